"""The paper's studies as commands: Q1, embodiment scaling, Q2, the
co-training recipe, and Q3, model-based control:

    python -m dexwm_py.studies scaling [--preset small|paper] [--config c.toml] [--out runs/scaling]
                                       [--workers 2] [--ray local|ADDRESS]
    python -m dexwm_py.studies cotrain [same options]                       (see `cotrain --help`)
    python -m dexwm_py.studies control [same options]                       (see `control --help`)

Each study is a module (`scaling`, `cotrain`, `control`) with a typed config
whose fields are the keys of `--config`; `common` holds the worker pool, the
resumable run records, the training call and the interval summaries.
"""

from __future__ import annotations

import sys

from dexwm_py.studies import control, cotrain, scaling
from dexwm_py.studies.common import ROBOT_HANDS
from dexwm_py.studies.control import ControlConfig, control_model_specs
from dexwm_py.studies.cotrain import CotrainConfig, cotrain_runs
from dexwm_py.studies.scaling import Run, ScalingConfig, plan_runs

__all__ = [
    "ROBOT_HANDS",
    "ControlConfig",
    "CotrainConfig",
    "Run",
    "ScalingConfig",
    "control_model_specs",
    "cotrain_runs",
    "main",
    "plan_runs",
]


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    studies = {"scaling": scaling.run, "cotrain": cotrain.run, "control": control.run}
    if not argv or argv[0] not in studies:
        print(
            f"usage: python -m dexwm_py.studies {{{'|'.join(studies)}}} [options]  (--help after the study)",
            file=sys.stderr,
        )
        return 2
    return studies[argv[0]](argv[1:])
