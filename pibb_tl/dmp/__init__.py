"""Discrete dynamic movement primitives: the :class:`DMP` (rollouts, least-squares ``fit``), its exact
linear system (``_system``) and the checks of its array arguments (``_inputs``).
"""

from __future__ import annotations

from ._inputs import checked_theta, endpoints, forcing_scale, resampled_demo
from ._primitive import DMP, ImmobileDimensionWarning, MAX_GAIN, SCALINGS
from ._system import DMPRollout, Response, basis_layout, build_response, expm, normalised_basis

__all__ = [
    "DMP",
    "DMPRollout",
    "ImmobileDimensionWarning",
    "MAX_GAIN",
    "Response",
    "SCALINGS",
    "basis_layout",
    "build_response",
    "checked_theta",
    "endpoints",
    "expm",
    "forcing_scale",
    "normalised_basis",
    "resampled_demo",
]
