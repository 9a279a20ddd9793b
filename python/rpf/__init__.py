"""rpf: robust visual path following, from Python.

A thin layer over the project's Rust crates (``rpf._core``): the
simulator, renderer, expert and metrics are the ones ``rpf`` itself uses,
so a Python policy is scored exactly as ``rpf eval run`` scores the
built-in ones.

- :class:`PathFollowEnv` -- a ``gymnasium.Env``: one episode of following
  (or homing along) a path shown once, on a scene directory or on the
  frozen episodes of an eval manifest.
- :func:`evaluate` -- run a Python callable closed loop over a frozen
  manifest and write a result summary that ``rpf eval report`` shows.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable, Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _core

__all__ = ["PathFollowEnv", "VectorEnv", "evaluate", "open_dataset", "ACTIONS"]

#: Action codes: 0 stay, 1 rotate left 30 deg, 2 rotate right 30 deg,
#: 3 forward 0.40 m.
ACTIONS = ("stay", "left", "right", "forward")


class PathFollowEnv(gym.Env):
    """Follow (or walk back) a path shown once, with noisy motors.

    Construct it from a scene directory (``scene=...``, or ``house=`` a
    generated house id such as ``"test-0003"``, made under ``scenes_root``
    if absent; episodes are sampled from the seed given to :meth:`reset`)
    or from a frozen eval
    manifest (``manifest=...``; :meth:`reset` takes the episode index from
    ``options={"episode": i}``, else the seed modulo the number of
    episodes).

    Observations are a dict: ``image`` (the current view, uint8 H x W x 3),
    ``memory_images`` (the reference views, J x H x W x 3), ``memory_actions``
    (the actions of the path to walk, J codes) and ``memory_poses`` (the
    path's poses relative to its start, J x 3: x, y metres, theta radians).
    Memories shorter than the environment's largest J are padded with
    zeros; ``info["memory_len"]`` gives the length.

    ``step`` executes the action with the project's noise model and
    collisions. ``info`` holds the true pose, ``good_actions`` (the
    expert's labels: which of the four actions are optimal), ``collided``,
    ``expert_action`` (the evaluation expert's choice) and, after the
    episode's last step, ``metrics`` (success, SPL, distances, collisions
    as ``rpf eval run`` computes them). The episode ends (``terminated``)
    after its T steps; the reward is 1 at the end of a successful episode
    and 0 otherwise.
    """

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(
        self,
        scene: Optional[str] = None,
        task: str = "follow",
        *,
        manifest: Optional[str] = None,
        house: Optional[str] = None,
        scenes_root: str = "datasets/scenes",
        j: int = 30,
        t: Optional[int] = None,
        noise: float = 0.2,
        bucket: str = "far",
        demo_r: float = 0.5,
        exec_r: float = 0.5,
        size: int = 64,
        render_mode: Optional[str] = None,
    ) -> None:
        if sum(x is not None for x in (scene, manifest, house)) != 1:
            raise ValueError("give exactly one of scene=, house= and manifest=")
        if house is not None:
            scene = str(_core.generated_house(house, Path(scenes_root)))
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r} (expected None or 'rgb_array')")
        if manifest is not None:
            self._core = _core.Env.from_manifest(str(manifest), str(scenes_root))
        else:
            self._core = _core.Env(
                str(scene), task, j, t, noise, bucket, demo_r, exec_r, size
            )
        self.render_mode = render_mode
        h, w = self._core.image_size
        n = self._core.max_memory_len
        self._j = n
        self.observation_space = spaces.Dict(
            {
                "image": spaces.Box(0, 255, (h, w, 3), np.uint8),
                "memory_images": spaces.Box(0, 255, (n, h, w, 3), np.uint8),
                "memory_actions": spaces.Box(0, 3, (n,), np.uint8),
                # x, y within the scene (metres), theta in radians.
                "memory_poses": spaces.Box(-1.0e4, 1.0e4, (n, 3), np.float32),
            }
        )
        self.action_space = spaces.Discrete(4)
        self._last_image: Optional[np.ndarray] = None

    @property
    def num_episodes(self) -> int:
        """Frozen episodes of a manifest environment (0 when sampling)."""
        return self._core.num_episodes

    def _pad(self, obs: dict) -> dict:
        j = obs["memory_actions"].shape[0]
        if j < self._j:
            extra = self._j - j
            obs["memory_images"] = np.concatenate(
                [obs["memory_images"], np.zeros((extra,) + obs["memory_images"].shape[1:], np.uint8)]
            )
            obs["memory_actions"] = np.concatenate([obs["memory_actions"], np.zeros(extra, np.uint8)])
            obs["memory_poses"] = np.concatenate([obs["memory_poses"], np.zeros((extra, 3), np.float32)])
        self._last_image = obs["image"]
        return obs

    @staticmethod
    def _info(info: dict, j: int) -> dict:
        info["episode"] = json.loads(info["episode"])
        info["memory_len"] = j
        if "metrics" in info:
            info["metrics"] = json.loads(info["metrics"])
        return info

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(0, 2**63 - 1))
        index = None if options is None else options.get("episode")
        obs, info = self._core.reset(int(seed), index)
        j = obs["memory_actions"].shape[0]
        return self._pad(obs), self._info(info, j)

    def step(self, action):
        obs, info, done = self._core.step(int(action))
        j = obs["memory_actions"].shape[0]
        info = self._info(info, j)
        reward = 1.0 if done and info["metrics"]["success"] else 0.0
        return self._pad(obs), reward, bool(done), False, info

    def render(self):
        if self.render_mode == "rgb_array":
            return self._last_image
        return None


class VectorEnv:
    """``n`` environments stepped together in Rust threads.

    The same arguments as :class:`PathFollowEnv` (a scene directory or a
    manifest) plus ``threads`` (default: all cores). The GIL is released
    while the environments step, so Python may prepare the next actions
    meanwhile. Observations are stacked along a first axis of length ``n``
    (memories padded to the largest J, ``info["memory_len"]`` per
    environment); infos are a list. Auto-reset happens at the next step:
    an environment whose episode ended (``terminated``) starts its next
    episode at the following :meth:`step`, whose action for it is ignored.
    Environment i's episodes come from seeds derived from (the reset seed,
    i, episode count), or for a manifest from the episodes i, i + n, ...,
    so runs are the same for any number of threads.
    """

    def __init__(
        self,
        n: int,
        scene: Optional[str] = None,
        task: str = "follow",
        *,
        manifest: Optional[str] = None,
        scenes_root: str = "datasets/scenes",
        j: int = 30,
        t: Optional[int] = None,
        noise: float = 0.2,
        bucket: str = "far",
        demo_r: float = 0.5,
        exec_r: float = 0.5,
        size: int = 64,
        threads: Optional[int] = None,
    ) -> None:
        if (scene is None) == (manifest is None):
            raise ValueError("give exactly one of scene= and manifest=")
        if manifest is not None:
            self._core = _core.VecEnv.from_manifest(n, str(manifest), str(scenes_root), threads)
        else:
            self._core = _core.VecEnv(
                n, str(scene), task, j, t, noise, bucket, demo_r, exec_r, size, threads
            )
        self.num_envs = n
        self.action_space = spaces.MultiDiscrete([4] * n)

    @property
    def threads(self) -> int:
        """Threads the environments step on."""
        return self._core.threads

    def reset(self, seed: int = 0):
        obs, infos = self._core.reset(int(seed))
        return obs, [PathFollowEnv._info(i, i["memory_len"]) for i in infos]

    def step(self, actions):
        codes = [int(a) for a in np.asarray(actions).reshape(-1)]
        obs, rewards, terminated, infos = self._core.step(codes)
        infos = [PathFollowEnv._info(i, i["memory_len"]) for i in infos]
        terminated = np.asarray(terminated, bool)
        return obs, np.asarray(rewards, np.float32), terminated, np.zeros_like(terminated), infos


def open_dataset(manifest: str, datasets: str = "datasets"):
    """The episodes of a training dataset (``manifests/datasets/<name>.json``,
    shards under ``datasets/``), one dict per episode in manifest order,
    each shard checked against its content hash before it is read.

    Arrays: ``ref_images`` (J x H x W x 3 uint8), ``ref_actions``,
    ``ref_poses`` (J x 3), ``path_actions``, ``path_poses``, ``obs_images``
    (T x H x W x 3), ``actions``, ``good`` (the good-action bit masks: bit a
    set iff action a is good), ``poses`` (T + 1 x 3), ``collisions``; and
    the scalars ``scene_id``, ``task``, ``seed``, ``noise``, ``homing``, ...
    (docs/FORMAT.md). ``len()`` is the number of episodes.
    """
    return _core.DatasetReader(Path(manifest), Path(datasets))


def evaluate(
    manifest: str,
    policy: Callable[[dict], Any],
    name: str,
    *,
    out: str = "results",
    scenes_root: str = "datasets/scenes",
    resamples: int = 1000,
) -> Path:
    """Run ``policy`` closed loop on every episode of a frozen manifest.

    ``policy`` is called once per step with a dict holding ``image``, the
    memory (``memory_images``, ``memory_actions``, ``memory_poses``,
    ``homing``), ``t`` and ``previous`` (the action executed before, or
    None), and returns an action code. Episodes run in parallel Rust
    threads, each taking the GIL only while the policy runs, and are
    independent of each other (a stateful policy should key its state on
    the memory it is given). The result summary and per-episode records
    are written under ``out`` in ``rpf eval run``'s format and key scheme
    (policy ``name``), so ``rpf eval report`` includes them. Returns the
    summary's path.
    """
    return Path(
        _core.evaluate(str(manifest), policy, name, Path(out), Path(scenes_root), resamples)
    )
