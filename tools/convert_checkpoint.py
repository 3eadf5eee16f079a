#!/usr/bin/env python3
"""Converts the official MDM / priorMDM checkpoints and OpenAI's CLIP into priormdm's HDF5 files.

Needs Debian's python3-torch, python3-h5py and python3-numpy (tools/install_deps.sh --peers).

    convert_checkpoint.py mdm  save/humanml_trans_enc_512/model000200000.pt \\
        --mean dataset/HumanML3D/Mean.npy --std dataset/HumanML3D/Std.npy --out prior.h5
    convert_checkpoint.py clip ~/.cache/clip/ViT-B-32.pt --bpe bpe_simple_vocab_16e6.txt.gz --out CLIP.h5

mdm: an MDM, ComMDM (pw3d_text / pw3d_prefix) or motion-control (root_horizontal, left_wrist,
  right_foot) checkpoint, with the args.json beside it (or --args); of newer MDM's {model, model_avg}
  saves, the EMA weights when args.json has use_ema. The state-dict keys are kept as they are
  (priormdm uses the original's names, spec sections 1.4 and 5.4); clip_model.* keys and
  t_pos_encoder.pe are dropped (as the original's loader does); every other key must be one the architecture in
  args.json has, and each unknown or missing key is refused by name. The config is args.json with
  the values the original hard-codes made explicit (heads 4, ff_size 1024, dropout 0.1, gelu,
  263 features, CLIP text; mask_frames as stored). ComMDM: multi_backbone_split / multi_func /
  multi_num_layers / predict_6dof as stored (the code's defaults 8 / in_both_out_cur / 2 / true
  where absent); a prefix-mode block (multi_train_mode prefix, pw3d_prefix) is recorded as trained
  unconditionally on canon + 20 frames, as priormdm's own prefix blocks are. Control
  models keep inpainting_mask and get filter_noise true unless args.json says otherwise (they were
  fine-tuned with the noise-filtered inpainting diffusion, spec 6.2). --mean/--std (HumanML3D's
  Mean.npy and Std.npy; ComMDM uses them too, spec 5.3) are stored as the model's normalisation,
  which sampling needs; without them only `priormdm denoise` runs.
clip: the text tower of a CLIP checkpoint (OpenAI's TorchScript archive or a plain state dict),
  weights kept in their stored precision (fp16 for OpenAI's), with the BPE merges and Python's
  html tables that the tokenizer's clean-up needs.
Writes atomically (a temporary file beside the output, renamed over it).
"""
import argparse
import gzip
import html
import html.entities
import json
import os
import re
import sys

import h5py
import numpy as np
import torch

LAYER_KEYS = ["self_attn.in_proj_weight", "self_attn.in_proj_bias", "self_attn.out_proj.weight",
              "self_attn.out_proj.bias", "linear1.weight", "linear1.bias", "linear2.weight", "linear2.bias",
              "norm1.weight", "norm1.bias", "norm2.weight", "norm2.bias"]
PE_KEYS = ["sequence_pos_encoder.pe", "embed_timestep.sequence_pos_encoder.pe"]
# Dropped as the original's loaders drop them: CLIP (never part of a checkpoint), and the unused
# t_pos_encoder table of earlier priorMDM code (utils/model_util.py:load_model_wo_clip ignores it).
def dropped(key):
    return key.startswith("clip_model.") or key == "t_pos_encoder.pe"


HINTS = {"emb_trans_or_not.weight": "a BABEL model with trans_emb (DoubleTake on BABEL), which priormdm does not read",
         "embed_action.action_embedding": "an action-to-motion model, which priormdm does not read"}
SUPPORTED_DATASETS = {"humanml", "pw3d"}


class ConvertError(Exception):
    pass


