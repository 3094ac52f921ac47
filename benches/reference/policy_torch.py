"""PyTorch CPU reference of the FPL policy network and its training step (the anchor of
`scripts/bench.sh`): the same flow-matching MLP with FiLM as core/src/policy/net.rs, the same
loss, AdamW settings and EMA update as core/src/policy/train.rs, on the same batch size and
thread count.

    python policy_torch.py --check DIR     # loss of our initial weights on our exported batch,
                                           # before and after one AdamW step, vs ours
    python policy_torch.py --steps 300 --threads 1   # training steps/s

DIR holds what `fpl bench policy --export DIR` wrote: weights.safetensors (our initial weights,
candle names), batch.safetensors (x_t, t, obs, z, target, w) and expected.json (sizes, lr, our
losses). Prints one JSON line.
"""

import argparse
import json
import math
import resource
import time

import torch
import torch.nn.functional as F
from safetensors.torch import load_file


class FlowNet(torch.nn.Module):
    def __init__(self, obs_width, time_dim, cond_dim, chunk_dim, width, ctx_width, n_blocks):
        super().__init__()
        ctx_in = obs_width + time_dim + cond_dim
        self.time_dim, self.width, self.n_blocks = time_dim, width, n_blocks
        self.ctx1 = torch.nn.Linear(ctx_in, ctx_width)
        self.ctx2 = torch.nn.Linear(ctx_width, ctx_width)
        self.film = torch.nn.Linear(ctx_width, 2 * width * n_blocks)
        self.input = torch.nn.Linear(chunk_dim + ctx_in, width)
        self.blocks = torch.nn.ModuleList(torch.nn.Linear(width, width) for _ in range(n_blocks))
        self.out = torch.nn.Linear(width, chunk_dim)
        half = time_dim // 2
        freqs = [math.exp(math.log(1000.0) * k / (max(half, 2) - 1)) for k in range(half)]
        self.register_buffer("freqs", torch.tensor(freqs, dtype=torch.float32).unsqueeze(0))

    def forward(self, x, t, obs, z):
        arg = t * self.freqs
        temb = torch.cat([arg.sin(), arg.cos()], 1)
        ctx_in = torch.cat([obs, temb, z], 1) if z is not None else torch.cat([obs, temb], 1)
        e = F.gelu(self.ctx2(F.gelu(self.ctx1(ctx_in), approximate="tanh")), approximate="tanh")
        film = self.film(e)
        h = F.gelu(self.input(torch.cat([x, ctx_in], 1)), approximate="tanh")
        w = self.width
        for k, b in enumerate(self.blocks):
            gamma = film[:, 2 * k * w:(2 * k + 1) * w]
            beta = film[:, (2 * k + 1) * w:(2 * k + 2) * w]
            h = F.gelu(b(h) * (gamma + 1.0) + beta, approximate="tanh")
        return self.out(h)

    def load_candle(self, weights):
        """Candle names: ctx1.weight, block0.bias, ... (Linear weights are (out, in) in both)."""
        with torch.no_grad():
            for name, p in self.named_parameters():
                key = name.replace("blocks.", "block")
                p.copy_(weights[key])


def loss_fn(net, b):
    out = net(b["xt"], b["t"], b["obs"], b.get("z"))
    per_sample = (out - b["target"]).square().mean(1)
    return (per_sample * b["w"]).sum() / b["w"].sum().clamp_min(1e-12)


def make_opt(net, lr, wd):
    kw = dict(lr=lr, betas=(0.9, 0.95), eps=1e-8, weight_decay=wd)
    try:
        return torch.optim.AdamW(net.parameters(), fused=True, **kw), "fused"
    except (RuntimeError, TypeError):
        return torch.optim.AdamW(net.parameters(), foreach=True, **kw), "foreach"


def build(cfg):
    return FlowNet(cfg["obs_width"], cfg["time_dim"], cfg["cond_dim"], cfg["chunk_dim"], cfg["width"],
                   cfg["ctx_width"], cfg["n_blocks"])


