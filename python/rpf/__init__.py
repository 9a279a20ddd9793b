"""rpf: robust visual path following, from Python.

A thin layer over the project's Rust crates (``rpf._core``): the
simulator, renderer, expert and metrics are the ones ``rpf`` itself uses,
so a Python policy is scored exactly as ``rpf eval run`` scores the
built-in ones.

- :class:`PathFollowEnv` -- a ``gymnasium.Env``: one episode of following
  (or homing along) a path shown once, on a scene directory or on the
  frozen episodes of an eval manifest.
- :class:`VectorEnv` -- a ``gymnasium.vector.VectorEnv`` of n of them,
  stepped in Rust threads.
- :class:`RpfPolicy` -- a trained RPF, step by step on an environment.
- :func:`evaluate` -- run a Python callable or an RPF closed loop over a
  frozen manifest and write a result summary that ``rpf eval report``
  shows.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable, Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _core

__all__ = [
    "PathFollowEnv",
    "VectorEnv",
    "RpfPolicy",
    "RpfEpisode",
    "evaluate",
    "open_dataset",
    "render_rate",
    "ACTIONS",
]

#: Action codes: 0 stay, 1 rotate left 30 deg, 2 rotate right 30 deg,
#: 3 forward 0.40 m.
ACTIONS = ("stay", "left", "right", "forward")


def _scene_dir(scene, manifest, house, scenes_root):
    """The scene directory an environment's episodes are sampled in (None
    for a manifest's episodes): ``scene`` as given, or generated house
    ``house`` under ``scenes_root`` (made there if absent). Exactly one of
    the three sources must be given."""
    if sum(x is not None for x in (scene, manifest, house)) != 1:
        raise ValueError("give exactly one of scene=, house= and manifest=")
    if house is not None:
        return str(_core.generated_house(house, Path(scenes_root)))
    return scene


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
    zeros; ``info["memory_len"]`` gives the length. With ``memory="reset"``
    the memory, which never changes within an episode, is given once, in
    the info of :meth:`reset` (the same three keys and ``homing``), and
    observations hold ``image`` only; ``info["episode_spec"]`` is then also in
    the reset's info only.

    ``step`` executes the action with the project's noise model and
    collisions. ``info`` holds the true pose, ``good_actions`` (the
    expert's labels: which of the four actions are optimal), ``collided``,
    ``expert_action`` (the evaluation expert's choice), ``episode_spec``
    (the episode: scene, start, goal, reference, seeds; Gymnasium's
    ``RecordEpisodeStatistics`` owns the key ``episode``) and, after the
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
        memory: str = "observation",
    ) -> None:
        scene = _scene_dir(scene, manifest, house, scenes_root)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r} (expected None or 'rgb_array')")
        if manifest is not None:
            self._core = _core.Env.from_manifest(str(manifest), str(scenes_root), memory)
        else:
            self._core = _core.Env(
                str(scene), task, j, t, noise, bucket, demo_r, exec_r, size, memory
            )
        self.render_mode = render_mode
        self.memory = memory
        h, w = self._core.image_size
        n = self._core.max_memory_len
        self._j = n
        self._memory_len = 0
        self.observation_space = observation_space(h, w, n, memory)
        self.action_space = spaces.Discrete(4)
        self._last_image: Optional[np.ndarray] = None

    @property
    def num_episodes(self) -> int:
        """Frozen episodes of a manifest environment (0 when sampling)."""
        return self._core.num_episodes

    def _pad(self, d: dict) -> int:
        """Pad the memory entries of ``d`` (if it holds them) to the largest J;
        returns the memory's length (or the last one seen)."""
        if "memory_actions" not in d:
            return self._memory_len
        j = d["memory_actions"].shape[0]
        if j < self._j:
            extra = self._j - j
            d["memory_images"] = np.concatenate(
                [d["memory_images"], np.zeros((extra,) + d["memory_images"].shape[1:], np.uint8)]
            )
            d["memory_actions"] = np.concatenate([d["memory_actions"], np.zeros(extra, np.uint8)])
            d["memory_poses"] = np.concatenate([d["memory_poses"], np.zeros((extra, 3), np.float32)])
        self._memory_len = j
        return j

    @staticmethod
    def _info(info: dict, j: int) -> dict:
        if "episode_spec" in info:
            info["episode_spec"] = json.loads(info["episode_spec"])
        info["memory_len"] = j
        if "metrics" in info:
            info["metrics"] = json.loads(info["metrics"])
        return info

    def _out(self, obs: dict, info: dict):
        j = self._pad(info) if self.memory == "reset" else self._pad(obs)
        self._last_image = obs["image"]
        return obs, self._info(info, j)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(0, 2**63 - 1))
        index = None if options is None else options.get("episode")
        obs, info = self._core.reset(int(seed), index)
        return self._out(obs, info)

    def step(self, action):
        obs, info, done = self._core.step(int(action))
        obs, info = self._out(obs, info)
        reward = 1.0 if done and info["metrics"]["success"] else 0.0
        return obs, reward, bool(done), False, info

    def render(self):
        if self.render_mode == "rgb_array":
            return self._last_image
        return None


