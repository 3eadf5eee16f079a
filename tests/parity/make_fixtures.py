#!/usr/bin/env python3
"""Writes the PyTorch parity fixtures that tests/nn/test_parity.cpp checks priormdm against.

Run from the repository root with Debian's python3-torch and python3-h5py:
    /usr/bin/python3 tests/parity/make_fixtures.py tests/parity/fixtures.h5
The fixtures are committed, so CI needs no torch. Rerun after changing a case here, and bump
FORMAT_VERSION when the layout below changes (the C++ test checks it).

Layout: one group per case, /<case>/
  attrs: config (JSON string), kind (which module)
  params/<pytorch state-dict key>   float32, PyTorch's shapes (buffers included where noted)
  inputs/<name>                     the module's inputs, in priormdm's batch-first layout
  outputs/<name>                    the forward result
  cotangent                         R: the gradients below are of sum(output * R)
  grads/<param key or input name>   d sum(output * R) / d that tensor
All modules run in eval mode (dropout off), in float32, with gradients from autograd.
"""
import json
import math
import sys

import h5py
import numpy as np
import torch

FORMAT_VERSION = 1
torch.manual_seed(0)
torch.set_num_threads(1)


def put(g, name, t):
    a = t.detach().cpu().numpy() if torch.is_tensor(t) else np.asarray(t)
    g.create_dataset(name, data=a)


def run_case(f, name, kind, config, module, inputs, forward, param_prefix="", skip=()):
    """Forward `module` on `inputs` (dict of tensors), backward sum(out * R), store everything."""
    g = f.create_group(name)
    g.attrs["config"] = json.dumps(config)
    g.attrs["kind"] = kind
    module.eval()
    for k, t in inputs.items():
        if torch.is_tensor(t) and t.dtype == torch.float32 and "mask" not in k:  # masks are constants
            t.requires_grad_(True)
    out = forward(module, inputs)
    r = torch.randn_like(out)
    (out * r).sum().backward()
    pg = g.create_group("params")
    for k, v in module.state_dict().items():
        if k not in skip:
            put(pg, param_prefix + k, v)
    ig = g.create_group("inputs")
    for k, v in inputs.items():
        put(ig, k, v)
    put(g.create_group("outputs"), "y", out)
    put(g, "cotangent", r)
    gg = g.create_group("grads")
    for k, p in module.named_parameters():
        if p.grad is not None:
            put(gg, param_prefix + k, p.grad)
    for k, v in inputs.items():
        if torch.is_tensor(v) and v.grad is not None:
            put(gg, k, v.grad)


# ---- a PyTorch MDM (trans_enc) written from the spec, section 1 ------------------------------
class PositionalEncoding(torch.nn.Module):
    def __init__(self, d, dropout, max_len=5000):
        super().__init__()
        self.dropout = torch.nn.Dropout(p=dropout)
        pe = torch.zeros(max_len, d)
        position = torch.arange(0, max_len, dtype=torch.float).unsqueeze(1)
        div_term = torch.exp(torch.arange(0, d, 2).float() * (-np.log(10000.0) / d))
        pe[:, 0::2] = torch.sin(position * div_term)
        pe[:, 1::2] = torch.cos(position * div_term)
        self.register_buffer("pe", pe.unsqueeze(0).transpose(0, 1))  # (max_len, 1, d)

    def forward(self, x):  # (S, B, d)
        return self.dropout(x + self.pe[: x.shape[0], :])


class TimestepEmbedder(torch.nn.Module):
    def __init__(self, d, pos):
        super().__init__()
        self.sequence_pos_encoder = pos
        self.time_embed = torch.nn.Sequential(torch.nn.Linear(d, d), torch.nn.SiLU(), torch.nn.Linear(d, d))

    def forward(self, t):
        return self.time_embed(self.sequence_pos_encoder.pe[t]).permute(1, 0, 2)  # (1, B, d)


