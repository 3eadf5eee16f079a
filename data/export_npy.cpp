// Motion file -> joints .npy (export_npy.h).
#include "data/export_npy.h"

#include "data/npy.h"

namespace pm::data {

void export_npy(const MotionFile& mf, const std::string& path) {
  validate_motion_file(mf);
  write_npy(path, mf.joints);
}

}  // namespace pm::data
