"""Behaviour cloning of a small PyTorch network on an rpf dataset, a few
DAgger rounds of its own roll-outs in ``rpf.VectorEnv``, and its score
closed loop on a frozen suite with ``rpf.evaluate``.

The network sees the current view, a window of the memory around the
step's index (the views and actions of path steps t - w ... t + w: the
open-loop guess of where the robot is on the path, and its neighbours,
so that the network can tell whether it lags or leads), the action it
executed before, whether the task is homing and whether the step is past
the memory's end. It is trained to put its probability on the expert's
good actions (``good``: any of them counts). It is a baseline to start
from, not RPF: it has no learned pointer and no recurrent state.

    make python-torch        # PyTorch into the package's environment
    make torch-example       # this script on the default dataset (rpf datagen makes it)

or by hand, from the repository root::

    target/py-venv/bin/python python/examples/bc_torch.py \\
        --manifest manifests/datasets/default.json --suite manifests/eval/base-follow.json

Results go under ``--out`` in ``rpf eval run``'s format (policy name
``--name``; a rerun under the same name replaces them), so ``rpf eval
report`` shows them beside the built-in policies.
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

import rpf

ACTIONS = 4


def path_views(ref_images: np.ndarray, homing: bool) -> np.ndarray:
    """The memory's views in the order of the path to walk: the reference
    views, reversed when walking back home."""
    return ref_images[::-1] if homing else ref_images


def window(memory: np.ndarray, memory_actions: np.ndarray, t: int, w: int):
    """Views and actions of path steps t - w ... t + w (clamped to the
    memory), and whether t is past the memory's end."""
    j = len(memory_actions)
    k = np.clip(np.arange(t - w, t + w + 1), 0, j - 1)
    return memory[k], memory_actions[k], t >= j


