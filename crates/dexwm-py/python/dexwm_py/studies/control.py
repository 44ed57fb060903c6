"""Q3, model-based control: closed-loop reshaping toward the letter targets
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
Table I). Results: results.csv, summary.csv, control.png, report.md.

    python -m dexwm_py.studies control [--preset small|paper] [--config c.toml] [--out runs/control]
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from dexwm_py.studies.common import (
    ROBOT_HANDS,
    configured,
    pyplot,
    run_all,
    save_config,
    save_figure,
    save_run,
    save_tables,
    study_arguments,
    updated,
    with_intervals,
)
from dexwm_py.studies.cotrain import CotrainConfig, CotrainRun, cotrain_data, cotrain_job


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
    preset: Literal["quick", "paper"] = "quick"
    max_skills: int = 4
    samples: int | None = None
    iterations: int | None = None
    # The known-dynamics reference: hands planned with the simulator as the model, and trials per letter.
    # A simulated skill costs about 2.4 s on one core (one of the default learned model: 40 ms).
    simulator_hands: list[str] = field(default_factory=lambda: ["ability"])
    simulator_trials: int = 1

    @staticmethod
    def preset_named(name: str) -> ControlConfig:
        if name == "small":
            return ControlConfig()
        if name == "paper":
            # The paper planner tries 5,000 candidates of 4 skills per update: 13 core-hours with the simulator.
            return ControlConfig(
                trials=5,
                real_episodes=200,
                steps=None,
                epochs=60,
                hidden=150,
                batch=16,
                lr=1e-4,
                length_scale=1.0,
                max_windows=None,
                threads=2,
                preset="paper",
                max_skills=6,
                simulator_hands=[],
            )
        raise ValueError(f"preset: unknown {name!r}; use small or paper")

    def updated(self, table: dict[str, Any]) -> ControlConfig:
        return updated(self, table)

    def cotrain_config(self) -> CotrainConfig:
        """The data and training settings, in the co-training study's terms."""
        return CotrainConfig(
            real_hand=self.real_hand,
            sim_hands=self.sim_hands,
            real_episodes=self.real_episodes,
            real_test_episodes=2,
            ratios=[self.sim_ratio],
            sim_only=False,
            seeds=[0],
            steps=self.steps,
            reshaping=self.reshaping,
            horizon=1,
            epochs=self.epochs,
            hidden=self.hidden,
            batch=self.batch,
            seq=self.seq,
            lr=self.lr,
            length_scale=self.length_scale,
            max_windows=self.max_windows,
            threads=self.threads,
        )


CONTROL_MODELS = {"human_only": 0.0, "cotrained": None}  # None: the config's sim_ratio
SIMULATOR = "simulator"  # the known-dynamics reference's model column


@dataclass(frozen=True)
class ControlTrial:
    """One closed loop of the study."""

    id: str
    model: str  # a CONTROL_MODELS name, or SIMULATOR
    hand: str
    letter: str
    trial: int  # also the planner's seed


def control_model_specs(c: ControlConfig) -> list[CotrainRun]:
    if c.sim_ratio <= 0 or abs(2 * c.sim_ratio - round(2 * c.sim_ratio)) > 1e-9:
        raise ValueError(f"sim_ratio: {c.sim_ratio} is not a positive multiple of 0.5")
    ratios = {name: c.sim_ratio if r is None else r for name, r in CONTROL_MODELS.items()}
    return [CotrainRun(f"model__{name}", name, r, True, int(round(2 * r)), 0) for name, r in ratios.items()]


def control_trial(spec: ControlTrial, c: dict[str, Any], models: dict[str, str], out: str) -> dict[str, Any]:
    import dexwm_py

    cfg, root = ControlConfig(**c), Path(out)
    started = time.time()
    dexwm_py.set_num_threads(cfg.threads)
    target = dexwm_py.letter_target(spec.letter)
    known = spec.model == SIMULATOR
    summary = dexwm_py.plan_reshaping(
        target,
        hand=spec.hand,
        model=None if known else models[spec.model],
        preset=cfg.preset,
        max_skills=cfg.max_skills,
        samples=cfg.samples,
        iterations=cfg.iterations,
        seed=spec.trial,
        dynamics="simulator" if known else "model",
    )
    return save_run(
        root,
        {
            "id": spec.id,
            "model": spec.model,
            "hand": spec.hand,
            "letter": spec.letter,
            "trial": spec.trial,
            "start_cd": summary["start"]["cd"],
            "start_emd": summary["start"]["emd"],
            "cd": summary["end"]["cd"],
            "emd": summary["end"]["emd"],
            "cd_emd": summary["end"]["total"],
            "success": bool(summary["success"]),
            "skills": int(summary["skills"]),
            "seconds": round(time.time() - started, 1),
        },
    )


