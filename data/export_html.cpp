// Motion file -> self-contained HTML viewer (export_html.h). The C++ side only packs data; the
// page's script below does all drawing.
#include "data/export_html.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>

#include "data/skeleton.h"
#include "tensor/check.h"

namespace pm::data {

namespace {

std::string base64(const std::vector<uint8_t>& bytes) {
  static constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3) {
    const uint32_t v = (bytes[i] << 16) | (bytes[i + 1] << 8) | bytes[i + 2];
    out += kAlphabet[v >> 18];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
    out += kAlphabet[v & 63];
  }
  if (i < bytes.size()) {
    const uint32_t v = (bytes[i] << 16) | (i + 1 < bytes.size() ? bytes[i + 1] << 8 : 0);
    out += kAlphabet[v >> 18];
    out += kAlphabet[(v >> 12) & 63];
    out += i + 1 < bytes.size() ? kAlphabet[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

// Little-endian on the wire whatever the host, since the page decodes with DataView(..., true).
void put_f32(std::vector<uint8_t>& out, float v) {
  uint32_t u;
  std::memcpy(&u, &v, 4);
  for (int k = 0; k < 4; ++k) out.push_back(static_cast<uint8_t>(u >> (8 * k)));
}
void put_i16(std::vector<uint8_t>& out, double metres) {
  const double mm = std::clamp(std::round(metres * 1000.0), -32767.0, 32767.0);
  const auto u = static_cast<uint16_t>(static_cast<int16_t>(mm));
  out.push_back(static_cast<uint8_t>(u & 0xff));
  out.push_back(static_cast<uint8_t>(u >> 8));
}

// A JSON string literal that is also safe inside <script>: '<', '>' and '&' are escaped, so a
// caption can never close the script element.
std::string json_string(const std::string& s) {
  std::string out = "\"";
  for (unsigned char c : s) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\r': out += "\\r"; break;
      case '\t': out += "\\t"; break;
      case '<': out += "\\u003c"; break;
      case '>': out += "\\u003e"; break;
      case '&': out += "\\u0026"; break;
      default:
        if (c < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof buf, "\\u%04x", c);
          out += buf;
        } else {
          out += static_cast<char>(c);
        }
    }
  }
  return out + "\"";
}

std::string html_escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '&': out += "&amp;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

template <class T>
std::string json_list(const std::vector<T>& v) {
  std::string out = "[";
  for (size_t i = 0; i < v.size(); ++i) {
    if (i) out += ',';
    if constexpr (std::is_same_v<T, std::string>) out += json_string(v[i]);
    else out += std::to_string(v[i]);
  }
  return out + "]";
}

// The page. Kept as one raw string so the exporter has no files to find at run time.
constexpr const char* kPageHead = R"PMHTML(<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>)PMHTML";

constexpr const char* kPageStyle = R"PMHTML(</title>
<style>
  html, body { margin: 0; background: #ffffff; font: 13px/1.3 system-ui, sans-serif; color: #222; }
  #bar { display: flex; gap: 8px; align-items: center; padding: 6px 8px; flex-wrap: wrap; }
  #bar button { min-width: 64px; }
  #scrub { flex: 1; min-width: 160px; }
  #timeline { display: block; margin: 0 8px; height: 10px; width: calc(100% - 16px); }
  #legend { padding: 2px 8px 4px; display: flex; gap: 14px; flex-wrap: wrap; }
  #legend span.sw { display: inline-block; width: 12px; height: 12px; margin-right: 4px; vertical-align: -2px; }
  #grid { display: grid; gap: 6px; padding: 0 8px 8px; justify-content: start; }
  .cell { display: flex; flex-direction: column; }
  .cell canvas { display: block; cursor: grab; border: 1px solid #ddd; }
  .caption { height: 34px; overflow: hidden; padding: 2px 2px; font-size: 12px; }
</style></head><body>
<div id="bar">
  <button id="play">Pause</button>
  <input id="scrub" type="range" min="0" value="0" step="1">
  <label>speed <select id="speed">
    <option value="0.25">0.25x</option><option value="0.5">0.5x</option><option value="1" selected>1x</option>
    <option value="2">2x</option><option value="4">4x</option></select></label>
  <span id="info"></span>
</div>
<canvas id="timeline"></canvas>
<div id="legend"></div>
<div id="grid"></div>
<script type="application/json" id="pm-data">)PMHTML";

constexpr const char* kPageScript = R"PMHTML(</script>
<script>
(function () {
  "use strict";
  const D = JSON.parse(document.getElementById("pm-data").textContent);
  const S = D.S, P = D.P, T = D.T, J = 22, K = D.K;
  function bytes(s) {
    const bin = atob(s), u = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) u[i] = bin.charCodeAt(i);
    return new DataView(u.buffer);
  }
  function f32(s) {
    const v = bytes(s), a = new Float32Array(v.byteLength / 4);
    for (let i = 0; i < a.length; i++) a[i] = v.getFloat32(4 * i, true);
    return a;
  }
  function i16(s) {
    const v = bytes(s), a = new Int16Array(v.byteLength / 2);
    for (let i = 0; i < a.length; i++) a[i] = v.getInt16(2 * i, true);
    return a;
  }
  const root = f32(D.root), rel = i16(D.rel), targets = D.targets ? f32(D.targets) : null;
  const KIND = ["#e8772e", "#2f7fd6", "#8e44c9"], KIND_NAME = ["interval", "blend", "handshake"];
  const PERSON = ["#e8772e", "#2f7fd6", "#2aa14a", "#c8324a"];
  const TARGET = "#d62828";

  function joint(s, p, t, j, out) {
    const q = (s * P + p) * T + t, k = (q * J + j) * 3;
    out[0] = root[2 * q] + rel[k] * 0.001;
    out[1] = rel[k + 1] * 0.001;
    out[2] = root[2 * q + 1] + rel[k + 2] * 0.001;
    return out;
  }
  function shade(hex, f) {  // f > 0 lightens towards white, f < 0 darkens towards black
    const n = parseInt(hex.slice(1), 16), c = [n >> 16, (n >> 8) & 255, n & 255];
    const m = c.map(v => Math.round(f > 0 ? v + (255 - v) * f : v * (1 + f)));
    return "rgb(" + m.join(",") + ")";
  }
  function figureColour(p, t) {
    if (D.frame_kind && P === 1) return KIND[D.frame_kind[t]];
    return PERSON[p % PERSON.length];
  }
  function caption(s, t) {
    if (D.segment && D.texts.length) return D.texts[D.segment[t]] || "";
    if (D.texts.length === S) return D.texts[s];
    return D.texts.length === 1 ? D.texts[0] : "";
  }

  // --- camera: orbit around the persons' mean root, shared by all cells ---
  const cam = { yaw: 0.6, pitch: 0.32, dist: 4.2 };
  const yawHash = /yaw=(-?[\d.]+)/.exec(location.hash);  // e.g. #yaw=3.1 looks from behind
  if (yawHash) cam.yaw = parseFloat(yawHash[1]);
  if (P > 1) cam.dist = 5.5;
  const FOCAL = 0.5 / Math.tan(20 * Math.PI / 180);  // 40 degree vertical field of view
  function view(target, w, h) {
    const cp = Math.cos(cam.pitch);
    const eye = [target[0] + cam.dist * cp * Math.sin(cam.yaw), target[1] + cam.dist * Math.sin(cam.pitch),
                 target[2] + cam.dist * cp * Math.cos(cam.yaw)];
    let f = [target[0] - eye[0], target[1] - eye[1], target[2] - eye[2]];
    const fl = Math.hypot(f[0], f[1], f[2]); f = f.map(v => v / fl);
    let r = [f[1] * 0 - f[2] * 1, f[2] * 0 - f[0] * 0, f[0] * 1 - f[1] * 0];  // f x up
    const rl = Math.hypot(r[0], r[1], r[2]); r = r.map(v => v / rl);
    const u = [r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]];
    return { eye, f, r, u, w, h, focal: FOCAL * h };
  }
  function toCam(v, p) {
    const d = [p[0] - v.eye[0], p[1] - v.eye[1], p[2] - v.eye[2]];
    return [d[0] * v.r[0] + d[1] * v.r[1] + d[2] * v.r[2], d[0] * v.u[0] + d[1] * v.u[1] + d[2] * v.u[2],
            d[0] * v.f[0] + d[1] * v.f[1] + d[2] * v.f[2]];
  }
  const NEAR = 0.05;
  function toScreen(v, c) { return [v.w / 2 + v.focal * c[0] / c[2], v.h / 2 - v.focal * c[1] / c[2]]; }
  function line3(ctx, v, a, b) {  // a segment clipped to the near plane
    let ca = toCam(v, a), cb = toCam(v, b);
    if (ca[2] < NEAR && cb[2] < NEAR) return;
    if (ca[2] < NEAR || cb[2] < NEAR) {
      const s = (NEAR - ca[2]) / (cb[2] - ca[2]), m = [0, 1, 2].map(i => ca[i] + (cb[i] - ca[i]) * s);
      if (ca[2] < NEAR) ca = m; else cb = m;
    }
    const sa = toScreen(v, ca), sb = toScreen(v, cb);
    ctx.moveTo(sa[0], sa[1]); ctx.lineTo(sb[0], sb[1]);
  }

  // --- layout ---
  const grid = document.getElementById("grid"), cells = [];
  for (let s = 0; s < S; s++) {
    const cell = document.createElement("div"); cell.className = "cell";
    const canvas = document.createElement("canvas");
    const cap = document.createElement("div"); cap.className = "caption";
    cell.appendChild(canvas); cell.appendChild(cap); grid.appendChild(cell);
    cells.push({ canvas, cap, text: null });
  }
  const dpr = window.devicePixelRatio || 1;
  function layout() {
    const cols = S <= 3 ? S : Math.ceil(Math.sqrt(S)), rows = Math.ceil(S / cols);
    // Width from the grid's own box (scrollbars excluded), less the 1 px canvas borders; the
    // columns are fixed so cells never wrap.
    const w = Math.max(120, Math.floor((grid.clientWidth - 16 - 6 * (cols - 1)) / cols) - 2);
    grid.style.gridTemplateColumns = "repeat(" + cols + ", " + (w + 2) + "px)";
    const top = grid.getBoundingClientRect().top;
    const hFit = Math.floor((window.innerHeight - top - 8) / rows) - 42;
    const h = Math.max(120, Math.min(Math.floor(w * 0.85), hFit));
    for (const c of cells) {
      c.canvas.style.width = w + "px"; c.canvas.style.height = h + "px";
      c.canvas.width = Math.round(w * dpr); c.canvas.height = Math.round(h * dpr);
      c.cap.style.width = w + "px";
    }
    const tl = document.getElementById("timeline");
    tl.width = Math.round(tl.clientWidth * dpr); tl.height = Math.round(10 * dpr);
    dirty = true;
  }

  // --- drawing ---
  const tmp = [0, 0, 0], tmp2 = [0, 0, 0];
  function drawCell(s, t) {
    const c = cells[s], ctx = c.canvas.getContext("2d"), W = c.canvas.width, H = c.canvas.height;
    const ft = Math.min(t, D.lengths[s] - 1);
    ctx.fillStyle = "#f6f6f2"; ctx.fillRect(0, 0, W, H);
    const target = [0, 0.9, 0];
    for (let p = 0; p < P; p++) { joint(s, p, ft, 0, tmp); target[0] += tmp[0] / P; target[2] += tmp[2] / P; }
    const v = view(target, W, H);
    // ground grid, 0.5 m squares snapped to world coordinates so it slides as the figure walks
    ctx.strokeStyle = "#d4d4cc"; ctx.lineWidth = dpr; ctx.beginPath();
    const gx = Math.round(target[0] * 2) / 2, gz = Math.round(target[2] * 2) / 2, R = 4;
    for (let k = -R; k <= R; k += 0.5) {
      line3(ctx, v, [gx + k, 0, gz - R], [gx + k, 0, gz + R]);
      line3(ctx, v, [gx - R, 0, gz + k], [gx + R, 0, gz + k]);
    }
    ctx.stroke();
    // root trails
    for (let p = 0; p < P; p++) {
      ctx.strokeStyle = shade(PERSON[p % PERSON.length], 0.55); ctx.lineWidth = 2 * dpr; ctx.beginPath();
      for (let k = Math.max(0, ft - 600); k < ft; k++) {
        joint(s, p, k, 0, tmp); joint(s, p, k + 1, 0, tmp2); tmp[1] = 0; tmp2[1] = 0; line3(ctx, v, tmp, tmp2);
      }
      ctx.stroke();
    }
    // control targets: the whole path, broken where a frame has none, and the current one
    if (targets) {
      for (let k = 0; k < K; k++) {
        ctx.strokeStyle = TARGET; ctx.lineWidth = 2 * dpr; ctx.setLineDash([5 * dpr, 3 * dpr]); ctx.beginPath();
        let prev = null;
        for (let f = 0; f < D.lengths[s]; f++) {
          const o = ((s * T + f) * K + k) * 3;
          if (isNaN(targets[o]) || isNaN(targets[o + 1]) || isNaN(targets[o + 2])) { prev = null; continue; }
          const cur = [targets[o], targets[o + 1], targets[o + 2]];
          if (prev) line3(ctx, v, prev, cur);
          prev = cur;
        }
        ctx.stroke(); ctx.setLineDash([]);
        const o = ((s * T + ft) * K + k) * 3;
        if (!isNaN(targets[o])) {
          const cc = toCam(v, [targets[o], targets[o + 1], targets[o + 2]]);
          if (cc[2] > NEAR) {
            const q = toScreen(v, cc);
            ctx.fillStyle = TARGET; ctx.beginPath(); ctx.arc(q[0], q[1], 5 * dpr, 0, 2 * Math.PI); ctx.fill();
          }
        }
      }
    }
    // figures, far person first
    const order = [];
    for (let p = 0; p < P; p++) order.push([toCam(v, joint(s, p, ft, 0, tmp))[2], p]);
    order.sort((a, b) => b[0] - a[0]);
    const SHADE = [-0.25, 0.25, 0, -0.25, 0.25];  // right chains darker, left lighter
    for (const [, p] of order) {
      const base = figureColour(p, ft);
      D.chains.forEach((chain, ci) => {
        ctx.strokeStyle = shade(base, SHADE[ci]); ctx.lineWidth = (ci === 2 ? 5 : 4) * dpr;
        ctx.lineCap = "round"; ctx.lineJoin = "round"; ctx.beginPath();
        for (let i = 0; i + 1 < chain.length; i++)
          line3(ctx, v, joint(s, p, ft, chain[i], tmp), joint(s, p, ft, chain[i + 1], tmp2));
        ctx.stroke();
      });
      const head = toCam(v, joint(s, p, ft, 15, tmp));
      if (head[2] > NEAR) {
        const q = toScreen(v, head);
        ctx.fillStyle = base; ctx.beginPath(); ctx.arc(q[0], q[1], Math.max(3, 0.09 * v.focal / head[2]), 0, 2 * Math.PI);
        ctx.fill();
      }
    }
    ctx.fillStyle = "#555"; ctx.font = (11 * dpr) + "px sans-serif";
    let label = S > 1 ? "sample " + s : "";
    if (D.frame_kind) label += (label ? " \u00b7 " : "") + KIND_NAME[D.frame_kind[ft]];
    ctx.fillText(label, 6 * dpr, 14 * dpr);
    const text = caption(s, ft);
    if (text !== c.text) { c.cap.textContent = text; c.text = text; }
  }
  function drawTimeline(t) {
    const tl = document.getElementById("timeline"), ctx = tl.getContext("2d"), W = tl.width, H = tl.height;
    ctx.fillStyle = "#ddd"; ctx.fillRect(0, 0, W, H);
    if (D.frame_kind) {
      for (let f = 0; f < T; f++) {
        ctx.fillStyle = KIND[D.frame_kind[f]];
        const x0 = Math.floor(f * W / T), x1 = Math.ceil((f + 1) * W / T);
        ctx.fillRect(x0, 0, x1 - x0, H);
      }
    }
    ctx.fillStyle = "#111"; ctx.fillRect(Math.floor(t * W / T), 0, Math.max(2, dpr * 2), H);
  }
  function legend() {
    const el = document.getElementById("legend"), items = [];
    if (D.frame_kind) KIND.forEach((c, i) => items.push([c, KIND_NAME[i]]));
    if (P > 1) for (let p = 0; p < P; p++) items.push([PERSON[p % PERSON.length], "person " + p]);
    if (targets) items.push([TARGET, "target: " + D.target_joints.join(", ")]);
    for (const [c, name] of items) {
      const span = document.createElement("span"), sw = document.createElement("span");
      sw.className = "sw"; sw.style.background = c; span.appendChild(sw);
      span.appendChild(document.createTextNode(name)); el.appendChild(span);
    }
  }

  // --- playback ---
  const play = document.getElementById("play"), scrub = document.getElementById("scrub");
  const speedSel = document.getElementById("speed"), info = document.getElementById("info");
  scrub.max = T - 1;
  let t = 0, playing = !/paused/.test(location.hash), last = null, dirty = true, shown = -1;
  const m = /frame=(\d+)/.exec(location.hash);
  if (m) t = Math.min(T - 1, parseInt(m[1], 10));
  function setPlaying(on) { playing = on; play.textContent = on ? "Pause" : "Play"; last = null; }
  setPlaying(playing);
  play.onclick = () => setPlaying(!playing);
  scrub.oninput = () => { t = parseInt(scrub.value, 10); dirty = true; };
  window.addEventListener("keydown", e => {
    if (e.code === "Space") { setPlaying(!playing); e.preventDefault(); }
    else if (e.code === "ArrowRight") { t = Math.min(T - 1, Math.floor(t) + 1); dirty = true; }
    else if (e.code === "ArrowLeft") { t = Math.max(0, Math.floor(t) - 1); dirty = true; }
  });
  let drag = null;
  grid.addEventListener("pointerdown", e => { drag = [e.clientX, e.clientY]; });
  window.addEventListener("pointerup", () => { drag = null; });
  window.addEventListener("pointermove", e => {
    if (!drag) return;
    cam.yaw -= (e.clientX - drag[0]) * 0.01;
    cam.pitch = Math.min(1.45, Math.max(0.02, cam.pitch + (e.clientY - drag[1]) * 0.01));
    drag = [e.clientX, e.clientY]; dirty = true;
  });
  grid.addEventListener("wheel", e => {
    cam.dist = Math.min(30, Math.max(1.2, cam.dist * Math.exp(e.deltaY * 0.001))); dirty = true; e.preventDefault();
  }, { passive: false });
  window.addEventListener("resize", layout);

  function render() {
    const f = Math.floor(t);
    if (!dirty && f === shown) return;
    for (let s = 0; s < S; s++) drawCell(s, f);
    drawTimeline(f);
    scrub.value = f;
    info.textContent = "frame " + f + " / " + (T - 1) + "  (" + (f / D.fps).toFixed(2) + " s of " +
                       ((T - 1) / D.fps).toFixed(2) + " s)";
    shown = f; dirty = false;
  }
  function tick(now) {
    if (playing) {
      if (last !== null) t = (t + (now - last) / 1000 * D.fps * parseFloat(speedSel.value)) % T;
      last = now;
    }
    render();
    requestAnimationFrame(tick);
  }
  legend();
  layout();
  render();  // draw at once, so the page shows the figure even before the first animation frame
  requestAnimationFrame(tick);
})();
</script>
</body></html>
)PMHTML";

}  // namespace

