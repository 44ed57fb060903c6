"""The training entry point runs end to end on a dataset written here, and
the training loss can fit data (a single window is learned)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import dexwm_py
import numpy as np
import pytest

torch = pytest.importorskip("torch")
from dexwm_py import model as dm  # noqa: E402
from dexwm_py import train as tr  # noqa: E402


def pushing_dataset(path: Path, episodes: int = 6, steps: int = 4) -> None:
    """Random pushes recorded by a hand-made scene: a box of 30 particles that moves with the hand when touched."""
    rng = np.random.default_rng(0)
    box = (rng.random((30, 3)) * 0.06 - [0.03, 0.03, 0.0]).astype(np.float32)
    with dexwm_py.DatasetWriter(path) as w:
        for e in range(episodes):
            w.begin_episode(
                hand="toy",
                task="pushing",
                domain="sim",
                joint_names=["x"],
                n_hand=10,
                n_object=30,
                object_correspondence=True,
                step_dt=0.1,
                seed=e,
            )
            hand = (rng.random((10, 3)) * 0.02 + [-0.07, -0.01, 0.0]).astype(np.float32)
            obj = box.copy()
            v = np.array([0.008 + 0.002 * e, 0.0, 0.0], dtype=np.float32)
            for t in range(steps + 1):
                action = np.tile(v, (10, 1)) if t < steps else np.zeros((10, 3), np.float32)
                w.write_step(hand, obj, np.zeros(1), np.zeros(1), action)
                touching = hand[:, 0].max() + v[0] > obj[:, 0].min() - 0.005
                hand = hand + action
                if touching:
                    obj = obj + v
            w.end_episode()


def test_train_cli_writes_a_model_rust_loads(tmp_path: Path) -> None:
    data = tmp_path / "d.mcap"
    pushing_dataset(data)
    out = tmp_path / "m.safetensors"
    assert (
        tr.main(
            [
                "--data",
                str(data),
                "--task",
                "pushing",
                "--out",
                str(out),
                "--epochs",
                "2",
                "--batch",
                "4",
                "--seq",
                "2",
                "--hidden",
                "16",
                "--max-neighbors",
                "8",
                "--quiet",
                "--val-fraction",
                "0.34",
                "--checkpoint-every",
                "1",
            ]
        )
        == 0
    )
    assert out.with_suffix(".last.safetensors").exists()
    assert [p.name for p in sorted(tmp_path.glob("m.epoch*.safetensors"))] == [
        "m.epoch000.safetensors",
        "m.epoch001.safetensors",
    ]
    log = [json.loads(line) for line in out.with_suffix(".log.jsonl").read_text().splitlines()]
    assert len(log) == 2 and {"epoch", "train_loss", "val_loss", "do_nothing_val_loss", "lr"} <= set(log[0])
    assert all(np.isfinite(r["train_loss"]) and np.isfinite(r["val_loss"]) for r in log)
    rust = dexwm_py.WorldModel.load(out)
    assert (rust.config["hidden"], rust.config["max_neighbors"]) == (16, 8)
    assert rust.config["rigid_planar"], "a pushing model from scratch moves the box as one rigid body"
    torch_model = dm.load(out)
    ds = dexwm_py.Dataset(data)
    e = ds.episode(0)
    with torch.no_grad():
        ours = torch_model(
            torch.from_numpy(e["object"][0]), torch.from_numpy(e["hand"][0]), torch.from_numpy(e["particle_action"][0])
        ).numpy()
    np.testing.assert_allclose(rust.step(e["object"][0], e["hand"][0], e["particle_action"][0]), ours, atol=1e-5)
    before = np.linalg.norm(e["object"][0][:, None] - e["object"][0][None], axis=-1)
    np.testing.assert_allclose(np.linalg.norm(ours[:, None] - ours[None], axis=-1), before, atol=1e-5)
    # --init keeps the loaded model's projection unless told otherwise.
    plain = tmp_path / "plain.safetensors"
    argv = ["--data", str(data), "--task", "pushing", "--epochs", "1", "--batch", "4", "--seq", "2", "--quiet"]
    assert tr.main([*argv, "--init", str(out), "--out", str(plain), "--no-rigid-planar"]) == 0
    assert not dexwm_py.WorldModel.load(plain).config["rigid_planar"]
    assert tr.main([*argv, "--init", str(plain), "--out", str(plain)]) == 0
    assert not dm.load(plain).config.rigid_planar
    with pytest.raises(SystemExit, match="no reshaping episodes"):
        tr.main(["--data", str(data), "--task", "reshaping", "--out", str(out), "--quiet"])


def test_the_rollout_loss_learns_a_window() -> None:
    rng = np.random.default_rng(2)
    obj = (rng.random((30, 3)) * 0.06).astype(np.float32)
    hand = (rng.random((10, 3)) * 0.02 + [-0.03, 0.02, 0.0]).astype(np.float32)
    shift = np.float32([0.01, 0.0, 0.0])
    w = tr.Window(
        np.stack([obj, obj + shift, obj + 2 * shift]),
        np.stack([hand, hand + shift, hand + 2 * shift]),
        np.stack([np.tile(shift, (10, 1))] * 2),
        True,
    )
    torch.manual_seed(0)
    net = dm.DPINet(dm.DpiConfig(hidden=32, radius_inner=0.04, length_scale=100.0))
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    first = tr.window_loss(net, w).item()
    assert first == pytest.approx(tr.do_nothing_loss(w), rel=0.05), "a new model starts near 'nothing moves'"
    for _ in range(80):
        opt.zero_grad()
        loss = tr.window_loss(net, w)
        loss.backward()
        opt.step()
    assert loss.item() < first / 10, (first, loss.item())


def test_chamfer_and_emd_losses_for_unpaired_clouds() -> None:
    a = torch.tensor([[0.0, 0, 0], [1, 0, 0]])
    b = torch.tensor([[1.0, 0, 0], [0, 0, 0]])
    assert tr.chamfer(a, b).item() == 0.0 and tr.emd(a, b).item() == 0.0
    c = torch.tensor([[0.0, 0, 0], [0.0, 0, 0]])
    assert tr.chamfer(a, c).item() == pytest.approx(0.5 + 0.0)  # a->c: (0 + 1)/2; c->a: 0
    assert tr.emd(a, c).item() == pytest.approx(0.5)


def test_collect_from_python_matches_the_cli_format(tmp_path: Path) -> None:
    out = tmp_path / "p.mcap"
    assert dexwm_py.collect("ability", "pushing", 3, out, seed=2, steps=4) == 3
    ds = dexwm_py.Dataset(out)
    assert [h["steps"] for h in ds.episodes] == [5, 5, 5]
    assert ds.episodes[0]["params"]["sampler"]["steps"] == 4
    hand = dexwm_py.Hand.builtin("xhand")
    assert dexwm_py.collect(hand, "pushing", 1, tmp_path / "x.mcap", steps=2) == 1
    with pytest.raises(ValueError, match="unknown field"):
        dexwm_py.collect("leap", "pushing", 1, tmp_path / "y.mcap", config={"pushing": {"colour": 1}})
    with pytest.raises(dexwm_py.SimulationError, match="pushing.box_mass"):
        dexwm_py.collect("leap", "pushing", 1, tmp_path / "y.mcap", config={"pushing": {"box_mass": -1.0}})
    with pytest.raises(dexwm_py.KinematicsError, match="unknown hand"):
        dexwm_py.collect("gripper", "pushing", 1, tmp_path / "y.mcap")


def test_a_short_training_run_beats_doing_nothing(tmp_path: Path) -> None:
    """PalmPress data on a small block: after 6 epochs the validation loss is well below
    the loss of predicting no clay motion. The presses are centred on the block (not
    drawn over its footprint and beyond), each on a fresh block, so that every episode
    moves clay the same way."""
    data = tmp_path / "clay.mcap"
    config = {
        "reshaping": {"block_size": [0.04, 0.04, 0.03], "substeps_per_step": 30, "n_object": 100, "n_hand": 50},
        "reshape_sampler": {"skills": ["palm_press"], "steps": 6, "footprint_margin": False, "skills_per_clay": 1},
    }
    dexwm_py.collect("leap", "reshaping", 24, data, config=config)
    out = tmp_path / "clay.safetensors"
    args = [
        "--data",
        str(data),
        "--task",
        "reshaping",
        "--out",
        str(out),
        "--epochs",
        "6",
        "--batch",
        "8",
        "--hidden",
        "48",
        "--seq",
        "2",
        "--lr",
        "1e-3",
        "--length-scale",
        "100",
        "--val-fraction",
        "0.25",
        "--quiet",
    ]
    assert tr.main(args) == 0
    log = [json.loads(line) for line in out.with_suffix(".log.jsonl").read_text().splitlines()]
    best = min(r["val_loss"] for r in log)
    baseline = log[0]["do_nothing_val_loss"]
    assert best < 0.75 * baseline, (best, baseline)


def test_data_weights_set_each_files_share_of_an_epoch() -> None:
    paths, weights = tr.parse_data(["a.mcap", "b.mcap:0.5", "c.mcap:2", "dir:x/d.mcap"])
    assert [str(p) for p in paths] == ["a.mcap", "b.mcap", "c.mcap", "dir:x/d.mcap"] and weights == [1.0, 0.5, 2.0, 1.0]
    with pytest.raises(ValueError, match="non-negative"):
        tr.parse_data(["a.mcap:-1"])
    import random

    sources = [0] * 10 + [1] * 10 + [2] * 4
    order = tr.epoch_order(sources, [1.0, 0.5, 2.5], random.Random(0))
    counts = [sum(1 for i in order if sources[i] == s) for s in range(3)]
    assert counts == [10, 5, 10]
    assert sorted(i for i in order if sources[i] == 0) == list(range(10)), "weight 1 is one pass over the file"
    # Weight 1 everywhere is exactly the plain shuffle of every window.
    plain = list(range(24))
    random.Random(3).shuffle(plain)
    assert tr.epoch_order(sources, [1.0, 1.0, 1.0], random.Random(3)) == plain


def test_pseudo_real_clay_trains_with_the_chamfer_emd_loss(tmp_path: Path) -> None:
    """Episodes of the pseudo-real domain (virtual depth cameras, perception, no
    correspondence): the trainer switches to CD + EMD and the loss goes down."""
    data = tmp_path / "pseudo_real.mcap"
    config = {
        "reshaping": {"block_size": [0.04, 0.04, 0.03], "substeps_per_step": 30, "n_object": 100, "n_hand": 50},
        "reshape_sampler": {"skills": ["palm_press"], "steps": 4},
        "pseudo_real": {},
    }
    assert dexwm_py.collect("ability", "reshaping", 10, data, config=config) == 10
    ds = dexwm_py.Dataset(data)
    header = ds.episodes[0]
    assert header["domain"] == "real" and header["object_correspondence"] is False
    assert header["params"]["pseudo_real"]["yield_stress_scale"] == 1.3
    out = tmp_path / "pr.safetensors"
    args = [
        "--data",
        str(data),
        "--task",
        "reshaping",
        "--out",
        str(out),
        "--epochs",
        "4",
        "--batch",
        "4",
        "--hidden",
        "32",
        "--seq",
        "1",
        "--lr",
        "1e-3",
        "--length-scale",
        "100",
        "--val-fraction",
        "0.3",
        "--quiet",
    ]
    assert tr.main(args) == 0
    log = [json.loads(line) for line in out.with_suffix(".log.jsonl").read_text().splitlines()]
    assert min(r["train_loss"] for r in log[1:]) < log[0]["train_loss"], log
    # The baseline is doing nothing under the same CD + EMD loss.
    assert all(r["do_nothing_val_loss"] > 0 for r in log)


def test_validation_can_be_capped_to_a_fixed_subset(tmp_path: Path) -> None:
    data = tmp_path / "d.mcap"
    pushing_dataset(data)

    def run(cap: int | None, seed: int = 0) -> tr.TrainResult:
        config = tr.TrainConfig(
            data=[str(data)],
            task="pushing",
            out=tmp_path / f"m{cap}_{seed}.safetensors",
            epochs=1,
            batch=4,
            seq=2,
            hidden=8,
            val_fraction=0.5,
            max_val_windows=cap,
            seed=seed,
            quiet=True,
        )
        return tr.train(config)

    full = run(None)
    assert full.val_windows == 9  # 3 held-out episodes x 3 windows of 2 steps
    capped = run(4)
    assert capped.val_windows == 4 and capped.train_windows == full.train_windows
    # The same seed scores the same windows, other than the whole set's.
    assert run(4).do_nothing_loss == capped.do_nothing_loss
    assert capped.do_nothing_loss != full.do_nothing_loss
    assert run(20).val_windows == 9, "a cap above the set keeps it whole"


def test_state_noise_moves_each_particle_by_one_offset_and_keeps_the_displacements() -> None:
    rng = np.random.default_rng(3)
    obj = rng.normal(size=(4, 50, 3)).astype(np.float32)
    hand = rng.normal(size=(4, 7, 3)).astype(np.float32)
    paired = tr.Window(obj=obj, hand=hand, action=np.diff(hand, axis=0), correspondence=True)
    unpaired = replace(paired, correspondence=False)
    noisy, kept = tr.with_state_noise([paired, unpaired], 0.002, np.random.default_rng(0))
    offset = noisy.obj - paired.obj
    # One offset per particle, the same in every state: the recorded displacements are the targets.
    np.testing.assert_allclose(np.diff(noisy.obj, axis=0), np.diff(paired.obj, axis=0), atol=1e-6)
    np.testing.assert_allclose(offset, np.broadcast_to(offset[:1], offset.shape), atol=1e-6)
    assert 0.0015 < offset[0].std() < 0.0025, offset[0].std()
    np.testing.assert_array_equal(noisy.hand, paired.hand)
    assert kept is unpaired, "clouds without correspondence have no particle to move"
    assert tr.with_state_noise([paired], 0.0, np.random.default_rng(0))[0] is paired


def test_state_noise_is_checked_and_reaches_the_training_run(tmp_path: Path) -> None:
    data = tmp_path / "d.mcap"
    pushing_dataset(data)
    base = tr.config_from_args(
        ["--data", str(data), "--task", "pushing", "--out", str(tmp_path / "m.safetensors")]
        + ["--epochs", "1", "--batch", "4", "--seq", "2", "--hidden", "8", "--quiet", "--state-noise", "0.001"]
    )
    assert base.state_noise == 0.001
    for bad in (-0.001, float("nan")):
        with pytest.raises(ValueError, match="state_noise"):
            tr.train(replace(base, state_noise=bad))
    # Same seed, same windows: only the noise tells the two runs' training losses apart.
    still = tr.train(replace(base, state_noise=0.0, out=tmp_path / "a.safetensors"))
    noisy = tr.train(replace(base, out=tmp_path / "b.safetensors"))
    assert noisy.epochs[0]["train_loss"] != still.epochs[0]["train_loss"]
    assert noisy.do_nothing_loss == still.do_nothing_loss, "validation is scored as recorded"
