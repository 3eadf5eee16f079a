#!/usr/bin/env python3
"""Builds small checkpoints in the official formats, converts them with tools/convert_checkpoint.py, and
writes what PyTorch computes with them, for tests/nn/test_clip.cpp and tests/cli/test_convert_cli.cpp.

Run from the repository root with Debian's python3-torch, python3-h5py and python3-regex:
    /usr/bin/python3 tests/parity/make_converter_fixtures.py tests/parity/converter
converted/ and expected.h5 are committed (about 4 MB), so CI needs no torch; original/ is not.

original/   (not committed: rebuilt bit for bit by this script) what a user downloads, in miniature, with random weights and the original key names:
  clip.pt             a TorchScript archive with CLIP's module structure (text tower + a stub visual
                      tower + logit_scale), weights in fp16 as OpenAI's; bpe.txt.gz its merges (learned
                      here on the captions below, in CLIP's file format: a header line, then "a b" lines)
  mdm/model000000100.pt + args.json        an MDM (latent 32, 2 layers; the original's hard-coded heads
                                           4 / ff 1024 / 263 features / 512-d text), clip_model.* keys
                                           included as a careless save would have them, both pe tables
                                           (the other two leave them out, as newer MDM saves do)
  commdm/model000000100.pt + args.json     a ComMDM on it (split 1, in_both_out_cur, 1 block layer)
  control/model000000100.pt + args.json    the MDM as a root_horizontal,left_wrist fine-tune, saved as newer
                                           MDM does ({model, model_avg, opt, step}, use_ema: the EMA
                                           weights are the real ones), with earlier priorMDM's stray
                                           t_pos_encoder.pe
  Mean.npy, Std.npy   normalisation statistics (263)
converted/  the converter's outputs (clip.h5, mdm.h5, commdm.h5, control.h5)
expected.h5
  /clip   attrs texts (list); ids int64 (N, 77) = MDM's encode_text tokens (context 22, zero-padded to
          77); embedding (N, 512) = CLIP's encode_text in fp32 on the fp16 weights;
          embedding_fp16 = the same with fp16 arithmetic (as the original runs it on a GPU), emulated
          by rounding every intermediate to fp16 (Debian's torch has no fp16 CPU kernels)
  /mdm    x_t (B, T, 263), t (B), uncond (B), attrs texts: x0 (B, T, 263) from those texts through
          CLIP and the MDM (frames-major, priormdm's layout)
  /commdm x_t, other_x_t (B, 1+T, 263), t, uncond, text_embedding (B, 512): x0 of x_t's person

The tokenizer used for `ids` is written here from CLIP's algorithm (bytes_to_unicode, BPE with
</w>, its regex over the `regex` module's Unicode classes, html.unescape twice, whitespace clean,
str.lower), without ftfy (not in Debian): the captions are ones ftfy leaves unchanged.
"""
import collections
import copy
import gzip
import html
import json
import os
import shutil
import subprocess
import sys

import h5py
import numpy as np
import regex
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from make_fixtures import MDM, ComMDM  # noqa: E402  (the spec-written PyTorch models)

torch.manual_seed(0)
torch.set_num_threads(1)
np.random.seed(0)

CAPTIONS = [
    "a person walks forward and then turns around",
    "A man JUMPS over an obstacle!!!",
    "someone's waving with the left hand, 3 times",
    "the person does a pirouette \u2014 tr\u00e8s \u00e9l\u00e9gant",
    "\u4eba\u304c\u6b69\u304f",
    "rock &amp; roll dance",
    "a person walks slowly to the left then stops and waves both hands above the head before sitting "
    "down on a chair and standing up again",
    "",
    "  multiple   spaces\tand\nnewlines  ",
    "\u039f\u0394\u039f\u03a3 \u0130stanbul walks",
]
PAT = regex.compile(r"""<\|startoftext\|>|<\|endoftext\|>|'s|'t|'re|'ve|'m|'ll|'d|[\p{L}]+|[\p{N}]|[^\s\p{L}\p{N}]+""",
                    regex.IGNORECASE)


