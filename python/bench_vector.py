"""Frames per second of rpf.VectorEnv (render + simulate + label, GIL
released while stepping) at 1 and 2 threads, on a generated test house.

    python python/bench_vector.py [SCENE_DIR] [--envs N] [--steps S]
"""

import argparse
import time

import numpy as np

import rpf


def main():
    p = argparse.ArgumentParser()
    p.add_argument("scene", nargs="?", default="datasets/scenes/test/test-0000")
    p.add_argument("--envs", type=int, default=8)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--size", type=int, default=64)
    a = p.parse_args()
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 4, size=(a.steps, a.envs))
    for threads in (1, 2):
        venv = rpf.VectorEnv(a.envs, scene=a.scene, size=a.size, threads=threads)
        venv.reset(seed=0)
        venv.step(actions[0])  # warm
        t0 = time.perf_counter()
        for row in actions:
            venv.step(row)
        dt = time.perf_counter() - t0
        frames = a.steps * a.envs
        print(f"threads {threads}: {a.envs} envs x {a.steps} steps at {a.size}x{a.size}: "
              f"{frames / dt:.0f} frames/s ({dt:.2f} s)")
    env = rpf.PathFollowEnv(scene=a.scene, size=a.size)
    env.reset(seed=0)
    t0 = time.perf_counter()
    n = 0
    for row in actions:
        _, _, terminated, _, _ = env.step(row[0])
        n += 1
        if terminated:
            env.reset()
    dt = time.perf_counter() - t0
    print(f"PathFollowEnv (one env, Python loop): {n / dt:.0f} frames/s")


if __name__ == "__main__":
    main()
