// `priormdm dataset synth`: the procedural corpus in the HumanML3D (or 3DPW two-person) layout.
#include <cstdio>
#include <memory>
#include <string>

#include "cli/commands.h"
#include "cli/progress.h"
#include "data/synth/corpus.h"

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
}

}  // namespace pm::cli
