"""What the three studies share: the robot hands, configs updated from
`--config`, the worker pool (local processes or Ray) with resumable run
records, one training call, mean ± 95 % interval summaries, CSV output."""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, fields
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Literal, Protocol, TypeVar

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the same parser as a package (the `studies` extra installs it)
    import tomli as tomllib

ROBOT_HANDS = ["ability", "allegro", "xhand", "leap", "shadow", "shadow-noforearm"]

C = TypeVar("C")


def updated(config: C, table: dict[str, Any]) -> C:
    """A copy of the dataclass `config` with the entries of `table` (a `--config` file); unknown keys are refused."""
    known = {f.name for f in fields(config)}  # type: ignore[arg-type]
    unknown = sorted(set(table) - known)
    if unknown:
        raise ValueError(f"config: unknown keys {unknown}; known: {sorted(known)}")
    return type(config)(**{**asdict(config), **table})  # type: ignore[call-overload]


class StillModel:
    """Predicts no motion: the reference every model must beat."""

    def step(self, obj: np.ndarray, hand: np.ndarray, action: np.ndarray) -> np.ndarray:
        return obj

    def rollout(self, obj: np.ndarray, hand: np.ndarray, actions: np.ndarray) -> np.ndarray:
        return np.repeat(obj[None], len(actions), axis=0)


class TrainingSettings(Protocol):
    """The training fields every study config has."""

    epochs: int
    hidden: int
    batch: int
    seq: int
    lr: float
    length_scale: float
    max_windows: int | None
    threads: int


def train_model(
    data: list[str],
    task: Literal["pushing", "reshaping"],
    model: Path,
    settings: TrainingSettings,
    seed: int,
    arch: Literal["dpi", "pt"] = "dpi",
) -> None:
    """Trains one study model with `dexwm_py.train.train`; its summary line goes to MODEL.train.txt."""
    from dexwm_py import train

    config = train.TrainConfig(
        data=data,
        task=task,
        out=model,
        arch=arch,
        epochs=settings.epochs,
        batch=settings.batch,
        hidden=settings.hidden,
        seq=settings.seq,
        lr=settings.lr,
        length_scale=settings.length_scale,
        max_windows=settings.max_windows,
        seed=seed,
        threads=settings.threads,
        quiet=True,
    )
    model.parent.mkdir(parents=True, exist_ok=True)
    result = train.train(config)
    model.with_suffix(".train.txt").write_text(result.line() + "\n")


def save_run(out: Path, result: dict[str, Any]) -> dict[str, Any]:
    """Records a finished run under OUT/runs (what `run_all` resumes from); returns it."""
    (out / "runs").mkdir(parents=True, exist_ok=True)
    (out / "runs" / f"{result['id']}.json").write_text(json.dumps(result))
    return result


def t_quantile(n: int) -> float:
    """The 0.975 quantile of Student's t with n - 1 degrees of freedom (0 for n < 2)."""
    if n < 2:
        return 0.0
    from scipy import stats

    return float(stats.t.ppf(0.975, n - 1))


def with_intervals(row: dict[str, Any], group: list[dict[str, Any]], metrics: list[str]) -> dict[str, Any]:
    """`row` with `n` and, per metric, the group's mean (`M_mean`) and 95 % interval half-width (`M_ci95`)."""
    row = {**row, "n": len(group)}
    for m in metrics:
        v = np.array([g[m] for g in group], dtype=float)
        sd = float(v.std(ddof=1)) if len(v) > 1 else 0.0
        row[f"{m}_mean"] = float(v.mean())
        row[f"{m}_ci95"] = t_quantile(len(v)) * sd / math.sqrt(len(v))
    return row


def pyplot() -> Any:
    """matplotlib's pyplot on the file-only Agg backend (studies run headless, also in workers)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, path: Path) -> None:
    """Writes a study's figure as PNG and frees it."""
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    pyplot().close(fig)


def save_config(out: Path, config: Any) -> None:
    """Creates the study's folder and records its config (`config.json`)."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(asdict(config), indent=2))


def save_tables(
    a: argparse.Namespace, results: list[dict[str, Any]], summary: list[dict[str, Any]], figure: str, what: str = "runs"
) -> int:
    """Writes `results.csv` and `summary.csv` beside the figure and report, says so; the exit status."""
    write_csv(a.out / "results.csv", results)
    write_csv(a.out / "summary.csv", summary)
    if not a.quiet:
        print(f"{a.out}: {len(results)} {what}; results.csv, summary.csv, {figure}, report.md")
    return 0


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


class Spec(Protocol):
    """One job of a study: anything with a unique `id` (the name of its run record)."""

    @property
    def id(self) -> str: ...


S = TypeVar("S", bound=Spec)


def run_all(
    specs: list[S],
    job: Callable[..., dict[str, Any]],
    args: tuple[Any, ...],
    out: Path,
    workers: int,
    ray_address: str | None,
    threads: int,
    quiet: bool,
) -> list[dict[str, Any]]:
    """Runs `job(spec, *args)` for every spec (each has an `id`) not yet in `out/runs`, over
    local processes or Ray; a failed run is retried once. Returns the results in spec order."""
    done: dict[str, dict[str, Any]] = {}
    for p in (out / "runs").glob("*.json") if (out / "runs").exists() else []:
        r = json.loads(p.read_text())
        done[r["id"]] = r
    todo = [sp for sp in specs if sp.id not in done]
    from tqdm import tqdm

    bar = tqdm(total=len(specs), initial=len(specs) - len(todo), disable=quiet, desc="runs")
    results = [done[sp.id] for sp in specs if sp.id in done]
    if ray_address is not None:
        import ray

        ray.init(
            address=None if ray_address == "local" else ray_address,
            include_dashboard=False,
            log_to_driver=False,
            ignore_reinit_error=True,
        )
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
                        if sp.id in retried:
                            raise RuntimeError(f"run {sp.id} failed twice") from e
                        retried.add(sp.id)
                        futures[pool.submit(job, sp, *args)] = sp
                    break
    bar.close()
    order = {sp.id: i for i, sp in enumerate(specs)}
    return sorted(results, key=lambda r: order.get(r["id"], len(order)))


def study_arguments(name: str, doc: str, keys: str, argv: list[str]) -> argparse.Namespace:
    """The options every study takes."""
    p = argparse.ArgumentParser(
        prog=f"python -m dexwm_py.studies {name}", description=doc, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--preset", default="small", choices=["small", "paper"])
    p.add_argument("--config", type=Path, help=f"TOML of {keys} keys, applied over the preset")
    p.add_argument("--out", type=Path, default=Path(f"runs/{name}"))
    p.add_argument("--workers", type=int, default=2, help="local worker processes (each runs one job)")
    p.add_argument("--ray", default=None, help="run on Ray: 'local' or a cluster address")
    p.add_argument("--quiet", action="store_true")
    return p.parse_args(argv)


def configured(preset: Callable[[str], C], a: argparse.Namespace) -> C:
    """The preset's config with the `--config` file's entries over it."""
    c = preset(a.preset)
    return c if a.config is None else updated(c, tomllib.loads(a.config.read_text()))