class MDM(torch.nn.Module):
    def __init__(self, c):
        super().__init__()
        d, f = c["latent_dim"], c["njoints"] * c["nfeats"]
        self.c = c
        self.input_process = torch.nn.Module()
        self.input_process.poseEmbedding = torch.nn.Linear(f, d)
        self.sequence_pos_encoder = PositionalEncoding(d, c["dropout"])
        layer = torch.nn.TransformerEncoderLayer(d, c["heads"], c["ff_size"], c["dropout"], c["activation"])
        self.seqTransEncoder = torch.nn.TransformerEncoder(layer, c["layers"])
        self.embed_timestep = TimestepEmbedder(d, self.sequence_pos_encoder)
        self.embed_text = torch.nn.Linear(c["clip_dim"], d)
        self.output_process = torch.nn.Module()
        self.output_process.poseFinal = torch.nn.Linear(d, f)

    def forward(self, x, t, text, uncond):  # x (B, F, 1, T) as in the original
        bs, nj, nf, nframes = x.shape
        emb = self.embed_timestep(t)
        keep = (1.0 - uncond.float()).view(bs, 1)
        emb = emb + self.embed_text(text * keep)
        x = x.permute(3, 0, 1, 2).reshape(nframes, bs, nj * nf)
        x = self.input_process.poseEmbedding(x)
        xseq = self.sequence_pos_encoder(torch.cat((emb, x), axis=0))
        out = self.seqTransEncoder(xseq)[1:]
        out = self.output_process.poseFinal(out)
        return out.reshape(nframes, bs, nj, nf).permute(1, 2, 3, 0)


class TransEmbMDM(MDM):
    """DoubleTake's BABEL model (spec 4.3, doubleTake_MDM with trans_emb): a per-frame 0/1 flag looked
    up in Embedding(2, 4) and concatenated after each frame's features, so poseEmbedding takes F + 4."""
    def __init__(self, c):
        super().__init__(c)
        d, f = c["latent_dim"], c["njoints"] * c["nfeats"]
        self.input_process.poseEmbedding = torch.nn.Linear(f + 4, d)
        self.emb_trans_or_not = torch.nn.Embedding(2, 4)

    def forward(self, x, t, text, uncond, is_transition):  # is_transition (B, T) int64
        bs, nj, nf, nframes = x.shape
        emb = self.embed_timestep(t)
        keep = (1.0 - uncond.float()).view(bs, 1)
        emb = emb + self.embed_text(text * keep)
        x = x.permute(3, 0, 1, 2).reshape(nframes, bs, nj * nf)
        x = torch.cat((x, self.emb_trans_or_not(is_transition.t())), dim=2)  # (T, B, F + 4)
        x = self.input_process.poseEmbedding(x)
        xseq = self.sequence_pos_encoder(torch.cat((emb, x), axis=0))
        out = self.seqTransEncoder(xseq)[1:]
        out = self.output_process.poseFinal(out)
        return out.reshape(nframes, bs, nj, nf).permute(1, 2, 3, 0)


# ---- a PyTorch ComMDM written from the spec, section 5.2 --------------------------------------
class MultiPersonBlock(torch.nn.Module):
    def __init__(self, c):
        super().__init__()
        d = c["latent_dim"]
        self.func = c["multi_func"]
        self.canon_agg = torch.nn.Linear(8, d)
        self.canon_out = torch.nn.Linear(d, 4)
        if self.func.startswith("in_both"):
            self.aggregation = torch.nn.Linear(2 * d, d)
        layer = torch.nn.TransformerEncoderLayer(d, c["multi_heads"], c["multi_ff_size"], 0.1, "gelu")
        self.model = torch.nn.TransformerEncoder(layer, c["multi_num_layers"])

    def forward(self, cur, other, cur_canon, other_canon):  # (S, B, d), (S, B, d), (B, F, 1, 1)
        x = self.aggregation(torch.cat((cur, other), dim=-1)) if self.func.startswith("in_both") else other
        cc = cur_canon.squeeze(-1).permute(2, 0, 1)[..., :4]
        oc = other_canon.squeeze(-1).permute(2, 0, 1)[..., :4]
        x = torch.cat((self.canon_agg(torch.cat((cc, oc), dim=-1)), x), dim=0)
        out = self.model(x)
        canon, out = out[:1], out[1:]
        canon = self.canon_out(canon).permute(1, 2, 0).unsqueeze(-1)  # (B, 4, 1, 1)
        pad = torch.zeros(canon.shape[0], cur_canon.shape[1] - 4, 1, 1)
        return out, torch.cat((canon, pad), dim=1)


