// Motion file -> one self-contained HTML viewer: inline script, a 2D canvas with a hand-written
// perspective projection, no external scripts, fonts or network. Not here: video or mesh rendering.
//
// What the page does: plays every sample side by side in a grid (play/pause, a scrubber, a speed
// selector, space / arrow keys; drag to orbit the camera, wheel to zoom), draws each person as a
// stick figure of the five kinematic chains over a ground grid with the root's trail, colours
// persons differently, colours frames by kind as the original videos do (interval orange, blend
// blue, handshake purple; also a timeline bar with a legend), shows each sample's caption (the
// current segment's prompt for long motions), and draws control targets as red polylines with a
// marker at the current frame. The URL fragment may say `#paused` and/or `frame=N` (used by tests
// and for sharing a moment).
//
// Embedding: per (sample, person, frame) the root's x, z as float32, and all 22 joints relative to
// (root x, 0, root z) as int16 millimetres (±32 m), both base64 in a JSON block; targets as float32
// with NaN. About 190 bytes per frame per person: a 12,000-frame (10-minute) motion is ~2.3 MB.
#pragma once

#include <string>

#include "data/motion_file.h"

namespace pm::data {

struct HtmlOptions {
  std::string title = "priormdm motion";
};

// Validates the motion file and returns the page.
std::string motion_to_html(const MotionFile& mf, const HtmlOptions& opt = {});
void write_html(const std::string& path, const MotionFile& mf, const HtmlOptions& opt = {});

}  // namespace pm::data
