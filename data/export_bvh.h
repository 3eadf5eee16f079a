// Joint positions -> BVH that Blender (and other DCC tools) can open: the 22-joint hierarchy of
// data/skeleton.h with per-frame rotations solved from the positions. Not here: the BVH reader and
// forward kinematics (bvh.h), nor any retargeting to other skeletons.
//
// What gets written:
// - ROOT pelvis with 6 channels (Xposition Yposition Zposition Zrotation Xrotation Yrotation), every
//   other joint with 3 (Zrotation Xrotation Yrotation): rotation matrix Rz·Rx·Ry, degrees. Leaves
//   (feet, head, wrists) carry an End Site along their bone and a zero rotation.
// - Units: centimetres by default (BvhOptions::scale = 100 units per metre, as mocap BVH files
//   usually are; in Blender's importer set Scale 0.01 for metres), y up, the skeleton faces +z.
// - Offsets: the rest pose. A bone from a single-child parent points along kRawOffsets with its
//   mean measured length. The children of the two branching joints (pelvis: hips and spine1;
//   spine3: neck and collars) keep their mean measured placement in the parent's body frame
//   instead, because one rotation can align two or three child bones only if the rest pose has
//   their actual angles between them.
// - Rotations: each branching joint gets the full rotation of its body frame (x from the right to
//   the left child, y towards the up child, z = x × y). Every other joint gets the shortest
//   rotation (a swing, no twist) that turns its child bone from where its parent's rotation left it
//   onto the measured direction; the twist is therefore inherited down each chain.
// Round trip: FK of the written file reproduces the joints exactly (up to print precision) when the
// bones are rigid; otherwise the error is the bone-length and branch-shape variation of the input.
#pragma once

#include <string>
#include <vector>

#include "data/motion_file.h"
#include "tensor/tensor.h"

namespace pm::data {

struct BvhOptions {
  double scale = 100.0;  // file units per metre: 100 = centimetres, 1 = metres
};

// joints (T, 22, 3) in metres -> BVH text. Throws on wrong shapes, non-finite values or T < 1.
std::string joints_to_bvh(const Tensor& joints, double fps, const BvhOptions& opt = {});
void write_bvh(const std::string& path, const Tensor& joints, double fps, const BvhOptions& opt = {});

// One BVH per sample and person, each cut to its sample's length. With a single motion the file is
// `path`; otherwise `stem_s00[_p0].bvh` beside it. Returns the paths written.
std::vector<std::string> export_bvh(const MotionFile& mf, const std::string& path, const BvhOptions& opt = {});

}  // namespace pm::data
