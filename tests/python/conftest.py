"""Shared fixtures: small datasets written through dexwm_py itself."""

from __future__ import annotations

import importlib.util
import os
import shutil
import sys
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import dexwm_py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def script(request: pytest.FixtureRequest) -> ModuleType:
    """The script a test module is named after, loaded from its file: scripts/NAME.py for test_NAME.py."""
    name = Path(str(request.path)).stem.removeprefix("test_")
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # a dataclass of the script looks its module up there
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def stand_in() -> Callable[[Path, str], Path]:
    """Writes a stand-in for the dexwm binary, for tests of the scripts that drive it:
    `stand_in(folder, body)` is Python that has `a` (its argv), `json` and `out` (the
    `--out` folder, created) at hand, then runs `body`."""

    def write(folder: Path, body: str) -> Path:
        fake = folder / "dexwm"
        header = "#!/usr/bin/env python3\nimport json, sys\nfrom pathlib import Path\n"
        header += "a = sys.argv\nout = Path(a[a.index('--out') + 1])\nout.mkdir(parents=True)\n"
        fake.write_text(header + body)
        fake.chmod(0o755)
        return fake

    return write


@pytest.fixture
def dexwm_exe() -> str:
    """The `dexwm` binary: $DEXWM_BIN, the workspace's build (the test command builds it), or one on PATH."""
    for p in [
        os.environ.get("DEXWM_BIN"),
        ROOT / "target/debug/dexwm",
        ROOT / "target/release/dexwm",
        shutil.which("dexwm"),
    ]:
        if p and Path(p).exists():
            return str(p)
    pytest.skip("no dexwm binary (cargo build -p dexwm-cli)")


def make_episode(rng: np.random.Generator, steps: int, n_hand: int, n_object: int, dof: int) -> dict[str, np.ndarray]:
    return {
        "hand": rng.standard_normal((steps, n_hand, 3)).astype(np.float32),
        "object": rng.standard_normal((steps, n_object, 3)).astype(np.float32),
        "q": rng.standard_normal((steps, dof)).astype(np.float32),
        "u": rng.standard_normal((steps, dof)).astype(np.float32),
        "particle_action": rng.standard_normal((steps, n_hand, 3)).astype(np.float32),
    }


@pytest.fixture
def dataset(tmp_path: Path) -> tuple[Path, list[dict[str, np.ndarray]]]:
    """Three episodes of two hands, with an attachment."""
    rng = np.random.default_rng(0)
    path = tmp_path / "d.mcap"
    episodes = []
    with dexwm_py.DatasetWriter(path) as w:
        w.attach("hands/leap/hand.urdf", "application/xml", b"<robot name='leap'/>")
        for e, (hand, task, dof) in enumerate(
            [("leap", "pushing", 16), ("ability", "reshaping", 6), ("leap", "pushing", 16)]
        ):
            arrays = make_episode(rng, steps=4 + e, n_hand=50, n_object=100, dof=dof)
            w.begin_episode(
                hand=hand,
                task=task,
                domain="sim",
                joint_names=[f"j{i}" for i in range(dof)],
                n_hand=50,
                n_object=100,
                object_correspondence=True,
                step_dt=0.1,
                seed=e,
                params={"episode": e, "box": [0.1, 0.1, 0.1]},
            )
            for t in range(4 + e):
                w.write_step(*(arrays[k][t] for k in ("hand", "object", "q", "u", "particle_action")))
            w.end_episode()
            episodes.append(arrays)
    return path, episodes