class VectorEnv(gym.vector.VectorEnv):
    """``n`` environments stepped together in Rust threads: a
    ``gymnasium.vector.VectorEnv``.

    The same arguments as :class:`PathFollowEnv` (a scene directory, a
    generated house id or a manifest, and ``memory``) plus ``threads``
    (default: all cores). The
    GIL is released while the environments step, so Python may prepare the
    next actions meanwhile.

    Spaces follow Gymnasium's vector API: ``single_observation_space`` and
    ``single_action_space`` (``Discrete(4)``) are one environment's,
    ``observation_space`` and ``action_space`` the batched ones.
    Observations are stacked along a first axis of length ``n`` (memories
    padded to the largest J). Infos are Gymnasium's batched dict: every key
    holds an array over the environments and ``_key`` the mask of those
    that have it: ``t``, ``pose``, ``collided``, ``collisions``,
    ``good_actions`` (n x 4), ``expert_action``, ``homing``,
    ``memory_len`` and ``scene`` at every call; ``episode_spec`` (the
    episode as a dict: scene, start, goal, reference, seeds) for the
    environments whose episode started at this call and ``metrics`` for
    those whose episode ended; with ``memory="reset"``, the memories
    (``memory_images``, ``memory_actions``, ``memory_poses``, mask
    ``_memory``) of the environments whose episode started.

    Auto-reset is Gymnasium's next-step mode (``metadata["autoreset_mode"]``):
    an environment whose episode ended (``terminated``) starts its next
    episode at the following :meth:`step`, whose action for it is ignored
    and whose reward for it is 0. Environment i's episodes come from seeds
    derived from (the reset seed, i, episode count), or for a manifest from
    the episodes i, i + n, ..., so runs are the same for any number of
    threads.
    """

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        n: int,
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
        threads: Optional[int] = None,
        memory: str = "observation",
    ) -> None:
        scene = _scene_dir(scene, manifest, house, scenes_root)
        if manifest is not None:
            self._core = _core.VecEnv.from_manifest(
                n, str(manifest), str(scenes_root), threads, memory
            )
        else:
            self._core = _core.VecEnv(
                n, str(scene), task, j, t, noise, bucket, demo_r, exec_r, size, threads, memory
            )
        self.num_envs = n
        self.memory = memory
        h, w = self._core.image_size
        self.single_observation_space = observation_space(h, w, self._core.max_memory_len, memory)
        self.single_action_space = spaces.Discrete(4)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, n)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, n)
        self._mask = np.ones(n, bool)
        # Gymnasium's masks of the info keys every call gives, made once.
        self._masks = {"_" + key: self._mask for key in _STEP_INFO}

    @property
    def threads(self) -> int:
        """Threads the environments step on."""
        return self._core.threads

    def _out(self, batch):
        obs, info, rewards, terminated, events = batch
        info.update(self._masks)
        if "_memory" in info:
            for key in ("memory_images", "memory_actions", "memory_poses"):
                info["_" + key] = info["_memory"]
        for i, episode, metrics in events:
            if episode is not None:
                # One dict per environment (its seeds do not fit an int64 array).
                if "episode_spec" not in info:
                    info["episode_spec"] = np.full(self.num_envs, None, dtype=object)
                    info["_episode_spec"] = np.zeros(self.num_envs, bool)
                info["episode_spec"][i] = json.loads(episode)
                info["_episode_spec"][i] = True
            if metrics is not None:
                self._add_info(info, {"metrics": json.loads(metrics)}, i)
        info["scene"] = np.array(info["scene"], dtype=object)
        return obs, rewards, terminated, info

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        """Start every environment. ``seed`` is one integer (environment i's
        episodes derive from it and i); None draws one."""
        if options:
            raise ValueError(f"VectorEnv.reset takes no options (got {sorted(options)})")
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1, np.uint64)[0])
        elif not isinstance(seed, (int, np.integer)):
            raise ValueError(
                f"VectorEnv.reset takes one integer seed (got {type(seed).__name__}): "
                "environment i's episodes derive from it and i"
            )
        obs, _, _, info = self._out(self._core.reset(int(seed)))
        return obs, info

    def step(self, actions):
        actions = np.asarray(actions, dtype=np.int64).reshape(-1)
        obs, rewards, terminated, info = self._out(self._core.step(actions))
        return obs, rewards, terminated, np.zeros_like(terminated), info

    def close_extras(self, **kwargs) -> None:
        self._core = None


# Info keys every call of VectorEnv gives for every environment.
_STEP_INFO = (
    "t", "pose", "collided", "collisions", "good_actions", "expert_action",
    "homing", "memory_len", "scene",
)


