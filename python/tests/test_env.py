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
    assert a[1][0]["episode"] != c[1][0]["episode"]
    # The episode ends after its T steps with its metrics.
    assert "metrics" in a[1][-1] and len(a[1]) == a[1][0]["episode"]["t"] + 1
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
    for k, a in enumerate(actions[: info["episode"]["t"]]):
        obs, *_ = single.step(a)
        assert np.array_equal(obs["image"], runs[0][0][k + 1][1]), k
    # Episodes end after T steps and the next step starts the next episode.
    t = info["episode"]["t"]
    assert runs[0][1][t - 1][1] and not runs[0][1][t][1]
    with pytest.raises(ValueError):
        venv.step([0, 0])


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
