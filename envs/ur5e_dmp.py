"""The simulated UR5e environment ``pibb_tl/UR5eDMP-v0`` (SPEC sections 8, 9).

One step = one episode (the contract of :mod:`pibb_tl.envs.base`): the DMP
trajectory of the action ``theta`` is the end-effector plan; for a planar task
(dimension 2) its x-y points are lifted to the plane ``z = task.plane_height``
(world metres: the robot base is at the origin, the table top at z = 0), for a
3-D task they are used as they are. A :class:`~pibb_tl.envs.arm.CartesianTracker`
executes the plan on the UR5e in MuJoCo at the task's control rate (``task.dt``;
``task.dt / model.opt.timestep`` physics steps per control step), orientation
held pointing down. The formula is evaluated on the **achieved** motion:
regions (places) on the end-effector path, obstacles on the whole arm (the
smaller of the end effector's signed distance and the arm's collision
clearance, ``mj_geomDistance``), unless the task file measures an obstacle
on the end effector only (``measured_on = "end_effector"``). So
``satisfied`` is never true while any link touches an obstacle of the formula.

``info`` adds to the base environment's keys:

=========================  ====================================================
``trajectory``             ``(T, D)`` achieved end-effector path in task
                           coordinates (x-y for a planar task) (m)
``planned_trajectory``     ``(T, D)`` the DMP output (m)
``ee_positions``           ``(T, 3)`` achieved ``attachment_site`` positions (m)
``planned_ee_positions``   ``(T, 3)`` the tracked targets (m)
``joint_positions``        ``(T, 6)`` achieved arm joint angles (rad)
``tracking_errors``        ``(T,)`` ``|achieved - planned|`` per control step (m)
``tracking_error_max``     max ``|achieved - planned|`` over the episode (m)
``tracking_error_mean``    mean of the same (m)
``joint_limit_hits``       control steps whose IK solution sat on a joint limit
``ik_failures``            control steps whose target was out of reach
``contacts``               arm-obstacle contacts summed over the control steps
``clearances``             obstacle name -> ``(T,)`` signed distance (m) from the
                           arm's collision geometry to it, capped at twice the
                           task's feature size; with the end effector's own
                           distance it decides the obstacle atoms
                           (``robustness``, ``satisfied``: the whole robot)
``unreachable``            True when any target was out of reach
``solved``                 the task's success: ``satisfied``, the tracking
                           error at most :data:`TRACKING_ERROR_BOUND`, no
                           joint-limit hit, no contact of any kind (obstacles,
                           table), no joint over its speed limit, and for a
                           task with objects also ``placed`` with no bottle
                           ``disturbed``
``table_clearance``        ``(T,)`` the robot's signed distance (m) from the
                           table top (every link and the gripper; the finger
                           pads only outside the grasp and place primitives),
                           measured up to the task's margin, ``inf`` beyond
``table_contacts``         samples at which the robot is in the table
``self_clearance``         ``(T,)`` the penetration (m, negative) of two links
                           of the robot that touch, ``inf`` where none do
``self_contacts``          samples at which two links of the robot touch
``joint_speed_max``        the fastest joint speed of the executed motion (rad/s)
``joint_speed_violations`` executed steps with a joint over
                           :data:`JOINT_SPEED_LIMIT`
``joint_speed_limit``      :data:`JOINT_SPEED_LIMIT` (rad/s)
``joint_speed_margin``     the speed conjunct (m), see "What satisfied means"
``implicit_robustness``    the implicit conjuncts (m): ``min(table clearance,
                           self clearance, speed margin)``, see "What
                           satisfied means"
``fidelity``               ``"physics"``, ``"kinematic"`` or ``"plan"``
=========================  ====================================================

A task with ``[objects]`` (the reagent tasks: bottles, a rack;
:mod:`pibb_tl.envs.grasp`) has the Robotiq 2F-85 on the flange, and its
episodes run the grasp and place primitives inside the DMP path. The arrays
above keep one row per DMP sample (``T``), the clearances of the primitives
folded into the sample where they were inserted; ``info`` adds:

=========================  ====================================================
``grasped``                the bottle held after the grasp (its region's
                           name), or None
``placed``                 a bottle stands in the rack's slot at the end
``dropped``                the grasped bottle slipped out before its release
``bottle_tilt_max``        the fetched bottle's largest tilt (degrees; None
                           when no grasp ran)
``bottle_slip_max``        its largest motion relative to the pads while held
                           (m; None when no grasp ran)
``disturbed``              the other bottles (names, sorted) that were moved
                           or tipped: knocked by the arm, the gripper or the
                           carried bottle (:data:`~pibb_tl.envs.grasp.DISTURB_TOLERANCE`)
``executed``               :class:`~pibb_tl.envs.grasp.Executed`: every
                           executed control step, primitives included (the
                           flange, the arm's joints, the targets, the gripper
                           commands, the phases, the step of each DMP sample); one object, so
                           that a vector env can gather episodes of different
                           lengths
=========================  ====================================================

**What satisfied means.** Every UR5e task has three implicit conjuncts beside
its formula, so ``robustness = min(formula, table, self, speed)`` (the
smoothed one likewise) and ``satisfied`` is false while any fails:

* *the table*: ``G (table clearance > 0)`` on the robot's collision geometry
  (every link, the gripper, the finger pads outside the grasp and place
  primitives, which reach down on purpose), the signed distance from the
  table top, in metres, measured exactly up to the task's margin (the
  ``table_cutoff`` of the tracker) and not binding beyond it: no cost and no
  verdict can change there, only a reported robustness above the margin;
* *itself*: no two links of the arm that may touch (not neighbours, not
  excluded by the model) overlap: their penetration depth when they do,
  nothing otherwise (some links sit 1-2 cm apart by construction, which
  must not cap a task's robustness);
* *the joint speeds*: ``(margin / SPEED_BAND) (1 - peak / JOINT_SPEED_LIMIT)``,
  in metres, with ``peak`` the fastest joint speed of the executed motion
  (finite differences at the control rate, primitives included): it is the
  task's whole margin at 90 % of the UR5e's 180 deg/s and negative above the
  limit. The episode is not slowed down: a result that satisfies its task
  exports to a real arm without re-timing (``pibb-tl export``).

**Fidelities.** ``fidelity="physics"`` (the default) runs the plan on the
simulated arm. ``fidelity="kinematic"`` takes the executed motion to be the
IK plan: no physics step; the regions are measured on the planned flange
path, the obstacles and the table on the whole arm at the planned joints with
the same clearance code; a fetched bottle rides rigidly with the pads from
the end of the grasp's close to the start of the place's open and stays
where it is let go; the gripper stays open; a bottle the robot's geometry
overlaps counts as ``disturbed``; none is ``dropped``. ``placed`` is judged
from that geometry by the same rules as the physics. Training runs its
updates on this fidelity and lets the physics judge (:mod:`pibb_tl.training`).
``fidelity="plan"`` is cheaper again: the executed motion is the DMP path
itself, with its IK (the closed form) planned for all episodes of a batch at
once; no primitive is inserted and nothing is measured on the robot's
geometry. The formula's regions and obstacles are measured on the path (the
end effector: ``clearances`` is absent), and the implicit conjuncts are the
joint-speed margin of the planned joints alone; ``info`` holds the path
(``ee_positions``, the flange where the IK fails), ``joint_positions``,
``joint_limit_hits``, ``ik_failures``, ``unreachable`` and the joint-speed
keys, and ``solved`` is None: no contact, table, self-contact or bottle is
judged in this fidelity. It is the first fidelity of a training's restart
(:mod:`pibb_tl.training`, docs/training.md "Three fidelities"); a plan
episode renders no motion.

**State after reset**: the ``home`` keyframe with the arm moved to the IK
solution of the task's start point (solved from ``home``, at rest, the servos
holding it): exactly the state every episode starts from. Nothing of a previous
episode survives a reset (qpos, qvel, ctrl, act, mocap, warm starts, frames).

Rendering uses :mod:`pibb_tl.envs.rendering` (EGL headless: set
``MUJOCO_GL=egl``); frames show the camera ``camera`` (default ``task_cam``)
with the achieved end-effector path so far drawn as a trail. In
``"human"`` mode an episode plays in MuJoCo's viewer in real time
(:mod:`pibb_tl.envs.viewer`; refused with a one-line error where there is no
display). In ``"rgb_array_list"`` mode :meth:`render` returns the frames of the whole
executed episode (primitives included) at ``render_fps`` frames per second
of simulated time; :class:`~pibb_tl.envs.record.RecordEpisodeVideo` writes
them all as a video (Gymnasium's ``RecordVideo`` keeps one frame per step:
2 frames of an episode here).
"""