def control_summary(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    rows = []
    # Each (model, hand)'s letters in the order of the trials, then its aggregate.
    groups: list[tuple[str, str, str]] = []
    for m, h in dict.fromkeys((r["model"], r["hand"]) for r in results):
        letters = dict.fromkeys(r["letter"] for r in results if (r["model"], r["hand"]) == (m, h))
        groups += [(m, h, letter) for letter in letters] + [(m, h, "all")]
    for model, hand, letter in groups:
        g = [
            r
            for r in results
            if r["model"] == model and r["hand"] == hand and (letter == "all" or r["letter"] == letter)
        ]
        row = with_intervals(
            {"model": model, "hand": hand, "letter": letter}, g, ["start_cd", "start_emd", "cd", "emd", "cd_emd"]
        )
        row["success_rate"] = float(np.mean([x["success"] for x in g]))
        rows.append(row)
    return rows


def control_label(model: str) -> str:
    return "simulator (known dynamics)" if model == SIMULATOR else model.replace("_", " ")


def control_plot(path: Path, summary: list[dict[str, Any]], results: list[dict[str, Any]]) -> None:
    """Mean final CD + EMD per (hand, letter) and model as bars, each trial as a dot, the
    start and the success threshold as lines; log axis (the failures span a decade)."""
    plt = pyplot()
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
    starts = [
        next(r["start_cd_mean"] + r["start_emd_mean"] for r in rows if (r["hand"], r["letter"]) == cell)
        for cell in cells
    ]
    ax.scatter(np.arange(len(cells)), starts, marker="_", s=400, color="tab:red", label="start", zorder=4)
    ax.axhline(0.0125, color="grey", linestyle="--", linewidth=1, label="success threshold")
    ax.set_yscale("log")
    ax.set_xticks(np.arange(len(cells)), [f"{h}\n{letter}" for h, letter in cells], fontsize=8)
    ax.set_ylabel("final CD + EMD to the letter (m)")
    ax.legend(fontsize=8)
    save_figure(fig, path)


def control_report(
    path: Path,
    c: ControlConfig,
    summary: list[dict[str, Any]],
    models: list[dict[str, Any]],
    argv: list[str],
    results: list[dict[str, Any]],
) -> None:
    minutes = sum(float(r["seconds"]) for r in results + models) / 60
    reference = (
        f" Reference: the same planner predicting with the simulator itself (known dynamics) on "
        f"{', '.join(c.simulator_hands)}, {c.simulator_trials} trial(s) per letter: what the skills and the "
        f"planner's budget reach at best."
        if c.simulator_hands
        else ""
    )
    lines = [
        "# Model-based control (Q3)",
        "",
        f"`python -m dexwm_py.studies {' '.join(argv)}`: {len(models)} models, {len(results)} closed-loop trials, "
        f"{minutes:.0f} worker-minutes.",
        "",
        f"Models: DPI-Net width {c.hidden}, {c.epochs} epochs of at most {c.max_windows} windows, on "
        f"{c.real_episodes} pseudo-real episodes of the {c.real_hand} hand (human only) or those plus "
        f"{c.sim_ratio:g}x as many simulated episodes of {', '.join(c.sim_hands)} (co-trained). "
        f"Planner: preset {c.preset}, at most {c.max_skills} skills per trial; {c.trials} trial(s) per letter."
        + reference,
        "",
        "Held-out one-step CD + EMD of the models on pseudo-real episodes: "
        + ", ".join(f"{m['kind'].replace('_', ' ')} {m['cd_emd_1']:.4f}" for m in models)
        + ".",
        "",
        "![control](control.png)",
        "",
        "| model | hand | letter | trials | start CD + EMD | final CD | final EMD | final CD + EMD | success |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in summary:
        lines.append(
            f"| {control_label(r['model'])} | {r['hand']} | {r['letter']} | {r['n']} | "
            f"{r['start_cd_mean'] + r['start_emd_mean']:.4f} | {r['cd_mean']:.4f} | {r['emd_mean']:.4f} | "
            f"{r['cd_emd_mean']:.4f} ± {r['cd_emd_ci95']:.4f} | {100 * r['success_rate']:.0f} % |"
        )
    path.write_text("\n".join(lines) + "\n")


def run(argv: list[str]) -> int:
    a = study_arguments("control", __doc__ or "", "ControlConfig", argv)
    c = configured(ControlConfig.preset_named, a)
    unknown = sorted(set(c.letters) - {"X", "R", "T", "A"})
    if unknown or c.trials < 1 or c.simulator_trials < 1:
        raise SystemExit(
            f"config: letters must be among X, R, T, A (got {unknown}), trials and simulator_trials at least 1"
        )
    save_config(a.out, c)
    training = c.cotrain_config()
    files = cotrain_data(a.out, training)
    model_specs = control_model_specs(c)
    trained = run_all(
        model_specs, cotrain_job, (asdict(training), files, str(a.out)), a.out, a.workers, a.ray, c.threads, a.quiet
    )
    models = {m["kind"]: str(a.out / "models" / f"{m['id']}.safetensors") for m in trained}

    def trial(m: str, h: str, letter: str, t: int) -> ControlTrial:
        return ControlTrial(f"trial__{m}__{h}__{letter}__t{t}", m, h, letter, t)

    specs = [trial(m, h, x, t) for m in CONTROL_MODELS for h in c.hands for x in c.letters for t in range(c.trials)]
    specs += [
        trial(SIMULATOR, h, x, t) for h in c.simulator_hands for x in c.letters for t in range(c.simulator_trials)
    ]
    results = run_all(
        specs, control_trial, (asdict(c), models, str(a.out)), a.out, a.workers, a.ray, c.threads, a.quiet
    )
    summary = control_summary(results)
    control_plot(a.out / "control.png", summary, results)
    control_report(a.out / "report.md", c, summary, trained, ["control", *argv], results)
    return save_tables(a, results, summary, "control.png", "trials")
