"""Q1, embodiment scaling:

    python -m dexwm_py.studies scaling [--preset small|paper] [--config c.toml] [--out runs/scaling]
                                       [--workers 2] [--ray local|ADDRESS]

python -m dexwm_py.studies scaling [--preset small|paper] [--config c.toml] [--out runs/scaling]
                                       [--workers 2] [--ray local|ADDRESS]
    python -m dexwm_py.studies cotrain [same options]                       (see `cotrain --help`)
    python -m dexwm_py.studies control [same options]                       (see `control --help`)

For each target hand, hold it out and train world models on subsets of the
other hands (every subset of each size, or at most `max_subsets` of them),
plus every hand including the target ("x = 6*"), the target alone, and the
"equal data" control (the target alone with as many episodes as the largest
subset has in all). The metric is the prediction error on the target's
held-out episodes: one-step and `horizon`-step MSE per coordinate (m²), as
`dexwm eval` computes them. Results: `results.csv` (one row per run),
`summary.csv` (mean and 95% confidence interval over subsets), `scaling.png`
and `report.md`. Runs already in `runs/` are not repeated, so an interrupted
sweep resumes; a failed run is retried once. Runs fan out over `--workers`
local processes or over Ray (`--ray local` starts a local instance).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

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

Predict = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


@dataclass
class ScalingConfig:
    """Parameters of the embodiment-scaling study (the keys of `--config`)."""

    task: Literal["pushing", "reshaping"] = "pushing"
    hands: list[str] = field(default_factory=lambda: list(ROBOT_HANDS))
    targets: list[str] = field(default_factory=lambda: ["ability", "leap"])
    sizes: list[int] = field(default_factory=lambda: [1, 2, 3, 4, 5])
    max_subsets: int | None = 2  # per size; None: all C(n, x)
    episodes: int = 30  # training episodes per hand
    test_episodes: int = 10
    steps: int | None = None  # model steps per episode (None: the collector's default)
    controls: bool = True  # x = 6*, target only, equal data
    seeds: list[int] = field(default_factory=lambda: [0])
    archs: list[Literal["dpi", "pt"]] = field(default_factory=lambda: ["dpi"])  # "dpi", "pt" (Point Transformer)
    horizon: int = 10
    # Training (python -m dexwm_py.train).
    epochs: int = 24
    hidden: int = 32
    batch: int = 8
    seq: int = 2
    lr: float = 1e-3
    length_scale: float = 100.0
    max_windows: int | None = 500  # per epoch: the same number of optimiser steps for every run
    threads: int = 1  # torch threads per run

    @staticmethod
    def preset(name: str) -> ScalingConfig:
        if name == "small":
            return ScalingConfig()
        if name == "paper":
            return ScalingConfig(
                targets=list(ROBOT_HANDS),
                max_subsets=None,
                episodes=100,
                test_episodes=20,
                seeds=[0, 1, 2],
                archs=["dpi", "pt"],
                epochs=60,
                hidden=150,
                batch=16,
                seq=5,
                lr=1e-4,
                length_scale=1.0,
                max_windows=None,
                threads=2,
            )
        raise ValueError(f"preset: unknown {name!r}; use small or paper")

    def updated(self, table: dict[str, Any]) -> ScalingConfig:
        return updated(self, table)


@dataclass
class Run:
    """One training run of the sweep."""

    target: str
    kind: str  # "subset", "all", "target_only", "equal_data"
    hands: list[str]  # training hands (data files)
    seed: int
    arch: Literal["dpi", "pt"] = "dpi"

    @property
    def x(self) -> int:
        return 6 if self.kind == "all" else (len(self.hands) if self.kind == "subset" else 0)

    @property
    def id(self) -> str:
        return f"{self.arch}__{self.target}__{self.kind}__{'+'.join(self.hands)}__s{self.seed}"


def plan_runs(c: ScalingConfig) -> list[Run]:
    unknown = sorted(set(c.archs) - {"dpi", "pt"})
    if unknown:
        raise ValueError(f"archs: unknown {unknown}; use dpi and/or pt")
    return [Run(r.target, r.kind, r.hands, r.seed, arch) for arch in c.archs for r in hand_runs(c)]


def hand_runs(c: ScalingConfig) -> list[Run]:
    runs: list[Run] = []
    for target in c.targets:
        if target not in c.hands:
            raise ValueError(f"targets: {target!r} is not among the hands {c.hands}")
        others = [h for h in c.hands if h != target]
        for seed in c.seeds:
            for x in c.sizes:
                if not 1 <= x <= len(others):
                    raise ValueError(f"sizes: {x} is not within 1..{len(others)}")
                subsets = list(itertools.combinations(others, x))
                if c.max_subsets is not None and len(subsets) > c.max_subsets:
                    # An even spread over the enumeration, the same for every seed.
                    pick = np.linspace(0, len(subsets) - 1, c.max_subsets).round().astype(int)
                    subsets = [subsets[i] for i in sorted(set(pick.tolist()))]
                runs += [Run(target, "subset", list(s), seed) for s in subsets]
            if c.controls:
                runs.append(Run(target, "all", list(c.hands), seed))
                runs.append(Run(target, "target_only", [target], seed))
                runs.append(Run(target, "equal_data", [target], seed))
    return runs


def data_files(out: Path, c: ScalingConfig) -> dict[str, Path]:
    """Collects (or reuses) each hand's training and test episodes and the targets' equal-data sets."""
    import dexwm_py

    data = out / "data"
    data.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    largest = max(c.sizes) if c.sizes else 1
    jobs = [(h, "train", c.episodes, 1) for h in c.hands] + [(h, "test", c.test_episodes, 2) for h in c.targets]
    if c.controls:
        jobs += [(h, "equal", c.episodes * largest, 3) for h in c.targets]
    for hand, split, episodes, seed in jobs:
        path = data / f"{hand}_{split}.mcap"
        # resume=True completes a file an interrupted run left short, and keeps a complete one.
        dexwm_py.collect(hand, c.task, episodes, path, seed=seed, steps=c.steps, resume=path.exists())
        files[f"{hand}_{split}"] = path
    return files


def prediction_error(model_path: Path | None, test: Path, horizon: int, arch: str = "dpi") -> dict[str, float]:
    """One-step and `horizon`-step MSE per coordinate on every episode of `test`, as
    `dexwm eval`: DPI-Net through the Rust inference, the Point Transformer in PyTorch
    (`model_path` None: predicting no motion)."""
    import dexwm_py

    step: Predict
    rollout: Predict
    if model_path is None:
        still = StillModel()
        step, rollout = still.step, still.rollout
    elif arch == "pt":
        import torch

        from dexwm_py import model as dm

        net: Any = dm.load(model_path).eval()

        def pt_step(o: np.ndarray, h: np.ndarray, a: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                out: np.ndarray = net(torch.from_numpy(o), torch.from_numpy(h), torch.from_numpy(a)).numpy()
            return out

        def pt_rollout(o: np.ndarray, h: np.ndarray, a: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                a = np.ascontiguousarray(a)
                out: np.ndarray = net.rollout(torch.from_numpy(o), torch.from_numpy(h), torch.from_numpy(a)).numpy()
            return out

        step, rollout = pt_step, pt_rollout
    else:
        model = dexwm_py.WorldModel(model_path)
        step = lambda o, h, a: model.step(o, h, a)  # noqa: E731
        rollout = lambda o, h, a: model.rollout(o, h, a)  # noqa: E731
    ds = dexwm_py.Dataset(test)
    one, roll = [], []
    for i in range(len(ds)):
        e = ds.episode(i)
        obj, hand = e["object"], e["hand"]
        act = np.diff(hand, axis=0)
        for t in range(len(obj) - 1):
            one.append(float(((step(obj[t], hand[t], act[t]) - obj[t + 1]) ** 2).mean()))
        for t in range(0, len(obj) - horizon, horizon):
            out = rollout(obj[t], hand[t], act[t : t + horizon])
            roll.append(float(((out[-1] - obj[t + horizon]) ** 2).mean()))
    return {"mse_1": float(np.mean(one)), f"mse_{horizon}": float(np.mean(roll)) if roll else math.nan}


def train_and_evaluate(r: Run, c: dict[str, Any], files: dict[str, str], out: str) -> dict[str, Any]:
    """One run: train on the run's hands, evaluate on the target's test episodes (a worker's job)."""
    cfg, root = ScalingConfig(**c), Path(out)
    started = time.time()
    split = "equal" if r.kind == "equal_data" else "train"
    model = root / "models" / f"{r.id}.safetensors"
    train_model([files[f"{h}_{split}"] for h in r.hands], cfg.task, model, cfg, r.seed, r.arch)
    errors = prediction_error(model, Path(files[f"{r.target}_test"]), cfg.horizon, r.arch)
    return save_run(
        root,
        {
            "id": r.id,
            "arch": r.arch,
            "target": r.target,
            "kind": r.kind,
            "x": r.x,
            "hands": "+".join(r.hands),
            "seed": r.seed,
            **errors,
            "seconds": round(time.time() - started, 1),
        },
    )


def summarise(results: list[dict[str, Any]], horizon: int) -> list[dict[str, Any]]:
    keys = sorted(
        {(r.get("arch", "dpi"), r["target"], r["kind"], r["x"]) for r in results},
        key=lambda k: (k[1], k[0], k[3] == 0, k[3], k[2]),
    )
    return [
        with_intervals(
            {"arch": arch, "target": target, "kind": kind, "x": x},
            [r for r in results if (r.get("arch", "dpi"), r["target"], r["kind"], r["x"]) == (arch, target, kind, x)],
            ["mse_1", f"mse_{horizon}"],
        )
        for arch, target, kind, x in keys
    ]


def no_motion_rows(c: ScalingConfig, files: dict[str, Path]) -> list[dict[str, Any]]:
    """Per target, the error of predicting that nothing moves: the floor a model must beat
    (clay on a glued table moves little, so a model that learned nothing scores well)."""
    rows = []
    for target in c.targets:
        e = prediction_error(None, files[f"{target}_test"], c.horizon)
        row: dict[str, Any] = {"arch": "still", "target": target, "kind": "do_nothing", "x": 0, "n": 1}
        for m in ("mse_1", f"mse_{c.horizon}"):
            row[f"{m}_mean"], row[f"{m}_ci95"] = e[m], 0.0
        rows.append(row)
    return rows


def plot(path: Path, summary: list[dict[str, Any]], horizon: int) -> None:
    plt = pyplot()
    targets = sorted({r["target"] for r in summary})
    metrics = [("mse_1", "one-step"), (f"mse_{horizon}", f"{horizon}-step")]
    fig, axes = plt.subplots(
        len(metrics), len(targets), figsize=(4.2 * len(targets), 3.4 * len(metrics)), squeeze=False
    )
    for row, (metric, label) in enumerate(metrics):
        for ax, target in zip(axes[row], targets):
            for arch, colour in (("dpi", "tab:blue"), ("pt", "tab:orange")):
                rows = [r for r in summary if r["target"] == target and r["arch"] == arch]
                if not rows:
                    continue
                name = {"dpi": "DPI-Net", "pt": "Point Transformer"}[arch]
                sub = [r for r in rows if r["kind"] in ("subset", "all")]
                ax.errorbar(
                    [r["x"] for r in sub],
                    [r[f"{metric}_mean"] for r in sub],
                    yerr=[r[f"{metric}_ci95"] for r in sub],
                    marker="o",
                    capsize=3,
                    color=colour,
                    label=f"{name}: x source hands (6: all incl. target)",
                )
                for kind, style in (("target_only", "--"), ("equal_data", ":")):
                    for r in rows:
                        if r["kind"] == kind:
                            ax.axhline(
                                r[f"{metric}_mean"],
                                linestyle=style,
                                color=colour,
                                label=f"{name}: {kind.replace('_', ' ')}",
                            )
            for r in summary:
                if r["target"] == target and r["kind"] == "do_nothing":
                    ax.axhline(r[f"{metric}_mean"], linestyle="-.", color="grey", label="predict no motion")
            ax.set_yscale("log")
            ax.set_xticks(sorted({r["x"] for r in summary if r["kind"] in ("subset", "all")}))
            ax.set_xlabel("training embodiments x")
            ax.set_ylabel(f"{label} MSE on {target} (m²)")
            ax.set_title(f"unseen: {target}")
            ax.legend(fontsize=7)
    save_figure(fig, path)


def report(
    path: Path, c: ScalingConfig, summary: list[dict[str, Any]], argv: list[str], results: list[dict[str, Any]]
) -> None:
    h = c.horizon
    minutes = sum(float(r["seconds"]) for r in results) / 60
    lines = [
        "# Embodiment scaling (Q1)",
        "",
        f"`python -m dexwm_py.studies {' '.join(argv)}`: {len(results)} runs, {minutes:.0f} worker-minutes of training "
        f"and evaluation (one torch thread each).",
        "",
        f"Task {c.task}; hands {', '.join(c.hands)}; {c.episodes} training episodes per hand, "
        f"{c.test_episodes} test episodes of the target; models {', '.join(c.archs)}, width {c.hidden}, {c.epochs} epochs; "
        f"subsets per size: {'all' if c.max_subsets is None else f'at most {c.max_subsets}'}; seeds {c.seeds}.",
        "",
        "![scaling](scaling.png)",
        "",
        f"| target | model | training data | x | runs | one-step MSE | {h}-step MSE (mean ± 95% CI) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in summary:
        what = {
            "subset": "other hands",
            "all": "all hands incl. target",
            "target_only": "target only",
            "equal_data": "target only, equal data",
            "do_nothing": "(predict no motion)",
        }[r["kind"]]
        model = "—" if r["arch"] == "still" else r["arch"]
        lines.append(
            f"| {r['target']} | {model} | {what} | {r['x'] or ''} | {r['n']} | {r['mse_1_mean']:.3e} | "
            f"{r[f'mse_{h}_mean']:.3e} ± {r[f'mse_{h}_ci95']:.1e} |"
        )
    path.write_text("\n".join(lines) + "\n")


def run(argv: list[str]) -> int:
    a = study_arguments("scaling", __doc__ or "", "ScalingConfig", argv)
    c = configured(ScalingConfig.preset, a)
    if c.task not in ("pushing", "reshaping"):
        raise SystemExit(f"config: task must be pushing or reshaping, got {c.task!r}")
    runs = plan_runs(c)
    save_config(a.out, c)
    files = data_files(a.out, c)
    job_args = (asdict(c), {k: str(v) for k, v in files.items()}, str(a.out))
    results = run_all(runs, train_and_evaluate, job_args, a.out, a.workers, a.ray, c.threads, a.quiet)
    summary = summarise(results, c.horizon) + no_motion_rows(c, files)
    plot(a.out / "scaling.png", summary, c.horizon)
    report(a.out / "report.md", c, summary, ["scaling", *argv], results)
    return save_tables(a, results, summary, "scaling.png")