def load_torch(path, prefer_avg=False):
    """A state dict from a .pt: a TorchScript archive, a plain state dict, a module, or newer MDM's
    dict of {'model', 'model_avg' (EMA weights, taken with prefer_avg), 'opt', ...}."""
    if not os.path.isfile(path):
        raise ConvertError(f"{path}: no such file")
    try:
        obj = torch.jit.load(path, map_location="cpu").state_dict()
    except Exception:
        try:
            obj = torch.load(path, map_location="cpu", weights_only=False)
        except Exception as e:
            raise ConvertError(f"{path}: not a PyTorch checkpoint ({e})")
    if isinstance(obj, torch.nn.Module):
        obj = obj.state_dict()
    if isinstance(obj, dict) and not all(torch.is_tensor(v) for v in obj.values()):
        order = ("model_avg", "model", "state_dict") if prefer_avg else ("model", "state_dict")
        for k in order:
            if k in obj and isinstance(obj[k], dict):
                obj = obj[k]
                break
    if not isinstance(obj, dict) or not all(torch.is_tensor(v) for v in obj.values()):
        what = type(obj).__name__
        if isinstance(obj, dict):
            what += " with " + ", ".join(f"{k}: {type(v).__name__}" for k, v in list(obj.items())[:10])
        raise ConvertError(f"{path}: expected a state dict (name -> tensor), or a dict holding one under 'model', "
                           f"'model_avg' or 'state_dict'; found a {what}")
    return obj


def model_config(args, keys):
    """Our config from args.json (spec 1.1: what get_model_args hard-codes)."""
    c = dict(args)
    dataset = c.get("dataset", "humanml")
    if dataset not in SUPPORTED_DATASETS:
        raise ConvertError(f"dataset '{dataset}' is not supported (priormdm reads HumanML3D's 263-d features: "
                           f"expected one of {sorted(SUPPORTED_DATASETS)})")
    arch = c.get("arch", "trans_enc")
    if arch != "trans_enc":
        raise ConvertError(f"arch '{arch}' is not supported (expected trans_enc)")
    c.update(arch=arch, latent_dim=int(c.get("latent_dim", 512)), layers=int(c.get("layers", 8)), heads=4,
             ff_size=1024, dropout=0.1, activation="gelu", njoints=263, nfeats=1, data_rep="hml_vec",
             cond_mode="text", dataset=dataset, clip_dim=512, cond_mask_prob=float(c.get("cond_mask_prob", 0.1)),
             mask_frames=bool(c.get("mask_frames", False)), norm_first=False, text_encoder=None)
    if any(k.startswith("multi_person.") for k in keys) or "multi_backbone_split" in args:
        c["multi_backbone_split"] = int(c.get("multi_backbone_split", 8))
        c["multi_func"] = c.get("multi_func", "in_both_out_cur")
        c["multi_num_layers"] = int(c.get("multi_num_layers", 2))
        c["predict_6dof"] = bool(c.get("predict_6dof", True))  # argparse's dest of --no_6dof
        if c.get("multi_train_mode", "prefix") == "prefix":
            # Trained unconditionally (cond_mask_prob 1, spec 5.5) on canon + 20 known frames: what
            # priormdm's own prefix blocks record, so two-person refuses text for it and completes 20 frames.
            c["cond_mask_prob"] = 1.0
            c["train_commdm"] = {"mode": "prefix", "prefix": 20}
        else:
            c["train_commdm"] = {"mode": "text"}
    if c.get("inpainting_mask"):
        c.setdefault("filter_noise", True)
    return c


def expected_keys(c):
    """Every state-dict key the architecture has (pe buffers included), spec 1.4 and 5.4."""
    keys = list(PE_KEYS)
    keys += [f"embed_timestep.time_embed.{i}.{p}" for i in (0, 2) for p in ("weight", "bias")]
    keys += [f"{m}.{p}" for m in ("input_process.poseEmbedding", "output_process.poseFinal", "embed_text")
             for p in ("weight", "bias")]
    L = c["layers"]
    if "multi_backbone_split" in c:
        n = c["multi_backbone_split"]
        if not 0 < n <= L:
            raise ConvertError(f"multi_backbone_split {n} is outside [1, {L}]")
        keys += [f"seqTransEncoder_start.layers.{i}.{k}" for i in range(n) for k in LAYER_KEYS]
        keys += [f"seqTransEncoder_end.layers.{i}.{k}" for i in range(L - n) for k in LAYER_KEYS]
        mods = ["canon_agg", "canon_out"] + (["aggregation"] if c["multi_func"].startswith("in_both") else [])
        keys += [f"multi_person.{m}.{p}" for m in mods for p in ("weight", "bias")]
        keys += [f"multi_person.model.layers.{i}.{k}" for i in range(c["multi_num_layers"]) for k in LAYER_KEYS]
    else:
        keys += [f"seqTransEncoder.layers.{i}.{k}" for i in range(L) for k in LAYER_KEYS]
    return keys


