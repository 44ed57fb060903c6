"""Train a particle world model on dexwm datasets.

    python -m dexwm_py.train --data a.mcap b.mcap --task reshaping --out model.safetensors

or from Python, `train(TrainConfig(data=["a.mcap"], task="reshaping", out=Path("m.safetensors")))`.

The training follows the paper's authors: windows of `--seq` consecutive steps
(5) are rolled out from the first state with the recorded hand displacements,
the graph rebuilt from the predictions at every step, gradients through the
whole rollout; the loss is MSE on object particles where they keep
correspondence (simulation) and 0.5 CD + 0.5 EMD where they do not (real
data); Adam (1e-4) with ReduceLROnPlateau (0.8, patience 3); validation on held-out
episodes; the best model by validation loss is written as safetensors that
`dexwm_py.WorldModel` and the Rust crates load. Requires the `train` extra.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
import time
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

import dexwm_py
from dexwm_py import model as dm
from dexwm_py.point_transformer import PointTransformer, PtConfig


@dataclass
class Window:
    """`seq + 1` consecutive states of one episode."""

    obj: np.ndarray  # (seq + 1, No, 3)
    hand: np.ndarray  # (seq + 1, Nh, 3)
    action: np.ndarray  # (seq, Nh, 3): hand displacement per step
    correspondence: bool
    source: int = 0  # index of the --data file it came from


def load_windows(
    paths: list[Path], task: str, seq: int, val_fraction: float, seed: int
) -> tuple[list[Window], list[Window], list[str]]:
    """Windows of every episode of `task`, split into train and validation by episode."""
    episodes: list[tuple[str, int, Path]] = []
    source_of = {path: k for k, path in enumerate(paths)}
    # `Dataset.episodes` builds every header on each access: read them once per file.
    datasets = {path: dexwm_py.Dataset(path) for path in paths}
    headers = {path: ds.episodes for path, ds in datasets.items()}
    for path in paths:
        for h in headers[path]:
            if h["task"] == task and h["steps"] > seq:
                episodes.append((h["hand"], h["index"], path))
    if not episodes:
        raise ValueError(f"no {task} episodes with more than {seq} steps in {', '.join(map(str, paths))}")
    rng = random.Random(seed)
    order = list(range(len(episodes)))
    rng.shuffle(order)
    n_val = max(1, int(round(val_fraction * len(episodes)))) if len(episodes) > 1 else 0
    val_ids = set(order[:n_val])
    train: list[Window] = []
    val: list[Window] = []
    hands = sorted({e[0] for e in episodes})
    for k, (_, index, path) in enumerate(episodes):
        e = datasets[path].episode(index)
        corr = bool(headers[path][index]["object_correspondence"])
        steps = e["object"].shape[0]
        for t in range(steps - seq):
            w = Window(
                e["object"][t : t + seq + 1],
                e["hand"][t : t + seq + 1],
                np.diff(e["hand"][t : t + seq + 1], axis=0),
                corr,
                source_of[path],
            )
            (val if k in val_ids else train).append(w)
    return train, val, hands


def parse_data(entries: list[str]) -> tuple[list[Path], list[float]]:
    """`PATH` or `PATH:WEIGHT` per --data entry."""
    paths: list[Path] = []
    weights: list[float] = []
    for entry in entries:
        head, sep, tail = entry.rpartition(":")
        try:
            weight = float(tail) if sep else 1.0
        except ValueError:
            head, weight = entry, 1.0
        if weight < 0 or not math.isfinite(weight):
            raise ValueError(f"data {entry}: the weight must be a non-negative number")
        paths.append(Path(head if sep and head else entry))
        weights.append(weight)
    return paths, weights


def epoch_order(sources: list[int], weights: list[float], rng: random.Random) -> list[int]:
    """Training windows of one epoch: from each file `round(weight × its windows)`,
    without replacement up to all of them, the whole file repeated for larger weights,
    shuffled together. Weight 1 everywhere is one pass over the data."""
    by_source: dict[int, list[int]] = {}
    for i, s in enumerate(sources):
        by_source.setdefault(s, []).append(i)
    order: list[int] = []
    for s, idx in sorted(by_source.items()):
        n = round(weights[s] * len(idx))
        full, rest = divmod(n, len(idx))
        order += idx * full + rng.sample(idx, rest)
    rng.shuffle(order)
    return order


def chamfer(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Mean nearest Euclidean distance both ways, summed (the authors' CD)."""
    d = torch.cdist(a, b)
    return d.min(dim=1).values.mean() + d.min(dim=0).values.mean()