class ComMDM(MDM):
    def __init__(self, c):
        super().__init__(c)
        n, d = c["multi_backbone_split"], c["latent_dim"]
        layer = torch.nn.TransformerEncoderLayer(d, c["heads"], c["ff_size"], c["dropout"], c["activation"])
        del self.seqTransEncoder
        self.seqTransEncoder_start = torch.nn.TransformerEncoder(layer, n)
        self.seqTransEncoder_end = torch.nn.TransformerEncoder(layer, c["layers"] - n)
        self.multi_person = MultiPersonBlock(c)
        for name, p in self.named_parameters():  # the prior is frozen
            p.requires_grad_(name.startswith("multi_person."))

    def forward_one(self, x, other, t, text, uncond):  # x, other (B, F, 1, 1+T)
        c = self.c
        canon, x = x[..., :1], x[..., 1:]
        canon_other, x_other = other[..., :1], other[..., 1:]
        bs, nj, nf, nframes = x.shape
        emb = self.embed_timestep(t)
        keep = (1.0 - uncond.float()).view(bs, 1)
        emb = emb + self.embed_text(text * keep)

        def embed(m):
            m = self.input_process.poseEmbedding(m.permute(3, 0, 1, 2).reshape(nframes, bs, nj * nf))
            return self.sequence_pos_encoder(torch.cat((emb, m), axis=0))
        mid = self.seqTransEncoder_start(embed(x))
        mid_other = self.seqTransEncoder_start(embed(x_other))
        delta, canon_out = self.multi_person(mid, mid_other, canon, canon_other)
        if c["multi_func"].endswith("out_cur"):
            mid = mid + delta
        elif c["multi_func"].endswith("out_cond"):
            mid = torch.cat((mid[:1] + delta[:1], mid[1:]), dim=0)
        if c["multi_backbone_split"] < c["layers"]:
            mid = self.seqTransEncoder_end(mid)
        out = self.output_process.poseFinal(mid[1:])
        out = out.reshape(nframes, bs, nj, nf).permute(1, 2, 3, 0)
        return torch.cat((canon_out, out), dim=-1)


