"""The embodiment-scaling study in CI size: every output file with its columns,
resuming without repeating runs, and the same sweep on a local Ray instance."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from dexwm_py import studies

TINY = """
targets = ["ability"]
sizes = [1, 5]
max_subsets = 1
episodes = 4
test_episodes = 2
steps = 8
epochs = 1
max_windows = 20
horizon = 4
hidden = 16
"""


def rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def test_the_run_plan_enumerates_subsets_and_controls() -> None:
    c = studies.ScalingConfig(targets=["leap"], sizes=[1, 2, 5], max_subsets=None, seeds=[0, 1])
    with pytest.raises(ValueError, match="archs"):
        studies.plan_runs(studies.ScalingConfig(archs=["gnn"]))
    runs = studies.plan_runs(c)
    per_seed = 5 + 10 + 1 + 3  # C(5,1) + C(5,2) + C(5,5) + all, target only, equal data
    assert len(runs) == 2 * per_seed
    assert all("leap" not in r.hands for r in runs if r.kind == "subset")
    assert len({r.id for r in runs}) == len(runs)
    capped = studies.plan_runs(studies.ScalingConfig(targets=["leap"], sizes=[2], max_subsets=3, controls=False))
    assert len(capped) == 3
    with pytest.raises(ValueError, match="unknown keys"):
        studies.ScalingConfig().updated({"epoch": 3})
    with pytest.raises(ValueError, match="not among the hands"):
        studies.plan_runs(studies.ScalingConfig(targets=["human"]))


def test_the_scaling_study_writes_its_table_figure_and_report_and_resumes(tmp_path: Path) -> None:
    config = tmp_path / "tiny.toml"
    config.write_text(TINY)
    out = tmp_path / "scaling"
    assert studies.main(["scaling", "--config", str(config), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    results = rows(out / "results.csv")
    assert len(results) == 5
    assert set(results[0]) >= {"id", "arch", "target", "kind", "x", "hands", "seed", "mse_1", "mse_4", "seconds"}
    assert {r["kind"] for r in results} == {"subset", "all", "target_only", "equal_data"}
    assert all(float(r["mse_1"]) > 0 for r in results)
    summary = rows(out / "summary.csv")
    assert set(summary[0]) == {
        "arch",
        "target",
        "kind",
        "x",
        "n",
        "mse_1_mean",
        "mse_1_ci95",
        "mse_4_mean",
        "mse_4_ci95",
    }
    assert (out / "scaling.png").stat().st_size > 5000
    assert "| ability | dpi | other hands | 5 |" in (out / "report.md").read_text()
    # The do-nothing floor, against the squared one-step displacement of the test clouds.
    (still,) = [r for r in summary if r["kind"] == "do_nothing"]
    assert (still["target"], still["n"]) == ("ability", "1")
    import dexwm_py

    test = dexwm_py.Dataset(out / "data" / "ability_test.mcap")
    steps = [np.diff(test.episode(i)["object"], axis=0) ** 2 for i in range(len(test))]
    expected = np.mean([s.mean() for e in steps for s in e])
    assert float(still["mse_1_mean"]) == pytest.approx(expected, rel=1e-6)
    assert "| ability | — | (predict no motion) |" in (out / "report.md").read_text()
    # A second call finds every run done and repeats none.
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "runs").iterdir()}
    assert studies.main(["scaling", "--config", str(config), "--out", str(out), "--quiet"]) == 0
    assert {p.name: p.stat().st_mtime_ns for p in (out / "runs").iterdir()} == stamps


def test_the_sweep_runs_on_a_local_ray_instance(tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    config = tmp_path / "tiny.toml"
    # Both architectures: the Point Transformer trains and is evaluated in PyTorch.
    config.write_text(TINY.replace("sizes = [1, 5]", "sizes = [1]") + 'archs = ["dpi", "pt"]\n')
    out = tmp_path / "ray"
    try:
        assert studies.main(["scaling", "--config", str(config), "--out", str(out), "--ray", "local", "--quiet"]) == 0
    finally:
        ray.shutdown()
    results = rows(out / "results.csv")
    assert len(results) == 8 and {r["arch"] for r in results} == {"dpi", "pt"}
    assert json.loads((out / "config.json").read_text())["sizes"] == [1]


def test_the_cotraining_study_writes_its_table_figure_and_report(tmp_path: Path) -> None:
    config = tmp_path / "tiny.toml"
    config.write_text(
        "real_episodes = 4\nreal_test_episodes = 2\nratios = [0.0, 1.0]\nseeds = [0, 1]\nsteps = 3\n"
        "epochs = 1\nmax_windows = 10\nhorizon = 2\nhidden = 16\n"
    )
    out = tmp_path / "cotrain"
    assert studies.main(["cotrain", "--config", str(config), "--out", str(out), "--quiet"]) == 0
    results = rows(out / "results.csv")
    assert [r["kind"] for r in results] == ["real_only", "cotrain", "sim_only"] * 2 + ["do_nothing"]
    assert all(float(r["cd_emd_1"]) > 0 and float(r["cd_emd_2"]) > 0 for r in results)
    # Near the hand the perceived clouds are scored too (the hand touches the clay in every episode).
    assert all(float(r["cd_near_1"]) > 0 and float(r["cd_near_2"]) > 0 for r in results)
    summary = rows(out / "summary.csv")
    assert {r["kind"] for r in summary} == {"real_only", "cotrain", "sim_only", "do_nothing"}
    assert all(int(r["n"]) == 2 for r in summary if r["kind"] != "do_nothing")
    assert (out / "cotrain.png").stat().st_size > 5000
    assert "| real + 1x sim | 2 |" in (out / "report.md").read_text()
    with pytest.raises(ValueError, match="multiple of 0.5"):
        studies.cotrain_runs(studies.CotrainConfig(ratios=[0.3]))


def test_the_control_study_plans_with_both_models_and_the_simulator_and_writes_its_table(tmp_path: Path) -> None:
    config = tmp_path / "tiny.toml"
    config.write_text(
        'hands = ["ability"]\nletters = ["R"]\ntrials = 1\nreal_episodes = 2\nsteps = 2\nepochs = 1\nmax_windows = 4\nhidden = 16\n'
        "max_skills = 1\nsamples = 4\niterations = 1\n"
        "[reshaping]\nblock_size = [0.04, 0.04, 0.03]\nsubsteps_per_step = 30\nn_object = 100\nn_hand = 50\n"
    )
    out = tmp_path / "control"
    assert studies.main(["control", "--config", str(config), "--out", str(out), "--quiet"]) == 0
    results = rows(out / "results.csv")
    # The small preset's known-dynamics reference plans on the Ability Hand, one trial per letter.
    models = ("human_only", "cotrained", "simulator")
    assert [r["model"] for r in results] == list(models)
    assert all(r["hand"] == "ability" and r["letter"] == "R" and int(r["skills"]) <= 1 for r in results)
    assert all(float(r["cd"]) > 0 and float(r["emd"]) > 0 and r["success"] in ("True", "False") for r in results)
    # The simulator predicts exactly what it carries out: a skill it chose never leaves the clay farther from
    # the letter. Toward R one of its four candidates improves on the block (toward X none does, and the
    # check would hold with nothing carried out).
    known = results[-1]
    assert int(known["skills"]) == 1
    assert float(known["cd_emd"]) <= float(known["start_cd"]) + float(known["start_emd"]) + 1e-6
    summary = rows(out / "summary.csv")
    assert {(r["model"], r["letter"]) for r in summary} == {(m, x) for m in models for x in ("R", "all")}
    assert all(0.0 <= float(r["success_rate"]) <= 1.0 for r in summary)
    assert (out / "control.png").stat().st_size > 5000
    report = (out / "report.md").read_text()
    assert "| human only | ability | R | 1 |" in report and "| cotrained | ability | all | 1 |" in report
    assert "| simulator (known dynamics) | ability | R | 1 |" in report and "known dynamics) on ability" in report
    with pytest.raises(ValueError, match="multiple of 0.5"):
        studies.control_model_specs(studies.ControlConfig(sim_ratio=0.3))


def test_near_hand_keeps_the_points_within_reach_of_the_hand() -> None:
    from dexwm_py.studies.cotrain import near_hand
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(3)
    cloud = rng.uniform(-0.05, 0.05, (300, 3)).astype(np.float32)
    path = rng.uniform(-0.05, 0.05, (40, 3)).astype(np.float32)
    d, _ = cKDTree(path).query(cloud)
    np.testing.assert_array_equal(near_hand(cloud, path, 0.02), cloud[d < 0.02])
    assert len(near_hand(cloud, path + 1.0, 0.02)) == 0
