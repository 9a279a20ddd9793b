"""The PyTorch example (python/examples/bc_torch.py) on the tiny dataset:
it trains, rolls its network out in ``rpf.VectorEnv`` for a DAgger round,
and is scored by ``rpf.evaluate``. Skipped where PyTorch is not installed
(``make python-torch`` installs it)."""

import importlib.util
import json

import numpy as np
import pytest

from test_env import REPO, TINY, run_binary, scenes  # noqa: F401 (scenes: the fixture)

torch = pytest.importorskip("torch")


def load_example():
    path = REPO / "python" / "examples" / "bc_torch.py"
    spec = importlib.util.spec_from_file_location("bc_torch", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_pytorch_example_learns_and_is_scored_closed_loop(scenes, tmp_path):  # noqa: F811
    run_binary("datagen", "--config", str(REPO / "configs" / "datagen" / "tiny.toml"), cwd=tmp_path)
    example = load_example()
    manifest, datasets = tmp_path / "manifests" / "datasets" / "tiny.json", tmp_path / "datasets"
    common = [
        "--manifest", str(manifest), "--datasets", str(datasets), "--suite", str(TINY),
        "--scenes", str(scenes), "--out", str(tmp_path / "results"), "--batch", "16",
        "--envs", "2", "--threads", "1",
    ]
    steps, houses, shape = example.load_dataset(manifest, datasets, 2)
    assert houses == ["train-0000", "train-0001"] and shape == (10, 14, 32)
    net, losses, summary = example.main(
        common + ["--steps", "60", "--dagger-rounds", "1", "--dagger-episodes", "4",
                  "--dagger-steps", "10"]
    )
    # It learns: the loss on the expert's labels falls.
    assert len(losses) == 70
    assert np.mean(losses[50:60]) < np.mean(losses[:10])
    # It is scored on every episode of the suite, in rpf eval run's format.
    s = json.loads(summary.read_text())
    assert s["policy"]["name"] == "bc-torch"
    episodes = len(json.loads(TINY.read_text())["episodes"])
    assert sum(x["aggregate"]["episodes"] for x in s["settings"]) == episodes
    # The DAgger round labels the states the network visits: at least 4
    # episodes of 14 steps, one label per step.
    example_steps = example.Steps(2)
    success = example.dagger_round(net, example_steps, houses, 4, 2, shape, 1, str(scenes), 1)
    assert 0.0 <= success <= 1.0
    assert len(example_steps.episodes) >= 4
    assert all(e[0].shape == (14, 32, 32, 3) and e[5].shape == (14, 4) for e in example_steps.episodes)
    assert all(e[3][0] == -1 for e in example_steps.episodes)
    # Same seed, same network.
    a, _, _ = example.main(common + ["--steps", "20", "--dagger-rounds", "0"])
    b, _, _ = example.main(common + ["--steps", "20", "--dagger-rounds", "0"])
    for p, q in zip(a.parameters(), b.parameters()):
        assert torch.equal(p, q)