def observation_space(h: int, w: int, n: int, memory: str) -> spaces.Dict:
    """One environment's observation space: the view, and with
    ``memory="observation"`` the memory padded to J = ``n``."""
    entries = {"image": spaces.Box(0, 255, (h, w, 3), np.uint8)}
    if memory == "observation":
        entries.update(
            memory_images=spaces.Box(0, 255, (n, h, w, 3), np.uint8),
            memory_actions=spaces.Box(0, 3, (n,), np.uint8),
            # x, y within the scene (metres), theta in radians.
            memory_poses=spaces.Box(-1.0e4, 1.0e4, (n, 3), np.float32),
        )
    return spaces.Dict(entries)


def render_rate(scene: str, size: int = 64, seconds: float = 2.0) -> float:
    """Frames per second of the bare renderer on one thread (random free
    poses of the scene in ``scene``): the ceiling of the environments'
    speed, for benchmarks."""
    return _core.render_rate(str(scene), size, seconds)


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


class RpfPolicy:
    """A trained RPF (any variant: ``rpf``, ``no-visual-memory``, ...)
    loaded from a model directory (``results/runs/rpf/model``, or
    ``runs/<name>/model`` after training), on the CPU.

    Step by step on an environment (:class:`PathFollowEnv`, either memory
    mode)::

        policy = rpf.RpfPolicy("results/runs/rpf/model")
        obs, info = env.reset(seed=0)
        episode = policy.begin(obs, info)
        while True:
            obs, reward, terminated, truncated, info = env.step(episode.act(obs))
            if terminated:
                break

    On a frozen suite, ``rpf.evaluate(manifest, policy)`` runs it exactly as
    ``rpf eval run --policy rpf --checkpoint DIR`` does (the same result
    bytes).
    """

    def __init__(self, model_dir: str) -> None:
        self._core = _core.RpfPolicy(str(model_dir))
        self.model_dir = Path(model_dir)

    @property
    def name(self) -> str:
        """The policy's name in results (``rpf``, ``rpf-no-visual-memory``)."""
        return self._core.name

    @property
    def key(self) -> dict:
        """The policy's result key: variant and weights hash."""
        return json.loads(self._core.key)

    @property
    def image_size(self) -> tuple:
        """(height, width) of the views the network takes."""
        return self._core.image_size

    def begin(self, obs: dict, info: dict) -> "RpfEpisode":
        """An episode of the policy from a reset's observation and info: the
        memory's views from ``info`` (``memory="reset"``) or ``obs``, the
        episode from ``info["episode_spec"]``."""
        if "episode_spec" not in info:
            raise ValueError("info has no episode_spec: give the info of the reset that started the episode")
        images = info["memory_images"] if "memory_images" in info else obs["memory_images"]
        core = self._core.begin(json.dumps(info["episode_spec"]), np.ascontiguousarray(images))
        return RpfEpisode(core)


class RpfEpisode:
    """One episode of an :class:`RpfPolicy`: the memory encoded once, the
    network's recurrent state and pointer carried between calls."""

    def __init__(self, core) -> None:
        self._core = core
        self._previous: Optional[int] = None

    def act(self, obs, previous: Optional[int] = None) -> int:
        """The action code at the current view (``obs``: an observation dict
        or the H x W x 3 image). ``previous`` is the action executed before
        this view; by default the one this episode returned last (the
        action the environment was given)."""
        image = obs["image"] if isinstance(obs, dict) else obs
        if previous is None:
            previous = self._previous
        a = self._core.act(np.ascontiguousarray(image), None if previous is None else int(previous))
        self._previous = a
        return a


def evaluate(
    manifest: str,
    policy,
    name: Optional[str] = None,
    *,
    out: str = "results",
    scenes_root: str = "datasets/scenes",
    resamples: int = 1000,
) -> Path:
    """Run ``policy`` closed loop on every episode of a frozen manifest.

    ``policy`` is an :class:`RpfPolicy` (run in Rust, exactly as ``rpf eval
    run --policy rpf --checkpoint DIR``; ``name`` is not needed) or a
    Python callable. A callable is called once per step with a dict holding
    ``image``, the memory (``memory_images``, ``memory_actions``,
    ``memory_poses``, ``homing``), ``t`` and ``previous`` (the action
    executed before, or None), and returns an action code; it needs a
    ``name`` (its results' policy name, key ``{"policy": "python", "name":
    name}``). Episodes run in parallel Rust threads, each taking the GIL
    only while the callable runs, and are independent of each other (a
    stateful callable should key its state on the memory it is given). The
    result summary and per-episode records are written under ``out`` in
    ``rpf eval run``'s format and key scheme, so ``rpf eval report``
    includes them. Returns the summary's path.
    """
    if isinstance(policy, RpfPolicy):
        return Path(
            _core.evaluate_rpf(str(manifest), policy._core, Path(out), Path(scenes_root), resamples)
        )
    if name is None:
        raise ValueError("a Python policy needs a name (its results' policy name)")
    return Path(
        _core.evaluate(str(manifest), policy, name, Path(out), Path(scenes_root), resamples)
    )