def read_npy_stats(path, name):
    if not os.path.isfile(path):
        raise ConvertError(f"--{name} {path}: no such file")
    a = np.load(path).astype(np.float32).reshape(-1)
    if a.shape != (263,):
        raise ConvertError(f"--{name} {path}: expected 263 values (HumanML3D's features), found {a.size}")
    bad = np.flatnonzero(~np.isfinite(a) | ((a <= 0) if name == "std" else False))
    if bad.size:
        raise ConvertError(f"--{name} {path}: values must be finite{' and positive' if name == 'std' else ''}; "
                           f"value {bad[0]} is {a[bad[0]]}")
    return [float(x) for x in a]


def put(g, k, a):
    """One state-dict dataset; large ones shuffled and deflated (priormdm's reader needs nothing extra)."""
    if a.size >= 1024:
        g.create_dataset(k, data=a, compression="gzip", compression_opts=4, shuffle=True)
    else:
        g.create_dataset(k, data=a)


def write_atomic(out, fill):
    tmp = f"{out}.tmp.{os.getpid()}"
    try:
        with h5py.File(tmp, "w") as f:
            fill(f)
        os.replace(tmp, out)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def convert_mdm(a):
    args_path = a.args or os.path.join(os.path.dirname(os.path.abspath(a.checkpoint)), "args.json")
    if not os.path.isfile(args_path):
        raise ConvertError(f"{args_path}: no such file (the args.json the checkpoint was trained with; give it with --args)")
    try:
        with open(args_path) as fh:
            args = json.load(fh)
    except json.JSONDecodeError as e:
        raise ConvertError(f"{args_path}: not valid JSON ({e})")
    if not isinstance(args, dict):
        raise ConvertError(f"{args_path}: expected a JSON object, found {type(args).__name__}")
    sd = load_torch(a.checkpoint, prefer_avg=bool(args.get("use_ema", False)))
    state = {k: v for k, v in sd.items() if not dropped(k)}
    c = model_config(args, state.keys())
    want = expected_keys(c)
    unknown = [k for k in state if k not in want]
    missing = [k for k in want if k not in state and k not in PE_KEYS]
    if unknown or missing:
        msg = [f"{a.checkpoint}: its keys are not those of the {'ComMDM' if 'multi_backbone_split' in c else 'MDM'} "
               f"that {args_path} describes"]
        if unknown:
            msg.append(f"unknown keys ({len(unknown)}): " + ", ".join(unknown[:20]) + (" ..." if len(unknown) > 20 else ""))
            msg += [f"{k}: {HINTS[k]}" for k in unknown if k in HINTS]
        if missing:
            msg.append(f"missing keys ({len(missing)}): " + ", ".join(missing[:20]) + (" ..." if len(missing) > 20 else ""))
        raise ConvertError("\n  ".join(msg))
    if (a.mean is None) != (a.std is None):
        raise ConvertError("--mean and --std go together")
    if a.mean is not None:
        c["normalization"] = {"mean": read_npy_stats(a.mean, "mean"), "std": read_npy_stats(a.std, "std")}
    m = re.search(r"model(\d+)\.pt$", a.checkpoint)
    c["converted_from"] = {"path": os.path.abspath(a.checkpoint), "step": int(m.group(1)) if m else None}

    def fill(f):
        f.attrs["config"] = json.dumps(c)
        g = f.create_group("state_dict")
        for k in want:
            if k in state:
                put(g, k, state[k].detach().to(torch.float32).cpu().numpy())

    write_atomic(a.out, fill)
    kind = "ComMDM" if "multi_backbone_split" in c else ("control model" if c.get("inpainting_mask") else "MDM")
    print(f"wrote {a.out}: {kind}, {len(state)} tensors"
          + ("" if a.mean else " (no --mean/--std: only `priormdm denoise` can use it)"))


CLIP_TEXT = re.compile(r"^(token_embedding\.weight|positional_embedding|text_projection|ln_final\.(weight|bias)|"
                       r"transformer\.resblocks\.\d+\.(attn\.(in_proj_weight|in_proj_bias|out_proj\.weight|"
                       r"out_proj\.bias)|ln_[12]\.(weight|bias)|mlp\.(c_fc|c_proj)\.(weight|bias)))$")
