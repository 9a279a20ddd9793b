#!/usr/bin/env python3
"""The RPF training step in PyTorch, for comparison with `rpf bench model`.

Same network as crates/model (phi: 3x3 conv + 2x2 max-pool + ReLU per layer,
two fully connected layers; psi: two-layer MLP over (action one-hot, pose
features, phi(I_j)); pointer read-out mu_t = sum_j psi(M_j) exp(-|eta_t - j|);
GRU controller with its input projection split into a memory part and an
observation part precomputed for all steps; 4 logits + increment b;
eta_{t+1} = eta_t + 1 + tanh(b)), same loss (-log of the good actions'
probability mass over valid steps), Adam at lr 1e-4, same batch shapes
(u8 HWC images converted to f32 NCHW inside the timed step).

    python3 crates/model/bench/torch_rpf.py --preset all --episodes 8 --iterations 3 --threads 2

Prints `torch model <widths>: N episodes/s (best step M episodes/s)` per preset.
"""

import argparse
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

PRESETS = {
    "default": dict(widths=[16, 32, 64, 128, 128], fc_hidden=256),
    "paper": dict(widths=[32, 64, 128, 256, 512], fc_hidden=512),
}
FEATURE, MEMORY, MLP_HIDDEN, GRU_HIDDEN = 64, 64, 128, 128
ACTIONS = 4
MASKED = 1.0e4


class Phi(nn.Module):
    def __init__(self, widths, fc_hidden, size):
        super().__init__()
        chans = [3] + widths
        self.convs = nn.ModuleList(
            nn.Conv2d(chans[i], chans[i + 1], 3, padding=1) for i in range(len(widths))
        )
        final = size // (1 << len(widths))
        self.fc1 = nn.Linear(widths[-1] * final * final, fc_hidden)
        self.fc2 = nn.Linear(fc_hidden, FEATURE)

    def forward(self, x):
        for conv in self.convs:
            x = F.relu(F.max_pool2d(conv(x), 2))
        return self.fc2(F.relu(self.fc1(x.flatten(1))))


class Rpf(nn.Module):
    def __init__(self, widths, fc_hidden, size):
        super().__init__()
        self.phi = Phi(widths, fc_hidden, size)
        tuple_dim = ACTIONS + 4 + FEATURE
        self.psi = nn.Sequential(
            nn.Linear(tuple_dim, MLP_HIDDEN), nn.ReLU(), nn.Linear(MLP_HIDDEN, MEMORY)
        )
        self.memory_in = nn.Linear(MEMORY, 3 * GRU_HIDDEN, bias=False)
        self.obs_in = nn.Linear(FEATURE, 3 * GRU_HIDDEN)
        self.hidden = nn.Linear(GRU_HIDDEN, 3 * GRU_HIDDEN)
        self.head = nn.Linear(GRU_HIDDEN, ACTIONS + 1)

    def forward(self, images, n_ref, actions, poses, mask, steps):
        b, j = mask.shape
        feats = self.phi(images)
        ref = feats[:n_ref].reshape(b, j, FEATURE)
        obs = feats[n_ref:].reshape(b, steps, FEATURE)
        psi = self.psi(torch.cat([actions, poses, ref], 2))
        pre_all = self.obs_in(obs)
        index = torch.arange(j, dtype=torch.float32).unsqueeze(0)
        h = torch.zeros(b, GRU_HIDDEN)
        eta = torch.zeros(b, 1)
        logits = []
        hs = GRU_HIDDEN
        for t in range(steps):
            w = torch.exp(-(eta - index).abs()) * mask
            mu = torch.bmm(w.unsqueeze(1), psi).squeeze(1)
            pre = self.memory_in(mu) + pre_all[:, t]
            gh = self.hidden(h)
            rz = torch.sigmoid(pre[:, : 2 * hs] + gh[:, : 2 * hs])
            r, z = rz[:, :hs], rz[:, hs:]
            n = torch.tanh(pre[:, 2 * hs :] + r * gh[:, 2 * hs :])
            h = n + z * (h - n)
            out = self.head(h)
            logits.append(out[:, :ACTIONS])
            eta = eta + 1.0 + torch.tanh(out[:, ACTIONS:])
        return torch.stack(logits, 1)


def loss_fn(logits, good, counts):
    logp = F.log_softmax(logits, 2)
    masked = logp + (good - 1.0) * MASKED
    lse = torch.logsumexp(masked, 2)
    return -(lse * counts).sum() / counts.sum().clamp(min=1.0)


def batch(episodes, j, steps, size, gen):
    ref_u8 = torch.randint(0, 256, (episodes * j, size, size, 3), dtype=torch.uint8, generator=gen)
    obs_u8 = torch.randint(0, 256, (episodes * steps, size, size, 3), dtype=torch.uint8, generator=gen)
    acts = torch.randint(0, ACTIONS, (episodes, j), generator=gen)
    actions = F.one_hot(acts, ACTIONS).float()
    poses = torch.randn(episodes, j, 4, generator=gen)
    mask = torch.ones(episodes, j)
    good = F.one_hot(torch.randint(0, ACTIONS, (episodes, steps), generator=gen), ACTIONS).float()
    counts = torch.ones(episodes, steps)
    return ref_u8, obs_u8, actions, poses, mask, good, counts


def to_nchw(u8):
    return u8.permute(0, 3, 1, 2).float().div_(255.0).sub_(0.5).contiguous()


def bench(preset, episodes, j, steps, size, warmup, iterations):
    torch.manual_seed(0)
    cfg = PRESETS[preset]
    model = Rpf(cfg["widths"], cfg["fc_hidden"], size)
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    gen = torch.Generator().manual_seed(1)
    ref_u8, obs_u8, actions, poses, mask, good, counts = batch(episodes, j, steps, size, gen)
    total = 0.0
    best = float("inf")
    for i in range(warmup + iterations):
        t0 = time.perf_counter()
        images = torch.cat([to_nchw(ref_u8), to_nchw(obs_u8)], 0)
        logits = model(images, episodes * j, actions, poses, mask, steps)
        loss = loss_fn(logits, good, counts)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        dt = time.perf_counter() - t0
        if i >= warmup:
            total += dt
            best = min(best, dt)
    per_step = total / iterations
    widths = "-".join(str(w) for w in cfg["widths"])
    print(
        f"torch model {widths}: {episodes / per_step:.2f} episodes/s "
        f"(best step {episodes / best:.2f} episodes/s)"
    )


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default="all", choices=["default", "paper", "all"])
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--memory-len", type=int, default=30)
    p.add_argument("--steps", type=int, default=40)
    p.add_argument("--size", type=int, default=64)
    p.add_argument("--warmup", type=int, default=1)
    p.add_argument("--iterations", type=int, default=3)
    p.add_argument("--threads", type=int, default=2)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    presets = ["default", "paper"] if a.preset == "all" else [a.preset]
    for preset in presets:
        bench(preset, a.episodes, a.memory_len, a.steps, a.size, a.warmup, a.iterations)


if __name__ == "__main__":
    main()