def main(path):
    with h5py.File(path, "w") as f:
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["torch_version"] = str(torch.__version__)
        f.attrs["regenerate"] = "/usr/bin/python3 tests/parity/make_fixtures.py tests/parity/fixtures.h5"

        lin = torch.nn.Linear(33, 17)
        run_case(f, "linear", "Linear", {"in": 33, "out": 17}, lin, {"x": torch.randn(4, 5, 33)},
                 lambda m, i: m(i["x"]))

        ln = torch.nn.LayerNorm(65)
        with torch.no_grad():
            ln.weight.normal_()
            ln.bias.normal_()
        run_case(f, "layer_norm", "LayerNorm", {"d": 65, "eps": 1e-5}, ln, {"x": torch.randn(3, 7, 65) * 2 + 1},
                 lambda m, i: m(i["x"]))

        # MultiheadAttention, self-attention, batch-first inputs (B, S, D); PyTorch runs it seq-first.
        B, S, D, H = 2, 9, 64, 4
        kpm = torch.zeros(B, S, dtype=torch.bool)
        kpm[1, 6:] = True
        amask = torch.randn(S, S)
        amask[0, 3] = float("-inf")
        for mask_name, use_kpm, use_amask in [("mha", False, False), ("mha_masked", True, True)]:
            mha = torch.nn.MultiheadAttention(D, H, dropout=0.1)
            with torch.no_grad():
                mha.in_proj_bias.normal_(0, 0.1)
                mha.out_proj.bias.normal_(0, 0.1)
            inputs = {"x": torch.randn(B, S, D)}
            if use_kpm:
                inputs["key_padding_mask"] = kpm.to(torch.uint8)
            if use_amask:
                inputs["attn_mask"] = amask

            def fwd(m, i, use_kpm=use_kpm, use_amask=use_amask):
                x = i["x"].transpose(0, 1)
                y, _ = m(x, x, x, need_weights=False,
                         key_padding_mask=i["key_padding_mask"].bool() if use_kpm else None,
                         attn_mask=i["attn_mask"] if use_amask else None)
                return y.transpose(0, 1)
            run_case(f, mask_name, "MultiheadAttention", {"d": D, "heads": H, "dropout": 0.1}, mha, inputs, fwd)

        # TransformerEncoderLayer: post-norm gelu (MDM), pre-norm quick-gelu-free relu, masks on/off.
        for name, act, norm_first, masks in [("encoder_layer", "gelu", False, False),
                                             ("encoder_layer_masked", "gelu", False, True),
                                             ("encoder_layer_prenorm_relu", "relu", True, False)]:
            layer = torch.nn.TransformerEncoderLayer(D, H, 96, 0.1, act, norm_first=norm_first)
            with torch.no_grad():
                for p in layer.parameters():
                    if p.dim() == 1:
                        p.normal_(0, 0.1)
            inputs = {"x": torch.randn(B, S, D)}
            if masks:
                inputs["key_padding_mask"] = kpm.to(torch.uint8)
                inputs["attn_mask"] = amask

            def fwd(m, i, masks=masks):
                y = m(i["x"].transpose(0, 1), src_mask=i["attn_mask"] if masks else None,
                      src_key_padding_mask=i["key_padding_mask"].bool() if masks else None)
                return y.transpose(0, 1)
            run_case(f, name, "TransformerEncoderLayer",
                     {"d": D, "heads": H, "ff": 96, "dropout": 0.1, "activation": act, "norm_first": norm_first},
                     layer, inputs, fwd)

        # MDM, small: the real key names and wiring, small widths. Buffers (pe) are not stored.
        cfg = {"arch": "trans_enc", "latent_dim": 64, "layers": 2, "heads": 4, "ff_size": 128, "dropout": 0.1,
               "activation": "gelu", "njoints": 263, "nfeats": 1, "data_rep": "hml_vec", "cond_mode": "text",
               "dataset": "humanml", "clip_dim": 48, "cond_mask_prob": 0.1, "diffusion_steps": 1000,
               "noise_schedule": "cosine", "sigma_small": True}
        mdm = MDM(cfg)
        Bm, T = 3, 20
        inputs = {"x_t": torch.randn(Bm, T, 263), "t": torch.tensor([0, 517, 999], dtype=torch.int64),
                  "text_embedding": torch.randn(Bm, 48), "uncond": torch.tensor([0, 1, 0], dtype=torch.uint8)}

        def fwd_mdm(m, i):
            x = i["x_t"].permute(0, 2, 1).unsqueeze(2)  # (B, F, 1, T)
            return m(x, i["t"], i["text_embedding"], i["uncond"]).squeeze(2).permute(0, 2, 1)
        run_case(f, "mdm", "MDM", cfg, mdm, inputs, fwd_mdm,
                 skip=("sequence_pos_encoder.pe", "embed_timestep.sequence_pos_encoder.pe"))
        put(f["mdm"], "pe_head", mdm.sequence_pos_encoder.pe[:256])  # PyTorch's table, first rows

        # ComMDM, small: a split inside the encoder (in_both_out_cur) and one after it (in_other_out_cond).
        # Output: both persons' x0 (B, 1+T, F) stacked along the batch, person 0 first.
        for name, split, func in [("commdm", 2, "in_both_out_cur"), ("commdm_other_cond", 3, "in_other_out_cond")]:
            ccfg = dict(cfg, layers=3, multi_backbone_split=split, multi_func=func, multi_num_layers=2,
                        predict_6dof=True, multi_heads=4, multi_ff_size=96)
            torch.manual_seed(7 + split)
            com = ComMDM(ccfg)
            with torch.no_grad():  # a block that is not near zero, so its effect is visible
                for p in com.multi_person.parameters():
                    if p.dim() == 1:
                        p.normal_(0, 0.1)
            T1 = 13
            x0 = torch.randn(Bm, T1, 263)
            x1 = torch.randn(Bm, T1, 263)
            x0[:, 0, 4:] = 0
            x1[:, 0, 4:] = 0
            inputs = {"x_t": x0, "other_x_t": x1, "t": torch.tensor([3, 517, 999], dtype=torch.int64),
                      "text_embedding": torch.randn(Bm, 48), "uncond": torch.tensor([0, 1, 0], dtype=torch.uint8)}

            def fwd_com(m, i):
                a = i["x_t"].permute(0, 2, 1).unsqueeze(2)
                b = i["other_x_t"].permute(0, 2, 1).unsqueeze(2)
                ya = m.forward_one(a, b, i["t"], i["text_embedding"], i["uncond"])
                yb = m.forward_one(b, a, i["t"], i["text_embedding"], i["uncond"])
                return torch.cat((ya, yb), dim=0).squeeze(2).permute(0, 2, 1)
            run_case(f, name, "ComMDM", ccfg, com, inputs, fwd_com,
                     skip=("sequence_pos_encoder.pe", "embed_timestep.sequence_pos_encoder.pe"))

        # AdamW: 10 steps on two parameters from recorded gradients.
        g = f.create_group("adamw")
        opts = {"lr": 1e-3, "betas": [0.9, 0.999], "eps": 1e-8, "weight_decay": 0.01}
        g.attrs["config"] = json.dumps(opts)
        ps = [torch.nn.Parameter(torch.randn(5, 7)), torch.nn.Parameter(torch.randn(33))]
        put(g, "p0_init", ps[0])
        put(g, "p1_init", ps[1])
        opt = torch.optim.AdamW(ps, lr=opts["lr"], betas=tuple(opts["betas"]), eps=opts["eps"],
                                weight_decay=opts["weight_decay"])
        for step in range(10):
            g0, g1 = torch.randn(5, 7) * 0.1, torch.randn(33) * (step + 1)
            ps[0].grad, ps[1].grad = g0, g1
            opt.step()
            put(g, f"grad0_{step}", g0)
            put(g, f"grad1_{step}", g1)
            put(g, f"p0_{step}", ps[0])
            put(g, f"p1_{step}", ps[1])
        g.attrs["steps"] = 10

        # MDM with a transition embedding (last, with its own seed, so the cases above keep their values).
        torch.manual_seed(11)
        tcfg = dict(cfg, trans_emb=True)
        tmdm = TransEmbMDM(tcfg)
        flags = torch.zeros(Bm, T, dtype=torch.int64)
        flags[0, :5] = 1
        flags[1, 14:] = 1
        flags[2, :3] = 1
        flags[2, 17:] = 1
        inputs = {"x_t": torch.randn(Bm, T, 263), "t": torch.tensor([4, 250, 998], dtype=torch.int64),
                  "text_embedding": torch.randn(Bm, 48), "uncond": torch.tensor([0, 0, 1], dtype=torch.uint8),
                  "transition": flags.to(torch.uint8)}

        def fwd_trans(m, i):
            x = i["x_t"].permute(0, 2, 1).unsqueeze(2)
            return m(x, i["t"], i["text_embedding"], i["uncond"], i["transition"].long()).squeeze(2).permute(0, 2, 1)
        run_case(f, "mdm_trans_emb", "MDM", tcfg, tmdm, inputs, fwd_trans,
                 skip=("sequence_pos_encoder.pe", "embed_timestep.sequence_pos_encoder.pe"))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "tests/parity/fixtures.h5")