from __future__ import annotations

import math
from typing import Any, Unpack

import mujoco
import numpy as np

from pibb_tl.envs import grasp
from pibb_tl.envs.base import DMPEnvBase, EnvOptions, TaskLike
from pibb_tl.envs.arm import ArmObstacles
from pibb_tl.envs.arm import CartesianTracker
from pibb_tl.task import TaskFileError

__all__ = ["FIDELITIES", "JOINT_SPEED_LIMIT", "NTHREAD_ENV", "SPEED_BAND", "TRACKING_ERROR_BOUND", "UR5eDMPEnv",
           "physics_threads"]

#: The episode fidelities (see the module docstring).
FIDELITIES = ("physics", "kinematic", "plan")
#: The UR5e's published joint speed limit, every joint (rad/s): 180 deg/s (UR5e
#: User Manual, e-Series, technical specifications; :data:`pibb_tl.export.UR5E_LIMITS`).
JOINT_SPEED_LIMIT = math.radians(180.0)
#: A solved episode's arm stays this close to its plan (m): the physics tracks a
#: feasible learned path to about 1 mm (benchmarks/bench_ur5e.py); 1 cm off means
#: the arm was stopped or pushed (a contact, a limit), not the path it was given.
TRACKING_ERROR_BOUND = 0.01
#: The speed conjunct binds in the last ``SPEED_BAND`` of the limit: a motion at
#: ``(1 - SPEED_BAND)`` of it keeps the task's whole margin.
SPEED_BAND = 0.1


