"""Q2, the co-training recipe: a fixed amount of real data (the pseudo-real
human domain: the built-in human hand's skills on clay with a material gap,
seen through virtual depth cameras and perception, no correspondence) plus
simulated robot data (all six robot hands, tracked particles) at ratios
0 (real only), 0.5, 1, 2, 4 of the real amount, and simulation only; every
run has the same number of optimiser steps. Metric: CD, EMD and CD + EMD of
predictions against the perceived clouds of held-out real episodes (one
step and `horizon` steps), mean and 95% interval over seeds. Results:
results.csv, summary.csv, cotrain.png, report.md.

    python -m dexwm_py.studies cotrain [--preset small|paper] [--config c.toml] [--out runs/cotrain]
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dexwm_py.studies.common import (
    ROBOT_HANDS,
    StillModel,
    configured,
    pyplot,
    run_all,
    save_config,
    save_figure,
    save_run,
    save_tables,
    study_arguments,
    train_model,
    updated,
    with_intervals,
)

SMALL_CLAY = {"block_size": [0.04, 0.04, 0.03], "substeps_per_step": 30, "n_object": 100, "n_hand": 50}


@dataclass
class CotrainConfig:
    """Parameters of the co-training study (the keys of `--config`)."""

    real_hand: str = "human"
    sim_hands: list[str] = field(default_factory=lambda: list(ROBOT_HANDS))
    real_episodes: int = 24
    real_test_episodes: int = 6
    ratios: list[float] = field(default_factory=lambda: [0.0, 0.5, 1.0, 2.0, 4.0])
    sim_only: bool = True
    seeds: list[int] = field(default_factory=lambda: [0, 1])
    steps: int | None = 8  # model steps per episode
    reshaping: dict[str, Any] = field(default_factory=lambda: dict(SMALL_CLAY))
    horizon: int = 4
    epochs: int = 30
    hidden: int = 32
    batch: int = 8
    seq: int = 1
    lr: float = 1e-3
    length_scale: float = 100.0
    max_windows: int | None = 400
    threads: int = 1

    @staticmethod
    def preset(name: str) -> CotrainConfig:
        if name == "small":
            return CotrainConfig()
        if name == "paper":
            return CotrainConfig(
                real_episodes=200,
                real_test_episodes=40,
                seeds=[0, 1, 2],
                steps=None,
                reshaping={},
                epochs=60,
                hidden=150,
                batch=16,
                lr=1e-4,
                length_scale=1.0,
                max_windows=None,
                threads=2,
            )
        raise ValueError(f"preset: unknown {name!r}; use small or paper")

    def updated(self, table: dict[str, Any]) -> CotrainConfig:
        return updated(self, table)

    def blocks(self) -> int:
        """Simulation data comes in blocks of half the real amount."""
        return int(round(2 * max(self.ratios))) if self.ratios else 0


@dataclass(frozen=True)
class CotrainRun:
    """One model of the study: its data mixture and seed."""

    id: str
    kind: str  # "real_only", "cotrain", "sim_only"; the control study names its models here
    ratio: float  # simulated data as a multiple of the real amount
    real: bool  # whether the real data is in the mixture
    blocks: int  # blocks of simulated data (half the real amount each)
    seed: int


def cotrain_runs(c: CotrainConfig) -> list[CotrainRun]:
    specs = []
    for seed in c.seeds:
        for r in c.ratios:
            if r < 0 or abs(2 * r - round(2 * r)) > 1e-9:
                raise ValueError(f"ratios: {r} is not a non-negative multiple of 0.5")
            kind = "real_only" if r == 0 else "cotrain"
            specs.append(CotrainRun(f"cotrain__r{r:g}__s{seed}", kind, r, True, int(round(2 * r)), seed))
        if c.sim_only:
            specs.append(CotrainRun(f"sim_only__s{seed}", "sim_only", max(c.ratios), False, c.blocks(), seed))
    return specs


def cotrain_data(out: Path, c: CotrainConfig) -> dict[str, str]:
    import dexwm_py

    data = out / "data"
    data.mkdir(parents=True, exist_ok=True)
    sim = {"reshaping": c.reshaping}
    real = {"reshaping": c.reshaping, "pseudo_real": {}}
    block = max(1, c.real_episodes // 2)
    jobs = [
        ("real_train", c.real_hand, c.real_episodes, 11, real),
        ("real_test", c.real_hand, c.real_test_episodes, 12, real),
    ]
    jobs += [(f"sim_{b}", c.sim_hands[b % len(c.sim_hands)], block, 20 + b, sim) for b in range(c.blocks())]
    files = {}
    for name, hand, episodes, seed, config in jobs:
        path = data / f"{name}.mcap"
        dexwm_py.collect(
            hand, "reshaping", episodes, path, seed=seed, steps=c.steps, config=config, resume=path.exists()
        )
        files[name] = str(path)
    return files


# Clay within this distance (m) of the hand's particles over a window is what the window can
# move; the rest of a perceived cloud changes only by the perception's noise.
REACH = 0.02
# Fewest points near the hand, in each cloud, for a window to be scored there.
MIN_NEAR = 8


def near_hand(cloud: np.ndarray, hand_path: np.ndarray, reach: float = REACH) -> np.ndarray:
    """The points of `cloud` within `reach` of any point of `hand_path`."""
    d2 = ((cloud[:, None, :] - hand_path[None, :, :]) ** 2).sum(-1).min(axis=1)
    near: np.ndarray = cloud[d2 < reach * reach]
    return near


def cloud_errors(model_path: Path | None, test: Path, horizon: int) -> dict[str, float]:
    """CD, EMD and their sum of one-step and `horizon`-step predictions against the
    perceived clouds (`model_path` None: predicting no motion), and the CD of the
    clay near the hand (`cd_near_*`: the points of both clouds within REACH of the
    hand's particles over the window), where the motion is and the noise is not all."""
    import dexwm_py

    model: Any = StillModel() if model_path is None else dexwm_py.WorldModel(model_path)
    ds = dexwm_py.Dataset(test)
    keys = ("cd_1", "emd_1", "cd_near_1", f"cd_{horizon}", f"emd_{horizon}", f"cd_near_{horizon}")
    acc: dict[str, list[float]] = {k: [] for k in keys}

    def near(pred: np.ndarray, seen: np.ndarray, path: np.ndarray, key: str) -> None:
        a, b = near_hand(pred, path), near_hand(seen, path)
        if len(a) >= MIN_NEAR and len(b) >= MIN_NEAR:
            acc[key].append(dexwm_py.chamfer(a, b))

    for i in range(len(ds)):
        e = ds.episode(i)
        obj, hand = e["object"], e["hand"]
        act = np.diff(hand, axis=0)
        for t in range(len(obj) - 1):
            pred = model.step(obj[t], hand[t], act[t])
            acc["cd_1"].append(dexwm_py.chamfer(pred, obj[t + 1]))
            acc["emd_1"].append(dexwm_py.emd(pred, obj[t + 1])[0])
            near(pred, obj[t + 1], hand[t : t + 2].reshape(-1, 3), "cd_near_1")
        for t in range(0, len(obj) - horizon, horizon):
            pred = model.rollout(obj[t], hand[t], act[t : t + horizon])[-1]
            acc[f"cd_{horizon}"].append(dexwm_py.chamfer(pred, obj[t + horizon]))
            acc[f"emd_{horizon}"].append(dexwm_py.emd(pred, obj[t + horizon])[0])
            near(pred, obj[t + horizon], hand[t : t + horizon + 1].reshape(-1, 3), f"cd_near_{horizon}")
    out = {k: float(np.mean(v)) if v else math.nan for k, v in acc.items()}
    out["cd_emd_1"] = out["cd_1"] + out["emd_1"]
    out[f"cd_emd_{horizon}"] = out[f"cd_{horizon}"] + out[f"emd_{horizon}"]
    return out


def cotrain_job(spec: CotrainRun, c: dict[str, Any], files: dict[str, str], out: str) -> dict[str, Any]:
    """One run: train on the spec's real and simulated data, score on the held-out real episodes (a worker's job)."""
    cfg, root = CotrainConfig(**c), Path(out)
    started = time.time()
    data = ([files["real_train"]] if spec.real else []) + [files[f"sim_{b}"] for b in range(spec.blocks)]
    model = root / "models" / f"{spec.id}.safetensors"
    train_model(data, "reshaping", model, cfg, spec.seed)
    errors = cloud_errors(model, Path(files["real_test"]), cfg.horizon)
    return save_run(
        root,
        {
            "id": spec.id,
            "kind": spec.kind,
            "ratio": spec.ratio,
            "seed": spec.seed,
            **errors,
            "seconds": round(time.time() - started, 1),
        },
    )


def cotrain_summary(results: list[dict[str, Any]], horizon: int) -> list[dict[str, Any]]:
    keys = list(dict.fromkeys((r["kind"], float(r["ratio"])) for r in results))
    metrics = ["cd_1", "emd_1", "cd_emd_1", f"cd_{horizon}", f"emd_{horizon}", f"cd_emd_{horizon}"]
    metrics += ["cd_near_1", f"cd_near_{horizon}"]
    return [
        with_intervals(
            {"kind": kind, "ratio": ratio},
            [r for r in results if (r["kind"], float(r["ratio"])) == (kind, ratio)],
            metrics,
        )
        for kind, ratio in keys
    ]


def cotrain_label(r: dict[str, Any]) -> str:
    fixed = {"real_only": "real only", "sim_only": "sim only", "do_nothing": "(predict no motion)"}
    return fixed.get(r["kind"], f"real + {r['ratio']:g}x sim")


def cotrain_plot(path: Path, summary: list[dict[str, Any]], horizon: int) -> None:
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    labels = [cotrain_label(r) for r in summary]
    for ax, (metric, name) in zip(axes, [("cd", "CD"), ("emd", "EMD"), ("cd_emd", "CD + EMD")]):
        for h, offset, colour in ((1, -0.18, "tab:blue"), (horizon, 0.18, "tab:orange")):
            ax.bar(
                np.arange(len(summary)) + offset,
                [r[f"{metric}_{h}_mean"] for r in summary],
                width=0.36,
                yerr=[r[f"{metric}_{h}_ci95"] for r in summary],
                capsize=3,
                color=colour,
                label=f"{h}-step",
            )
        ax.set_xticks(np.arange(len(summary)), labels, rotation=30, ha="right", fontsize=8)
        ax.set_ylabel(f"{name} on held-out real episodes (m)")
        ax.legend(fontsize=8)
    save_figure(fig, path)


def cotrain_report(
    path: Path, c: CotrainConfig, summary: list[dict[str, Any]], argv: list[str], results: list[dict[str, Any]]
) -> None:
    h = c.horizon
    minutes = sum(float(r["seconds"]) for r in results) / 60
    lines = [
        "# Co-training recipe (Q2)",
        "",
        f"`python -m dexwm_py.studies {' '.join(argv)}`: {len(results)} runs, {minutes:.0f} worker-minutes.",
        "",
        f"Real data: {c.real_episodes} pseudo-real episodes of the {c.real_hand} hand ({c.real_test_episodes} held "
        f"out); simulation: blocks of {max(1, c.real_episodes // 2)} episodes from {', '.join(c.sim_hands)}; "
        f"DPI-Net width {c.hidden}, {c.epochs} epochs of at most {c.max_windows} windows; seeds {c.seeds}.",
        "",
        "![cotrain](cotrain.png)",
        "",
        f"| training data | runs | CD + EMD, one step | CD + EMD, {h} steps | CD, one step | EMD, one step "
        f"| CD near the hand, one step | CD near the hand, {h} steps |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in summary:
        lines.append(
            f"| {cotrain_label(r)} | {r['n']} | {r['cd_emd_1_mean']:.4f} ± {r['cd_emd_1_ci95']:.4f} | "
            f"{r[f'cd_emd_{h}_mean']:.4f} ± {r[f'cd_emd_{h}_ci95']:.4f} | {r['cd_1_mean']:.4f} | {r['emd_1_mean']:.4f} "
            f"| {r['cd_near_1_mean']:.4f} ± {r['cd_near_1_ci95']:.4f} "
            f"| {r[f'cd_near_{h}_mean']:.4f} ± {r[f'cd_near_{h}_ci95']:.4f} |"
        )
    lines += [
        "",
        f"CD near the hand: both clouds cut to their points within {REACH} m of the hand's particles over the "
        "window, where the clay moves; far from the hand a perceived cloud changes only by the perception's noise.",
    ]
    path.write_text("\n".join(lines) + "\n")


def run(argv: list[str]) -> int:
    a = study_arguments("cotrain", __doc__ or "", "CotrainConfig", argv)
    c = configured(CotrainConfig.preset, a)
    specs = cotrain_runs(c)
    save_config(a.out, c)
    files = cotrain_data(a.out, c)
    results = run_all(specs, cotrain_job, (asdict(c), files, str(a.out)), a.out, a.workers, a.ray, c.threads, a.quiet)
    still = {
        "id": "do_nothing",
        "kind": "do_nothing",
        "ratio": 0.0,
        "seed": 0,
        **cloud_errors(None, Path(files["real_test"]), c.horizon),
        "seconds": 0.0,
    }
    results.append(still)
    summary = cotrain_summary(results, c.horizon)
    cotrain_plot(a.out / "cotrain.png", summary, c.horizon)
    cotrain_report(a.out / "report.md", c, summary, ["cotrain", *argv], results)
    return save_tables(a, results, summary, "cotrain.png")
