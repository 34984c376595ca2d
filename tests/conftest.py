"""Test-wide setup."""

import os

# MuJoCo picks its OpenGL backend at first import; the tests render headless.
os.environ.setdefault("MUJOCO_GL", "egl")
