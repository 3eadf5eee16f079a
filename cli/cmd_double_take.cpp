// `priormdm double-take`: minutes-long motion from a prior trained on short clips (DoubleTake,
// sequential composition): intervals from repeated --text/--seconds or a prompt file.
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "cli/commands.h"
#include "cli/progress.h"
#include "infer/double_take.h"

namespace pm::cli {

void add_double_take_options(CLI::App* cmd, infer::DoubleTakeOptions& d, std::string& mask) {
  cmd->add_option("--handshake", d.handshake, "Frames shared by consecutive intervals")->capture_default_str();
  cmd->add_option("--blend", d.blend, "Frames of each soft-mask ramp in the second take")->capture_default_str();
  cmd->add_option("--skip-steps", d.skip_steps, "Second take: skipped steps of the full 1000 (scaled when respaced)")
      ->capture_default_str();
  cmd->add_option("--soft-mask", mask, "code (handshake kept, ramps beside it) or paper (ramps into the handshake)")
      ->capture_default_str()
      ->check(CLI::IsMember({"code", "paper"}));
  cmd->add_option("--m-hard", d.m_hard, "Ramp value far from the handshake")->capture_default_str();
  cmd->add_option("--m-soft", d.m_soft, "Paper mask: value on the handshake")->capture_default_str();
  cmd->add_flag("--anchor-rotations", d.anchor_heading,
                "Turn each interval's rotation features into its neighbour's heading before cross-fading and "
                "stitching (not in the original; see README)");
}

infer::SoftMask soft_mask_from(const std::string& mask) {
  PM_CHECK(mask == "code" || mask == "paper", "--soft-mask: expected code or paper, got '", mask, "'");
  return mask == "paper" ? infer::SoftMask::kPaper : infer::SoftMask::kCode;
}

void add_double_take(CLI::App& app) {
  struct Opts {
    infer::DoubleTakeOptions d;
    std::vector<std::string> texts;
    std::vector<double> seconds;
    std::string prompts, mask = "code", model = default_double_take_model_path();
    bool first_only = false, second_only = false;
    MotionOutputs out;
  };
  auto o = std::make_shared<Opts>();
  auto* cmd = app.add_subcommand("double-take", "Long motion from a list of intervals (DoubleTake): each interval has "
                                                "its own prompt and length, joined by handshakes and refined transitions");
  auto* text = cmd->add_option("--text", o->texts, "Prompt of the next interval (repeat, in order)");
  cmd->add_option("--seconds", o->seconds, "Length of each interval in seconds (20 fps, handshakes included); one "
                                           "value for all, or one per --text (default 7.5)");
  cmd->add_option("--prompts", o->prompts, "Prompt file: .txt (one prompt per line, 150 frames each) or .csv "
                                           "(text,length in frames including handshakes)")
      ->excludes(text)
      ->check(CLI::ExistingFile);
  add_double_take_options(cmd, o->d, o->mask);
  cmd->add_option("--guidance", o->d.guidance, "Classifier-free guidance scale of the first take")->capture_default_str();
  cmd->add_flag("--first-take-only", o->first_only, "Skip the second take");
  cmd->add_flag("--second-take-only", o->second_only, "No handshake blending in the first take (as the original's flag)");
  cmd->add_option("--steps", o->d.steps, "Sampling steps (respaced; 0: the model's default)")->capture_default_str();
  cmd->add_option("--seed", o->d.seed, "Random seed")->capture_default_str();
  cmd->add_option("--max-rows", o->d.max_rows, "Rows per network forward, bounding memory (0: all; the result is "
                                               "the same)")
      ->capture_default_str();
  cmd->add_option("--model", o->model, "Prior checkpoint (.h5); the default is the built-in prior continued on "
                                       "two-action clips")
      ->capture_default_str();
  add_output_options(cmd, o->out);
  add_clip_option(cmd);
  cmd->callback([o] {
    if (o->first_only && o->second_only) throw Error("double-take: --first-take-only and --second-take-only exclude each other");
    o->d.second_take = !o->first_only;
    o->d.first_take = !o->second_only;
    o->d.mask = soft_mask_from(o->mask);
    std::vector<infer::Interval> intervals;
    if (!o->prompts.empty()) {
      if (!o->seconds.empty()) throw Error("double-take: --seconds goes with --text; a prompt file carries its lengths");
      intervals = infer::read_prompt_file(o->prompts);
    } else {
      if (o->texts.empty()) throw Error("double-take: give the intervals with --text (repeated) or --prompts FILE");
      if (o->seconds.size() > 1 && o->seconds.size() != o->texts.size())
        throw Error("double-take: expected one --seconds or one per --text (" + std::to_string(o->texts.size()) +
                    "), got " + std::to_string(o->seconds.size()));
      for (size_t i = 0; i < o->texts.size(); ++i) {
        const double s = o->seconds.empty() ? 7.5 : o->seconds[o->seconds.size() == 1 ? 0 : i];
        if (!(s > 0)) throw Error("double-take: --seconds must be positive, got " + std::to_string(s));
        intervals.push_back({o->texts[i], static_cast<int64_t>(std::lround(s * 20))});
      }
    }
    const auto model = load_prior(o->model);
    const std::vector<int64_t> len =
        infer::double_take_lengths(intervals, o->d, model->config.extra.value("max_frames", int64_t{196}));
    for (size_t i = 0; i < len.size(); ++i)
      if (len[i] != intervals[i].frames)
        std::fprintf(stderr, "warning: interval %zu ('%s') is %lld frames, below the minimum 2h + 2b + 10 = %lld; "
                     "clamped to %lld\n", i + 1, intervals[i].text.c_str(), static_cast<long long>(intervals[i].frames),
                     static_cast<long long>(len[i]), static_cast<long long>(len[i]));
    Progress bar("double take");
    o->d.progress = bar.callback();
    std::vector<std::string> unknown;
    const data::MotionFile mf = infer::double_take(*model, intervals, o->d, &unknown);
    bar.finish();
    warn_unknown_words(unknown);
    std::printf("%zu intervals, %lld frames (%.1f s)\n", intervals.size(), static_cast<long long>(mf.num_frames()),
                static_cast<double>(mf.num_frames()) / mf.fps);
    write_outputs(mf, o->out);
  });
}

}  // namespace pm::cli
