"""The paper's studies as commands: Q1, embodiment scaling, Q2, the
co-training recipe, and Q3, model-based control:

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

import argparse
import contextlib
import csv
import itertools
import json
import math
import sys
import time
import tomllib
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, fields
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Callable

import numpy as np

ROBOT_HANDS = ["ability", "allegro", "xhand", "leap", "shadow", "shadow-noforearm"]


def updated(config: Any, table: dict[str, Any]) -> Any:
    """A copy of the dataclass `config` with the entries of `table` (a `--config` file); unknown keys are refused."""
    known = {f.name for f in fields(config)}
    unknown = sorted(set(table) - known)
    if unknown:
        raise ValueError(f"config: unknown keys {unknown}; known: {sorted(known)}")
    return type(config)(**{**asdict(config), **table})


@dataclass
class ScalingConfig:
    """Parameters of the embodiment-scaling study (the keys of `--config`)."""

    task: str = "pushing"
    hands: list[str] = field(default_factory=lambda: list(ROBOT_HANDS))
    targets: list[str] = field(default_factory=lambda: ["ability", "leap"])
    sizes: list[int] = field(default_factory=lambda: [1, 2, 3, 4, 5])
    max_subsets: int | None = 2  # per size; None: all C(n, x)
    episodes: int = 30  # training episodes per hand
    test_episodes: int = 10
    steps: int | None = None  # model steps per episode (None: the collector's default)
    controls: bool = True  # x = 6*, target only, equal data
    seeds: list[int] = field(default_factory=lambda: [0])
    archs: list[str] = field(default_factory=lambda: ["dpi"])  # "dpi", "pt" (Point Transformer)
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
    def preset(name: str) -> "ScalingConfig":
        if name == "small":
            return ScalingConfig()
        if name == "paper":
            return ScalingConfig(
                targets=list(ROBOT_HANDS), max_subsets=None, episodes=100, test_episodes=20, seeds=[0, 1, 2], archs=["dpi", "pt"],
                epochs=60, hidden=150, batch=16, seq=5, lr=1e-4, length_scale=1.0, max_windows=None, threads=2,
            )
        raise ValueError(f"preset: unknown {name!r}; use small or paper")

    def updated(self, table: dict[str, Any]) -> "ScalingConfig":
        return updated(self, table)


@dataclass
class Run:
    """One training run of the sweep."""

    target: str
    kind: str  # "subset", "all", "target_only", "equal_data"
    hands: list[str]  # training hands (data files)
    seed: int
    arch: str = "dpi"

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


class StillModel:
    """Predicts no motion: the reference every model must beat."""

    def step(self, obj: np.ndarray, hand: np.ndarray, action: np.ndarray) -> np.ndarray:
        return obj

    def rollout(self, obj: np.ndarray, hand: np.ndarray, actions: np.ndarray) -> np.ndarray:
        return np.repeat(obj[None], len(actions), axis=0)


def prediction_error(model_path: Path | None, test: Path, horizon: int, arch: str = "dpi") -> dict[str, float]:
    """One-step and `horizon`-step MSE per coordinate on every episode of `test`, as
    `dexwm eval`: DPI-Net through the Rust inference, the Point Transformer in PyTorch
    (`model_path` None: predicting no motion)."""
    import dexwm_py

    if model_path is None:
        still = StillModel()
        step, rollout = still.step, still.rollout
    elif arch == "pt":
        import torch

        from dexwm_py import model as dm

        net = dm.load(model_path).eval()

        def step(o: np.ndarray, h: np.ndarray, a: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                return net(torch.from_numpy(o), torch.from_numpy(h), torch.from_numpy(a)).numpy()

        def rollout(o: np.ndarray, h: np.ndarray, a: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                return net.rollout(torch.from_numpy(o), torch.from_numpy(h), torch.from_numpy(np.ascontiguousarray(a))).numpy()
    else:
        model = dexwm_py.WorldModel(model_path)
        step, rollout = model.step, model.rollout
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


def train_and_evaluate(run: dict[str, Any], c: dict[str, Any], files: dict[str, str], out: str) -> dict[str, Any]:
    """One run: train on the run's hands, evaluate on the target's test episodes (a worker's job)."""
    from dexwm_py import train

    r, cfg, root = Run(**{k: v for k, v in run.items() if k != "id"}), ScalingConfig(**c), Path(out)
    started = time.time()
    split = "equal" if r.kind == "equal_data" else "train"
    data = [files[f"{h}_{split}"] for h in r.hands]
    model = root / "models" / f"{r.id}.safetensors"
    model.parent.mkdir(parents=True, exist_ok=True)
    args = ["--data", *data, "--task", cfg.task, "--out", str(model), "--epochs", str(cfg.epochs),
            "--batch", str(cfg.batch), "--hidden", str(cfg.hidden), "--seq", str(cfg.seq), "--lr", str(cfg.lr),
            "--length-scale", str(cfg.length_scale), "--seed", str(r.seed), "--threads", str(cfg.threads), "--quiet",
            "--arch", r.arch]
    if cfg.max_windows is not None:
        args += ["--max-windows", str(cfg.max_windows)]
    # The trainer's own summary goes to the run's log, not between the progress bars.
    with (model.with_suffix(".train.txt")).open("w") as log, contextlib.redirect_stdout(log):
        status = train.main(args)
    if status != 0:
        raise RuntimeError(f"training of {r.id} failed")
    errors = prediction_error(model, Path(files[f"{r.target}_test"]), cfg.horizon, r.arch)
    result = {"id": r.id, "arch": r.arch, "target": r.target, "kind": r.kind, "x": r.x, "hands": "+".join(r.hands), "seed": r.seed,
              **errors, "seconds": round(time.time() - started, 1)}
    (root / "runs").mkdir(exist_ok=True)
    (root / "runs" / f"{r.id}.json").write_text(json.dumps(result))
    return result


def t_quantile(n: int) -> float:
    """The 0.975 quantile of Student's t with n - 1 degrees of freedom (0 for n < 2)."""
    if n < 2:
        return 0.0
    from scipy import stats

    return float(stats.t.ppf(0.975, n - 1))


def summarise(results: list[dict[str, Any]], horizon: int) -> list[dict[str, Any]]:
    keys = sorted({(r.get("arch", "dpi"), r["target"], r["kind"], r["x"]) for r in results},
                  key=lambda k: (k[1], k[0], k[3] == 0, k[3], k[2]))
    rows = []
    for arch, target, kind, x in keys:
        group = [r for r in results if (r.get("arch", "dpi"), r["target"], r["kind"], r["x"]) == (arch, target, kind, x)]
        row: dict[str, Any] = {"arch": arch, "target": target, "kind": kind, "x": x, "n": len(group)}
        for m in ("mse_1", f"mse_{horizon}"):
            v = np.array([g[m] for g in group], dtype=float)
            sd = float(v.std(ddof=1)) if len(v) > 1 else 0.0
            row[f"{m}_mean"] = float(v.mean())
            row[f"{m}_ci95"] = t_quantile(len(v)) * sd / math.sqrt(len(v))
        rows.append(row)
    return rows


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


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def plot(path: Path, summary: list[dict[str, Any]], horizon: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    targets = sorted({r["target"] for r in summary})
    metrics = [("mse_1", "one-step"), (f"mse_{horizon}", f"{horizon}-step")]
    fig, axes = plt.subplots(len(metrics), len(targets), figsize=(4.2 * len(targets), 3.4 * len(metrics)), squeeze=False)
    for row, (metric, label) in enumerate(metrics):
        for ax, target in zip(axes[row], targets):
            for arch, colour in (("dpi", "tab:blue"), ("pt", "tab:orange")):
                rows = [r for r in summary if r["target"] == target and r["arch"] == arch]
                if not rows:
                    continue
                name = {"dpi": "DPI-Net", "pt": "Point Transformer"}[arch]
                sub = [r for r in rows if r["kind"] in ("subset", "all")]
                ax.errorbar([r["x"] for r in sub], [r[f"{metric}_mean"] for r in sub],
                            yerr=[r[f"{metric}_ci95"] for r in sub], marker="o", capsize=3, color=colour,
                            label=f"{name}: x source hands (6: all incl. target)")
                for kind, style in (("target_only", "--"), ("equal_data", ":")):
                    for r in rows:
                        if r["kind"] == kind:
                            ax.axhline(r[f"{metric}_mean"], linestyle=style, color=colour,
                                       label=f"{name}: {kind.replace('_', ' ')}")
            for r in summary:
                if r["target"] == target and r["kind"] == "do_nothing":
                    ax.axhline(r[f"{metric}_mean"], linestyle="-.", color="grey", label="predict no motion")
            ax.set_yscale("log")
            ax.set_xticks(sorted({r["x"] for r in summary if r["kind"] in ("subset", "all")}))
            ax.set_xlabel("training embodiments x")
            ax.set_ylabel(f"{label} MSE on {target} (m²)")
            ax.set_title(f"unseen: {target}")
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def report(path: Path, c: ScalingConfig, summary: list[dict[str, Any]], argv: list[str], results: list[dict[str, Any]]) -> None:
    h = c.horizon
    minutes = sum(float(r["seconds"]) for r in results) / 60
    lines = ["# Embodiment scaling (Q1)", "",
             f"`python -m dexwm_py.studies {' '.join(argv)}`: {len(results)} runs, {minutes:.0f} worker-minutes of training "
             f"and evaluation (one torch thread each).", "",
             f"Task {c.task}; hands {', '.join(c.hands)}; {c.episodes} training episodes per hand, "
             f"{c.test_episodes} test episodes of the target; models {', '.join(c.archs)}, width {c.hidden}, {c.epochs} epochs; "
             f"subsets per size: {'all' if c.max_subsets is None else f'at most {c.max_subsets}'}; seeds {c.seeds}.", "",
             "![scaling](scaling.png)", "",
             f"| target | model | training data | x | runs | one-step MSE | {h}-step MSE (mean ± 95% CI) |",
             "|---|---|---|---|---|---|---|"]
    for r in summary:
        what = {"subset": "other hands", "all": "all hands incl. target", "target_only": "target only",
                "equal_data": "target only, equal data", "do_nothing": "(predict no motion)"}[r["kind"]]
        model = "—" if r["arch"] == "still" else r["arch"]
        lines.append(f"| {r['target']} | {model} | {what} | {r['x'] or ''} | {r['n']} | {r['mse_1_mean']:.3e} | "
                     f"{r[f'mse_{h}_mean']:.3e} ± {r[f'mse_{h}_ci95']:.1e} |")
    path.write_text("\n".join(lines) + "\n")


def run_all(specs: list[dict[str, Any]], job: Callable[..., dict[str, Any]], args: tuple[Any, ...], out: Path,
            workers: int, ray_address: str | None, threads: int, quiet: bool) -> list[dict[str, Any]]:
    """Runs `job(spec, *args)` for every spec (each has an `id`) not yet in `out/runs`, over
    local processes or Ray; a failed run is retried once. Returns the results in spec order."""
    done = {}
    for p in (out / "runs").glob("*.json") if (out / "runs").exists() else []:
        r = json.loads(p.read_text())
        done[r["id"]] = r
    todo = [sp for sp in specs if sp["id"] not in done]
    from tqdm import tqdm

    bar = tqdm(total=len(specs), initial=len(specs) - len(todo), disable=quiet, desc="runs")
    results = [done[sp["id"]] for sp in specs if sp["id"] in done]
    if ray_address is not None:
        import ray

        ray.init(address=None if ray_address == "local" else ray_address, include_dashboard=False,
                 log_to_driver=False, ignore_reinit_error=True)
        remote = ray.remote(num_cpus=threads, max_retries=1)(job)
        pending = {remote.remote(sp, *args): sp for sp in todo}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            pending.pop(ready[0])
            results.append(ray.get(ready[0]))
            bar.update()
    else:
        with ProcessPoolExecutor(max_workers=max(1, workers), mp_context=get_context("spawn")) as pool:
            futures = {pool.submit(job, sp, *args): sp for sp in todo}
            retried: set[str] = set()
            while futures:
                for f in as_completed(list(futures)):
                    sp = futures.pop(f)
                    try:
                        results.append(f.result())
                        bar.update()
                    except Exception as e:  # one retry, then the sweep fails with the cause
                        if sp["id"] in retried:
                            raise RuntimeError(f"run {sp['id']} failed twice") from e
                        retried.add(sp["id"])
                        futures[pool.submit(job, sp, *args)] = sp
                    break
    bar.close()
    order = {sp["id"]: i for i, sp in enumerate(specs)}
    return sorted(results, key=lambda r: order.get(r["id"], len(order)))


def study_arguments(name: str, doc: str, keys: str, argv: list[str]) -> argparse.Namespace:
    """The options every study takes."""
    p = argparse.ArgumentParser(prog=f"python -m dexwm_py.studies {name}", description=doc,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default="small", choices=["small", "paper"])
    p.add_argument("--config", type=Path, help=f"TOML of {keys} keys, applied over the preset")
    p.add_argument("--out", type=Path, default=Path(f"runs/{name}"))
    p.add_argument("--workers", type=int, default=2, help="local worker processes (each runs one job)")
    p.add_argument("--ray", default=None, help="run on Ray: 'local' or a cluster address")
    p.add_argument("--quiet", action="store_true")
    return p.parse_args(argv)


def configured(preset: Callable[[str], Any], a: argparse.Namespace) -> Any:
    """The preset's config with the `--config` file's entries over it."""
    c = preset(a.preset)
    return c if a.config is None else c.updated(tomllib.loads(a.config.read_text()))


def scaling(argv: list[str]) -> int:
    a = study_arguments("scaling", __doc__ or "", "ScalingConfig", argv)
    c: ScalingConfig = configured(ScalingConfig.preset, a)
    if c.task not in ("pushing", "reshaping"):
        raise SystemExit(f"config: task must be pushing or reshaping, got {c.task!r}")
    runs = plan_runs(c)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "config.json").write_text(json.dumps(asdict(c), indent=2))
    files = data_files(a.out, c)
    specs = [{**asdict(r), "id": r.id} for r in runs]
    job_args = (asdict(c), {k: str(v) for k, v in files.items()}, str(a.out))
    results = run_all(specs, train_and_evaluate, job_args, a.out, a.workers, a.ray, c.threads, a.quiet)
    write_csv(a.out / "results.csv", results)
    summary = summarise(results, c.horizon) + no_motion_rows(c, files)
    write_csv(a.out / "summary.csv", summary)
    plot(a.out / "scaling.png", summary, c.horizon)
    report(a.out / "report.md", c, summary, ["scaling", *argv], results)
    if not a.quiet:
        print(f"{a.out}: {len(results)} runs; results.csv, summary.csv, scaling.png, report.md")
    return 0


# ---------------------------------------------------------------- Q2: co-training

COTRAIN_DOC = """Q2, the co-training recipe: a fixed amount of real data (the pseudo-real
human domain: the built-in human hand's skills on clay with a material gap,
seen through virtual depth cameras and perception, no correspondence) plus
simulated robot data (all six robot hands, tracked particles) at ratios
0 (real only), 0.5, 1, 2, 4 of the real amount, and simulation only; every
run has the same number of optimiser steps. Metric: CD, EMD and CD + EMD of
predictions against the perceived clouds of held-out real episodes (one
step and `horizon` steps), mean and 95% interval over seeds. Results:
results.csv, summary.csv, cotrain.png, report.md."""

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
    def preset(name: str) -> "CotrainConfig":
        if name == "small":
            return CotrainConfig()
        if name == "paper":
            return CotrainConfig(real_episodes=200, real_test_episodes=40, seeds=[0, 1, 2], steps=None, reshaping={},
                                 epochs=60, hidden=150, batch=16, lr=1e-4, length_scale=1.0, max_windows=None, threads=2)
        raise ValueError(f"preset: unknown {name!r}; use small or paper")

    def updated(self, table: dict[str, Any]) -> "CotrainConfig":
        return updated(self, table)

    def blocks(self) -> int:
        """Simulation data comes in blocks of half the real amount."""
        return int(round(2 * max(self.ratios))) if self.ratios else 0


def cotrain_runs(c: CotrainConfig) -> list[dict[str, Any]]:
    specs = []
    for seed in c.seeds:
        for r in c.ratios:
            if r < 0 or abs(2 * r - round(2 * r)) > 1e-9:
                raise ValueError(f"ratios: {r} is not a non-negative multiple of 0.5")
            specs.append({"id": f"cotrain__r{r:g}__s{seed}", "kind": "real_only" if r == 0 else "cotrain",
                          "ratio": r, "real": True, "blocks": int(round(2 * r)), "seed": seed})
        if c.sim_only:
            specs.append({"id": f"sim_only__s{seed}", "kind": "sim_only", "ratio": max(c.ratios), "real": False,
                          "blocks": c.blocks(), "seed": seed})
    return specs


def cotrain_data(out: Path, c: CotrainConfig) -> dict[str, str]:
    import dexwm_py

    data = out / "data"
    data.mkdir(parents=True, exist_ok=True)
    sim = {"reshaping": c.reshaping}
    real = {"reshaping": c.reshaping, "pseudo_real": {}}
    block = max(1, c.real_episodes // 2)
    jobs = [("real_train", c.real_hand, c.real_episodes, 11, real), ("real_test", c.real_hand, c.real_test_episodes, 12, real)]
    jobs += [(f"sim_{b}", c.sim_hands[b % len(c.sim_hands)], block, 20 + b, sim) for b in range(c.blocks())]
    files = {}
    for name, hand, episodes, seed, config in jobs:
        path = data / f"{name}.mcap"
        dexwm_py.collect(hand, "reshaping", episodes, path, seed=seed, steps=c.steps, config=config, resume=path.exists())
        files[name] = str(path)
    return files


def cloud_errors(model_path: Path | None, test: Path, horizon: int) -> dict[str, float]:
    """CD, EMD and their sum of one-step and `horizon`-step predictions against the
    perceived clouds (`model_path` None: predicting no motion)."""
    import dexwm_py

    model: Any = StillModel() if model_path is None else dexwm_py.WorldModel(model_path)
    ds = dexwm_py.Dataset(test)
    acc: dict[str, list[float]] = {k: [] for k in ("cd_1", "emd_1", f"cd_{horizon}", f"emd_{horizon}")}
    for i in range(len(ds)):
        e = ds.episode(i)
        obj, hand = e["object"], e["hand"]
        act = np.diff(hand, axis=0)
        for t in range(len(obj) - 1):
            pred = model.step(obj[t], hand[t], act[t])
            acc["cd_1"].append(dexwm_py.chamfer(pred, obj[t + 1]))
            acc["emd_1"].append(dexwm_py.emd(pred, obj[t + 1])[0])
        for t in range(0, len(obj) - horizon, horizon):
            pred = model.rollout(obj[t], hand[t], act[t : t + horizon])[-1]
            acc[f"cd_{horizon}"].append(dexwm_py.chamfer(pred, obj[t + horizon]))
            acc[f"emd_{horizon}"].append(dexwm_py.emd(pred, obj[t + horizon])[0])
    out = {k: float(np.mean(v)) if v else math.nan for k, v in acc.items()}
    out["cd_emd_1"] = out["cd_1"] + out["emd_1"]
    out[f"cd_emd_{horizon}"] = out[f"cd_{horizon}"] + out[f"emd_{horizon}"]
    return out


def cotrain_job(spec: dict[str, Any], c: dict[str, Any], files: dict[str, str], out: str) -> dict[str, Any]:
    from dexwm_py import train

    cfg, root = CotrainConfig(**c), Path(out)
    started = time.time()
    data = ([files["real_train"]] if spec["real"] else []) + [files[f"sim_{b}"] for b in range(spec["blocks"])]
    model = root / "models" / f"{spec['id']}.safetensors"
    model.parent.mkdir(parents=True, exist_ok=True)
    args = ["--data", *data, "--task", "reshaping", "--out", str(model), "--epochs", str(cfg.epochs),
            "--batch", str(cfg.batch), "--hidden", str(cfg.hidden), "--seq", str(cfg.seq), "--lr", str(cfg.lr),
            "--length-scale", str(cfg.length_scale), "--seed", str(spec["seed"]), "--threads", str(cfg.threads), "--quiet"]
    if cfg.max_windows is not None:
        args += ["--max-windows", str(cfg.max_windows)]
    with (model.with_suffix(".train.txt")).open("w") as log, contextlib.redirect_stdout(log):
        status = train.main(args)
    if status != 0:
        raise RuntimeError(f"training of {spec['id']} failed")
    errors = cloud_errors(model, Path(files["real_test"]), cfg.horizon)
    result = {"id": spec["id"], "kind": spec["kind"], "ratio": spec["ratio"], "seed": spec["seed"], **errors,
              "seconds": round(time.time() - started, 1)}
    (root / "runs").mkdir(exist_ok=True)
    (root / "runs" / f"{spec['id']}.json").write_text(json.dumps(result))
    return result


def cotrain_summary(results: list[dict[str, Any]], horizon: int) -> list[dict[str, Any]]:
    keys: list[tuple[str, float]] = []
    for r in results:
        k = (r["kind"], float(r["ratio"]))
        if k not in keys:
            keys.append(k)
    rows = []
    for kind, ratio in keys:
        group = [r for r in results if (r["kind"], float(r["ratio"])) == (kind, ratio)]
        row: dict[str, Any] = {"kind": kind, "ratio": ratio, "n": len(group)}
        for m in ("cd_1", "emd_1", "cd_emd_1", f"cd_{horizon}", f"emd_{horizon}", f"cd_emd_{horizon}"):
            v = np.array([g[m] for g in group], dtype=float)
            sd = float(v.std(ddof=1)) if len(v) > 1 else 0.0
            row[f"{m}_mean"] = float(v.mean())
            row[f"{m}_ci95"] = t_quantile(len(v)) * sd / math.sqrt(len(v))
        rows.append(row)
    return rows


def cotrain_label(r: dict[str, Any]) -> str:
    fixed = {"real_only": "real only", "sim_only": "sim only", "do_nothing": "(predict no motion)"}
    return fixed.get(r["kind"], f"real + {r['ratio']:g}x sim")


def cotrain_plot(path: Path, summary: list[dict[str, Any]], horizon: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    labels = [cotrain_label(r) for r in summary]
    for ax, (metric, name) in zip(axes, [("cd", "CD"), ("emd", "EMD"), ("cd_emd", "CD + EMD")]):
        for h, offset, colour in ((1, -0.18, "tab:blue"), (horizon, 0.18, "tab:orange")):
            ax.bar(np.arange(len(summary)) + offset, [r[f"{metric}_{h}_mean"] for r in summary], width=0.36,
                   yerr=[r[f"{metric}_{h}_ci95"] for r in summary], capsize=3, color=colour, label=f"{h}-step")
        ax.set_xticks(np.arange(len(summary)), labels, rotation=30, ha="right", fontsize=8)
        ax.set_ylabel(f"{name} on held-out real episodes (m)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def cotrain_report(path: Path, c: CotrainConfig, summary: list[dict[str, Any]], argv: list[str],
                   results: list[dict[str, Any]]) -> None:
    h = c.horizon
    minutes = sum(float(r["seconds"]) for r in results) / 60
    lines = ["# Co-training recipe (Q2)", "",
             f"`python -m dexwm_py.studies {' '.join(argv)}`: {len(results)} runs, {minutes:.0f} worker-minutes.", "",
             f"Real data: {c.real_episodes} pseudo-real episodes of the {c.real_hand} hand ({c.real_test_episodes} held "
             f"out); simulation: blocks of {max(1, c.real_episodes // 2)} episodes from {', '.join(c.sim_hands)}; "
             f"DPI-Net width {c.hidden}, {c.epochs} epochs of at most {c.max_windows} windows; seeds {c.seeds}.", "",
             "![cotrain](cotrain.png)", "",
             f"| training data | runs | CD + EMD, one step | CD + EMD, {h} steps | CD, one step | EMD, one step |",
             "|---|---|---|---|---|---|"]
    for r in summary:
        lines.append(f"| {cotrain_label(r)} | {r['n']} | {r['cd_emd_1_mean']:.4f} ± {r['cd_emd_1_ci95']:.4f} | "
                     f"{r[f'cd_emd_{h}_mean']:.4f} ± {r[f'cd_emd_{h}_ci95']:.4f} | {r['cd_1_mean']:.4f} | {r['emd_1_mean']:.4f} |")
    path.write_text("\n".join(lines) + "\n")


def cotrain(argv: list[str]) -> int:
    a = study_arguments("cotrain", COTRAIN_DOC, "CotrainConfig", argv)
    c: CotrainConfig = configured(CotrainConfig.preset, a)
    specs = cotrain_runs(c)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "config.json").write_text(json.dumps(asdict(c), indent=2))
    files = cotrain_data(a.out, c)
    results = run_all(specs, cotrain_job, (asdict(c), files, str(a.out)), a.out, a.workers, a.ray, c.threads, a.quiet)
    still = {"id": "do_nothing", "kind": "do_nothing", "ratio": 0.0, "seed": 0,
             **cloud_errors(None, Path(files["real_test"]), c.horizon), "seconds": 0.0}
    results.append(still)
    write_csv(a.out / "results.csv", results)
    summary = cotrain_summary(results, c.horizon)
    write_csv(a.out / "summary.csv", summary)
    cotrain_plot(a.out / "cotrain.png", summary, c.horizon)
    cotrain_report(a.out / "report.md", c, summary, ["cotrain", *argv], results)
    if not a.quiet:
        print(f"{a.out}: {len(results)} runs; results.csv, summary.csv, cotrain.png, report.md")
    return 0


# ---------------------------------------------------------------- Q3: model-based control

CONTROL_DOC = """Q3, model-based control: closed-loop reshaping toward the letter targets
(X, R, T, A: clay of the initial block's volume) on robot hands the models never
saw in real data, with two world models trained by the same recipe: one on the
pseudo-real human data alone, one co-trained on it and simulated robot data
(all six robot hands, `sim_ratio` times the real amount). Every trial plans
with the model and carries the skills out in the MPM simulator (the plant),
as `dexwm plan` does. As a reference the same planner also predicts with the
simulator itself (known dynamics; `simulator_hands`, `simulator_trials`): what
the skill space and the planner's budget can reach at best, so a failure can be
told apart as the model's or the planner's. Metrics per (model, hand, letter):
final CD, EMD and success (CD + EMD < 0.0125, the paper's threshold), mean
over trials, then aggregated per model and hand (the layout of the paper's
Table I). Results: results.csv, summary.csv, control.png, report.md."""


@dataclass
class ControlConfig:
    """Parameters of the control study (the keys of `--config`)."""

    hands: list[str] = field(default_factory=lambda: ["ability", "xhand"])
    letters: list[str] = field(default_factory=lambda: ["X", "R", "T", "A"])
    trials: int = 2
    # The models' data (as in the co-training study, on the planner's default clay).
    real_hand: str = "human"
    sim_hands: list[str] = field(default_factory=lambda: list(ROBOT_HANDS))
    real_episodes: int = 32
    sim_ratio: float = 2.0
    steps: int | None = 8
    reshaping: dict[str, Any] = field(default_factory=dict)
    epochs: int = 30
    hidden: int = 64
    batch: int = 8
    seq: int = 1
    lr: float = 1e-3
    length_scale: float = 100.0
    max_windows: int | None = 400
    threads: int = 1
    # The planner (`dexwm plan`'s presets and limits).
    preset: str = "quick"
    max_skills: int = 4
    samples: int | None = None
    iterations: int | None = None
    # The known-dynamics reference: hands planned with the simulator as the model, and trials per letter.
    # A simulated skill costs about 2.4 s on one core (one of the default learned model: 40 ms).
    simulator_hands: list[str] = field(default_factory=lambda: ["ability"])
    simulator_trials: int = 1

    @staticmethod
    def preset_named(name: str) -> "ControlConfig":
        if name == "small":
            return ControlConfig()
        if name == "paper":
            # The paper planner tries 5,000 candidates of 4 skills per update: 13 core-hours with the simulator.
            return ControlConfig(trials=5, real_episodes=200, steps=None, epochs=60, hidden=150, batch=16, lr=1e-4,
                                 length_scale=1.0, max_windows=None, threads=2, preset="paper", max_skills=6,
                                 simulator_hands=[])
        raise ValueError(f"preset: unknown {name!r}; use small or paper")

    def updated(self, table: dict[str, Any]) -> "ControlConfig":
        return updated(self, table)

    def cotrain_config(self) -> CotrainConfig:
        """The data and training settings, in the co-training study's terms."""
        return CotrainConfig(real_hand=self.real_hand, sim_hands=self.sim_hands, real_episodes=self.real_episodes,
                             real_test_episodes=2, ratios=[self.sim_ratio], sim_only=False, seeds=[0], steps=self.steps,
                             reshaping=self.reshaping, horizon=1, epochs=self.epochs, hidden=self.hidden,
                             batch=self.batch, seq=self.seq, lr=self.lr, length_scale=self.length_scale,
                             max_windows=self.max_windows, threads=self.threads)


CONTROL_MODELS = {"human_only": 0.0, "cotrained": None}  # None: the config's sim_ratio
SIMULATOR = "simulator"  # the known-dynamics reference's model column


def control_model_specs(c: ControlConfig) -> list[dict[str, Any]]:
    if c.sim_ratio <= 0 or abs(2 * c.sim_ratio - round(2 * c.sim_ratio)) > 1e-9:
        raise ValueError(f"sim_ratio: {c.sim_ratio} is not a positive multiple of 0.5")
    return [{"id": f"model__{name}", "kind": name, "ratio": c.sim_ratio if r is None else r, "real": True,
             "blocks": int(round(2 * (c.sim_ratio if r is None else r))), "seed": 0}
            for name, r in CONTROL_MODELS.items()]


def control_trial(spec: dict[str, Any], c: dict[str, Any], models: dict[str, str], out: str) -> dict[str, Any]:
    import dexwm_py

    cfg, root = ControlConfig(**c), Path(out)
    started = time.time()
    dexwm_py.set_num_threads(cfg.threads)
    target = dexwm_py.letter_target(spec["letter"])
    known = spec["model"] == SIMULATOR
    summary = dexwm_py.plan_reshaping(target, hand=spec["hand"], model=None if known else models[spec["model"]],
                                      preset=cfg.preset, max_skills=cfg.max_skills, samples=cfg.samples,
                                      iterations=cfg.iterations, seed=spec["trial"],
                                      dynamics="simulator" if known else "model")
    result = {"id": spec["id"], "model": spec["model"], "hand": spec["hand"], "letter": spec["letter"],
              "trial": spec["trial"], "start_cd": summary["start"]["cd"], "start_emd": summary["start"]["emd"],
              "cd": summary["end"]["cd"], "emd": summary["end"]["emd"], "cd_emd": summary["end"]["total"],
              "success": bool(summary["success"]), "skills": int(summary["skills"]),
              "seconds": round(time.time() - started, 1)}
    (root / "runs").mkdir(exist_ok=True)
    (root / "runs" / f"{spec['id']}.json").write_text(json.dumps(result))
    return result


def control_summary(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    rows = []
    # Each (model, hand)'s letters in the order of the trials, then its aggregate.
    groups: list[tuple[str, str, str]] = []
    for m, h in dict.fromkeys((r["model"], r["hand"]) for r in results):
        letters = dict.fromkeys(r["letter"] for r in results if (r["model"], r["hand"]) == (m, h))
        groups += [(m, h, letter) for letter in letters] + [(m, h, "all")]
    for model, hand, letter in groups:
        g = [r for r in results if r["model"] == model and r["hand"] == hand and (letter == "all" or r["letter"] == letter)]
        row: dict[str, Any] = {"model": model, "hand": hand, "letter": letter, "n": len(g)}
        for m in ("start_cd", "start_emd", "cd", "emd", "cd_emd"):
            v = np.array([x[m] for x in g], dtype=float)
            sd = float(v.std(ddof=1)) if len(v) > 1 else 0.0
            row[f"{m}_mean"] = float(v.mean())
            row[f"{m}_ci95"] = t_quantile(len(v)) * sd / math.sqrt(len(v))
        row["success_rate"] = float(np.mean([x["success"] for x in g]))
        rows.append(row)
    return rows


def control_label(model: str) -> str:
    return "simulator (known dynamics)" if model == SIMULATOR else model.replace("_", " ")


def control_plot(path: Path, summary: list[dict[str, Any]], results: list[dict[str, Any]]) -> None:
    """Mean final CD + EMD per (hand, letter) and model as bars, each trial as a dot, the
    start and the success threshold as lines; log axis (the failures span a decade)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in summary if r["letter"] != "all"]
    models = list(dict.fromkeys(r["model"] for r in rows))
    cells = list(dict.fromkeys((r["hand"], r["letter"]) for r in rows))
    fig, ax = plt.subplots(figsize=(max(6, 0.8 * len(cells) + 2), 3.8))
    width = 0.8 / max(1, len(models))
    for i, m in enumerate(models):
        x = np.arange(len(cells)) + (i - (len(models) - 1) / 2) * width
        ys = [next((r for r in rows if r["model"] == m and (r["hand"], r["letter"]) == cell), None) for cell in cells]
        ax.bar(x, [y["cd_emd_mean"] if y else np.nan for y in ys], width=width, label=control_label(m))
        for xi, cell in zip(x, cells):
            trials = [t["cd_emd"] for t in results if t["model"] == m and (t["hand"], t["letter"]) == cell]
            ax.scatter([xi] * len(trials), trials, s=12, color="black", alpha=0.6, zorder=3)
    starts = [next(r["start_cd_mean"] + r["start_emd_mean"] for r in rows if (r["hand"], r["letter"]) == cell) for cell in cells]
    ax.scatter(np.arange(len(cells)), starts, marker="_", s=400, color="tab:red", label="start", zorder=4)
    ax.axhline(0.0125, color="grey", linestyle="--", linewidth=1, label="success threshold")
    ax.set_yscale("log")
    ax.set_xticks(np.arange(len(cells)), [f"{h}\n{letter}" for h, letter in cells], fontsize=8)
    ax.set_ylabel("final CD + EMD to the letter (m)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def control_report(path: Path, c: ControlConfig, summary: list[dict[str, Any]], models: list[dict[str, Any]],
                   argv: list[str], results: list[dict[str, Any]]) -> None:
    minutes = sum(float(r["seconds"]) for r in results + models) / 60
    reference = (f" Reference: the same planner predicting with the simulator itself (known dynamics) on "
                 f"{', '.join(c.simulator_hands)}, {c.simulator_trials} trial(s) per letter: what the skills and the "
                 f"planner's budget reach at best." if c.simulator_hands else "")
    lines = ["# Model-based control (Q3)", "",
             f"`python -m dexwm_py.studies {' '.join(argv)}`: {len(models)} models, {len(results)} closed-loop trials, "
             f"{minutes:.0f} worker-minutes.", "",
             f"Models: DPI-Net width {c.hidden}, {c.epochs} epochs of at most {c.max_windows} windows, on "
             f"{c.real_episodes} pseudo-real episodes of the {c.real_hand} hand (human only) or those plus "
             f"{c.sim_ratio:g}x as many simulated episodes of {', '.join(c.sim_hands)} (co-trained). "
             f"Planner: preset {c.preset}, at most {c.max_skills} skills per trial; {c.trials} trial(s) per letter."
             + reference, "",
             "Held-out one-step CD + EMD of the models on pseudo-real episodes: " + ", ".join(
                 f"{m['kind'].replace('_', ' ')} {m['cd_emd_1']:.4f}" for m in models) + ".", "",
             "![control](control.png)", "",
             "| model | hand | letter | trials | start CD + EMD | final CD | final EMD | final CD + EMD | success |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in summary:
        lines.append(f"| {control_label(r['model'])} | {r['hand']} | {r['letter']} | {r['n']} | "
                     f"{r['start_cd_mean'] + r['start_emd_mean']:.4f} | {r['cd_mean']:.4f} | {r['emd_mean']:.4f} | "
                     f"{r['cd_emd_mean']:.4f} ± {r['cd_emd_ci95']:.4f} | {100 * r['success_rate']:.0f} % |")
    path.write_text("\n".join(lines) + "\n")


def control(argv: list[str]) -> int:
    a = study_arguments("control", CONTROL_DOC, "ControlConfig", argv)
    c: ControlConfig = configured(ControlConfig.preset_named, a)
    unknown = sorted(set(c.letters) - {"X", "R", "T", "A"})
    if unknown or c.trials < 1 or c.simulator_trials < 1:
        raise SystemExit(f"config: letters must be among X, R, T, A (got {unknown}), trials and simulator_trials "
                         f"at least 1")
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "config.json").write_text(json.dumps(asdict(c), indent=2))
    training = c.cotrain_config()
    files = cotrain_data(a.out, training)
    model_specs = control_model_specs(c)
    trained = run_all(model_specs, cotrain_job, (asdict(training), files, str(a.out)), a.out, a.workers, a.ray,
                      c.threads, a.quiet)
    models = {m["kind"]: str(a.out / "models" / f"{m['id']}.safetensors") for m in trained}
    specs = [{"id": f"trial__{m}__{h}__{letter}__t{t}", "model": m, "hand": h, "letter": letter, "trial": t}
             for m in CONTROL_MODELS for h in c.hands for letter in c.letters for t in range(c.trials)]
    specs += [{"id": f"trial__{SIMULATOR}__{h}__{letter}__t{t}", "model": SIMULATOR, "hand": h, "letter": letter,
               "trial": t} for h in c.simulator_hands for letter in c.letters for t in range(c.simulator_trials)]
    results = run_all(specs, control_trial, (asdict(c), models, str(a.out)), a.out, a.workers, a.ray, c.threads, a.quiet)
    write_csv(a.out / "results.csv", results)
    summary = control_summary(results)
    write_csv(a.out / "summary.csv", summary)
    control_plot(a.out / "control.png", summary, results)
    control_report(a.out / "report.md", c, summary, trained, ["control", *argv], results)
    if not a.quiet:
        print(f"{a.out}: {len(results)} trials; results.csv, summary.csv, control.png, report.md")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    studies = {"scaling": scaling, "cotrain": cotrain, "control": control}
    if not argv or argv[0] not in studies:
        print(f"usage: python -m dexwm_py.studies {{{'|'.join(studies)}}} [options]  (--help after the study)",
              file=sys.stderr)
        return 2
    return studies[argv[0]](argv[1:])


if __name__ == "__main__":
    sys.exit(main())
