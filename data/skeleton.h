// The 22-joint SMPL skeleton of HumanML3D (spec §3.2): names, parents, kinematic chains, raw unit
// offsets, the lower-body set and the feature layout of the 263-d representation. Constants only.
#pragma once

#include <array>
#include <cstdint>
#include <string_view>

namespace pm::data {

constexpr int kJoints = 22;
constexpr int kFeatures = 263;
constexpr int kFps = 20;
constexpr int kMaxFrames = 196;

enum Joint : int {
  kPelvis = 0, kLeftHip, kRightHip, kSpine1, kLeftKnee, kRightKnee, kSpine2, kLeftAnkle, kRightAnkle, kSpine3,
  kLeftFoot, kRightFoot, kNeck, kLeftCollar, kRightCollar, kHead, kLeftShoulder, kRightShoulder, kLeftElbow,
  kRightElbow, kLeftWrist, kRightWrist,
};

constexpr std::array<std::string_view, kJoints> kJointNames = {
    "pelvis",     "left_hip",    "right_hip",     "spine1",         "left_knee",     "right_knee",
    "spine2",     "left_ankle",  "right_ankle",   "spine3",         "left_foot",     "right_foot",
    "neck",       "left_collar", "right_collar",  "head",           "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist",    "right_wrist"};

// The index of a joint by name, or -1 for a name that is no joint.
constexpr int joint_index(std::string_view name) {
  for (int j = 0; j < kJoints; ++j)
    if (kJointNames[static_cast<size_t>(j)] == name) return j;
  return -1;
}

constexpr std::array<int, kJoints> kParents = {-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19};

// t2m_raw_offsets: unit directions from each joint's parent, in the rest pose.
constexpr std::array<std::array<float, 3>, kJoints> kRawOffsets = {{
    {0, 0, 0},  {1, 0, 0},  {-1, 0, 0}, {0, 1, 0},  {0, -1, 0}, {0, -1, 0}, {0, 1, 0},  {0, -1, 0},
    {0, -1, 0}, {0, 1, 0},  {0, 0, 1},  {0, 0, 1},  {0, 1, 0},  {1, 0, 0},  {-1, 0, 0}, {0, 0, 1},
    {0, -1, 0}, {0, -1, 0}, {0, -1, 0}, {0, -1, 0}, {0, -1, 0}, {0, -1, 0},
}};

// t2m_kinematic_chain: the five limbs (also what the viewer draws).
constexpr std::array<std::array<int, 6>, 5> kChains = {{
    {0, 2, 5, 8, 11, -1}, {0, 1, 4, 7, 10, -1}, {0, 3, 6, 9, 12, 15}, {9, 14, 17, 19, 21, -1}, {9, 13, 16, 18, 20, -1},
}};

// Left/right pairs swapped by mirroring (with x negated).
constexpr std::array<int, 8> kLeftChain = {1, 4, 7, 10, 13, 16, 18, 20};
constexpr std::array<int, 8> kRightChain = {2, 5, 8, 11, 14, 17, 19, 21};

// HML_LOWER_BODY_JOINTS.
constexpr std::array<int, 9> kLowerBody = {0, 1, 2, 4, 5, 7, 8, 10, 11};

// Foot-contact joints, in feature order (259..262): left ankle, left foot, right ankle, right foot.
constexpr std::array<int, 4> kFootJoints = {7, 10, 8, 11};

// Feature layout of one 263-d frame (spec §3.1).
namespace feat {
constexpr int kRootRotVel = 0;  // 1: half the yaw increment (arcsin of the half-angle sine)
constexpr int kRootLinVel = 1;  // 2: x, z in the facing frame
constexpr int kRootY = 3;       // 1: absolute height
constexpr int kRic = 4;         // 63: joints 1..21 root-relative (x, z), absolute y, facing frame
constexpr int kRot = 67;        // 126: joints 1..21 local rotations, continuous 6D
constexpr int kVel = 193;       // 66: all 22 joints' velocities in the facing frame
constexpr int kContact = 259;   // 4: foot contacts
constexpr int ric(int joint) { return kRic + 3 * (joint - 1); }   // joint in 1..21
constexpr int rot(int joint) { return kRot + 6 * (joint - 1); }   // joint in 1..21
constexpr int vel(int joint) { return kVel + 3 * joint; }         // joint in 0..21
}  // namespace feat

}  // namespace pm::data
