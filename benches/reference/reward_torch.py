"""PyTorch CPU reference of the FPL reward model (text conditioning) and its training step, the
anchor of `scripts/bench.sh`: the causal transformer of core/src/reward/net.rs, the BT loss of
core/src/reward/train.rs and candle's AdamW (default betas 0.9/0.999, eps 1e-8), on the batches
that `fpl bench reward --export DIR` wrote (weights.safetensors, batches.safetensors,
expected.json).

    python reward_torch.py DIR [--threads 1] [--steps 60]

Checks our initial weights give our BT loss on batch 0, before and after one AdamW step, then
times optimizer steps cycling over the same batches. Prints one JSON line.
"""

import argparse
import json
import math
import resource
import time

import torch
import torch.nn.functional as F
from safetensors.torch import load_file


class Norm(torch.nn.Module):
    def __init__(self, d):
        super().__init__()
        self.weight = torch.nn.Parameter(torch.ones(d))
        self.bias = torch.nn.Parameter(torch.zeros(d))

    def forward(self, x):
        return F.layer_norm(x, x.shape[-1:], self.weight, self.bias, 1e-5)


class Block(torch.nn.Module):
    def __init__(self, d, d_ff, heads):
        super().__init__()
        self.ln1, self.ln2 = Norm(d), Norm(d)
        self.qkv = torch.nn.Linear(d, 3 * d)
        self.proj = torch.nn.Linear(d, d)
        self.ff1 = torch.nn.Linear(d, d_ff)
        self.ff2 = torch.nn.Linear(d_ff, d)
        self.heads = heads

    def forward(self, x, mask):
        n, t, d = x.shape
        hd = d // self.heads
        qkv = self.qkv(self.ln1(x)).reshape(n, t, 3, self.heads, hd)
        q, k, v = (qkv[:, :, i].transpose(1, 2) for i in range(3))
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)  # softmax(q k^T / sqrt(hd) + mask) v
        x = x + self.proj(y.transpose(1, 2).reshape(n, t, d))
        return x + self.ff2(F.relu(self.ff1(self.ln2(x))))


class RewardNet(torch.nn.Module):
    def __init__(self, c):
        super().__init__()
        d = c["d_model"]
        self.d = d
        self.obs_in = torch.nn.Linear(c["obs_dim"], d)
        self.text_in = torch.nn.Linear(c["text_dim"], d)
        self.blocks = torch.nn.ModuleList(Block(d, c["d_ff"], c["n_heads"]) for _ in range(c["n_layers"]))
        self.ln_f = Norm(d)
        self.text_head = torch.nn.Linear(c["text_dim"], d + 1)
        self.window = c["window"]
        # The position code's slowdown (core/src/reward/net.rs, Position) and whether an axis
        # token leads the sequence; files exported before these existed mean 1 and a token.
        self.slow = c.get("position_slowdown", 1.0)
        self.axis_token = c.get("axis_token", True)

    def returns(self, obs, mask, emb):
        n, t, _ = obs.shape
        d = self.d
        pos = torch.arange(t, dtype=torch.float64).unsqueeze(1)
        freq = torch.exp(-(2.0 * torch.arange(d // 2, dtype=torch.float64) / d) * math.log(10000.0)) / self.slow
        pe = torch.zeros(t, d, dtype=torch.float64)
        pe[:, 0::2], pe[:, 1::2] = torch.sin(pos * freq), torch.cos(pos * freq)
        cond = self.text_in(emb)
        x = self.obs_in(obs) + pe.float() + cond.unsqueeze(1)
        lead = 1 if self.axis_token else 0
        h = torch.cat([cond.unsqueeze(1), x], 1) if self.axis_token else x
        i = torch.arange(t + lead).unsqueeze(1)
        j = torch.arange(t + lead).unsqueeze(0)
        near = True if self.window is None else (i - j <= self.window)
        visible = (j <= i) & (((j == 0) | near) if self.axis_token else True)
        att_mask = torch.where(visible, 0.0, -1e9)
        for b in self.blocks:
            h = b(h, att_mask)
        h = self.ln_f(h[:, lead:])
        wb = self.text_head(emb)
        g = (h * wb[:, :d].unsqueeze(1)).sum(2) + wb[:, d:]
        g = g - torch.cat([g[:, :1], g[:, :-1]], 1)
        return (g * mask).sum(1)


def bt_loss(net, b):
    r = net.returns(b["obs"], b["mask"], b["emb"])
    delta = r[b["win"]] - r[b["lose"]]
    return F.softplus(-delta).mean()


def load(folder):
    exp = json.load(open(f"{folder}/expected.json"))
    raw = load_file(f"{folder}/batches.safetensors")
    batches = [{k: raw[f"{k}{i}"] for k in ("obs", "mask", "emb", "win", "lose")} for i in range(exp["batches"])]
    return exp, batches


def make(exp, weights):
    net = RewardNet(exp)
    with torch.no_grad():
        for name, p in net.named_parameters():
            p.copy_(weights[name.replace("blocks.", "block")])
    kw = dict(lr=exp["lr"], betas=(0.9, 0.999), eps=1e-8, weight_decay=exp["weight_decay"])
    try:
        opt = torch.optim.AdamW(net.parameters(), fused=True, **kw)
    except (RuntimeError, TypeError):
        opt = torch.optim.AdamW(net.parameters(), foreach=True, **kw)
    return net, opt


def main():
    p = argparse.ArgumentParser()
    p.add_argument("folder")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--steps", type=int, default=60)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.set_num_interop_threads(1)
    exp, batches = load(args.folder)
    weights = load_file(f"{args.folder}/weights.safetensors")
    net, opt = make(exp, weights)
    params = sum(p.numel() for p in net.parameters())
    loss0 = bt_loss(net, batches[0])
    opt.zero_grad()
    loss0.backward()
    opt.step()
    with torch.no_grad():
        loss1 = bt_loss(net, batches[0]).item()
    rel = lambda a, e: abs(a - e) / max(abs(e), 1e-12)
    r0, r1 = rel(loss0.item(), exp["loss0"]), rel(loss1, exp["loss1"])
    net, opt = make(exp, weights)
    times = []
    for s in range(args.steps + 5):
        t0 = time.perf_counter()
        loss = bt_loss(net, batches[s % len(batches)])
        loss.item()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if s >= 5:
            times.append(time.perf_counter() - t0)
    rates = sorted(len(c) / sum(c) for c in (times[i:i + 10] for i in range(0, len(times), 10)))
    print(json.dumps(dict(
        params=params, loss0=loss0.item(), loss1=loss1, ours_loss0=exp["loss0"], ours_loss1=exp["loss1"],
        rel0=r0, rel1=r1, ok=params == exp["params"] and r0 < 1e-4 and r1 < 1e-3,
        rate=rates[len(rates) // 2], min=rates[0], max=rates[-1], threads=torch.get_num_threads(),
        torch=torch.__version__, max_rss_mib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    )))


if __name__ == "__main__":
    main()