CLIP_OTHER = re.compile(r"^(visual\..*|logit_scale|input_resolution|context_length|vocab_size|"
                        r"transformer\.resblocks\.\d+\.attn_mask)$")  # the causal mask: rebuilt, not read


def convert_clip(a):
    sd = load_torch(a.checkpoint)
    unknown = [k for k in sd if not CLIP_TEXT.match(k) and not CLIP_OTHER.match(k)]
    if unknown:
        raise ConvertError(f"{a.checkpoint}: {len(unknown)} keys that are not CLIP's (expected token_embedding, "
                           f"positional_embedding, transformer.resblocks.*, ln_final, text_projection, visual.*, "
                           f"logit_scale): " + ", ".join(unknown[:20]))
    text = {k: v for k, v in sd.items() if CLIP_TEXT.match(k)}
    for k in ("token_embedding.weight", "positional_embedding", "text_projection", "ln_final.weight"):
        if k not in text:
            raise ConvertError(f"{a.checkpoint}: no {k} (not a CLIP checkpoint?)")
    width = text["ln_final.weight"].shape[0]
    layers = len({k.split(".")[2] for k in text if k.startswith("transformer.resblocks.")})
    config = {"type": "clip", "vocab_size": text["token_embedding.weight"].shape[0],
              "context_length": text["positional_embedding"].shape[0], "width": width,
              "heads": a.heads or width // 64, "layers": layers, "embed_dim": text["text_projection"].shape[1]}
    if not os.path.isfile(a.bpe):
        raise ConvertError(f"--bpe {a.bpe}: no such file (CLIP's bpe_simple_vocab_16e6.txt.gz)")
    opener = gzip.open if a.bpe.endswith(".gz") else open
    with opener(a.bpe, "rb") as fh:
        lines = fh.read().decode("utf-8").split("\n")
    n = config["vocab_size"] - 512 - 2  # simple_tokenizer: lines[1 : 49152 - 256 - 2 + 1] for CLIP
    merges = lines[1:1 + n]
    if len(merges) < n:
        raise ConvertError(f"--bpe {a.bpe}: expected {n} merge lines after the header (for a "
                           f"{config['vocab_size']}-token vocabulary), found {len(merges)}")
    for i, m in enumerate(merges):
        if len(m.split()) != 2:
            raise ConvertError(f"--bpe {a.bpe}: line {i + 2} should be two symbols separated by a space, found {m!r}")
    tables = {"html5": dict(html.entities.html5),
              "invalid_charrefs": {str(k): v for k, v in html._invalid_charrefs.items()},
              "invalid_codepoints": sorted(html._invalid_codepoints)}

    def fill(f):
        f.attrs["config"] = json.dumps(config)
        g = f.create_group("state_dict")
        for k, v in text.items():
            put(g, k, v.detach().cpu().numpy())  # stored precision kept (fp16 for OpenAI's)
        b = f.create_group("bpe")
        b.create_dataset("merges", data=np.frombuffer("\n".join(merges).encode("utf-8"), dtype=np.uint8))
        b.attrs["html"] = json.dumps(tables)

    write_atomic(a.out, fill)
    print(f"wrote {a.out}: CLIP text tower, width {width}, {layers} layers, {config['heads']} heads, "
          f"{len(merges)} merges, {next(iter(text.values())).dtype}")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="what", required=True)
    m = sub.add_parser("mdm", help="an MDM / priorMDM checkpoint (.pt + args.json)")
    m.add_argument("checkpoint")
    m.add_argument("--args", help="args.json (default: beside the checkpoint)")
    m.add_argument("--mean", help="HumanML3D's Mean.npy")
    m.add_argument("--std", help="HumanML3D's Std.npy")
    m.add_argument("--out", required=True)
    c = sub.add_parser("clip", help="CLIP's text tower and tokenizer")
    c.add_argument("checkpoint")
    c.add_argument("--bpe", required=True, help="bpe_simple_vocab_16e6.txt.gz from the clip package")
    c.add_argument("--heads", type=int, help="attention heads (default: width / 64, as CLIP's build_model)")
    c.add_argument("--out", required=True)
    a = p.parse_args(argv)
    try:
        (convert_mdm if a.what == "mdm" else convert_clip)(a)
    except ConvertError as e:
        print(f"convert_checkpoint: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