class Net(nn.Module):
    """The current view and the memory window stacked as channels, a few
    strided convolutions, global pooling (any image size), then the
    window's actions, the previous action and two flags."""

    def __init__(self, w: int, width: int = 32):
        super().__init__()
        self.w = w
        n = 2 * w + 1
        self.conv = nn.Sequential(
            nn.Conv2d(3 * (n + 1), width, 5, stride=2, padding=2), nn.ReLU(),
            nn.Conv2d(width, 2 * width, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(2 * width, 2 * width, 3, stride=2, padding=1), nn.ReLU(),
            nn.AdaptiveAvgPool2d(1), nn.Flatten(),
        )
        self.head = nn.Sequential(
            nn.Linear(2 * width + ACTIONS * (n + 1) + 2, 128), nn.ReLU(), nn.Linear(128, ACTIONS)
        )

    def forward(self, view, memory, memory_actions, previous, homing, past_end):
        """view: B x H x W x 3 uint8; memory: B x n x H x W x 3 uint8;
        memory_actions: B x n; previous: B (-1 for none); flags: B."""
        b, n, h, w, _ = memory.shape
        x = torch.cat([view[:, None], memory], dim=1)  # B x (n + 1) x H x W x 3
        x = x.permute(0, 1, 4, 2, 3).reshape(b, 3 * (n + 1), h, w).float() / 255.0
        a = nn.functional.one_hot(memory_actions.long(), ACTIONS).float().reshape(b, -1)
        p = nn.functional.one_hot((previous + 1).long(), ACTIONS + 1).float()[:, 1:]
        flags = torch.stack([homing.float(), past_end.float()], dim=1)
        return self.head(torch.cat([self.conv(x), a, p, flags], dim=1))


class Steps:
    """Labelled steps, stored per episode (its views, its memory in path
    order once) and gathered into batches on demand."""

    def __init__(self, w: int):
        self.w = w
        self.episodes = []  # (views T x H x W x 3, memory, memory actions, previous, homing, good T x 4)
        self.index = []  # (episode, t) of the steps with at least one good action

    def add(self, views, memory, memory_actions, previous, homing, good):
        e = len(self.episodes)
        self.episodes.append((views, memory, memory_actions, previous, bool(homing), good))
        self.index.extend((e, t) for t in np.flatnonzero(good.any(axis=1)))

    def __len__(self):
        return len(self.index)

    def batch(self, rows):
        out = [[] for _ in range(7)]
        for r in rows:
            e, t = self.index[r]
            views, memory, memory_actions, previous, homing, good = self.episodes[e]
            m, a, past_end = window(memory, memory_actions, int(t), self.w)
            for o, x in zip(out, (views[t], m, a, previous[t], homing, past_end, good[t])):
                o.append(x)
        view, m, a, prev, homing, past_end, good = (np.stack(o) for o in out)
        return (torch.from_numpy(view), torch.from_numpy(m), torch.from_numpy(a.astype(np.int64)),
                torch.from_numpy(prev.astype(np.int64)), torch.from_numpy(homing),
                torch.from_numpy(past_end), torch.from_numpy(good))


def load_dataset(manifest: str, datasets: str, w: int):
    """Every step of every episode of a dataset, with the good-action
    masks; also its houses and its episodes' (J, T, image size)."""
    steps = Steps(w)
    houses, shape = set(), None
    for ep in rpf.open_dataset(manifest, datasets):
        houses.add(ep["scene_id"])
        shape = shape or (len(ep["ref_actions"]), len(ep["actions"]), ep["obs_images"].shape[1])
        homing = bool(ep["homing"])
        actions = ep["actions"].astype(np.int64)
        previous = np.concatenate([[-1], actions[:-1]])
        bits = ep["good"].astype(np.uint8)
        good = np.stack([(bits >> a) & 1 for a in range(ACTIONS)], axis=1).astype(bool)
        steps.add(ep["obs_images"], path_views(ep["ref_images"], homing), ep["path_actions"],
                  previous, homing, good)
    return steps, sorted(houses), shape


def train(net: Net, steps: Steps, n_steps: int, batch: int, lr: float, seed: int,
          log_every: int = 200) -> list:
    """Minimises -log of the probability put on the good actions; returns
    the loss of every step."""
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    rng = np.random.default_rng(seed)
    losses = []
    net.train()
    t0 = time.perf_counter()
    for step in range(1, n_steps + 1):
        *x, good = steps.batch(rng.integers(0, len(steps), batch))
        logp = torch.log_softmax(net(*x), dim=1)
        loss = -torch.logsumexp(logp.masked_fill(~good, -1e9), dim=1).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
        if step % log_every == 0 or step == n_steps:
            acc = good[torch.arange(len(good)), logp.argmax(1)].float().mean()
            print(f"  step {step}: loss {np.mean(losses[-log_every:]):.3f}, "
                  f"good actions on the batch {acc:.2f} ({time.perf_counter() - t0:.0f} s)",
                  flush=True)
    return losses


def act(net: Net, views, memories, memory_actions, ts, previous, homing) -> np.ndarray:
    """The network's actions for a batch of states (numpy in, numpy out)."""
    rows = [window(m, a, int(t), net.w) for m, a, t in zip(memories, memory_actions, ts)]
    x = (torch.from_numpy(np.stack(views)),
         torch.from_numpy(np.stack([r[0] for r in rows])),
         torch.from_numpy(np.stack([r[1] for r in rows]).astype(np.int64)),
         torch.tensor(previous, dtype=torch.int64),
         torch.tensor(homing, dtype=torch.bool),
         torch.tensor([r[2] for r in rows], dtype=torch.bool))
    net.eval()
    with torch.no_grad():
        return net(*x).argmax(1).numpy()


def policy_of(net: Net):
    """The network as an ``rpf.evaluate`` policy (called once per step)."""

    def policy(obs):
        homing = bool(obs["homing"])
        memory = path_views(obs["memory_images"], homing)
        previous = -1 if obs["previous"] is None else int(obs["previous"])
        return int(act(net, [obs["image"]], [memory], [obs["memory_actions"]], [obs["t"]],
                       [previous], [homing])[0])

    return policy


def dagger_round(net: Net, steps: Steps, houses, episodes: int, n_envs: int, shape: tuple,
                 seed: int, scenes: str, threads=None) -> float:
    """Rolls the network out in the training houses (following and homing,
    about ``episodes`` in all), labels every state it visits with the
    expert's good actions (``info["good_actions"]``) and adds them to
    ``steps``; returns the roll-outs' success rate."""
    j, t_len, size = shape
    done, successes = 0, 0
    jobs = [(h, task) for h in houses for task in ("follow", "home")]
    per_job = -(-episodes // len(jobs))
    n_envs = min(n_envs, per_job)
    for k, (house, task) in enumerate(jobs):
        envs = rpf.VectorEnv(n_envs, house=house, task=task, j=j, t=t_len, size=size,
                             scenes_root=scenes, memory="reset", threads=threads)
        obs, info = envs.reset(seed=seed * 1000 + k)
        memory = [None] * n_envs
        buf = [None] * n_envs
        ended = np.zeros(n_envs, bool)
        collected = 0
        while collected < per_job:
            # Environments whose episode starts here: its memory, in the info.
            for i in np.flatnonzero(info.get("_memory", np.zeros(n_envs, bool))):
                jl = int(info["memory_len"][i])
                homing = bool(info["homing"][i])
                memory[i] = (path_views(info["memory_images"][i][:jl], homing),
                             info["memory_actions"][i][:jl], homing)
                buf[i] = ([], [], [-1])  # views, good masks, previous actions
            actions = act(net, obs["image"], [m[0] for m in memory], [m[1] for m in memory],
                          info["t"], [b[2][-1] for b in buf], [m[2] for m in memory])
            for i in np.flatnonzero(~ended):
                # An environment whose episode ended at the last step starts
                # its next one at this step (Gymnasium's next-step
                # auto-reset), ignoring its action: nothing to record.
                buf[i][0].append(obs["image"][i])
                buf[i][1].append(np.asarray(info["good_actions"][i], bool))
                buf[i][2].append(int(actions[i]))
            obs, _, ended, _, info = envs.step(actions)
            for i in np.flatnonzero(ended):
                views, good, previous = buf[i]
                m, a, homing = memory[i]
                steps.add(np.stack(views), m, a, np.array(previous[:-1]), homing, np.stack(good))
                successes += int(info["metrics"]["success"][i])
                collected += 1
                done += 1
        envs.close()
    return successes / max(done, 1)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--manifest", default="manifests/datasets/default.json", help="training dataset")
    p.add_argument("--datasets", default="datasets")
    p.add_argument("--suite", default="manifests/eval/base-follow.json", help="frozen suite to score on")
    p.add_argument("--scenes", default="datasets/scenes")
    p.add_argument("--out", default="runs/bc-torch/results")
    p.add_argument("--name", default="bc-torch", help="the results' policy name")
    p.add_argument("--window", type=int, default=2, help="memory steps either side of t")
    p.add_argument("--steps", type=int, default=2000, help="behaviour-cloning steps")
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--dagger-rounds", type=int, default=2)
    p.add_argument("--dagger-episodes", type=int, default=256, help="roll-outs per round")
    p.add_argument("--dagger-steps", type=int, default=1000, help="steps on all the data after each round")
    p.add_argument("--envs", type=int, default=8, help="environments per VectorEnv")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=None, help="PyTorch and environment threads")
    a = p.parse_args(argv)
    if a.threads:
        torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    t0 = time.perf_counter()
    steps, houses, shape = load_dataset(a.manifest, a.datasets, a.window)
    print(f"{len(steps)} labelled steps in {len(steps.episodes)} episodes of {a.manifest} "
          f"({len(houses)} houses, J = {shape[0]}, T = {shape[1]}, {shape[2]} px)", flush=True)
    net = Net(a.window)
    print(f"behaviour cloning, {a.steps} steps of {a.batch}", flush=True)
    losses = train(net, steps, a.steps, a.batch, a.lr, a.seed)
    for r in range(1, a.dagger_rounds + 1):
        success = dagger_round(net, steps, houses, a.dagger_episodes, a.envs, shape,
                               a.seed + r, a.scenes, a.threads)
        print(f"DAgger round {r}: {a.dagger_episodes} roll-outs of the network, success {success:.3f}; "
              f"{len(steps)} labelled steps; {a.dagger_steps} steps", flush=True)
        losses += train(net, steps, a.dagger_steps, a.batch, a.lr / 2, a.seed + r)
    summary = rpf.evaluate(a.suite, policy_of(net), a.name, out=a.out, scenes_root=a.scenes)
    print(f"{a.suite} -> {summary} ({time.perf_counter() - t0:.0f} s in all)", flush=True)
    for setting in json.loads(Path(summary).read_text())["settings"]:
        s = setting["aggregate"]["success"]
        print(f"  {setting['setting']['task']} {setting['setting']['label']}: success "
              f"{s['value']:.3f} [{s['lo']:.2f}, {s['hi']:.2f}]", flush=True)
    return net, losses, summary


if __name__ == "__main__":
    main()