#: The environment variable of the batched physics' thread count (``nthread``'s default).
NTHREAD_ENV = "PIBB_TL_NTHREAD"


def physics_threads(nthread: int | None = None) -> int | None:
    """The rollout threads of :meth:`UR5eDMPEnv.step_batch`: ``nthread``, else ``$PIBB_TL_NTHREAD``, else None.

    None leaves the count to the tracker (the machine's CPUs). The one place
    the variable is read.

    Raises
    ------
    pibb_tl.validate.InvalidValue
        A count (given or in the variable) that is not an integer >= 1.
    """
    import os

    from pibb_tl import validate as _validate

    if nthread is None:
        text = os.environ.get(NTHREAD_ENV, "").strip()
        if not text:
            return None
        if not text.isdigit() or int(text) < 1:
            raise _validate.InvalidValue(NTHREAD_ENV, f"must be an integer >= 1 (threads); got {text!r}")
        return int(text)
    return _validate.integer(nthread, "nthread", minimum=1)


class UR5eDMPEnv(DMPEnvBase):
    """A UR5e in MuJoCo executing the DMP trajectory through a Cartesian tracker.

    Parameters
    ----------
    task : str, pathlib.Path or pibb_tl.task.Task, optional
        As :class:`~pibb_tl.envs.base.DMPEnvBase` (default ``"ur5e-reagent"``).
    render_preset : {"fast", "pretty"}
        Rendering quality: ``"fast"`` (the default, for CPU rendering) or
        ``"pretty"`` (:mod:`pibb_tl.envs.rendering`).
    camera : str, default "task_cam"
        The camera frames are rendered from.
    tracker_kwargs : dict, optional
        Extra keywords of :class:`CartesianTracker` (damping, tolerances,
        ``feedforward``...).
    nthread : int, optional
        Threads of the batched physics (:meth:`step_batch`: one
        multi-threaded ``mujoco.rollout``; the episodes are bit-identical
        whatever the count). Default: the environment variable
        :data:`NTHREAD_ENV` (``PIBB_TL_NTHREAD``), else the machine's CPUs.
        A sweep's Ray task sets it to the CPUs Ray gave the run.
    fidelity : {"physics", "kinematic", "plan"}
        ``"physics"`` (the default): the arm executes the plan in MuJoCo.
        ``"kinematic"``: the executed motion is taken to be the IK plan, no
        physics step runs (the module docstring, "Fidelities"); about five
        times cheaper, for the many episodes of a training whose candidates
        the physics then judges (:mod:`pibb_tl.training`). ``"plan"``: the
        DMP path and its IK only, the formula on the path and the joint
        speeds on the IK (about fifty times cheaper than the physics);
        ``solved`` is None there.
    **options
        ``theta_max``, ``render_mode``, ``width``, ``height``,
        ``render_fps``: see :class:`~pibb_tl.envs.base.DMPEnvBase`; the frame
        at most the scene's offscreen buffer, 1280 x 960 pixels.
    """

    default_task = "ur5e-reagent"
    # "human": MuJoCo's viewer (pibb_tl.envs.viewer); refused without a display
    metadata = {**DMPEnvBase.metadata, "render_modes": [*DMPEnvBase.metadata["render_modes"], "human"]}

    def __init__(
        self,
        task: TaskLike | None = None,
        *,
        render_preset: str = "fast",
        camera: str = "task_cam",
        tracker_kwargs: dict[str, Any] | None = None,
        fidelity: str = "physics",
        nthread: int | None = None,
        **options: Unpack[EnvOptions],
    ) -> None:
        if fidelity not in FIDELITIES:
            raise ValueError(f"fidelity must be one of {', '.join(FIDELITIES)}, got {fidelity!r}")
        self.fidelity = fidelity
        super().__init__(task, **options)
        # what a pickle keeps (__getstate__): the compiled model is rebuilt, not stored
        self.nthread = physics_threads(nthread)
        self._init_kwargs = {"render_preset": render_preset, "camera": camera, "tracker_kwargs": tracker_kwargs,
                             "fidelity": fidelity, "nthread": self.nthread, **options}
        if self.render_mode == "human":
            from pibb_tl.envs.viewer import require_display

            require_display()  # one line now, not MuJoCo's exit() at the first frame
        from pibb_tl.envs.scene import build_model

        task_ = self.task
        # The loader's checks for a Task built without it (one that came through
        # the loader was checked there, once): the plane is above the table, dt a
        # multiple of the physics step, the points reachable, no time window with objects.
        problems = task_.load_problems()
        if problems:
            raise TaskFileError(task_.source, *problems[0])
        self.model: mujoco.MjModel = build_model(task_)
        self.data: mujoco.MjData = mujoco.MjData(self.model)
        # Arm clearances are measured exactly up to twice the task's feature
        # size: beyond that an obstacle is clear enough for any margin.
        # The table binds only where it is nearer than the margin: above it no cost
        # and no verdict can change (the module docstring, "What satisfied means").
        kwargs = {"clearance_cutoff": 2.0 * task_.scales.feature, "table_cutoff": max(task_.margin, 1e-3),
                  **(tracker_kwargs or {})}
        self.tracker = CartesianTracker(self.model, self.data, control_dt=self.dt, **kwargs)
        self.objects = grasp.task_objects(task_)
        # each bottle's geoms; their clearance from the robot (built when the kinematic
        # fidelity first needs it) and from the table (when the bottle is first carried)
        self._bottle_geoms: dict[str, list[int]] = {
            name: np.flatnonzero(self.model.geom_bodyid == mujoco.mj_name2id(
                self.model, mujoco.mjtObj.mjOBJ_BODY, grasp.BOTTLE_PREFIX + name)).tolist()
            for name in (self.objects.bottles if self.objects is not None else ())}
        self._bottles: ArmObstacles | None = None
        self._carried: dict[str, ArmObstacles] = {}
        self._pinch_offset = grasp.pinch_offset(self.model) if self.objects is not None else 0.0
        self.camera = camera
        self.render_preset = render_preset
        self._renderer: mujoco.Renderer | None = None
        self._viewer = None  # render_mode="human": a HumanViewer, opened at the first reset
        self._trail: list[np.ndarray] = []
        self._home_key = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_KEY, "home")
        start = self._lift(np.asarray(task_.start, float)[None])[0]
        self.tracker.reset()
        self._q_start, _, self._start_reachable = self.tracker.solve_ik(start)
        self.tracker.reset()
        self._reset_state()

    # ------------------------------------------------------------- helpers
    def _lift(self, Y: np.ndarray) -> np.ndarray:
        """Task coordinates (T, D) -> world points (T, 3)."""
        if self.task.dimension == 3:
            return np.ascontiguousarray(Y, dtype=float)
        P = np.empty((Y.shape[0], 3))
        P[:, :2] = Y
        P[:, 2] = self.task.plane_height
        return P

    def _ensure_renderer(self) -> mujoco.Renderer:
        if self._renderer is None:
            from pibb_tl.envs.rendering import make_renderer

            self._renderer = make_renderer(self.model, self.width, self.height, preset=self.render_preset)
        return self._renderer

    # --------------------------------------------------------------- hooks
    def _reset_state(self) -> None:
        m, d = self.model, self.data
        if self._home_key >= 0:
            mujoco.mj_resetDataKeyframe(m, d, self._home_key)
        else:
            mujoco.mj_resetData(m, d)
        tr = self.tracker
        d.qpos[tr.qadr] = self._q_start
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        d.ctrl[tr.actuator_ids] = self._q_start + d.qfrc_bias[tr.vadr] / tr.kp
        tr.reset()
        self._trail = []

    def _schedule(self, planned: np.ndarray) -> tuple[np.ndarray, grasp.Schedule | None, dict | None]:
        """The executed targets (N, 3) of a DMP path, its primitives' schedule and the gripper's commands."""
        targets = self._lift(planned)
        if self.objects is None:
            return targets, None, None
        sched = grasp.schedule(targets, self.objects, self.dt, self._pinch_offset)
        return sched.points, sched, {grasp.GRIPPER_ACTUATOR: sched.gripper}

    def _execute(self, planned: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        if self.fidelity == "plan":  # no primitive, no frame: neither the schedule nor a renderer
            achieved, info = self._planned([planned])[0]
            self._trail = [info["ee_positions"]]
            return achieved, info
        targets, sched, extra = self._schedule(planned)
        callback = None
        if self.render_mode == "rgb_array_list":
            renderer = self._ensure_renderer()
            wanted = set(int(t) for t in self.frame_steps(len(targets)))
            sid = self.tracker.site_id
            trail: list[np.ndarray] = []
            from pibb_tl.envs.rendering import render_frame

            def callback(t: int, data: mujoco.MjData) -> None:
                trail.append(data.site_xpos[sid].copy())
                if t in wanted:
                    self._frames.append(
                        render_frame(renderer, data, camera=self.camera, trail=np.array(trail))
                    )

        elif self.render_mode == "human":
            viewer, dt = self._ensure_viewer(), self.dt

            def callback(t: int, data: mujoco.MjData) -> None:
                viewer.play_step(t, dt)  # data is self.data, the viewer's, at step t

        if self.fidelity == "kinematic":
            res, bottles = self._kinematic([targets], [sched])[0]
            if callback is not None:
                d = self.data
                for t, q in enumerate(res.qpos):
                    d.qpos[:] = q
                    mujoco.mj_forward(self.model, d)
                    callback(t, d)
        else:
            res, bottles = self.tracker.track(targets, callback=callback, extra_controls=extra), None
        self._trail = [res.ee_positions]
        return self._tracking_info(res, sched, bottles)

    def _execute_batch(self, planned: list[np.ndarray]) -> list[tuple[np.ndarray, dict[str, Any]]]:
        """All episodes at once: the physics on the rollout threads (bit-identical to one by one)."""
        self._reset_state()
        if self.fidelity == "plan":
            return self._planned(planned)
        scheduled = [self._schedule(p) for p in planned]
        if self.fidelity == "kinematic":
            results = self._kinematic([t for t, _, _ in scheduled], [s for _, s, _ in scheduled])
        else:
            results = [(r, None) for r in self.tracker.track_batch(
                [t for t, _, _ in scheduled], nthread=self.nthread, extra_controls=[x for *_, x in scheduled])]
        if results:
            self._trail = [results[-1][0].ee_positions]
        return [self._tracking_info(r, s, b) for (r, b), (_, s, _) in zip(results, scheduled)]

    def _planned(self, planned: list[np.ndarray]) -> list[tuple[np.ndarray, dict[str, Any]]]:
        """The plan fidelity's episodes of DMP paths (each (T, D), m): the paths and their IK, planned together.

        The IK of every path is one batch (the rows are independent, so a
        batch equals its episodes alone); where a point has no IK solution
        the episode's path is the flange's at the best-effort joints (the
        closed form's forward kinematics, to 1e-9 m of MuJoCo's).
        """
        if not planned:
            return []
        targets = np.stack([self._lift(p) for p in planned])
        tr = self.tracker
        out = []
        for p, plan in zip(targets, tr.plan_batch(targets)):
            Q = plan.joint_positions
            if plan.failures == 0:
                ee = p
            else:  # the closed form's forward kinematics of all points at once where the arm has one
                ee = tr.analytic.site_position(Q) if tr.analytic is not None else np.array([tr.site_position(q) for q in Q])
            peak, over, speed_margin = self._speeds(Q)
            out.append((ee[:, : self.task.dimension].copy(), {
                "ee_positions": ee, "planned_ee_positions": p, "joint_positions": Q,
                "joint_limit_hits": int(plan.limit_hits), "ik_failures": int(plan.failures),
                "unreachable": plan.failures > 0, "joint_speed_max": peak, "joint_speed_violations": over,
                "joint_speed_limit": JOINT_SPEED_LIMIT, "joint_speed_margin": speed_margin,
                "implicit_robustness": speed_margin, "fidelity": self.fidelity}))
        return out

    def _speeds(self, joint_positions: np.ndarray) -> tuple[float, int, float]:
        """The joint-speed figures of executed joints (T, 6) (rad) at the control rate.

        ``(peak, steps over the limit, margin)``: the fastest joint speed
        (rad/s), the steps with a joint over :data:`JOINT_SPEED_LIMIT`, and the
        speed conjunct (m; the module docstring, "What satisfied means").
        """
        speeds = np.abs(np.diff(joint_positions, axis=0)) / self.dt  # every executed step (rad/s)
        peak = float(speeds.max()) if speeds.size else 0.0
        over = int(np.count_nonzero(np.any(speeds > JOINT_SPEED_LIMIT, axis=1)))
        return peak, over, float(self.task.margin / SPEED_BAND * (1.0 - peak / JOINT_SPEED_LIMIT))

    def _kinematic(self, targets: list[np.ndarray], scheds: list[grasp.Schedule | None]) -> list:
        """The kinematic episodes of scheduled targets: the IK plan, a carried bottle riding with the pads.

        Per episode ``(result, bottles)``, ``bottles`` as :meth:`_stacked_bottles`
        gives them (None without objects).
        """
        objects, model = self.objects, self.model
        kin = self.tracker.kinematics
        adjust = [None if s is None else (lambda q, f, s=s: grasp.carry(model, q, s, objects, kin, f)) for s in scheds]
        results, qpos, G = self.tracker.track_kinematic_stacked(targets, adjust)
        if objects is None:
            return [(r, None) for r in results]
        return list(zip(results, self._stacked_bottles(results, scheds, qpos, G)))

    def _stacked_bottles(self, results: list, scheds: list[grasp.Schedule], qpos: np.ndarray,
                         G: np.ndarray) -> list[tuple[np.ndarray, tuple[str, ...]]]:
        """Per kinematic episode: its carried bottle's table clearance (N,) and the other bottles the robot overlaps.

        Measured for the whole batch at once on its stacked poses ``qpos`` and
        geom centres ``G`` (the tracker's), each row as
        :meth:`_carried_clearance` would alone; the bottles but the one
        fetched that the robot's geometry overlaps at some step count as touched.
        """
        if self._bottles is None:
            # only whether they overlap matters: a tiny cutoff prunes nearly every pair; only
            # the bottles' collision geoms (not the caps, whose centres the tracker never computes)
            m = self.model
            solid = {name: [g for g in geoms if m.geom_contype[g] | m.geom_conaffinity[g]]
                     for name, geoms in self._bottle_geoms.items()}
            self._bottles = ArmObstacles(m, 1e-4, groups=solid, moving=self.tracker.robot_geoms)
        ends = np.cumsum([r.qpos.shape[0] for r in results])
        spans = [slice(e - r.qpos.shape[0], e) for e, r in zip(ends.tolist(), results)]
        carried = np.full(qpos.shape[0], np.inf)
        carriers: dict[str, list[np.ndarray]] = {}
        fetched = np.zeros((qpos.shape[0], len(self._bottle_geoms)), dtype=bool)
        for rows, sched in zip(spans, scheds):
            if sched.bottle is not None:
                carriers.setdefault(sched.bottle, []).append(rows.start + np.flatnonzero(self._carried_rows(sched)))
                fetched[rows, list(self._bottle_geoms).index(sched.bottle)] = True
        for bottle, rows in carriers.items():
            rows = np.concatenate(rows)
            carried[rows] = self._carried_table(bottle).clearances(qpos[rows], G[rows])["table"]
        near = self._bottles.clearances(qpos, G, where={n: ~fetched[:, i] for i, n in enumerate(self._bottle_geoms)})
        return [(carried[rows], tuple(sorted(n for n, c in near.items() if c[rows].min() < 0.0))) for rows in spans]

    def _tracking_info(self, res, sched: grasp.Schedule | None = None,
                       bottles: tuple[np.ndarray, tuple[str, ...]] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """An episode's observation and ``info``; ``bottles``: the kinematic fidelity's, from :meth:`_stacked_bottles`."""
        D = self.task.dimension
        extra: dict[str, Any] = {}
        table = self._table_signal(res, sched, None if bottles is None else bottles[0])
        itself = res.self_clearance if res.self_clearance is not None else np.full(table.shape, np.inf)
        peak, over, speed_margin = self._speeds(res.joint_positions)
        if sched is not None:
            # one row per DMP sample; a primitive's clearances count at the sample it follows
            extra = self._objects_info(res, sched, None if bottles is None else bottles[1])
            k = sched.samples
            res = res._replace(
                ee_positions=res.ee_positions[k], planned=res.planned[k], joint_targets=res.joint_targets[k],
                joint_positions=res.joint_positions[k], tracking_errors=res.tracking_errors[k],
                clearances={n: np.minimum.reduceat(c, k) for n, c in res.clearances.items()},
            )
            table = np.minimum.reduceat(table, k)
            itself = np.minimum.reduceat(itself, k)
        achieved = res.ee_positions[:, :D].copy()
        # the implicit conjuncts of every UR5e task: no link on the table top,
        # no joint over its speed limit (the module docstring, "What satisfied means")
        info = {
            "ee_positions": res.ee_positions,
            "planned_ee_positions": res.planned,
            "joint_positions": res.joint_positions,
            "tracking_errors": res.tracking_errors,
            "tracking_error_max": res.tracking_error_max,
            "tracking_error_mean": res.tracking_error_mean,
            "joint_limit_hits": res.joint_limit_hits,
            "ik_failures": res.ik_failures,
            "contacts": res.contacts,
            "clearances": res.clearances,
            "table_clearance": table,
            "table_contacts": int(np.count_nonzero(table < 0.0)),
            "joint_speed_max": peak,
            "joint_speed_violations": over,
            "joint_speed_limit": JOINT_SPEED_LIMIT,
            "joint_speed_margin": speed_margin,
            "self_clearance": itself,
            "self_contacts": int(np.count_nonzero(itself < 0.0)),
            "implicit_robustness": float(min(table.min(), itself.min(), speed_margin)),
            "unreachable": bool(res.unreachable),
            "fidelity": self.fidelity,
            **extra,
        }
        return achieved, info

    def _table_signal(self, res, sched: grasp.Schedule | None, carried: np.ndarray | None = None) -> np.ndarray:
        """(N,) the robot's clearance from the table top at every executed step (m, capped).

        Every link and the gripper count; the finger pads, and the carried
        bottle between the grasp and the place, only outside the grasp and
        place primitives, which reach down to the table on purpose.
        ``carried``: the carried bottle's clearance (:meth:`_carried_clearance`), if already measured.
        """
        if res.table_clearance is None:
            return np.full(res.ee_positions.shape[0], np.inf)
        table = res.table_clearance
        pads = res.pads_table_clearance
        if pads is not None:
            outside = _outside_primitives(sched, table.shape[0])
            low = pads
            if sched is not None and sched.bottle is not None:
                low = np.minimum(low, self._carried_clearance(res, sched) if carried is None else carried)
            table = np.where(outside, np.minimum(table, low), table)
        # measured up to the cutoff; beyond it the table does not bind (it would
        # otherwise cap every task's robustness at the cutoff)
        return np.where(table >= self.tracker.table_cutoff, np.inf, table)

    def _objects_info(self, res, sched: grasp.Schedule, touched: tuple[str, ...] | None = None) -> dict[str, Any]:
        """The bottles' outcome and the whole executed episode of a task with objects.

        ``touched``: the kinematic fidelity's touched bottles (:meth:`_stacked_bottles`).
        """
        out = grasp.outcome(self.model, res.qpos, sched, self.objects, self.tracker.kinematics, res.body_frames)
        if self.fidelity == "kinematic":
            # no bottle moves unless carried: one the robot touches counts as disturbed
            out = out._replace(disturbed=touched)
        return {
            "grasped": out.grasped,
            "placed": out.placed,
            "dropped": out.dropped,
            # None, not NaN, when no grasp ran: NaN != NaN breaks equality of
            # infos (Gymnasium's determinism check) and is not valid JSON
            "bottle_tilt_max": out.bottle_tilt_max,
            "bottle_slip_max": out.bottle_slip_max,
            "disturbed": list(out.disturbed),
            # not "episode": Gymnasium's RecordEpisodeStatistics (and CleanRL, SB3) own that key
            "executed": grasp.Executed(res.ee_positions, res.joint_positions, res.planned, sched.gripper,
                                       dict(sched.phases), sched.samples),
        }

    @staticmethod
    def _carried_rows(sched: grasp.Schedule) -> np.ndarray:
        """(N,) bool: the executed steps at which the carried bottle's table clearance counts.

        Held (from the end of the grasp's close to the place's open) and
        outside the primitives: before the grasp the bottle stands on the
        table, every step near it, and none of those steps counts.
        """
        n = sched.points.shape[0]
        held = np.zeros(n, dtype=bool)
        held[sched.phases["grasp.close"][1] - 1 : sched.phases.get("place.open", (n,))[0]] = True
        return held & _outside_primitives(sched, n)

    def _carried_clearance(self, res, sched: grasp.Schedule) -> np.ndarray:
        """(N,) the carried bottle's clearance from the table top (m, capped) where it counts, ``inf`` elsewhere."""
        rows = np.flatnonzero(self._carried_rows(sched))
        carried = np.full(sched.points.shape[0], np.inf)
        carried[rows] = self._carried_table(sched.bottle).clearances(res.qpos[rows], res.geom_centres[rows])["table"]
        return carried

    def _carried_table(self, bottle: str) -> ArmObstacles:
        """The clearance of bottle ``bottle``'s geoms from the table top (built once per bottle)."""
        found = self._carried.get(bottle)
        if found is None:
            m = self.model
            table = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table_top")
            found = self._carried[bottle] = ArmObstacles(m, self.tracker.table_cutoff, groups={"table": [table]},
                                                         moving=np.isin(np.arange(m.ngeom), self._bottle_geoms[bottle]))
        return found

    def _score(self, planned: np.ndarray, executed: np.ndarray, extra: dict[str, Any],
               robustness: tuple[float, float] | None = None) -> dict[str, Any]:
        info = super()._score(planned, executed, extra, robustness)
        if self.fidelity == "plan":
            info["solved"] = None  # nothing of the robot's geometry was measured (the module docstring)
            return info
        # the task's success: the formula (with the table and the joint speeds), the
        # arm where the plan put it, no contact of any kind, and for the reagent
        # tasks the bottle in the rack with every other bottle still standing
        info["solved"] = bool(
            info["satisfied"] and info["tracking_error_max"] <= TRACKING_ERROR_BOUND
            and info["joint_limit_hits"] == 0 and info["contacts"] == 0 and info["table_contacts"] == 0
            and info["self_contacts"] == 0
            and info["joint_speed_violations"] == 0
            and (self.objects is None or (info["placed"] and not info["disturbed"])))
        return info

    def _ensure_viewer(self):
        if self._viewer is None:
            from pibb_tl.envs.viewer import HumanViewer

            self._viewer = HumanViewer(self.model, self.data)
        return self._viewer

    def _render_human(self) -> None:
        self._ensure_viewer().show()

    def _render_current(self) -> np.ndarray:
        from pibb_tl.envs.rendering import render_frame

        renderer = self._ensure_renderer()
        trail = self._trail[0] if self._trail else None
        return render_frame(renderer, self.data, camera=self.camera, trail=trail)

    # ------------------------------------------------------------ pickling
    def __getstate__(self) -> dict[str, Any]:
        """The task (its file schema) and the constructor's keywords: a few kB, not the compiled model.

        Unpickling builds the environment again (:meth:`__setstate__`), in
        the state after a reset: its episodes are bit-identical to this one's.
        """
        return {"task": self.task.to_dict(), "source": self.task.source, "kwargs": self._init_kwargs}

    def __setstate__(self, state: dict[str, Any]) -> None:
        from pibb_tl.task import Task

        self.__init__(Task.from_dict(state["task"], source=state["source"]), **state["kwargs"])

    # ----------------------------------------------------------------- API
    def close(self) -> None:
        """Release the renderer and close the viewer's window (idempotent)."""
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()


def _outside_primitives(sched: grasp.Schedule | None, n: int) -> np.ndarray:
    """(n,) bool: the executed steps outside every primitive phase of ``sched`` (all without one)."""
    outside = np.ones(n, dtype=bool)
    for a, b in (sched.phases.values() if sched is not None else ()):
        outside[a:b] = False
    return outside
