// Motion file -> .npy of the joints, for NumPy users: (S, T, 22, 3), or (S, P, T, 22, 3) for P
// persons, float32 metres, y up, padded frames included (the motion file's /lengths says how many
// are valid). Not here: the .npy format itself (npy.h).
#pragma once

#include <string>

#include "data/motion_file.h"

namespace pm::data {

void export_npy(const MotionFile& mf, const std::string& path);

}  // namespace pm::data
