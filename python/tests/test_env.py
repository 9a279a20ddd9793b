"""The Python package against the project itself: Gymnasium's checker,
determinism, and the same numbers as the ``rpf`` binary on the same
manifest (the expert driven through the environment, an open-loop policy
written in Python through ``rpf.evaluate``)."""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rpf

REPO = Path(__file__).resolve().parents[2]
TINY = REPO / "manifests" / "eval" / "tiny.json"
RPF_BIN = Path(os.environ.get("RPF_BIN", REPO / "target" / "release" / "rpf"))
# The reported model (committed).
MODEL = REPO / "results" / "runs" / "rpf" / "model"


@pytest.fixture(scope="session")
def scenes(tmp_path_factory):
    """A scenes root holding the tiny suite's houses (regenerated from their
    seeds and checked by hash on first use)."""
    root = tmp_path_factory.mktemp("scenes")
    rpf.PathFollowEnv(manifest=TINY, scenes_root=root)
    return root


def run_binary(*args, cwd):
    assert RPF_BIN.is_file(), f"{RPF_BIN} missing: build it (make build) or set RPF_BIN"
    out = subprocess.run([str(RPF_BIN), *args], cwd=cwd, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    return out.stdout + out.stderr


def test_gymnasium_checker_passes_on_a_scene_and_on_a_manifest(scenes):
    check_env(rpf.PathFollowEnv(manifest=TINY, scenes_root=scenes), skip_render_check=True)
    house = scenes / "test" / "test-0000"
    check_env(rpf.PathFollowEnv(scene=house, task="home"), skip_render_check=True)


def rollout(env, seed, actions):
    obs, info = env.reset(seed=seed)
    frames = [obs["image"].copy()]
    infos = [info]
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        frames.append(obs["image"].copy())
        infos.append(info)
        if terminated:
            break
    return frames, infos


def test_same_seed_same_episode_and_images(scenes):
    house = scenes / "test" / "test-0001"
    actions = [3, 3, 1, 3, 2, 3, 0, 3] * 6
    a = rollout(rpf.PathFollowEnv(scene=house), 11, actions)
    b = rollout(rpf.PathFollowEnv(scene=house), 11, actions)
    assert all(np.array_equal(x, y) for x, y in zip(a[0], b[0]))
    assert [i["pose"] for i in a[1]] == [i["pose"] for i in b[1]]
    c = rollout(rpf.PathFollowEnv(scene=house), 12, actions)
    assert a[1][0]["episode_spec"] != c[1][0]["episode_spec"]
    # The episode ends after its T steps with its metrics.
    assert "metrics" in a[1][-1] and len(a[1]) == a[1][0]["episode_spec"]["t"] + 1
    env = rpf.PathFollowEnv(scene=house)
    env.reset(seed=11)
    with pytest.raises(ValueError):
        env.step(7)


def test_the_expert_through_the_env_scores_as_rpf_eval_run(scenes, tmp_path):
    env = rpf.PathFollowEnv(manifest=TINY, scenes_root=scenes)
    mine = []
    for i in range(env.num_episodes):
        obs, info = env.reset(seed=0, options={"episode": i})
        assert info["good_actions"][info["expert_action"]]
        terminated = False
        while not terminated:
            obs, reward, terminated, _, info = env.step(info["expert_action"])
        mine.append(info["metrics"])
        assert reward == (1.0 if info["metrics"]["success"] else 0.0)
    run_binary(
        "eval", "run", "--manifest", str(TINY), "--policy", "expert",
        "--out", str(tmp_path / "results"), "--scenes", str(scenes), cwd=tmp_path,
    )
    (episodes,) = (tmp_path / "results" / "tiny").glob("expert-*.episodes.jsonl")
    theirs = [json.loads(line)["metrics"] for line in episodes.read_text().splitlines()]
    assert mine == theirs


def test_a_python_policy_is_evaluated_like_a_built_in_one(scenes, tmp_path):
    def open_loop(obs):
        t, actions = obs["t"], obs["memory_actions"]
        return int(actions[t]) if t < len(actions) else 0

    out = tmp_path / "results"
    summary = rpf.evaluate(TINY, open_loop, "open-loop-py", out=out, scenes_root=scenes)
    assert summary.name.startswith("open-loop-py-") and summary.is_file()
    run_binary(
        "eval", "run", "--manifest", str(TINY), "--policy", "open-loop",
        "--out", str(out), "--scenes", str(scenes), cwd=tmp_path,
    )
    (builtin,) = (out / "tiny").glob("open-loop-????????????.json")
    ours = json.loads(summary.read_text())
    theirs = json.loads(builtin.read_text())
    assert [s["aggregate"] for s in ours["settings"]] == [s["aggregate"] for s in theirs["settings"]]
    assert ours["policy"]["key"] == {"policy": "python", "name": "open-loop-py"}
    # Same inputs, same bytes.
    again = rpf.evaluate(TINY, open_loop, "open-loop-py", out=tmp_path / "again", scenes_root=scenes)
    assert again.read_bytes() == summary.read_bytes()
    run_binary("eval", "report", "--results", str(out), "--out", str(out / "report"), cwd=tmp_path)
    report = (out / "report" / "report.md").read_text()
    assert "open-loop-py" in report
    # A policy that fails names itself.
    with pytest.raises(RuntimeError, match="bad.*invalid action code 9"):
        rpf.evaluate(TINY, lambda obs: 9, "bad", out=tmp_path / "bad", scenes_root=scenes)


def test_a_vector_env_steps_like_single_envs_on_any_thread_count(scenes):
    actions = [3, 1, 3, 3, 2, 0, 3, 3] * 6
    runs = []
    for threads in (1, 2):
        venv = rpf.VectorEnv(3, manifest=TINY, scenes_root=scenes, threads=threads)
        assert venv.threads == threads
        obs, infos = venv.reset(seed=5)
        frames = [obs["image"].copy()]
        dones = []
        for a in actions:
            obs, rewards, terminated, truncated, infos = venv.step([a] * 3)
            frames.append(obs["image"].copy())
            dones.append(terminated.copy())
        runs.append((frames, dones))
    assert all(np.array_equal(x, y) for x, y in zip(runs[0][0], runs[1][0]))
    # Environment 1 runs the manifest's episode 1, like a single env.
    single = rpf.PathFollowEnv(manifest=TINY, scenes_root=scenes)
    obs, info = single.reset(seed=0, options={"episode": 1})
    assert np.array_equal(obs["image"], runs[0][0][0][1])
    for k, a in enumerate(actions[: info["episode_spec"]["t"]]):
        obs, *_ = single.step(a)
        assert np.array_equal(obs["image"], runs[0][0][k + 1][1]), k
    # Episodes end after T steps and the next step starts the next episode.
    t = info["episode_spec"]["t"]
    assert runs[0][1][t - 1][1] and not runs[0][1][t][1]
    with pytest.raises(ValueError):
        venv.step([0, 0])


def test_the_memory_once_per_episode_gives_the_same_episode(scenes):
    house = scenes / "test" / "test-0001"
    full = rpf.PathFollowEnv(scene=house)
    lean = rpf.PathFollowEnv(scene=house, memory="reset")
    check_env(lean, skip_render_check=True)
    fo, fi = full.reset(seed=11)
    lo, li = lean.reset(seed=11)
    assert set(lo) == {"image"} and lean.observation_space.contains(lo)
    for k in ("memory_images", "memory_actions", "memory_poses"):
        assert np.array_equal(fo[k], li[k]), k
    assert li["episode_spec"] == fi["episode_spec"] and li["homing"] == fi["homing"]
    assert li["memory_len"] == fi["memory_len"] == 30
    steps = 0
    for a in [3, 3, 1, 3, 2, 3, 0, 3] * 6:
        fo, fr, ft, _, fi = full.step(a)
        lo, lr, lt, _, li = lean.step(a)
        steps += 1
        assert np.array_equal(fo["image"], lo["image"]), steps
        assert "memory_images" not in li and "episode_spec" not in li
        same = ("pose", "good_actions", "expert_action", "collided", "collisions", "t")
        assert [fi[k] for k in same] == [li[k] for k in same]
        assert (fr, ft) == (lr, lt)
        if ft:
            assert fi["metrics"] == li["metrics"]
            break
    assert steps == fi["episode_spec"]["t"]
    with pytest.raises(ValueError, match="memory="):
        rpf.PathFollowEnv(scene=house, memory="sometimes")


def test_the_vector_env_is_a_gymnasium_vector_env(scenes):
    import gymnasium as gym
    from gymnasium.wrappers.vector import RecordEpisodeStatistics

    n = 3
    envs = rpf.VectorEnv(n, manifest=TINY, scenes_root=scenes, threads=2, memory="reset")
    assert isinstance(envs, gym.vector.VectorEnv)
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    assert envs.single_action_space == gym.spaces.Discrete(4)
    assert envs.action_space == gym.spaces.MultiDiscrete([4] * n)
    envs = RecordEpisodeStatistics(envs)
    obs, infos = envs.reset(seed=0)
    assert envs.observation_space.contains(obs)
    assert infos["_memory"].all() and infos["memory_images"].shape[:2] == (n, 30)
    assert infos["_episode_spec"].all() and infos["t"].tolist() == [0] * n
    finished = 0
    envs.single_action_space.seed(0)
    for _ in range(100):
        actions = np.array([envs.single_action_space.sample() for _ in range(n)])
        obs, rewards, terminated, truncated, infos = envs.step(actions)
        assert envs.observation_space.contains(obs)
        assert rewards.shape == terminated.shape == truncated.shape == (n,)
        assert infos["good_actions"].shape == (n, 4) and infos["_pose"].all()
        if "episode" in infos:  # the wrapper's statistics, at the episodes' ends
            assert (infos["_episode"] == infos["_metrics"]).all()
            assert (infos["_episode"] == terminated).all()
            finished += int(infos["_episode"].sum())
    assert finished >= n
    with pytest.raises(ValueError, match="one integer seed"):
        envs.reset(seed=[1, 2, 3])
    envs.close()


def test_vector_memories_at_reset_equal_the_full_observations(scenes):
    full = rpf.VectorEnv(3, manifest=TINY, scenes_root=scenes, threads=1)
    lean = rpf.VectorEnv(3, manifest=TINY, scenes_root=scenes, threads=2, memory="reset")
    fo, fi = full.reset(seed=5)
    lo, li = lean.reset(seed=5)
    restarts = 0
    for a in [None] + [3, 1, 3, 3, 2, 0, 3, 3] * 12:
        if a is not None:
            fo, fr, ft, _, fi = full.step([a] * 3)
            lo, lr, lt, _, li = lean.step([a] * 3)
            assert np.array_equal(fr, lr) and np.array_equal(ft, lt)
        assert set(lo) == {"image"} and np.array_equal(fo["image"], lo["image"])
        for k in ("t", "pose", "good_actions", "expert_action", "memory_len"):
            assert np.array_equal(fi[k], li[k]), k
        started = fi.get("_episode_spec", np.zeros(3, bool))
        assert np.array_equal(li.get("_memory", np.zeros(3, bool)), started)
        if started.any():
            restarts += int(started.sum())
            for k in ("memory_images", "memory_actions", "memory_poses"):
                assert np.array_equal(fo[k][started], li[k][started]), k
    # Three resets and at least one auto-reset in each environment.
    assert restarts >= 6


def test_the_rpf_from_python_acts_and_scores_as_rpf_eval_run(scenes, tmp_path):
    policy = rpf.RpfPolicy(MODEL)
    assert policy.name == "rpf" and policy.image_size == (64, 64)
    assert policy.key["weights_blake3"] == json.loads((MODEL / "model.json").read_text())["weights_blake3"]
    summary = rpf.evaluate(TINY, policy, out=tmp_path / "py", scenes_root=scenes)
    run_binary(
        "eval", "run", "--manifest", str(TINY), "--policy", "rpf", "--checkpoint", str(MODEL),
        "--out", str(tmp_path / "bin"), "--scenes", str(scenes), cwd=tmp_path,
    )
    (theirs,) = (tmp_path / "bin" / "tiny").glob("rpf-????????????.json")
    assert summary.name == theirs.name and summary.read_bytes() == theirs.read_bytes()
    (records,) = (tmp_path / "bin" / "tiny").glob("rpf-*.episodes.jsonl")
    expected = [json.loads(line)["metrics"] for line in records.read_text().splitlines()]
    # Step by step through the environment, in both memory modes: the
    # same episodes as the evaluation's.
    for memory in ("reset", "observation"):
        env = rpf.PathFollowEnv(manifest=TINY, scenes_root=scenes, memory=memory)
        mine = []
        for i in range(env.num_episodes):
            obs, info = env.reset(seed=0, options={"episode": i})
            episode = policy.begin(obs, info)
            terminated = False
            while not terminated:
                obs, _, terminated, _, info = env.step(episode.act(obs))
            mine.append(info["metrics"])
        assert mine == expected, memory
    with pytest.raises(ValueError, match="episode_spec"):
        policy.begin(obs, {})
    with pytest.raises(ValueError, match="expected"):
        episode.act(np.zeros((32, 32, 3), np.uint8))
    with pytest.raises(ValueError, match="needs a name"):
        rpf.evaluate(TINY, lambda obs: 0, out=tmp_path / "x", scenes_root=scenes)


def test_a_dataset_reads_as_numpy_and_a_corrupt_shard_is_refused(tmp_path):
    run_binary("datagen", "--config", str(REPO / "configs" / "datagen" / "tiny.toml"), cwd=tmp_path)
    manifest = tmp_path / "manifests" / "datasets" / "tiny.json"
    data = rpf.open_dataset(manifest, tmp_path / "datasets")
    episodes = list(data)
    assert len(episodes) == len(data) > 0
    e = episodes[0]
    j, t = len(e["ref_actions"]), len(e["actions"])
    assert e["ref_images"].shape[0] == j and e["obs_images"].shape[0] == t
    assert e["ref_images"].dtype == np.uint8 and e["ref_images"].shape[3] == 3
    assert e["poses"].shape == (t + 1, 3) and len(e["good"]) == t
    # The executed action is labelled (good or not) at every step.
    assert all(g != 0 for g in e["good"])
    assert [x["episode"] for x in episodes] == sorted(x["episode"] for x in episodes)
    # The same bytes every time.
    again = next(iter(rpf.open_dataset(manifest, tmp_path / "datasets")))
    assert np.array_equal(again["obs_images"], e["obs_images"])
    # A shard whose bytes changed is refused, naming it.
    shard = next((tmp_path / "datasets" / "tiny" / "shards").glob("*.parquet"))
    raw = bytearray(shard.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    shard.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match=shard.stem):
        list(rpf.open_dataset(manifest, tmp_path / "datasets"))


def test_a_generated_house_by_id(tmp_path):
    env = rpf.PathFollowEnv(house="val-0001", scenes_root=tmp_path)
    obs, info = env.reset(seed=3)
    assert info["scene"] == "val-0001" and (tmp_path / "val" / "val-0001" / "scene.toml").is_file()
    with pytest.raises(ValueError, match="not a generated house id"):
        rpf.PathFollowEnv(house="kitchen", scenes_root=tmp_path)
    venv = rpf.VectorEnv(2, house="val-0001", scenes_root=tmp_path, threads=1)
    _, infos = venv.reset(seed=3)
    assert list(infos["scene"]) == ["val-0001", "val-0001"]
    with pytest.raises(ValueError, match="exactly one of"):
        rpf.VectorEnv(2, house="val-0001", manifest=TINY, scenes_root=tmp_path)

