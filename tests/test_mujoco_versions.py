"""What must not move between the lowest and the newest MuJoCo that pyproject allows.

CI (``.ci/run``) runs this file, with the env, tracker, model, dm_control
and export tests, in a second virtual environment at the other end of the
range (``mujoco==4.0.1`` with ``dm-control==1.0.52``, or the newest
releases), and sets ``PIBB_TL_REFERENCE_PYTHON`` to the main venv's
interpreter: the reagent's learned theta
(``tests/data/ur5e-reagent-learned-theta.npy``, the one
``tests/test_export.py`` exports) must have the same robustness under both
(measured: 0.03444244269930598 on 4.0.1 and on 4.1.0, every digit; the
smoothed robustness agrees to 1e-8).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import json
import subprocess
from pathlib import Path

import mujoco
import pytest

ROOT = Path(__file__).resolve().parents[1]
THETA = ROOT / "tests" / "data" / "ur5e-reagent-learned-theta.npy"
REFERENCE = os.environ.get("PIBB_TL_REFERENCE_PYTHON")

_EPISODE = f"""
import json, os
os.environ.setdefault("MUJOCO_GL", "egl")
import gymnasium as gym, mujoco, numpy as np
import pibb_tl
env = gym.make("pibb_tl/UR5eDMP-v0", task="ur5e-reagent")
env.reset(seed=0)
info = env.step(np.load({str(THETA)!r}))[4]
print(json.dumps({{"mujoco": mujoco.__version__, "robustness": info["robustness"],
                  "solved": info["solved"], "grasped": info["grasped"]}}))
"""


def _episode(python: str) -> dict:
    out = subprocess.run([python, "-c", _EPISODE], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_the_learned_reagent_theta_solves_the_task_on_this_mujoco() -> None:
    import gymnasium as gym
    import numpy as np

    import pibb_tl  # noqa: F401 - registers the ids

    env = gym.make("pibb_tl/UR5eDMP-v0", task="ur5e-reagent")
    env.reset(seed=0)
    info = env.step(np.load(THETA))[4]
    env.close()
    assert info["solved"] and info["grasped"] == "B" and info["robustness"] > 0, mujoco.__version__


@pytest.mark.skipif(not REFERENCE, reason="CI's second venv names the main venv's python in PIBB_TL_REFERENCE_PYTHON")
def test_the_learned_reagent_theta_has_the_same_robustness_on_both_ends_of_the_range() -> None:
    import sys

    here, there = _episode(sys.executable), _episode(REFERENCE)
    assert here["mujoco"] == mujoco.__version__ and there["mujoco"] != here["mujoco"]
    assert here["solved"] and there["solved"] and here["grasped"] == there["grasped"] == "B"
    # MuJoCo's releases change the last digits of the physics (4.0.1 against 4.2.0: 6e-9 m on this
    # episode): what must hold across the range is the verdict, the bottle, and the robustness to a
    # micrometre, far below any task's margin and the 1 cm tracking bound
    assert here["robustness"] == pytest.approx(there["robustness"], rel=0.0, abs=1e-6), (here, there)
