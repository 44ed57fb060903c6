"""Which DPI-Net width to plan with on this machine: one trained model
widened without changing what it computes (`scripts/widen_model.py`) and each
width fine-tuned the same way on the same data (the same seed, windows and
optimiser steps; the base width is fine-tuned too), then for each its
held-out rollout error over a whole skill (8 model steps, as a multiple of
predicting no motion) and the time of one quick-preset planning update with
it alone. Prints the markdown table of docs/models.md ("Width") and writes it
as JSON beside the models.

    python scripts/width_curve.py --out runs/width --init models/reshaping_chain.safetensors \
        --data out/v5/*_reshape.mcap --held-out out/v5/test_chain_ability.mcap ...

Models already in --out (cWIDTH.safetensors) are kept, so an interrupted curve
resumes; `--epochs` and `--max-windows` set the fine-tuning budget of each.
(Trained from scratch for the same budget, widths 32, 64 and 96 did not leave
predicting no motion: best validation 0.83-0.93x.)
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from tqdm import tqdm

ROOT = Path(__file__).resolve().parent.parent


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("--out", type=Path, required=True, help="folder of the models and results")
    p.add_argument("--data", nargs="+", type=Path, required=True, help="training datasets (.mcap)")
    p.add_argument("--held-out", nargs="+", type=Path, required=True, help="held-out datasets (.mcap)")
    p.add_argument("--init", type=Path, required=True, help="the trained model every width starts from")
    p.add_argument("--widths", nargs="+", type=int, default=[64, 96, 150])
    p.add_argument("--epochs", type=int, default=3)
    p.add_argument("--max-windows", type=int, default=1000)
    p.add_argument("--seed", type=int, default=5)
    p.add_argument("--horizon", type=int, default=8, help="rollout steps of the held-out error (a skill: 8)")
    p.add_argument("--target", type=Path, default=ROOT / "examples" / "targets" / "X.ply")
    p.add_argument("--dexwm", default=str(ROOT / "target" / "release" / "dexwm"), help="the dexwm binary")
    a = p.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for width in tqdm(a.widths, desc="widths"):
        model = a.out / f"c{width}.safetensors"
        log = a.out / f"c{width}.log.jsonl"
        train_s = None
        if not model.exists():
            start = time.perf_counter()
            init = a.out / f"c{width}_init.safetensors"
            widen = [sys.executable, str(ROOT / "scripts" / "widen_model.py"), str(a.init), "--hidden", str(width)]
            subprocess.run([*widen, "--out", str(init)], check=True)
            train(model, log, a.data, init, a.epochs, a.max_windows, a.seed)
            train_s = time.perf_counter() - start
        errors = {f.stem: held_out(a.dexwm, model, f, a.horizon) for f in a.held_out}
        epochs = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
        rows.append(
            {
                "width": width,
                "model": str(model),
                "train_seconds": train_s if train_s is not None else sum(e["seconds"] for e in epochs),
                "best_val_ratio": min(e["val_loss"] / e["do_nothing_val_loss"] for e in epochs),
                "held_out": errors,
                "update_seconds": update_seconds(a.dexwm, model, a.target),
            }
        )
    (a.out / "width_curve.json").write_text(json.dumps(rows, indent=2))
    print(table(rows, [f.stem for f in a.held_out], a.horizon))
    return 0


def train(model: Path, log: Path, data: list[Path], init: Path, epochs: int, windows: int, seed: int) -> None:
    """The recipe: the chained fine-tune's (3-step windows, batch 8, Adam 3e-4) from `init`."""
    cmd = [sys.executable, "-m", "dexwm_py.train", "--data", *map(str, data), "--task", "reshaping"]
    cmd += ["--init", str(init), "--out", str(model), "--epochs", str(epochs), "--max-windows", str(windows)]
    cmd += ["--max-val-windows", "400", "--batch", "8", "--seq", "3", "--lr", "3e-4"]
    cmd += ["--seed", str(seed), "--threads", "2", "--log", str(log), "--quiet"]
    subprocess.run(cmd, check=True)


def held_out(dexwm: str, model: Path, data: Path, horizon: int) -> dict[str, float]:
    """The H-step MSE over the dataset's hands, and predicting no motion's."""
    cmd = [dexwm, "eval", "--model", str(model), "--data", str(data), "--horizon", str(horizon), "--json"]
    report: dict[str, Any] = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    key = f"{horizon}_step"
    mse = statistics.fmean(h[key]["mse"] for h in report.values())
    still = statistics.fmean(h["do_nothing"][key]["mse"] for h in report.values())
    return {"mse": mse, "do_nothing": still, "ratio": mse / still}


def update_seconds(dexwm: str, model: Path, target: Path) -> float:
    """Wall-clock seconds of one quick-preset update toward `target` with `model` alone."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [dexwm, "plan", "--target", str(target), "--model", str(model), "--max-skills", "1", "--quiet"]
        subprocess.run([*cmd, "--out", tmp], check=True, capture_output=True)
        summary = json.loads((Path(tmp) / "summary.json").read_text())
    return float(summary["seconds_per_update"][0])


def table(rows: list[dict[str, Any]], sets: list[str], horizon: int) -> str:
    head = " | ".join(sets)
    lines = [
        f"| width | training (s) | best validation (× no motion) | {head} | mean | quick update (s) |",
        "|---|---|---|" + "---|" * len(sets) + "---|---|",
    ]
    for r in rows:
        ratios = [r["held_out"][s]["ratio"] for s in sets]
        cells = " | ".join(f"{x:.2f}×" for x in ratios)
        lines.append(
            f"| {r['width']} | {r['train_seconds']:.0f} | {r['best_val_ratio']:.2f}× | {cells} | "
            f"{statistics.fmean(ratios):.2f}× | {r['update_seconds']:.1f} |"
        )
    lines.append(f"\n({horizon}-step MSE on each held-out set as a multiple of predicting no motion.)")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