def check(folder):
    exp = json.load(open(f"{folder}/expected.json"))
    net = build(exp)
    net.load_candle(load_file(f"{folder}/weights.safetensors"))
    b = load_file(f"{folder}/batch.safetensors")
    if exp["cond_dim"] == 0:
        b.pop("z", None)
    opt, kind = make_opt(net, exp["lr"], exp["weight_decay"])
    loss0 = loss_fn(net, b)
    opt.zero_grad()
    loss0.backward()
    opt.step()
    with torch.no_grad():
        loss1 = loss_fn(net, b)
    params = sum(p.numel() for p in net.parameters())
    rel = lambda a, e: abs(a - e) / max(abs(e), 1e-12)
    r0, r1 = rel(loss0.item(), exp["loss0"]), rel(loss1.item(), exp["loss1"])
    ok = params == exp["params"] and r0 < 1e-4 and r1 < 1e-3
    return dict(params=params, loss0=loss0.item(), loss1=loss1.item(), ours_loss0=exp["loss0"],
                ours_loss1=exp["loss1"], rel0=r0, rel1=r1, ok=ok, optimizer=kind)


def bench(args):
    torch.manual_seed(0)
    cfg = dict(obs_width=args.obs_width, time_dim=32, cond_dim=args.cond_dim, chunk_dim=args.chunk_dim,
               width=args.width, ctx_width=args.ctx_width, n_blocks=args.n_blocks)
    net = build(cfg)
    n, bsz = args.samples, args.batch
    data_obs = torch.randn(n, args.obs_width)
    data_chunk = torch.randn(n, args.chunk_dim)
    data_cond = torch.randn(n, args.cond_dim)
    opt, kind = make_opt(net, args.lr, 1e-3)
    params = list(net.parameters())
    ema = [p.detach().clone() for p in params]
    beta = torch.distributions.Beta(torch.tensor(1.5), torch.tensor(1.0))
    times = []
    for step in range(args.steps + args.warmup):
        t0 = time.perf_counter()
        # The same batch assembly as train.rs (sample, noise, x_t, conditioning noise), vectorised.
        idx = torch.randint(0, n, (bsz,))
        a = data_chunk[idx]
        t = 0.999 * beta.sample((bsz, 1)) + 0.001
        e = torch.randn(bsz, args.chunk_dim)
        b = dict(obs=data_obs[idx], xt=t * e + (1 - t) * a, t=t, target=a, w=torch.ones(bsz))
        if args.cond_dim:
            b["z"] = data_cond[idx] + 0.2 * (2 * torch.rand(bsz, args.cond_dim) - 1)
        loss = loss_fn(net, b)
        lv = loss.item()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        decay = min(1.0 - (1.0 + step) ** -0.75, 0.9999)
        with torch.no_grad():
            torch._foreach_lerp_(ema, [p.detach() for p in params], 1.0 - decay)
        if step >= args.warmup:
            times.append(time.perf_counter() - t0)
        if not math.isfinite(lv):
            raise SystemExit(f"loss {lv}")
    times.sort()
    # Steps/s over windows of 50 steps, like `fpl bench policy`'s report interval.
    windows = [50 / sum(times[i:i + 50]) for i in range(0, len(times) - 49, 50)] or [len(times) / sum(times)]
    windows.sort()
    return dict(steps_per_s=len(times) / sum(times), median=windows[len(windows) // 2], min=windows[0],
                max=windows[-1], threads=torch.get_num_threads(), optimizer=kind, torch=torch.__version__,
                params=sum(p.numel() for p in params),
                max_rss_mib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--check")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--warmup", type=int, default=20)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--samples", type=int, default=82472)
    p.add_argument("--obs-width", type=int, default=54)
    p.add_argument("--cond-dim", type=int, default=2)
    p.add_argument("--chunk-dim", type=int, default=64)
    p.add_argument("--width", type=int, default=256)
    p.add_argument("--ctx-width", type=int, default=128)
    p.add_argument("--n-blocks", type=int, default=3)
    p.add_argument("--lr", type=float, default=1e-3)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.set_num_interop_threads(1)
    out = check(args.check) if args.check else bench(args)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
