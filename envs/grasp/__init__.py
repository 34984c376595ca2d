"""Grasp and place: the Robotiq 2F-85, the reagent bottles, the rack (SPEC section 8, revision 2).

The paper's UR5e experiment plans the path in the plane and grasps and
releases the reagent in 3-D at the regions it visits. This module holds what
that adds to a UR5e task:

**Objects of a task** (task file ``[objects]``, :func:`task_objects`)::

    [objects]
    bottles = ["A", "B"]   # regions with a reagent bottle standing at their centre
    rack = "G"             # the region with the rack; its slot is at the centre

**Scene** (:func:`add_objects`, called by :func:`pibb_tl.envs.scene.build_spec`):

* the **Robotiq 2F-85** of MuJoCo Menagerie (``pibb_tl/assets/robotiq_2f85``,
  unmodified) attached to the flange site ``attachment_site`` with
  :meth:`mujoco.MjSpec.attach`; its names get the prefix ``gripper/``
  (actuator :data:`GRIPPER_ACTUATOR`, 0 = open .. 255 = closed; site
  :data:`PINCH_SITE` between the finger pads, 0.156 m beyond the flange).
  Menagerie's contact options for it (elliptic friction cones,
  ``impratio = 10``) become the scene's, and the physics step is at most
  :data:`PHYSICS_STEP` (4 ms, a divisor of the task's ``dt``).
* a **reagent bottle** per bottle region, named ``bottle/<region>``: a free
  body, a cylinder of radius :data:`BOTTLE_RADIUS` and height
  :data:`BOTTLE_HEIGHT`, mass :data:`BOTTLE_MASS` (a 100 ml glass reagent
  bottle, filled), standing on the table at the region's centre.
* the **rack** at the rack region's centre: a base plate and four walls
  around a square slot :data:`RACK_CLEARANCE` wider than the bottle on each
  side, static (welded to the world).

Collision bits: the finger pads (``contype = 2``) touch the bottles and the
obstacles; the gripper's other parts (``contype = 4``) touch the obstacles
only; neither touches the arm or another part of the gripper (``conaffinity =
0``; the obstacles get ``conaffinity |= 6``, the bottles' ``|= 2``). A grasp is
made by the pads alone, the linkage's meshes never jam on the bottle, and the
step costs about 10 % less than with every pair tested. The table, the floor
and the rack touch the bottles only (``contype = 0``, ``conaffinity = 8``, the
bottles' ``contype |= 8``): the primitives keep the gripper far above them and
the table's implicit conjunct keeps the arm off the table. In these scenes the
obstacles stand on a static body of their own, ``obstacles``, not on the world
body, which MuJoCo tests against every moving body at every step. With the
base and the upper arm, which cannot touch, excluded (:mod:`pibb_tl.envs.scene`),
a step costs 9 % less again, the episodes the same bit for bit but where the
arm pushes on an obstacle (docs/benchmarks.md, "Cheaper physics"). Bodies at
rest sleep (``mjENBL_SLEEP``): a bottle standing untouched costs no collision
or constraint work until the gripper reaches it. All the gripper's collision
geoms count in the whole-robot clearance to the obstacles.

**Primitives** (:func:`schedule`): the DMP path at plane height is the only
thing PI^BB learns. The episode runs it, and

* at the first visit of a region holding a bottle (the first one visited),
  at the sample of that visit nearest the bottle, a **grasp**: approach
  (plane height, to above the bottle), descend (to the grasp height, the
  pads :data:`GRASP_BELOW_TOP` below the bottle's top), close, lift (back to
  plane height), return (to the path's sample);
* at the first visit of the rack region after the grasp, at the sample of
  that visit nearest the slot, a **place**: approach, descend (the bottle's
  bottom :data:`PLACE_GAP` above the slot's floor), open, retreat (to plane
  height), return.

Each move is a minimum-jerk Cartesian segment through the same IK tracker,
sampled at the task's control rate, the tool held pointing down; the
approach leaves the path, and the return joins it again, with the path's
velocity there (a quintic with those end velocities), so that the arm is not
jerked to a stop and back to speed; the bottle is held by the pads' contact
friction only (no weld). The durations
(:data:`TIMING`, seconds):

========  =======  =====  ====  ====  =======  ======
approach  descend  close  lift  open  retreat  return
0.16      0.4      0.2    0.4   0.16  0.4      0.16
========  =======  =====  ====  ====  =======  ======

A grasp takes 1.32 s, a place 1.28 s of simulated time, on top of the DMP's
duration (66 and 64 control steps at the reagent task's 50 Hz). The moves
are short (at most the region's radius across, the 0.13 m from the plane
down to the bottle); the gripper closes on the bottle in 0.2 s. The vertical
moves are timed for the arm, not the gripper: near the base (at B) a 0.13 m
descent turns wrist 1 by about 0.8 rad, and in 0.4 s it turns at most
2.1 rad/s, two thirds of the UR5e's joint speed limit (180 deg/s; in 0.24 s
it would exceed it). Measured on the reagent task's hand-made and learned
paths (tests/test_grasp.py): the bottle moves at most 7 mm in the pads and
tilts at most 3 degrees. An
episode with both primitives costs about three times the bare arm's on
the same path (the gripper's linkage and its contacts with the bottle; see
:data:`PHYSICS_STEP`).

The visits are found on the **planned** path (the primitives are planned
before the physics runs, like the rest of the episode); the
tracking error (below a few millimetres) makes no difference except for a
path that grazes a region's border. During a primitive the path's time
stands still: the formula is evaluated on the DMP's samples, and every
obstacle clearance measured during the primitive counts at the sample where
it was inserted (the smallest), so ``G !O`` covers the primitives too.

**Outcome** (:func:`outcome`): from the simulated states,

* ``grasped``: the bottle (its region's name) held at the end of the lift, or
  None;
* ``dropped``: the grasped bottle moved more than :data:`HOLD_TOLERANCE`
  relative to the pads before the place opened the gripper (or before the
  episode ended);
* ``placed``: at the end, a bottle stands in the slot: its axis within
  :data:`PLACE_TOLERANCE` of the slot's centre, its bottom within
  :data:`PLACE_HEIGHT_TOLERANCE` of the floor, tilted less than
  :data:`PLACE_TILT_DEG`, and the gripper open and above it;
* ``bottle_tilt_max`` (degrees) and ``bottle_slip_max`` (m): the grasped
  bottle's largest tilt over the episode and largest motion relative to the
  pads while held;
* ``disturbed``: the bottles other than the fetched one that moved more than
  :data:`DISTURB_TOLERANCE` from where they stood or tilted more than
  :data:`DISTURB_TILT_DEG` (knocked by the arm, the gripper or the carried
  bottle), sorted by name.

The reagent task is solved when its formula is satisfied, the bottle is
placed and no other bottle is disturbed. The formula need not name the other
bottles: a path may pass over one (the plane height carries the held
bottle's bottom over the others' tops), and "solved" checks that it did so
without touching it.
"""

from __future__ import annotations

# The experiment's three parts, one module each; this package's face is
# their one public face (the envs, the tests and the docs use ``grasp.<name>``).
# Each module lists its public names once, in its __all__; the face takes them whole.
from . import _objects, _outcome, _primitives
from ._objects import *  # noqa: F403
from ._outcome import *  # noqa: F403
from ._primitives import *  # noqa: F403

__all__ = [*_objects.__all__, *_primitives.__all__, *_outcome.__all__]
