"""The arm's contacts with the task's obstacles, and its distance to each (SPEC section 8).

Obstacles are the geoms named ``obstacle/<NAME>[/...]`` (``pibb_tl.envs.scene``);
the arm is every geom on a body that moves (not welded to the world) and is
not an obstacle, so a gripper and a carried object count as the arm too.

Both measurements are exact where they matter and cheap elsewhere: static
obstacle geoms get their world bounding box and arm geoms their bounding
sphere, and only the poses at which a sphere comes near a box are handed to
MuJoCo (``mj_collision`` for contacts, ``mj_geomDistance`` for distances).
A pair of geoms that holds its pose over a run of steps (a bottle standing by
an obstacle) is measured once a run. Every measurement is step by step, so
poses of several episodes stacked give each episode's values bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence

import mujoco
import numpy as np

__all__ = ["ArmObstacles", "SelfClearance"]

# The bounds are computed from numpy kinematics, which places mesh geoms within
# ~1e-7 m of MuJoCo's own poses: widen them by more than that to stay conservative.
_SLACK = 1e-6
# A one-axis bound is below the full one by no more than rounding: keep every pair it
# cannot rule out by more than this (m).
_AXIS_SLACK = 1e-9


class ArmObstacles:
    """Contacts and signed distances between a model's moving geoms and its obstacles.

    Parameters
    ----------
    model : mujoco.MjModel
        The MuJoCo model.
    cutoff : float
        Distances (m) are measured exactly up to this value and reported as
        this value beyond it (``mj_geomDistance``'s ``distmax``).
    groups : mapping of str to sequence of int, optional
        The obstacles: name -> geom ids (default: the ``obstacle/<NAME>[/...]``
        geoms, by name). The table and the bottles are measured with groups of
        their own (:class:`~pibb_tl.envs.arm.CartesianTracker`).
    moving : numpy.ndarray of bool, shape (ngeom,), optional
        The geoms measured against them (default: every geom on a body that
        moves); obstacle geoms never count.

    Raises
    ------
    ValueError
        ``cutoff`` is not a positive finite number.
    """

    def __init__(self, model: mujoco.MjModel, cutoff: float, *, groups: Mapping[str, Sequence[int]] | None = None,
                 moving: np.ndarray | None = None) -> None:
        if not (math.isfinite(cutoff) and cutoff > 0):
            raise ValueError(f"clearance_cutoff must be a positive number of metres, got {cutoff!r}")
        self.model = model
        self.cutoff = float(cutoff)
        self._data = mujoco.MjData(model)
        if groups is None:
            groups = {}
            for g in range(model.ngeom):
                name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
                if name.startswith("obstacle/"):
                    groups.setdefault(name[len("obstacle/"):].split("/")[0], []).append(g)
        # obstacle name -> its geoms
        self._obstacle_geoms: dict[str, list[int]] = {k: [int(g) for g in v] for k, v in groups.items()}
        is_obst = np.zeros(model.ngeom, dtype=bool)
        for geoms in self._obstacle_geoms.values():
            is_obst[geoms] = True
        self._is_obstacle = is_obst
        self._is_arm = ((model.body_weldid[model.geom_bodyid] != 0) if moving is None
                        else np.asarray(moving, dtype=bool)) & ~is_obst
        #: True when the model has any obstacle geom.
        self.any = bool(is_obst.any())
        self._pair_cache: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._depends = _pose_columns(model)
        self._init_filter()

    @property
    def names(self) -> tuple[str, ...]:
        """The obstacles' names (``obstacle/<NAME>`` geoms)."""
        return tuple(self._obstacle_geoms)

    def _init_filter(self) -> None:
        """Bounds that rule out arm-obstacle contacts cheaply (see :meth:`contacts`).

        Static obstacle geoms (on bodies welded to the world, not mocap) get
        their world axis-aligned bounding box, the collidable arm geoms their
        bounding-sphere radius, both grown by the geom margins.  A control step
        at which no arm sphere reaches any obstacle box cannot have an
        arm-obstacle contact, and the collision detection is skipped there.
        Obstacles that can move (the bottles) get their bounding sphere at
        each step's pose instead; a geom without a finite bound disables the
        filter.
        """
        m = self.model
        self._arm_geoms = np.flatnonzero(self._is_arm & ((m.geom_contype | m.geom_conaffinity) != 0))
        obst = np.flatnonzero(self._is_obstacle)
        self._filter = False
        if not self.any or self._arm_geoms.size == 0:
            return
        body = m.geom_bodyid[obst]
        static = (m.body_weldid[body] == 0) & (m.body_mocapid[m.body_rootid[body]] < 0)
        if np.any(m.geom_rbound[self._arm_geoms] <= 0) or np.any(m.geom_rbound[obst] <= 0):
            return
        self._arm_radius = m.geom_rbound[self._arm_geoms] + m.geom_margin[self._arm_geoms]
        if not static.all():
            self._obst_radius = m.geom_rbound[obst] + m.geom_margin[obst]
            self._filter = "spheres"
            # the vertical: objects that move stand on a table, and an arm mostly passes above them
            self._axis = 2
            return
        d = self._data
        mujoco.mj_kinematics(m, d)
        R = d.geom_xmat[obst].reshape(-1, 3, 3)
        aabb = m.geom_aabb[obst]
        self._obst_center = d.geom_xpos[obst] + np.einsum("gij,gj->gi", R, aabb[:, :3])
        self._obst_half = np.einsum("gij,gj->gi", np.abs(R), aabb[:, 3:]) + m.geom_margin[obst][:, None]
        self._filter = "boxes"
        # the boxes' thinnest axis (a table's height, a column's width) rules out the most pairs
        self._axis = int(np.argmin(self._obst_half.sum(axis=0)))

    def _lower_bounds(self, G: np.ndarray) -> np.ndarray:
        """(T, arm, obstacle geom) lower bounds on the distances at geom centres ``G`` (T, ngeom, 3).

        Only the bounds below the cutoff count (:meth:`clearances`, :meth:`maybe_contact`):
        a one-axis bound (:attr:`_axis`) first rules out most pairs, which read
        ``inf``; the others get the sphere-to-box (or sphere-to-sphere) bound,
        the same arithmetic on every pair, so each value is the same to the last bit
        whichever pairs the first test keeps.
        """
        obst = np.flatnonzero(self._is_obstacle)
        if not self._filter:
            return np.full((G.shape[0], self._arm_geoms.size, obst.size), -np.inf)
        a, spheres = self._axis, self._filter == "spheres"
        p = G[:, self._arm_geoms, a][:, :, None]  # (T, arm, 1)
        if spheres:
            gap = np.abs(p - G[:, None, obst, a])
            gap -= self._arm_radius[:, None] + self._obst_radius
        else:
            gap = np.abs(p - self._obst_center[:, a])
            gap -= self._obst_half[:, a]
            gap -= self._arm_radius[:, None]
        # within rounding (~1e-16 m) below the full bound; NaN centres (never measured) fail it too
        t, i, k = keep = np.nonzero(gap < self.cutoff + _AXIS_SLACK)
        out = np.full(gap.shape, np.inf)
        arm = G[t, self._arm_geoms[i]]  # (pairs kept, 3)
        if spheres:
            g = arm - G[t, obst[k]]
            d = np.einsum("...i,...i->...", g, g)
            np.sqrt(d, out=d)
            d -= self._arm_radius[i]
            d -= self._obst_radius[k]
        else:
            g = arm - self._obst_center[k]
            np.abs(g, out=g)
            g -= self._obst_half[k]
            np.maximum(g, 0.0, out=g)
            d = np.einsum("...i,...i->...", g, g)
            np.sqrt(d, out=d)
            d -= self._arm_radius[i]
        d -= _SLACK
        out[keep] = d
        return out

    def _pairs(self, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Obstacle ``name``'s columns in the bounds, and the (arm geom, obstacle geom) of each pair (cached)."""
        cached = self._pair_cache.get(name)
        if cached is None:
            obstacles = np.flatnonzero(self._is_obstacle)
            cols = np.flatnonzero(np.isin(obstacles, self._obstacle_geoms[name]))
            k = np.arange(self._arm_geoms.size * cols.size)
            cached = self._pair_cache[name] = (cols, self._arm_geoms[k // cols.size], obstacles[cols[k % cols.size]])
        return cached

    @property
    def geoms(self) -> np.ndarray:
        """The geom ids whose centres the measurements read (the collidable moving geoms and the obstacles')."""
        return np.union1d(self._arm_geoms, np.flatnonzero(self._is_obstacle))

    def maybe_contact(self, G: np.ndarray, lower: np.ndarray | None = None) -> np.ndarray:
        """(T,) bool: control steps whose arm geom centres ``G`` (T, ngeom, 3) may touch an obstacle.

        ``lower``: the lower bounds of ``G`` (:meth:`_lower_bounds`), if already computed.
        """
        if not self._filter:
            return np.ones(G.shape[0], dtype=bool)
        return np.any((self._lower_bounds(G) if lower is None else lower) <= 0.0, axis=(1, 2))

    def count_contacts(self, d: mujoco.MjData) -> int:
        """Arm-obstacle contacts among ``d``'s current contacts."""
        if not self.any or d.ncon == 0:
            return 0
        g = d.contact.geom[: d.ncon]
        g1, g2 = g[:, 0], g[:, 1]
        io, ia = self._is_obstacle, self._is_arm
        return int(np.count_nonzero((io[g1] & ia[g2]) | (io[g2] & ia[g1])))

    def measure(self, qpos: np.ndarray, G: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """:meth:`clearances` and :meth:`contact_counts` of the same poses, the bounds computed once."""
        if not self.any:
            return {}, np.zeros(qpos.shape[0], dtype=int)
        lower = self._lower_bounds(G)
        return self.clearances(qpos, G, lower=lower), self.contact_counts(qpos, G, lower=lower)

    def contacts(self, qpos: np.ndarray, G: np.ndarray, *, lower: np.ndarray | None = None) -> int:
        """Arm-obstacle contacts summed over poses ``qpos`` (T, nq) with geom centres ``G`` (T, ngeom, 3)."""
        return int(self.contact_counts(qpos, G, lower=lower).sum())

    def contact_counts(self, qpos: np.ndarray, G: np.ndarray, *, lower: np.ndarray | None = None) -> np.ndarray:
        """(T,) arm-obstacle contacts at each pose ``qpos`` (T, nq) with geom centres ``G`` (T, ngeom, 3)."""
        counts = np.zeros(qpos.shape[0], dtype=int)
        if not self.any:
            return counts
        m, d = self.model, self._data
        for t in np.flatnonzero(self.maybe_contact(G, lower)):
            d.qpos[:] = qpos[t]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            if d.ncon:
                counts[t] = self.count_contacts(d)
        return counts

    def clearances(self, qpos: np.ndarray, G: np.ndarray, names: Collection[str] | None = None, *,
                   lower: np.ndarray | None = None,
                   where: Mapping[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """Per obstacle, the arm's signed distance (m) to it at each pose ``qpos`` (T, nq).

        ``G`` (T, ngeom, 3) are the geom centres at those poses; ``names``
        the obstacles to measure (default all); ``where``: per obstacle, the
        steps (T,) bool at which it is measured (default all; the others
        read the cutoff). The value is
        the smallest ``mj_geomDistance`` between a moving collision geom and
        the obstacle's geoms, negative when they overlap, capped at
        :attr:`cutoff`.

        Only steps at which some arm geom's bounding sphere comes within the
        cutoff of the obstacle's bounding box are measured exactly; the others
        are at least the cutoff away. A pair of geoms that holds the same pose
        at every step (a bottle standing by an obstacle) is measured once.
        """
        T = qpos.shape[0]
        # lower bounds (T, arm, obstacle geom) on the distance: bounding sphere to bounding box (or sphere)
        if lower is None:
            lower = self._lower_bounds(G)
        starts = self._pose_starts(qpos)
        poser = _Poser(self.model, self._data, qpos)
        out: dict[str, np.ndarray] = {}
        for name in self._obstacle_geoms:
            if names is not None and name not in names:
                continue
            cols, pair_geom, pair_obst = self._pairs(name)
            lb = lower[:, :, cols].reshape(T, -1)               # (T, arm x geoms of this obstacle)
            near = lb < self.cutoff
            if where is not None and name in where:
                near &= where[name][:, None]
            values, held = self._run_distances(poser, near, starts[:, pair_geom] | starts[:, pair_obst],
                                               pair_geom, pair_obst)
            out[name] = self._nearest(poser, np.where(near & ~held, lb, np.inf), values, pair_geom, pair_obst)
        return out

    def _pose_starts(self, qpos: np.ndarray) -> np.ndarray:
        """(T, ngeom) bool: the steps at which a geom takes a pose other than the step before's (the first: all).

        A geom's pose depends only on the ``qpos`` of the joints above it
        (:func:`_pose_columns`); where those do not change, neither does what
        ``mj_kinematics`` makes of them, bit for bit. Only the geoms measured
        here are filled in (the others read False after the first step).
        """
        T, geoms = qpos.shape[0], self.geoms
        starts = np.zeros((T, self.model.ngeom), dtype=bool)
        starts[:1] = True
        moved = qpos[1:] != qpos[:-1]
        cols = np.flatnonzero(moved.any(axis=0))
        # each step's moved columns as the bits of an integer, 62 columns at a time: no BLAS
        # product (whose threads would spin on the second core) and no loop over geoms
        for k in range(0, cols.size, 62):
            c = cols[k : k + 62]
            weight = np.left_shift(1, np.arange(c.size, dtype=np.int64))
            step_bits = (moved[:, c] * weight).sum(axis=1)
            geom_bits = (self._depends[geoms][:, c] * weight).sum(axis=1)
            starts[1:, geoms] |= (step_bits[:, None] & geom_bits) != 0
        return starts

    def _run_distances(self, poser: "_Poser", near: np.ndarray, starts: np.ndarray, pair_geom: np.ndarray,
                       pair_obst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pairs that hold their pose over long runs of steps (a bottle standing by an obstacle), measured once a run.

        ``near`` (T, pairs): where a pair's bound is below the cutoff;
        ``starts`` (T, pairs): where one of its geoms takes a new pose
        (:meth:`_pose_starts`), which starts a run. Returns the smallest of
        those pairs' distances at each step (T,) (capped) and the pairs so
        measured (pairs,) bool: those with at least four near steps a run
        (the others are left to :meth:`_nearest`).
        """
        values = np.full(near.shape[0], self.cutoff)
        counts = near.sum(axis=0)
        held = (counts > 0) & (4 * starts.sum(axis=0) <= counts)
        for p in np.flatnonzero(held).tolist():
            rows = np.flatnonzero(near[:, p])
            run = np.cumsum(starts[:, p])[rows]
            ids, first = np.unique(run, return_index=True)
            d = np.empty(ids.size)
            for i, t in enumerate(rows[first].tolist()):
                poser.pose(t)
                d[i] = mujoco.mj_geomDistance(self.model, poser.data, int(pair_geom[p]), int(pair_obst[p]),
                                              self.cutoff, None)
            values[rows] = np.minimum(values[rows], d[np.searchsorted(ids, run)])
        return values, held

    def _nearest(self, poser: "_Poser", lb: np.ndarray, best: np.ndarray, pair_geom: np.ndarray,
                 pair_obst: np.ndarray) -> np.ndarray:
        """(T,) ``best`` (T,) lowered to the smallest distance of the pairs whose bound ``lb`` (T, pairs) is below it.

        At each step the candidates are measured nearest bound first, until
        no pair's bound can beat the best distance found.
        """
        best = best.copy()
        steps = np.flatnonzero(np.any(lb < best[:, None], axis=1))
        if not steps.size:
            return best
        order = np.argsort(lb[steps], axis=1)
        sorted_lb = np.take_along_axis(lb[steps], order, axis=1)
        # each row's candidates are a prefix of its sorted pairs (the loop below stops at the
        # first bound not below the best): only those go to Python, one flat list for all steps
        keep = sorted_lb < best[steps, None]
        ends = np.cumsum(keep.sum(axis=1)).tolist()
        bounds, geoms, obsts = sorted_lb[keep].tolist(), pair_geom[order[keep]].tolist(), pair_obst[order[keep]].tolist()
        m, d, dist = self.model, poser.data, mujoco.mj_geomDistance
        start = 0
        for t, end in zip(steps.tolist(), ends):
            poser.pose(t)
            b = float(best[t])
            for k in range(start, end):
                if bounds[k] >= b:
                    break
                b = min(b, dist(m, d, geoms[k], obsts[k], b, None))
            best[t] = b
            start = end
        return best


class _Poser:
    """An ``MjData`` posed at one row of ``qpos`` (T, nq) at a time, ``mj_kinematics`` run only when the row changes."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, qpos: np.ndarray) -> None:
        self.model, self.data, self.qpos = model, data, qpos
        self._row = -1

    def pose(self, t: int) -> None:
        """Pose :attr:`data` at row ``t``."""
        if t != self._row:
            self.data.qpos[:] = self.qpos[t]
            mujoco.mj_kinematics(self.model, self.data)
            self._row = t


def _pose_columns(model: mujoco.MjModel) -> np.ndarray:
    """(ngeom, nq) bool: the ``qpos`` entries each geom's world pose depends on (the joints of its body and above).

    A mocap body's pose is ``data.mocap_*``, not ``qpos``: its geoms depend on none.
    """
    body_cols = np.zeros((model.nbody, model.nq), dtype=bool)
    sizes = {int(mujoco.mjtJoint.mjJNT_FREE): 7, int(mujoco.mjtJoint.mjJNT_BALL): 4}
    for b in range(1, model.nbody):
        if model.body_mocapid[b] < 0:
            body_cols[b] = body_cols[model.body_parentid[b]]
        for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]):
            adr = model.jnt_qposadr[j]
            body_cols[b, adr : adr + sizes.get(int(model.jnt_type[j]), 1)] = True
    return body_cols[model.geom_bodyid]


class SelfClearance:
    """The robot's clearance from itself: the smallest distance between two of its links that may touch.

    The pairs are the robot's collidable geoms that MuJoCo would test against
    each other (``contype``/``conaffinity`` compatible, on bodies that are not
    the same, not parent and child, and not excluded by the model): for the
    UR5e, links two or more apart along the arm, e.g. the wrists against the
    upper arm when the elbow folds. Measured exactly (``mj_geomDistance``)
    up to ``cutoff``, pruned by bounding spheres.

    Parameters
    ----------
    model : mujoco.MjModel
    robot : numpy.ndarray of bool, shape (ngeom,)
        The robot's geoms.
    cutoff : float
        Distances (m) beyond it are reported as ``inf`` (they cannot bind).
    """

    def __init__(self, model: mujoco.MjModel, robot: np.ndarray, cutoff: float) -> None:
        self.model = model
        self.cutoff = float(cutoff)
        self._data = mujoco.MjData(model)
        body, parent = model.geom_bodyid, model.body_parentid
        excluded = {(int(s) >> 16, int(s) & 0xFFFF) for s in model.exclude_signature[: model.nexclude]}
        geoms = np.flatnonzero(robot)
        pairs = []
        for i, a in enumerate(geoms):
            for b in geoms[i + 1 :]:
                ba, bb = int(body[a]), int(body[b])
                if ba == bb or parent[ba] == bb or parent[bb] == ba or (min(ba, bb), max(ba, bb)) in excluded:
                    continue
                if not (model.geom_contype[a] & model.geom_conaffinity[b] or model.geom_contype[b] & model.geom_conaffinity[a]):
                    continue
                pairs.append((int(a), int(b)))
        self.pairs = np.array(pairs, dtype=int).reshape(-1, 2)
        self._radius = (model.geom_rbound + model.geom_margin)[self.pairs].sum(axis=1) if len(pairs) else np.empty(0)

    def clearance(self, qpos: np.ndarray, G: np.ndarray) -> np.ndarray:
        """(T,) the smallest distance (m) between two robot geoms that may touch, ``inf`` beyond the cutoff."""
        T = qpos.shape[0]
        out = np.full(T, np.inf)
        if not len(self.pairs):
            return out
        gap = G[:, self.pairs[:, 0]] - G[:, self.pairs[:, 1]]
        lower = np.sqrt(np.einsum("...i,...i->...", gap, gap)) - self._radius - _SLACK  # (T, pairs)
        near = lower < self.cutoff
        m, d = self.model, self._data
        for t in np.flatnonzero(near.any(axis=1)).tolist():
            d.qpos[:] = qpos[t]
            mujoco.mj_kinematics(m, d)
            best = self.cutoff
            for a, b in self.pairs[near[t]].tolist():
                best = min(best, mujoco.mj_geomDistance(m, d, a, b, best, None))
            out[t] = best if best < self.cutoff else np.inf
        return out
