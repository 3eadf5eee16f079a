// `priormdm dataset synth`: the procedural corpus in the HumanML3D (or 3DPW two-person) layout;
// `priormdm dataset pairs`: a two-person split as a motion file.
#include <cstdio>
#include <memory>
#include <string>

#include "cli/commands.h"
#include "cli/progress.h"
#include "data/synth/corpus.h"
#include "data/two_person_dataset.h"

namespace pm::cli {

void add_dataset(CLI::App& app) {
  auto* dataset = app.add_subcommand("dataset", "Motion datasets");
  dataset->require_subcommand(1);
  auto o = std::make_shared<data::synth::SynthOptions>();
  auto* synth = dataset->add_subcommand("synth", "Write the procedural motion corpus (HumanML3D layout, or the "
                                                 "3DPW two-person layout with --two-person)");
  synth->add_option("--out", o->out, "Output folder (created)")->required();
  synth->add_option("--seed", o->seed, "Random seed (the same seed writes the same files)")->capture_default_str();
  synth->add_option("--clips", o->clips, "Single-person clips (before mirroring)")->capture_default_str()->check(CLI::PositiveNumber);
  synth->add_option("--sequential", o->sequential, "Also write this many two-action clips (\"... and then ...\") "
                    "into the train split")->capture_default_str()->check(CLI::NonNegativeNumber);
  synth->add_flag("--transitions", o->transitions, "With --sequential: also caption each two-action clip's actions "
                  "as sub-clips that end or begin with the frames around the switch (BABEL's \"action + transition\" "
                  "items)");
  synth->add_option("--moving-joins", o->moving_joins, "Of the --sequential clips, this many join two locomotions "
                    "(walk, jog, run) in motion: the second starts at full speed where the first is still moving")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  synth->add_option("--between", o->between, "Also write this many clips of one action between the end of another "
                    "and the start of a third, captioned as that action alone (DoubleTake's middle intervals), into "
                    "the train split")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  synth->add_option("--seated", o->seated, "Also write this many clips of sit_down or stand_up between two standing "
                    "actions, or of an action after a sit_down or before a stand_up, the change of posture in the "
                    "transition frames, captioned as that action alone, into the train split")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  synth->add_flag("--two-person", o->two_person, "Write two-person interaction sequences instead");
  synth->add_option("--train-pairs", o->train_pairs, "Two-person train sequences")->capture_default_str();
  synth->add_option("--val-pairs", o->val_pairs, "Two-person validation sequences")->capture_default_str();
  synth->add_option("--test-pairs", o->test_pairs, "Two-person test sequences")->capture_default_str();
  synth->callback([o] {
    Progress bar(o->two_person ? "pairs" : "clips");
    data::synth::synthesize_corpus(*o, [&](int64_t done, int64_t total) { bar.update(done, total); });
    bar.finish();
    std::printf("wrote %s\n", o->out.c_str());
  });

  struct PairOpts {
    std::string data, split = "validation";
    int64_t frames = 80;
    bool mirrors = false;
    MotionOutputs out;
  };
  auto q = std::make_shared<PairOpts>();
  auto* pairs = dataset->add_subcommand("pairs", "Write a two-person corpus split as a motion file (persons placed by "
                                                 "their canon frames), e.g. as input for `two-person --prefix`");
  pairs->add_option("--data", q->data, "Two-person corpus folder (3DPW layout)")->required()->check(CLI::ExistingDirectory);
  pairs->add_option("--split", q->split, "train, validation or test")->capture_default_str();
  pairs->add_option("--frames", q->frames, "Frames per sequence (the first ones; shorter sequences are left out)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  pairs->add_flag("--mirrors", q->mirrors, "Include the mirrored sequences");
  add_output_options(pairs, q->out);
  pairs->callback([q] {
    data::TwoPersonOptions opt;
    opt.mode = data::TwoPersonMode::prefix;
    opt.prefix_frames = q->frames;
    const data::TwoPersonDataset ds(q->data, {q->split}, opt);
    const data::MotionFile mf = data::pairs_motion_file(ds, q->frames, q->mirrors);
    std::printf("%lld sequences of %lld frames\n", static_cast<long long>(mf.num_samples()),
                static_cast<long long>(mf.num_frames()));
    write_outputs(mf, q->out);
  });
}

}  // namespace pm::cli