def emd(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Exact optimal one-to-one matching (equal sizes), mean matched distance; the assignment is a constant."""
    from scipy.optimize import linear_sum_assignment

    d = torch.cdist(a, b)
    rows, cols = linear_sum_assignment(d.detach().cpu().numpy())
    return d[torch.as_tensor(rows), torch.as_tensor(cols)].mean()


def step_loss(pred: torch.Tensor, target: torch.Tensor, correspondence: bool) -> torch.Tensor:
    """One predicted step against the recorded one: MSE where particles keep
    correspondence, 0.5 CD + 0.5 EMD where they do not."""
    if correspondence:
        return torch.mean((pred - target) ** 2)
    return 0.5 * chamfer(pred, target) + 0.5 * emd(pred, target)


def window_loss(net: torch.nn.Module, w: Window) -> torch.Tensor:
    obj = torch.from_numpy(w.obj[0])
    hand = torch.from_numpy(w.hand[0])
    total = obj.new_zeros(())
    seq = len(w.action)
    for t in range(seq):
        a = torch.from_numpy(w.action[t])
        obj = net(obj, hand, a)
        hand = hand + a
        total = total + step_loss(obj, torch.from_numpy(w.obj[t + 1]), w.correspondence)
    return total / seq


def with_state_noise(windows: list[Window], sigma: float, rng: np.random.Generator) -> list[Window]:
    """`windows` with every object particle moved by its own Gaussian offset (std `sigma`, m per
    coordinate), the same offset in every state of a window: the clay starts from a perturbed
    configuration and the recorded displacements stay the targets. The model learns motion that does
    not depend on small irregularities of the particles, such as its own rollouts' errors (the
    authors' training state noise; here the targets move with the noise, so untouched clay stays put).
    Windows without correspondence are kept as they are (their particles are no track to move)."""
    if sigma <= 0:
        return windows
    out = []
    for w in windows:
        if not w.correspondence:
            out.append(w)
            continue
        offset = rng.normal(0.0, sigma, size=w.obj.shape[1:]).astype(w.obj.dtype)
        out.append(replace(w, obj=w.obj + offset[None]))
    return out


def batch_loss(net: torch.nn.Module, windows: list[Window]) -> torch.Tensor:
    """The mean of `window_loss` over `windows` (all of one length). A DPINet
    steps every window at once (`DPINet.step_batch`: one graph for the batch,
    in the Rust training kernels unless its `kernels` is "torch")."""
    if not isinstance(net, dm.DPINet):
        return torch.stack([window_loss(net, w) for w in windows]).mean()
    objs = [torch.from_numpy(w.obj[0]) for w in windows]
    hands = [torch.from_numpy(w.hand[0]) for w in windows]
    totals = [objs[0].new_zeros(()) for _ in windows]
    seq = len(windows[0].action)
    for t in range(seq):
        actions = [torch.from_numpy(w.action[t]) for w in windows]
        objs = net.step_batch(objs, hands, actions)
        hands = [h + a for h, a in zip(hands, actions, strict=True)]
        for i, w in enumerate(windows):
            totals[i] = totals[i] + step_loss(objs[i], torch.from_numpy(w.obj[t + 1]), w.correspondence)
    return torch.stack(totals).mean() / seq


def do_nothing_loss(w: Window) -> float:
    """The loss of predicting no object motion, with the window's own loss (MSE,
    or CD + EMD without correspondence): the baseline a model must beat."""
    seq = len(w.action)
    if w.correspondence:
        return float(np.mean([np.mean((w.obj[0] - w.obj[t + 1]) ** 2) for t in range(seq)]))
    still = torch.from_numpy(w.obj[0])
    return float(
        np.mean(
            [
                (
                    0.5 * chamfer(still, torch.from_numpy(w.obj[t + 1]))
                    + 0.5 * emd(still, torch.from_numpy(w.obj[t + 1]))
                ).item()
                for t in range(seq)
            ]
        )
    )


def evaluate(net: torch.nn.Module, windows: list[Window], batch: int = 16) -> float:
    """The mean loss over `windows`, without gradients."""
    if not windows:
        return float("nan")
    with torch.no_grad():
        losses = [
            batch_loss(net, windows[i : i + batch]).item() * len(windows[i : i + batch])
            for i in range(0, len(windows), batch)
        ]
    return float(sum(losses) / len(windows))


@dataclass
class TrainConfig:
    """One training run: the command line's options as fields (same names, same defaults)."""

    data: list[str]
    """dexwm .mcap datasets, each PATH or PATH:WEIGHT (windows drawn per epoch: WEIGHT × the file's)."""
    task: Literal["pushing", "reshaping"]
    out: Path
    """Output .safetensors (best validation loss); OUT.last and OUT.epochNNN beside it."""
    arch: Literal["dpi", "pt"] = "dpi"
    k: int = 16
    epochs: int = 200
    batch: int = 16
    seq: int = 5
    lr: float = 1e-4
    hidden: int = 150
    length_scale: float = 1.0
    max_neighbors: int | None = None
    """DPI-Net: keep at most this many nearest incoming edges per particle from its own group (None: every edge
    in the radii); with `init`, replaces the loaded model's cap."""
    rigid_planar: bool | None = None
    """DPI-Net: project each predicted step onto a planar rigid motion of the object (`DpiConfig.rigid_planar`).
    None: the task's `DpiConfig` (on for pushing) from scratch, the loaded model's with `init`."""
    val_fraction: float = 0.1
    max_windows: int | None = None
    max_val_windows: int | None = None
    """Validate on at most this many windows, drawn once with the seed (every epoch scores the same ones)."""
    checkpoint_every: int = 0
    init: Path | None = None
    seed: int = 0
    threads: int | None = None
    kernels: Literal["rust", "torch"] = "rust"
    """DPI-Net's forward and backward passes: dexwm's Rust training kernels, or PyTorch's."""
    state_noise: float = 0.0
    """Std (m) of a per-particle offset added to each training window's object states
    (`with_state_noise`); validation windows are scored as recorded. 0: none."""
    log: Path | None = None
    quiet: bool = False


