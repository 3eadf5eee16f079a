// `priormdm train prior`: train an MDM prior (with the built-in text encoder) on a HumanML3D-layout
// folder, with a progress bar, atomic checkpoints and exact resume; `priormdm train classifier`:
// the evaluator's motion classifier on a corpus's action families (families.txt); `priormdm train
// commdm`: ComMDM's communication block on two-person sequences, the prior frozen; `priormdm train
// control`: a prior fine-tuned for joint control (DiffusionBlending's models).
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "cli/commands.h"
#include "cli/progress.h"
#include "data/masks.h"
#include "train/train_classifier.h"
#include "train/train_commdm.h"
#include "train/train_prior.h"

namespace pm::cli {

void add_train(CLI::App& app) {
  auto* train = app.add_subcommand("train", "Training");
  train->require_subcommand(1);
  auto o = std::make_shared<train::PriorTrainOptions>();
  o->model.latent_dim = 256, o->model.layers = 4, o->model.heads = 4, o->model.ff_size = 512, o->model.clip_dim = 256;
  auto* prior = train->add_subcommand("prior", "Train an MDM prior and its built-in text encoder (or on CLIP text with --clip)");
  prior->add_option("--data", o->data, "HumanML3D-layout folder (e.g. from `priormdm dataset synth`)")
      ->required()
      ->check(CLI::ExistingDirectory);
  prior->add_option("--out", o->out, "Checkpoint to write (.h5); the loss log goes beside it")->required();
  prior->add_flag("--resume", o->resume, "Continue from --out (weights, optimizer state and step)");
  prior->add_option("--continue-from", o->continue_from, "Continue a prior that holds no optimizer state (a packed one, "
                                                         "e.g. data/models/prior.h5) as a fresh run into --out: its "
                                                         "weights, config and step, the optimizer starting anew (an "
                                                         "averaged checkpoint continues from its average)")
      ->check(CLI::ExistingFile)
      ->excludes("--resume");
  prior->add_flag("--trans-emb", o->trans_emb, "A transition embedding, as DoubleTake's BABEL model: each frame's flag "
                  "(1 on the frames of a caption's transition ranges, 1 on DoubleTake's handshakes) appended to its "
                  "features; with --continue-from it is added to the prior, its output unchanged until trained");
  prior->add_option("--lambda-rcxyz", o->lambda_rcxyz, "Weight of the joint-position loss (the original's BABEL "
                                                       "model: 1; HumanML3D's MDM: 0)")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  prior->add_option("--lambda-vel", o->lambda_vel, "Weight of the feature-velocity loss (BABEL model: 1)")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  prior->add_option("--lambda-fc", o->lambda_fc, "Weight of the foot-contact loss (BABEL model: 1)")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  prior->add_option("--steps", o->steps, "Total training steps")->capture_default_str()->check(CLI::PositiveNumber);
  prior->add_option("--batch", o->batch, "Batch size")->capture_default_str()->check(CLI::PositiveNumber);
  prior->add_option("--lr", o->lr, "AdamW learning rate")->capture_default_str()->check(CLI::PositiveNumber);
  prior->add_option("--weight-decay", o->weight_decay, "AdamW weight decay")->capture_default_str();
  prior->add_option("--grad-clip", o->grad_clip, "Clip the gradient's global norm (0: off)")->capture_default_str();
  prior->add_option("--save-every", o->save_every, "Checkpoint every N steps")->capture_default_str()->check(CLI::PositiveNumber);
  prior->add_option("--seed", o->seed, "Seed of every random draw")->capture_default_str();
  prior->add_option("--ema", o->ema, "Decay of an exponential moving average of the weights, which the checkpoint then "
                                     "holds as its model (0: off; may be switched on when resuming)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 0.999999));
  prior->add_option("--latent-dim", o->model.latent_dim, "Transformer width")->capture_default_str();
  prior->add_option("--layers", o->model.layers, "Transformer layers")->capture_default_str();
  prior->add_option("--heads", o->model.heads, "Attention heads")->capture_default_str();
  prior->add_option("--ff-size", o->model.ff_size, "Feed-forward width")->capture_default_str();
  prior->add_option("--dropout", o->model.dropout, "Dropout")->capture_default_str();
  prior->add_option("--cond-mask-prob", o->model.cond_mask_prob, "Condition dropout (for classifier-free guidance)")
      ->capture_default_str();
  prior->add_option("--text-dim", o->model.clip_dim, "Width of the text embedding")->capture_default_str();
  prior->add_option("--diffusion-steps", o->diffusion.steps, "Diffusion steps")->capture_default_str();
  prior->add_option("--noise-schedule", o->diffusion.schedule, "cosine or linear")->capture_default_str();
  prior->add_option("--precision", o->precision, "The linear layers' products (forward and both gradients): fp32 (exact) or bf16 "
                                                "(AVX512-BF16 products, fp32 accumulation; master weights and AdamW stay fp32)")
      ->capture_default_str()
      ->check(CLI::IsMember({"fp32", "bf16"}));
  add_clip_option(prior);
  prior->callback([o] {
    o->clip = clip_option();
    Progress bar("train");
    o->progress = bar.callback();
    const train::TrainResult r = train::train_prior(*o);
    bar.finish();
    std::printf("wrote %s at step %lld (loss %.4f); loss log %s.loss.csv\n", o->out.c_str(),
                static_cast<long long>(r.step), r.loss, o->out.c_str());
  });

  auto f = std::make_shared<train::PriorTrainOptions>();
  f->init_from = default_model_path();
  auto mask_text = std::make_shared<std::vector<std::string>>();
  auto* ctl = train->add_subcommand("control", "Fine-tune a prior for joint control: the masked features of x_t stay "
                                               "clean (noise-filtered inpainting, spec §6.2)");
  ctl->add_option("--prior", f->init_from, "Prior checkpoint to start from (a fresh run)")->capture_default_str();
  ctl->add_option("--mask", *mask_text, "Control mask names, repeatable or comma-separated (root_horizontal, left_wrist, "
                                        "right_foot, ...)")
      ->required();
  ctl->add_option("--data", f->data, "HumanML3D-layout folder (e.g. from `priormdm dataset synth`)")
      ->required()
      ->check(CLI::ExistingDirectory);
  ctl->add_option("--out", f->out, "Checkpoint to write (.h5); the loss log goes beside it")->required();
  ctl->add_flag("--resume", f->resume, "Continue from --out (weights, optimizer state and step)");
  ctl->add_option("--steps", f->steps, "Total fine-tuning steps")->capture_default_str()->check(CLI::PositiveNumber);
  ctl->add_option("--batch", f->batch, "Batch size")->capture_default_str()->check(CLI::PositiveNumber);
  ctl->add_option("--lr", f->lr, "AdamW learning rate")->capture_default_str()->check(CLI::PositiveNumber);
  ctl->add_option("--save-every", f->save_every, "Checkpoint every N steps")->capture_default_str()->check(CLI::PositiveNumber);
  ctl->add_option("--seed", f->seed, "Seed of every random draw")->capture_default_str();
  ctl->add_option("--precision", f->precision, "The linear layers' products (forward and both gradients): fp32 (exact) or bf16 "
                                                "(AVX512-BF16 products, fp32 accumulation; master weights and AdamW stay fp32)")
      ->capture_default_str()
      ->check(CLI::IsMember({"fp32", "bf16"}));
  ctl->add_option("--ema", f->ema, "Decay of an exponential moving average of the weights (0: off), as train prior's")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 0.999999));
  ctl->add_option("--keyframes", f->keyframe_prob, "Probability that a sample's control is restricted to random "
                                                   "keyframes (sparse control; 0: dense only, as the original)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  ctl->add_option("--max-keyframes", f->max_keyframes, "A sparse sample keeps 1 to this many frames")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  add_clip_option(ctl);
  ctl->callback([f, mask_text] {
    f->clip = clip_option();
    f->masks.clear();
    for (const auto& m : *mask_text)
      for (auto& name : data::parse_mask_names(m)) f->masks.push_back(name);
    Progress bar("train");
    f->progress = bar.callback();
    const train::TrainResult r = train::train_control(*f);
    bar.finish();
    std::printf("wrote %s at step %lld (loss %.4f); loss log %s.loss.csv\n", f->out.c_str(),
                static_cast<long long>(r.step), r.loss, f->out.c_str());
  });

  auto c = std::make_shared<train::ClassifierTrainOptions>();
  auto* cls = train->add_subcommand("classifier", "Train the evaluator's motion classifier on a corpus's action families");
  cls->add_option("--data", c->data, "Corpus folder with families.txt (from `priormdm dataset synth`)")
      ->required()
      ->check(CLI::ExistingDirectory);
  cls->add_option("--out", c->out, "Checkpoint to write (.h5)")->required();
  cls->add_option("--steps", c->steps, "Training steps")->capture_default_str()->check(CLI::PositiveNumber);
  cls->add_option("--batch", c->batch, "Batch size")->capture_default_str()->check(CLI::PositiveNumber);
  cls->add_option("--lr", c->lr, "AdamW learning rate")->capture_default_str()->check(CLI::PositiveNumber);
  cls->add_option("--seed", c->seed, "Seed of every random draw")->capture_default_str();
  cls->add_option("--width", c->model.width, "Transformer width")->capture_default_str()->check(CLI::PositiveNumber);
  cls->add_option("--layers", c->model.layers, "Transformer layers")->capture_default_str()->check(CLI::PositiveNumber);
  cls->callback([c] {
    c->save_every = c->steps;
    Progress bar("train");
    c->progress = bar.callback();
    const train::ClassifierResult r = train::train_classifier(*c);
    bar.finish();
    std::printf("wrote %s (loss %.4f, validation accuracy %.1f %%)\n", c->out.c_str(), r.loss, 100 * r.val_accuracy);
  });

  auto m = std::make_shared<train::ComMdmTrainOptions>();
  m->prior = default_model_path();
  m->block.split = 0;  // 0: after the prior's last layer
  auto* com = train->add_subcommand("commdm", "Train ComMDM's communication block on two-person sequences, the prior "
                                              "frozen (spec §5.5)");
  com->add_option("--prior", m->prior, "Single-person prior checkpoint (a fresh run)")->capture_default_str();
  com->add_option("--data", m->data, "Two-person corpus folder (e.g. from `priormdm dataset synth --two-person`)")
      ->required()
      ->check(CLI::ExistingDirectory);
  com->add_option("--splits", m->splits, "Comma-separated splits to train on")->capture_default_str();
  com->add_option("--mode", m->mode, "text (captions, CFG dropout) or prefix (unconditional, prefix completion)")
      ->capture_default_str()
      ->check(CLI::IsMember({"text", "prefix"}));
  com->add_option("--out", m->out, "Checkpoint to write (.h5); the loss log goes beside it")->required();
  com->add_flag("--resume", m->resume, "Continue from --out (weights, optimizer state and step)");
  com->add_option("--split", m->block.split, "Cut the prior after this layer (0: after its last, as the original's 8)")
      ->capture_default_str();
  com->add_option("--func", m->block.func, "Communication IO: in_{both,other}_out_{cur,cond,direct}")->capture_default_str();
  com->add_option("--com-layers", m->block.layers, "Layers of the block's transformer")->capture_default_str();
  com->add_option("--com-heads", m->block.heads, "Heads of the block's transformer")->capture_default_str();
  com->add_option("--com-ff-size", m->block.ff_size, "Feed-forward width of the block's transformer")->capture_default_str();
  com->add_flag("--prior-dropout", m->block.prior_dropout, "Dropout inside the frozen prior too (the original's accident)");
  com->add_option("--canon-gain", m->block.canon_gain, "Scale of the canon numbers in the diffusion (1: the original's "
                  "tenths; 10: the motion's scale)")->capture_default_str()->check(CLI::PositiveNumber);
  com->add_flag("--block-words", m->block_words, "Give the block its own bag of words over the training captions' "
                "vocabulary (text mode; for priors whose text encoder lacks the interaction words; not in the original)");
  com->add_option("--canon-weight", m->canon_weight, "Add this weight × the canon numbers' mean squared error to the "
                  "loss (0: the original's loss, where they are 4 of the (1+T)·263 values; not in the original)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  com->add_option("--pair-joint-weight", m->pair_joint_weight, "Add this weight × the mean squared error (m²) of the "
                  "current person's joints placed relative to the other person, through both canon frames, to the loss "
                  "(0: the original's loss on features only; not in the original)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  com->add_option("--pair-root-weight", m->pair_root_weight, "The same for the root (pelvis) alone: the pair's "
                  "relative trajectory (0: off; not in the original)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  com->add_flag("--canon-at-crop", m->canon_at_crop, "Give each training window canon frames that place the pair as "
                "it stands at the window's first frame, not at the sequence's (person 0's rotation and the pair's "
                "centre kept; not in the original, whose windows start anywhere with the sequence's frames)");
  com->add_flag("--order-by-side", m->order_by_side, "Order each training window's persons so that person 1 stands "
                "to person 0's +x side where swapping them changes it by more than 0.2 m (a pair side by side; not in "
                "the original, which keeps the files' order)");
  com->add_flag("--no-mirrors", m->no_mirrors, "Leave the mirrored sequences out of training (the original trains on "
                "them too; a mirror swaps the hands and the side a pair stands or passes on)");
  com->add_flag("--text-from-start", m->text_from_start, "Text mode: start every training window at the sequence's "
                "first frame, where sampling starts an interaction (its length still random; not in the original, "
                "whose windows start anywhere)");
  com->add_flag("--zero-canon-head", m->zero_canon_head, "Start the canon head at zero and the block's bag of words "
                "at an embedding's scale (a fresh run; repeat it with --resume, which checks the run's record; not in the "
                "original, which initialises both as PyTorch does)");
  com->add_option("--init-block", m->init_block, "Start the block from this ComMDM checkpoint's block (whole or "
                  "block-only, e.g. a shipped one) with a fresh optimizer at step 0; its mode, --func, --com-*, --split, "
                  "--prior-dropout, --canon-gain, --canon-sigma, --person-roles, --block-words vocabulary and prior "
                  "weights must be this run's; repeat it with --resume (not in the original)")->check(CLI::ExistingFile);
  com->add_option("--canon-sigma", m->block.canon_sigma, "Precondition the canon path for a canon of this standard "
                  "deviation in the diffusion's space (0: off, the original; 0.1 suits the corpus's tenths; not in the "
                  "original)")->capture_default_str()->check(CLI::NonNegativeNumber);
  com->add_flag("--person-roles", m->block.person_roles, "Tell the block which person owns the canon frame (person 0) "
                "with a learned role token (not in the original)");
  com->add_option("--prior-precision", m->prior_precision, "The frozen prior's linear layers: fp32 (exact) or bf16 "
                                                           "(AVX512-BF16: faster; the block's own precision is --precision)")
      ->capture_default_str()
      ->check(CLI::IsMember({"fp32", "bf16"}));
  com->add_option("--precision", m->precision, "The linear layers' products (forward and both gradients): fp32 (exact) or bf16 "
                                                "(AVX512-BF16 products, fp32 accumulation; master weights and AdamW stay fp32)")
      ->capture_default_str()
      ->check(CLI::IsMember({"fp32", "bf16"}));
  com->add_option("--max-train", m->max_train, "Train on the first N sequences only, with their mirrors (0: all)")
      ->capture_default_str();
  com->add_option("--steps", m->steps, "Total training steps")->capture_default_str()->check(CLI::PositiveNumber);
  com->add_option("--batch", m->batch, "Batch size")->capture_default_str()->check(CLI::PositiveNumber);
  com->add_option("--lr", m->lr, "AdamW learning rate")->capture_default_str()->check(CLI::PositiveNumber);
  com->add_option("--save-every", m->save_every, "Checkpoint every N steps")->capture_default_str()->check(CLI::PositiveNumber);
  com->add_option("--seed", m->seed, "Seed of every random draw")->capture_default_str();
  add_clip_option(com);
  com->callback([m] {
    m->clip = clip_option();
    Progress bar("train");
    m->progress = bar.callback();
    const train::TrainResult r = train::train_commdm(*m);
    bar.finish();
    std::printf("wrote %s at step %lld (loss %.4f); loss log %s.loss.csv\n", m->out.c_str(),
                static_cast<long long>(r.step), r.loss, m->out.c_str());
  });
}

}  // namespace pm::cli