def bytes_to_unicode():
    bs = list(range(ord("!"), ord("~") + 1)) + list(range(ord("\u00a1"), ord("\u00ac") + 1)) + \
        list(range(ord("\u00ae"), ord("\u00ff") + 1))
    cs = bs[:]
    n = 0
    for b in range(256):
        if b not in bs:
            bs.append(b)
            cs.append(256 + n)
            n += 1
    return dict(zip(bs, [chr(c) for c in cs]))


BYTE_ENC = bytes_to_unicode()


def clean(text):
    text = html.unescape(html.unescape(text)).strip()
    return regex.sub(r"\s+", " ", text).strip().lower()


def words(text):
    return ["".join(BYTE_ENC[b] for b in w.encode("utf-8")) for w in regex.findall(PAT, clean(text))]


def merge_pair(word, pair):
    """Every non-overlapping occurrence of `pair` in `word` (a tuple of symbols) joined, left to right."""
    out, i = [], 0
    while i < len(word):
        if i + 1 < len(word) and (word[i], word[i + 1]) == pair:
            out.append(word[i] + word[i + 1])
            i += 2
        else:
            out.append(word[i])
            i += 1
    return tuple(out)


def learn_merges(texts, n):
    """A tiny BPE vocabulary: the most frequent adjacent pair, n times (ties: the smallest pair)."""
    counts = collections.Counter()
    for t in texts:
        for w in words(t):
            counts[tuple(w[:-1]) + (w[-1] + "</w>",)] += 1
    merges = []
    for _ in range(n):
        pairs = collections.Counter()
        for w, c in counts.items():
            for p in zip(w, w[1:]):
                pairs[p] += c
        if not pairs:
            break
        best = min(pairs, key=lambda p: (-pairs[p], p))
        merges.append(best)
        new = collections.Counter()
        for w, c in counts.items():
            new[merge_pair(w, best)] += c
        counts = new
    return merges


class Tokenizer:
    def __init__(self, merges):
        vocab = list(BYTE_ENC.values())
        vocab += [v + "</w>" for v in vocab]
        vocab += ["".join(m) for m in merges]
        vocab += ["<|startoftext|>", "<|endoftext|>"]
        self.encoder = {v: i for i, v in enumerate(vocab)}
        self.ranks = {m: i for i, m in enumerate(merges)}
        self.sot, self.eot = self.encoder["<|startoftext|>"], self.encoder["<|endoftext|>"]
        self.size = len(vocab)

    def bpe(self, token):
        word = tuple(token[:-1]) + (token[-1] + "</w>",)
        while len(word) > 1:
            pairs = set(zip(word, word[1:]))
            best = min(pairs, key=lambda p: self.ranks.get(p, float("inf")))
            if best not in self.ranks:
                break
            word = merge_pair(word, best)
        return word

    def tokenize(self, text, context=22, pad=77):
        ids = [self.sot]
        for w in words(text):
            ids += [self.encoder[s] for s in self.bpe(w)]
        ids.append(self.eot)
        if len(ids) > context:
            ids = ids[:context]
            ids[-1] = self.eot
        return ids + [0] * (pad - len(ids))


# ---- CLIP's text tower with OpenAI's module structure --------------------------------------------
class LayerNorm(torch.nn.LayerNorm):
    def forward(self, x):  # CLIP's: computed in fp32 whatever the input type
        return super().forward(x.type(torch.float32)).type(x.dtype)


class QuickGELU(torch.nn.Module):
    def forward(self, x):
        return x * torch.sigmoid(1.702 * x)