@dataclass
class TrainResult:
    """What a training run gave."""

    out: Path
    best_loss: float
    """Best validation loss (training loss without validation windows)."""
    do_nothing_loss: float
    """The validation loss of predicting no motion."""
    train_windows: int
    val_windows: int
    hands: list[str]
    log: Path
    epochs: list[dict[str, float]] = field(default_factory=list)
    """One record per epoch, as in the log."""

    def line(self) -> str:
        """The one-line summary the command prints."""
        return (
            f"{self.out}: best validation loss {self.best_loss:.4e} (do-nothing {self.do_nothing_loss:.4e}); "
            f"{self.train_windows} train / {self.val_windows} validation windows of {', '.join(self.hands)}; log {self.log}"
        )


def train(config: TrainConfig) -> TrainResult:
    """Trains one model; raises ValueError on data or settings it cannot use."""
    from tqdm import tqdm

    c = config
    if c.threads:
        torch.set_num_threads(c.threads)
        dexwm_py.set_num_threads(c.threads)
    torch.manual_seed(c.seed)
    if not (math.isfinite(c.state_noise) and c.state_noise >= 0):
        raise ValueError(f"state_noise must be a finite std in m, at least 0; got {c.state_noise}")
    paths, weights = parse_data(c.data)
    train_w, val, hands = load_windows(paths, c.task, c.seq, c.val_fraction, c.seed)
    if c.max_val_windows is not None and len(val) > c.max_val_windows:
        val = random.Random(c.seed + 1).sample(val, c.max_val_windows)
    net: torch.nn.Module
    if c.init:
        net = dm.load(c.init)
        if c.max_neighbors is not None and isinstance(net, dm.DPINet):
            # The cap changes the graph, not the weights: an uncapped model can be fine-tuned capped.
            net.config = replace(net.config, max_neighbors=c.max_neighbors)
        if c.rigid_planar is not None and isinstance(net, dm.DPINet):
            # Likewise the projection: a per-particle model can be fine-tuned through it.
            net.config = replace(net.config, rigid_planar=c.rigid_planar)
    elif c.arch == "pt":
        net = PointTransformer(PtConfig(hidden=c.hidden, k=c.k, length_scale=c.length_scale))
    else:
        base = dm.DpiConfig.pushing() if c.task == "pushing" else dm.DpiConfig()
        sizes: dict[str, Any] = {"hidden": c.hidden, "length_scale": c.length_scale, "max_neighbors": c.max_neighbors}
        if c.rigid_planar is not None:
            sizes["rigid_planar"] = c.rigid_planar
        net = dm.DPINet(dm.DpiConfig(**{**asdict(base), **sizes}))
    arch = "pt" if isinstance(net, PointTransformer) else "dpi"  # init keeps the file's
    if isinstance(net, dm.DPINet):
        net.kernels = c.kernels
    opt = torch.optim.Adam(net.parameters(), lr=c.lr)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=0.8, patience=3)
    baseline = float(np.nanmean([do_nothing_loss(w) for w in val])) if val else float("nan")
    log_path = c.log or c.out.with_suffix(".log.jsonl")
    c.out.parent.mkdir(parents=True, exist_ok=True)
    best = math.inf
    rng = random.Random(c.seed)
    noise_rng = np.random.default_rng(c.seed)
    records: list[dict[str, float]] = []
    with open(log_path, "w") as log:
        bar = tqdm(range(c.epochs), desc="epochs", disable=c.quiet)
        for epoch in bar:
            t0 = time.time()
            order = epoch_order([w.source for w in train_w], weights, rng)
            if c.max_windows:
                order = order[: c.max_windows]
            losses = []
            for start in range(0, len(order), c.batch):
                opt.zero_grad()
                batch = with_state_noise([train_w[i] for i in order[start : start + c.batch]], c.state_noise, noise_rng)
                loss = batch_loss(net, batch)
                loss.backward()  # type: ignore[no-untyped-call]
                opt.step()
                losses.append(loss.item())
            train_loss = float(np.mean(losses))
            val_loss = evaluate(net, val)
            sched.step(train_loss)
            record = {
                "epoch": epoch,
                "train_loss": train_loss,
                "val_loss": val_loss,
                "do_nothing_val_loss": baseline,
                "lr": opt.param_groups[0]["lr"],
                "seconds": time.time() - t0,
            }
            records.append(record)
            log.write(json.dumps(record) + "\n")
            log.flush()
            extra = {"task": c.task, "hands": hands, "epoch": epoch, "val_loss": val_loss, "arch": arch}
            score = val_loss if val else train_loss
            if score < best:
                best = score
                dm.save(net, c.out, extra=extra)
            dm.save(net, c.out.with_suffix(".last.safetensors"), extra=extra)
            if c.checkpoint_every and (epoch + 1) % c.checkpoint_every == 0:
                dm.save(net, c.out.with_name(f"{c.out.stem}.epoch{epoch:03d}.safetensors"), extra=extra)
            bar.set_postfix(train=f"{train_loss:.3e}", val=f"{val_loss:.3e}", base=f"{baseline:.3e}")
    return TrainResult(c.out, best, baseline, len(train_w), len(val), hands, log_path, records)


