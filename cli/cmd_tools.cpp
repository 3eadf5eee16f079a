// Subcommands that inspect or convert: info, denoise (the parity harness), export, pack.
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

#include "cli/commands.h"
#include "data/export_bvh.h"
#include "data/export_html.h"
#include "data/export_npy.h"
#include "data/motion_file.h"
#include "infer/denoise_file.h"
#include "nn/checkpoint.h"
#include "nn/commdm.h"
#include "tensor/ops/matmul.h"
#include "tensor/parallel.h"
#include "tensor/simd.h"

namespace pm::cli {


void add_info(CLI::App& app) {
  auto* cmd = app.add_subcommand("info", "Print the build: CPU, threads and SIMD target");
  cmd->callback([] {
    std::printf("priormdm %s\n", PRIORMDM_VERSION);
    std::printf("cpu:          %s\n", cpu_model().c_str());
    std::printf("threads:      %d\n", num_threads());
    std::printf("simd:         %s, %lld floats per vector\n", xsimd::default_arch::name(),
                static_cast<long long>(simd::kWidth));
  });
}

void add_denoise(CLI::App& app) {
  struct Opts {
    std::string ckpt, in, out;
  };
  auto o = std::make_shared<Opts>();
  auto* cmd = app.add_subcommand("denoise", "Run the denoiser once (eval mode) and write its x0 prediction: "
                                            "the parity harness for converted checkpoints");
  cmd->add_option("--checkpoint", o->ckpt, "Model checkpoint (.h5)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--input", o->in, "IN.h5 with x_t [B,T,F], t int64 [B], text_embedding [B,clip_dim] (or a "
                                    "root attribute `texts`, encoded by the model's text encoder), "
                                    "optional uncond uint8 [B]; for ComMDM checkpoints also other_x_t, and x_t and "
                                    "other_x_t are [B,1+T,F] with the canon frame first")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--output", o->out, "OUT.h5 to write x0 [B,T,F] into (ComMDM: [B,1+T,F], frame 0 the canon "
                                      "prediction zero-padded)")->required();
  add_clip_option(cmd);
  cmd->callback([o, cmd] {
    // The parity harness is fp32 unless --precision was given on this command line.
    const CLI::Option* asked = cmd->get_parent()->get_option_no_throw("--precision");
    if (asked == nullptr || asked->count() == 0) set_inference_precision(Precision::kFp32);
    const PrecisionScope precision;
    infer::denoise_file(o->ckpt, o->in, o->out, clip_option());
    std::printf("wrote %s\n", o->out.c_str());
  });
}

void add_export(CLI::App& app) {
  struct Opts {
    std::string in, bvh, npy, html;
  };
  auto o = std::make_shared<Opts>();
  auto* cmd = app.add_subcommand("export", "Convert a motion file (HDF5) to BVH, NPY or a self-contained HTML viewer");
  cmd->add_option("input", o->in, "Motion file written by a sampler (.h5)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--bvh", o->bvh, "BVH path; one file per sample and person (name_s00[_p0].bvh)");
  cmd->add_option("--npy", o->npy, "NPY path: joints [S, T, 22, 3] (or [S, P, T, 22, 3])");
  cmd->add_option("--html", o->html, "HTML viewer path (plays in any browser, no network)");
  cmd->callback([o] {
    if (o->bvh.empty() && o->npy.empty() && o->html.empty())
      throw Error("export: nothing to do; give at least one of --bvh, --npy, --html");
    const data::MotionFile mf = data::read_motion_file(o->in);
    if (!o->bvh.empty())
      for (const auto& f : data::export_bvh(mf, o->bvh)) std::printf("wrote %s\n", f.c_str());
    if (!o->npy.empty()) {
      data::export_npy(mf, o->npy);
      std::printf("wrote %s\n", o->npy.c_str());
    }
    if (!o->html.empty()) {
      data::write_html(o->html, mf);
      std::printf("wrote %s\n", o->html.c_str());
    }
  });
}

void add_pack(CLI::App& app) {
  struct Opts {
    std::string in, out, prior_file;
    int64_t sampling_steps = -1;
    int deflate = 6;
    bool drop_pe = false;
  };
  auto o = std::make_shared<Opts>();
  auto* cmd = app.add_subcommand("pack", "Make a training checkpoint shippable: weights and config only (no optimizer "
                                         "state), deflate-compressed, optionally with a default sampling-step count");
  cmd->add_option("input", o->in, "Checkpoint (.h5)")->required()->check(CLI::ExistingFile);
  cmd->add_option("output", o->out, "Checkpoint to write (.h5)")->required();
  cmd->add_option("--sampling-steps", o->sampling_steps, "Store this default for `--steps 0` (the sampling commands' "
                                                         "default)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--deflate", o->deflate, "Deflate level 0..9")->capture_default_str()->check(CLI::Range(0, 9));
  cmd->add_option("--prior-file", o->prior_file, "ComMDM only: store the block alone, naming this prior checkpoint "
                                                 "(which must hold exactly the ComMDM's prior weights)")
      ->check(CLI::ExistingFile);
  cmd->add_flag("--drop-pe", o->drop_pe, "Priors: leave out the positional-encoding tables that loading rebuilds bit for "
                                         "bit (2 × 5000 × D floats)");
  cmd->callback([o] {
    nn::Checkpoint ck = nn::load_checkpoint(o->in);
    if (o->drop_pe && nn::drop_regenerable_tables(ck) == 0)
      std::fprintf(stderr, "pack: %s holds no table that loading rebuilds exactly; nothing dropped\n", o->in.c_str());
    const std::filesystem::path out_dir = std::filesystem::absolute(o->out).parent_path();
    if (!o->prior_file.empty()) {
      ck = nn::block_only_checkpoint(ck, o->prior_file, out_dir.string());
    } else if (ck.config.is_object() && ck.config.contains("prior_file") && ck.config["prior_file"].is_string()) {
      // A block-only file names its prior relative to its folder: rebase onto the output's.
      const auto prior = std::filesystem::absolute(o->in).parent_path() / ck.config["prior_file"].get<std::string>();
      ck.config["prior_file"] = std::filesystem::relative(prior, out_dir).generic_string();
    }
    ck.optimizer.clear();
    ck.deflate = o->deflate;
    if (o->sampling_steps >= 0) ck.config["sampling_steps"] = o->sampling_steps;
    nn::save_checkpoint(o->out, ck);
    std::printf("wrote %s (%zu tensors, step %lld)\n", o->out.c_str(), ck.state_dict.size(),
                static_cast<long long>(ck.step));
  });
}

void add_tokenize(CLI::App& app) {
  struct Opts {
    std::string clip;
    std::vector<std::string> texts;
    int64_t context = 77, pad = 0;
    bool tokens = false;
  };
  auto o = std::make_shared<Opts>();
  auto* cmd = app.add_subcommand("tokenize", "Print CLIP's token ids for texts, as Python's clip.tokenize(text, "
                                             "context_length, truncate=True) gives them");
  cmd->add_option("--clip", o->clip, "CLIP file (tools/convert_checkpoint.py clip)")->required()->check(CLI::ExistingFile);
  cmd->add_option("texts", o->texts, "Texts (one line of ids each)")->required();
  cmd->add_option("--context", o->context, "Context length (MDM's HumanML3D models: 22, then padded to 77)")
      ->capture_default_str()
      ->check(CLI::Range(int64_t{2}, int64_t{100000}));
  cmd->add_option("--pad", o->pad, "Zero-pad to this length (default: the context)");
  cmd->add_flag("--tokens", o->tokens, "Also print each id's vocabulary entry");
  cmd->callback([o] {
    const auto clip = nn::load_clip(o->clip);
    for (const auto& text : o->texts) {
      const std::vector<int64_t> ids = clip->tokenizer.tokenize(text, o->context, o->pad);
      std::string line;
      for (int64_t id : ids) {
        if (!line.empty()) line += ' ';
        line += std::to_string(id);
      }
      std::printf("%s\n", line.c_str());
      if (o->tokens) {
        std::string t;
        for (int64_t id : ids) {  // up to EOT: the zeros after it are padding (id 0 is also '!')
          if (!t.empty()) t += ' ';
          t += clip->tokenizer.token(id);
          if (id == clip->tokenizer.eot()) break;
        }
        std::printf("# %s\n", t.c_str());
      }
    }
  });
}

}  // namespace pm::cli
