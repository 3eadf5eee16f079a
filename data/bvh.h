// A BVH (Biovision hierarchy) reader and its forward kinematics: what the exporter's round-trip test
// and any BVH import need. Any hierarchy and any channel order; units are whatever the file uses.
// Not here: writing BVH from joint positions (export_bvh.h).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "tensor/tensor.h"

namespace pm::data {

struct BvhJoint {
  std::string name;
  int parent = -1;                   // index into Bvh::joints; -1 for the root
  std::array<double, 3> offset{};    // from the parent, in the parent's frame, file units
  std::vector<std::string> channels; // as written: "Xposition", ..., "Zrotation"
  int first_channel = 0;             // column of channels[0] in a motion row
  bool has_end_site = false;
  std::array<double, 3> end_offset{};
};

struct Bvh {
  std::vector<BvhJoint> joints;  // file order: every parent before its children
  int64_t frames = 0;
  double frame_time = 0;         // seconds
  int channels = 0;              // values per motion row
  std::vector<double> motion;    // (frames, channels), rotations in degrees
};

// Parses BVH text; `name` labels errors ("walk.bvh: line 12: expected OFFSET, got ...").
Bvh parse_bvh(const std::string& text, const std::string& name = "bvh");
Bvh read_bvh(const std::string& path);

// World positions of every joint per frame: (frames, joints, 3), file units. Each joint's local
// transform is its offset, then its position channels, then its rotation channels applied in the
// listed order (the first listed is outermost: "Zrotation Xrotation Yrotation" is Rz·Rx·Ry).
Tensor bvh_positions(const Bvh& bvh);

}  // namespace pm::data