def parser() -> argparse.ArgumentParser:
    """The command line of `python -m dexwm_py.train`: the fields of TrainConfig, with its defaults."""
    d = TrainConfig
    p = argparse.ArgumentParser(prog="python -m dexwm_py.train", description=(__doc__ or "").split("\n\n")[0])
    p.add_argument(
        "--data",
        nargs="+",
        required=True,
        help="dexwm .mcap datasets, each PATH or PATH:WEIGHT (windows drawn per epoch: WEIGHT × the file's; default 1)",
    )
    p.add_argument("--task", choices=["pushing", "reshaping"], required=True)
    p.add_argument("--out", type=Path, required=True, help="output .safetensors (best validation loss)")
    p.add_argument(
        "--arch",
        choices=["dpi", "pt"],
        default=d.arch,
        help="model architecture: DPI-Net or the Point Transformer baseline (PyTorch only)",
    )
    p.add_argument("--k", type=int, default=d.k, help="pt: neighbours per particle")
    p.add_argument("--epochs", type=int, default=d.epochs)
    p.add_argument("--batch", type=int, default=d.batch, help="windows per optimiser step")
    p.add_argument("--seq", type=int, default=d.seq, help="rollout steps per training window")
    p.add_argument("--lr", type=float, default=d.lr)
    p.add_argument("--hidden", type=int, default=d.hidden)
    p.add_argument(
        "--length-scale",
        type=float,
        default=d.length_scale,
        help="network length units per metre (1: the authors' metres; 100: cm)",
    )
    p.add_argument(
        "--max-neighbors",
        type=int,
        default=d.max_neighbors,
        help="dpi: keep at most this many nearest incoming edges per particle from its own group; "
        "with --init, the loaded model's cap (default: every edge in the radii, or the loaded model's cap)",
    )
    p.add_argument(
        "--rigid-planar",
        action=argparse.BooleanOptionalAction,
        default=d.rigid_planar,
        help="dpi: project each predicted step onto a planar rigid motion of the object (the pushing box); "
        "default: on for pushing, off for reshaping, the loaded model's with --init",
    )
    p.add_argument("--val-fraction", type=float, default=d.val_fraction)
    p.add_argument(
        "--max-windows", type=int, default=d.max_windows, help="use at most this many training windows per epoch"
    )
    p.add_argument(
        "--max-val-windows",
        type=int,
        default=d.max_val_windows,
        help="validate on at most this many windows (drawn once with the seed)",
    )
    p.add_argument(
        "--checkpoint-every",
        type=int,
        default=d.checkpoint_every,
        help="also keep OUT.epochNNN.safetensors every N epochs (0: only the best and OUT.last)",
    )
    p.add_argument(
        "--init",
        type=Path,
        default=d.init,
        help="start from these weights (a .safetensors of this trainer; its architecture is kept)",
    )
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--threads", type=int, default=d.threads, help="torch and dexwm threads (default: all cores)")
    p.add_argument(
        "--kernels",
        choices=["rust", "torch"],
        default=d.kernels,
        help="DPI-Net's forward and backward: dexwm's Rust training kernels (default) or PyTorch's",
    )
    p.add_argument(
        "--state-noise",
        type=float,
        default=d.state_noise,
        help="std (m) of a per-particle offset added to each training window's object states, the recorded "
        "displacements kept as targets (0: none)",
    )
    p.add_argument(
        "--log", type=Path, default=d.log, help="loss log, one JSON object per epoch (default: OUT.log.jsonl)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def config_from_args(argv: list[str] | None = None) -> TrainConfig:
    """A TrainConfig from command-line arguments."""
    args = parser().parse_args(argv)
    values: dict[str, Any] = vars(args)
    return TrainConfig(**{f.name: values[f.name] for f in fields(TrainConfig)})


def main(argv: list[str] | None = None) -> int:
    config = config_from_args(argv)
    try:
        result = train(config)
    except ValueError as e:
        raise SystemExit(f"python -m dexwm_py.train: error: {e}") from e
    print(result.line())
    return 0


if __name__ == "__main__":
    sys.exit(main())