std::string motion_to_html(const MotionFile& mf, const HtmlOptions& opt) {
  validate_motion_file(mf);
  const int64_t S = mf.num_samples(), P = mf.num_persons(), T = mf.num_frames();

  // Root x, z per (s, p, t) as float32; joints relative to (root x, 0, root z) in int16 mm, so a
  // long walk far from the origin keeps millimetre precision at two bytes a value.
  std::vector<uint8_t> root, rel;
  root.reserve(S * P * T * 8);
  rel.reserve(S * P * T * kJoints * 6);
  const float* j = mf.joints.data();
  for (int64_t q = 0; q < S * P * T; ++q) {
    const float* f = j + q * kJoints * 3;
    put_f32(root, f[0]);
    put_f32(root, f[2]);
    for (int k = 0; k < kJoints; ++k) {
      put_i16(rel, static_cast<double>(f[3 * k]) - f[0]);
      put_i16(rel, f[3 * k + 1]);
      put_i16(rel, static_cast<double>(f[3 * k + 2]) - f[2]);
    }
  }

  std::vector<int64_t> lengths = mf.lengths;
  if (lengths.empty()) lengths.assign(S, T);
  std::vector<std::vector<int>> chains;
  for (const auto& c : kChains) {
    std::vector<int> chain;
    for (int k : c)
      if (k >= 0) chain.push_back(k);
    chains.push_back(chain);
  }

  std::string data = "{\"S\":" + std::to_string(S) + ",\"P\":" + std::to_string(P) + ",\"T\":" + std::to_string(T);
  char fps[32];
  std::snprintf(fps, sizeof fps, "%.9g", mf.fps);
  data += ",\"fps\":" + std::string(fps) + ",\"lengths\":" + json_list(lengths) + ",\"texts\":" + json_list(mf.texts);
  data += ",\"chains\":[";
  for (size_t i = 0; i < chains.size(); ++i) {
    if (i) data += ',';
    data += json_list(chains[i]);
  }
  data += "]";
  data += ",\"frame_kind\":" + (mf.frame_kind.empty() ? std::string("null") : json_list(mf.frame_kind));
  data += ",\"segment\":" + (mf.segment.empty() ? std::string("null") : json_list(mf.segment));
  if (mf.targets.defined()) {
    std::vector<uint8_t> tb;
    tb.reserve(mf.targets.numel() * 4);
    for (int64_t i = 0; i < mf.targets.numel(); ++i) put_f32(tb, mf.targets.data()[i]);
    data += ",\"K\":" + std::to_string(mf.targets.size(2)) + ",\"targets\":\"" + base64(tb) +
            "\",\"target_joints\":" + json_list(mf.target_joints);
  } else {
    data += ",\"K\":0,\"targets\":null,\"target_joints\":[]";
  }
  data += ",\"root\":\"" + base64(root) + "\",\"rel\":\"" + base64(rel) + "\"}";

  std::string page = kPageHead;
  page += html_escape(opt.title);
  page += kPageStyle;
  page += data;
  page += kPageScript;
  return page;
}

void write_html(const std::string& path, const MotionFile& mf, const HtmlOptions& opt) {
  const std::string page = motion_to_html(mf, opt);
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  PM_CHECK(f.good(), path, ": cannot open for writing");
  f.write(page.data(), static_cast<std::streamsize>(page.size()));
  f.close();
  PM_CHECK(!f.fail(), path, ": write failed (disk full?)");
}

}  // namespace pm::data