class ResidualAttentionBlock(torch.nn.Module):
    def __init__(self, d, h, mask):
        super().__init__()
        self.attn = torch.nn.MultiheadAttention(d, h)
        self.ln_1 = LayerNorm(d)
        self.mlp = torch.nn.Sequential(collections.OrderedDict(
            [("c_fc", torch.nn.Linear(d, 4 * d)), ("gelu", QuickGELU()), ("c_proj", torch.nn.Linear(4 * d, d))]))
        self.ln_2 = LayerNorm(d)
        self.register_buffer("attn_mask", mask, persistent=False)

    def forward(self, x):
        h = self.ln_1(x)
        x = x + self.attn(h, h, h, need_weights=False, attn_mask=self.attn_mask.to(x.dtype))[0]
        return x + self.mlp(self.ln_2(x))

    def forward_rounded(self, x, r):
        """forward with every intermediate passed through r (fp16 rounding), attention written out:
        q, k, v, the scaled scores, the softmax (computed in fp32, stored in fp16, as GPU kernels do),
        the weighted values and each projection."""
        S, B, W = x.shape
        H = self.attn.num_heads
        h = r(self.ln_1(x))  # CLIP's LayerNorm works in fp32 and returns fp16
        q, k, v = r(torch.nn.functional.linear(h, self.attn.in_proj_weight.float(),
                                               self.attn.in_proj_bias.float())).chunk(3, dim=-1)
        heads = lambda t: t.reshape(S, B * H, W // H).transpose(0, 1)  # noqa: E731
        q, k, v = r(heads(q) * (W // H) ** -0.5), heads(k), heads(v)
        p = r(torch.softmax(r(q @ k.transpose(1, 2)) + self.attn_mask[:S, :S], dim=-1))
        o = r(p @ v).transpose(0, 1).reshape(S, B, W)
        x = r(x + r(self.attn.out_proj(o)))
        h = r(self.mlp.gelu(r(self.mlp.c_fc(r(self.ln_2(x))))))
        return r(x + r(self.mlp.c_proj(h)))


class Transformer(torch.nn.Module):
    def __init__(self, d, layers, h, mask):
        super().__init__()
        self.resblocks = torch.nn.Sequential(*[ResidualAttentionBlock(d, h, mask) for _ in range(layers)])

    def forward(self, x):
        return self.resblocks(x)


class Clip(torch.nn.Module):
    def __init__(self, vocab, context, width, heads, layers, embed):
        super().__init__()
        mask = torch.empty(context, context).fill_(float("-inf")).triu_(1)
        self.visual = torch.nn.Linear(4, embed)  # a stand-in for the image tower (the converter drops it)
        self.transformer = Transformer(width, layers, heads, mask)
        self.token_embedding = torch.nn.Embedding(vocab, width)
        self.positional_embedding = torch.nn.Parameter(torch.randn(context, width) * 0.3)
        self.ln_final = LayerNorm(width)
        self.text_projection = torch.nn.Parameter(torch.randn(width, embed) * width ** -0.5)
        self.logit_scale = torch.nn.Parameter(torch.ones([]) * np.log(1 / 0.07))
        with torch.no_grad():
            for n, p in self.named_parameters():
                if n.endswith("ln_1.weight") or n.endswith("ln_2.weight") or n.endswith("ln_final.weight"):
                    p.copy_(1 + 0.2 * torch.randn_like(p))
                elif n.endswith("bias"):
                    p.copy_(0.1 * torch.randn_like(p))

    def forward_fp16_emulated(self, text):
        """encode_text as fp16 arithmetic gives it, emulated: every intermediate rounded to fp16 (what a
        GPU's fp16 GEMMs with fp32 accumulation and fp16 outputs do), on this CPU build without fp16 kernels."""
        r = lambda v: v.half().float()  # noqa: E731
        x = r(self.token_embedding(text).float() + self.positional_embedding.float())
        for blk in self.transformer.resblocks:
            x = blk.forward_rounded(x.permute(1, 0, 2), r).permute(1, 0, 2)
        x = r(self.ln_final(x))
        return r(x[torch.arange(x.shape[0]), text.argmax(dim=-1)] @ self.text_projection.float())

    def forward(self, text):  # CLIP's encode_text
        x = self.token_embedding(text).type(self.text_projection.dtype) + self.positional_embedding.type(
            self.text_projection.dtype)
        x = self.transformer(x.permute(1, 0, 2)).permute(1, 0, 2)
        x = self.ln_final(x)
        return x[torch.arange(x.shape[0]), text.argmax(dim=-1)] @ self.text_projection


def convert_weights(model):
    """clip.model.convert_weights: Linear and attention weights and text_projection to fp16 (layer norms,
    embeddings and positions stay fp32)."""
    for m in model.modules():
        if isinstance(m, torch.nn.Linear):
            m.weight.data = m.weight.data.half()
            if m.bias is not None:
                m.bias.data = m.bias.data.half()
        if isinstance(m, torch.nn.MultiheadAttention):
            for a in ("in_proj_weight", "in_proj_bias"):
                getattr(m, a).data = getattr(m, a).data.half()
    model.text_projection.data = model.text_projection.data.half()


def put(g, name, t):
    g.create_dataset(name, data=t.detach().cpu().numpy() if torch.is_tensor(t) else np.asarray(t))


def convert(root, *args):
    subprocess.run([sys.executable, os.path.join(root, "tools", "convert_checkpoint.py"), *args], check=True)


def mdm_args(**kw):
    a = {"arch": "trans_enc", "latent_dim": 32, "layers": 2, "dataset": "humanml", "cond_mask_prob": 0.1,
         "noise_schedule": "cosine", "diffusion_steps": 1000, "sigma_small": True, "lambda_rcxyz": 0.0,
         "lambda_vel": 0.0, "lambda_fc": 0.0, "batch_size": 64, "lr": 1e-4, "emb_trans_dec": False}
    a.update(kw)
    return a


def main(out):
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    orig, conv = os.path.join(out, "original"), os.path.join(out, "converted")
    shutil.rmtree(out, ignore_errors=True)
    for d in (orig, conv):
        os.makedirs(d)

    # CLIP: the merges, then a random text tower stored in fp16 as OpenAI's.
    merges = learn_merges(CAPTIONS, 120)
    with gzip.open(os.path.join(orig, "bpe.txt.gz"), "wb") as f:
        f.write(("#version: 0.2 (made by make_converter_fixtures.py)\n" + "\n".join(" ".join(m) for m in merges)
                 + "\n").encode("utf-8"))
    tok = Tokenizer(merges)
    clip = Clip(tok.size, 77, 64, 4, 2, 512).eval()
    convert_weights(clip)
    # The archive: traced in fp32 (this CPU build may lack fp16 kernels), its weights then set to the fp16 ones.
    clip32 = Clip(tok.size, 77, 64, 4, 2, 512).eval()
    clip32.load_state_dict({k: v.float() for k, v in clip.state_dict().items()})
    traced = torch.jit.trace(copy.deepcopy(clip32), torch.zeros(1, 77, dtype=torch.long))  # shares its weights
    half = clip.state_dict()
    for k, p in traced.named_parameters():
        p.data = half[k].clone()
    traced.save(os.path.join(orig, "clip.pt"))
    convert(root, "clip", os.path.join(orig, "clip.pt"), "--bpe", os.path.join(orig, "bpe.txt.gz"), "--heads", "4",
            "--out", os.path.join(conv, "clip.h5"))
    ids = torch.tensor([tok.tokenize(t) for t in CAPTIONS])
    with torch.no_grad():
        emb = clip32(ids)
        emb16 = clip32.forward_fp16_emulated(ids)
        # The same measurement on ViT-B/32's geometry (width 512, 8 heads, 12 layers; this small
        # vocabulary), weights rounded to fp16 as convert_weights does: the gap to expect on the real model.
        big = Clip(tok.size, 77, 512, 8, 12, 512).eval()
        convert_weights(big)
        big32 = Clip(tok.size, 77, 512, 8, 12, 512).eval()
        big32.load_state_dict({k: v.float() for k, v in big.state_dict().items()})
        e32, e16 = big32(ids), big32.forward_fp16_emulated(ids)
        full_gap = float((e16 - e32).abs().max() / e32.abs().max())
        full_mean = float((e16 - e32).abs().mean() / e32.abs().mean())

    # MDM, ComMDM and a control fine-tune, saved as the original saves them (state dict, args.json).
    mean = np.random.randn(263).astype(np.float32) * 0.1
    std = (0.5 + np.random.rand(263)).astype(np.float32)
    np.save(os.path.join(orig, "Mean.npy"), mean)
    np.save(os.path.join(orig, "Std.npy"), std)
    cfg = {"latent_dim": 32, "layers": 2, "heads": 4, "ff_size": 1024, "dropout": 0.1, "activation": "gelu",
           "njoints": 263, "nfeats": 1, "clip_dim": 512}
    mdm = MDM(cfg).eval()
    com_cfg = dict(cfg, multi_backbone_split=1, multi_func="in_both_out_cur", multi_num_layers=1, multi_heads=4,
                   multi_ff_size=1024)
    com = ComMDM(com_cfg).eval()
    with torch.no_grad():  # a trained block is far from zero; so is this one
        for p in com.multi_person.parameters():
            p.normal_(0, 0.05)
    stats = ["--mean", os.path.join(orig, "Mean.npy"), "--std", os.path.join(orig, "Std.npy")]
    for name, model, args in [
            ("mdm", mdm, mdm_args()),
            ("commdm", com, mdm_args(multi_backbone_split=1, multi_func="in_both_out_cur", multi_num_layers=1,
                                     multi_train_mode="text", predict_6dof=True,
                                     pretrained_path="./save/mdm/model000000100.pt")),
            ("control", mdm, mdm_args(inpainting_mask="root_horizontal,left_wrist", use_ema=True))]:
        d = os.path.join(orig, name)
        os.makedirs(d)
        sd = dict(model.state_dict())
        sd["clip_model.positional_embedding"] = torch.zeros(3)  # stripped by the converter
        if name != "mdm":  # newer MDM saves drop the pe tables; priormdm rebuilds them
            for k in ("sequence_pos_encoder.pe", "embed_timestep.sequence_pos_encoder.pe"):
                del sd[k]
        if name == "control":
            sd["t_pos_encoder.pe"] = torch.zeros(5000, 1, 32)  # earlier priorMDM code's unused table: dropped
            # Newer MDM's save: the EMA weights under model_avg (args use_ema), other weights under model.
            sd = {"model": {k: v + 1 for k, v in sd.items()}, "model_avg": sd, "opt": {"lr": 1e-4}, "step": 100}
        torch.save(sd, os.path.join(d, "model000000100.pt"))
        with open(os.path.join(d, "args.json"), "w") as f:
            json.dump(args, f, indent=4)
        convert(root, "mdm", os.path.join(d, "model000000100.pt"), *stats, "--out", os.path.join(conv, f"{name}.h5"))

    B, T = 3, 11
    with h5py.File(os.path.join(out, "expected.h5"), "w") as f:
        f.attrs["regenerate"] = "/usr/bin/python3 tests/parity/make_converter_fixtures.py tests/parity/converter"
        f.attrs["torch_version"] = str(torch.__version__)
        g = f.create_group("clip")
        g.attrs["texts"] = CAPTIONS
        put(g, "ids", ids)
        put(g, "embedding", emb)
        put(g, "embedding_fp16", emb16)
        g.attrs["fp16_gap_vit_b32_geometry"] = full_gap  # max |fp16 - fp32| / max |fp32|
        g.attrs["fp16_gap_vit_b32_geometry_mean"] = full_mean  # mean |fp16 - fp32| / mean |fp32|
        texts = [CAPTIONS[0], CAPTIONS[3], CAPTIONS[6]]
        g = f.create_group("mdm")
        g.attrs["texts"] = texts
        x = torch.randn(B, 263, 1, T)
        t = torch.tensor([0, 499, 999])
        u = torch.tensor([0, 1, 0], dtype=torch.uint8)
        with torch.no_grad():
            text = clip32(torch.tensor([tok.tokenize(s) for s in texts]))
            x0 = mdm(x, t, text, u)
        put(g, "x_t", x.squeeze(2).permute(0, 2, 1))
        put(g, "t", t)
        put(g, "uncond", u)
        put(g, "x0", x0.squeeze(2).permute(0, 2, 1))
        g = f.create_group("commdm")
        x, xo = torch.randn(B, 263, 1, 1 + T), torch.randn(B, 263, 1, 1 + T)
        text = torch.randn(B, 512)
        with torch.no_grad():
            x0 = com.forward_one(x, xo, t, text, u)
        put(g, "x_t", x.squeeze(2).permute(0, 2, 1))
        put(g, "other_x_t", xo.squeeze(2).permute(0, 2, 1))
        put(g, "t", t)
        put(g, "uncond", u)
        put(g, "text_embedding", text)
        put(g, "x0", x0.squeeze(2).permute(0, 2, 1))
    d = (emb16 - emb).abs()
    print(f"CLIP fp16 vs fp32 compute, fixture model: max |diff| / max |emb| {d.max() / emb.abs().max():.3g}, "
          f"mean |diff| / mean |emb| {d.mean() / emb.abs().mean():.3g}; ViT-B/32 geometry: {full_gap:.3g}, {full_mean:.3g}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "tests/parity/converter")
