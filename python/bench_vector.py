"""Frames per second through Python, beside the bare renderer, in one run:

- the bare renderer on one thread (``rpf.render_rate``: the ceiling);
- ``rpf.VectorEnv`` (render + simulate + label, GIL released while
  stepping) with 8 and 32 environments on 1 and 2 threads, with the memory
  once per episode (``memory="reset"``) and in every observation;
- one ``rpf.PathFollowEnv`` stepped from a Python loop;
- MiniWorld's ``MiniWorld-Hallway-v0`` at the same size, stepped the same
  way, where the ``miniworld`` package is installed (``make bench-python``
  tries to install it; OpenGL headless through EGL).

    python python/bench_vector.py [SCENE_DIR] [--steps S] [--size PX] [--repeat N]

``--repeat N`` measures only the headline pair, the bare renderer and
``VectorEnv`` with 8 environments on 2 threads (``memory="reset"``), N
times alternately: this machine's speed wanders between runs.

(default scene: generated test house test-0000, made under datasets/scenes
if absent).
"""

import argparse
import time
from pathlib import Path

import numpy as np

import rpf


def vector_rate(scene, envs, threads, memory, steps, size):
    venv = rpf.VectorEnv(envs, scene=scene, size=size, threads=threads, memory=memory)
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 4, size=(steps, envs))
    venv.reset(seed=0)
    venv.step(actions[0])  # warm
    t0 = time.perf_counter()
    for row in actions:
        venv.step(row)
    dt = time.perf_counter() - t0
    venv.close()
    return steps * envs / dt


def main():
    p = argparse.ArgumentParser()
    p.add_argument("scene", nargs="?", default=None)
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--size", type=int, default=64)
    p.add_argument("--repeat", type=int, default=0)
    a = p.parse_args()
    if a.scene is None:
        a.scene = str(rpf._core.generated_house("test-0000", Path("datasets/scenes")))
    if a.repeat:
        shares = []
        for i in range(a.repeat):
            bare = rpf.render_rate(a.scene, a.size, 3.0)
            rate = vector_rate(a.scene, 8, 2, "reset", a.steps, a.size)
            shares.append(rate / bare)
            print(
                f"run {i + 1}: bare renderer {bare:.0f} frames/s, VectorEnv 8 envs on 2 threads "
                f"{rate:.0f} frames/s ({rate / bare:.0%})"
            )
        shares.sort()
        print(f"share of the bare renderer: median {shares[len(shares) // 2]:.0%}, "
              f"range {shares[0]:.0%} - {shares[-1]:.0%}")
        return
    bare = rpf.render_rate(a.scene, a.size, 3.0)
    print(f"bare renderer, 1 thread, {a.size}x{a.size}: {bare:.0f} frames/s")
    for memory in ("reset", "observation"):
        for envs in (8, 32):
            for threads in (1, 2):
                rate = vector_rate(a.scene, envs, threads, memory, a.steps, a.size)
                print(
                    f"VectorEnv memory={memory:<11} {envs:>2} envs, {threads} thread(s): "
                    f"{rate:.0f} frames/s ({rate / bare:.0%} of the bare renderer on one thread)"
                )
    env = rpf.PathFollowEnv(scene=a.scene, size=a.size)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    n = 0
    for action in rng.integers(0, 4, size=a.steps * 4):
        _, _, terminated, _, _ = env.step(int(action))
        n += 1
        if terminated:
            env.reset()
    dt = time.perf_counter() - t0
    print(f"PathFollowEnv (one env, Python loop): {n / dt:.0f} frames/s")
    print(miniworld_rate(a.size, a.steps * 4))


def miniworld_rate(size, steps):
    """MiniWorld's env step with random actions, or why it was not measured."""
    try:
        import pyglet

        pyglet.options["headless"] = True
        import gymnasium as gym
        import miniworld  # noqa: F401
    except ImportError as e:
        return f"MiniWorld: not installed ({e}); `make bench-python` tries to install it"
    try:
        env = gym.make("MiniWorld-Hallway-v0", obs_width=size, obs_height=size)
        env.reset(seed=0)
    except Exception as e:  # no OpenGL context on this machine
        return f"MiniWorld: installed but cannot render here ({e})"
    env.action_space.seed(0)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    dt = time.perf_counter() - t0
    env.close()
    return f"MiniWorld-Hallway-v0 (one env, Python loop, {size}x{size}): {steps / dt:.0f} frames/s"


if __name__ == "__main__":
    main()
