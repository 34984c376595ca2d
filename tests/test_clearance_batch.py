"""The kinematic fidelity's cheaper measurement (issue 18): the same distances, contacts and verdicts.

Oracles: a brute-force ``mj_geomDistance`` of every (arm geom, obstacle geom)
pair at every pose, with MuJoCo's own kinematics (no bound, no pruning, no pair
measured once for a run of steps); each episode measured alone against the
batch measured stacked; a hand-made path into the column, batched beside clean ones.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import pibb_tl.envs  # noqa: F401 - registers the environments
from pibb_tl.envs.arm import ArmObstacles
from pibb_tl.envs.ur5e_dmp import UR5eDMPEnv

from test_fidelity import LEARNED  # noqa: E402
from test_grasp import INTO_O, OVER_A, ROUTE_B, route


@pytest.fixture(scope="module")
def env():
    e = UR5eDMPEnv(task="ur5e-reagent", fidelity="kinematic")
    yield e
    e.close()


def _theta(env: UR5eDMPEnv, points) -> np.ndarray:
    return env.task.dmp.fit(route(points, env.task.n_steps))


def _stacked(env: UR5eDMPEnv, thetas: np.ndarray):
    """The kinematic batch's results and its stacked poses and geom centres."""
    scheds = [env._schedule(env.task.dmp.positions(th)) for th in thetas]
    kin, model = env.tracker.kinematics, env.model
    adjust = [lambda q, f, s=s: pibb_tl.envs.grasp.carry(model, q, s, env.objects, kin, f) for _, s, _ in scheds]
    return env.tracker.track_kinematic_stacked([t for t, _, _ in scheds], adjust)


def _poses(env: UR5eDMPEnv) -> tuple[np.ndarray, np.ndarray]:
    """Poses of an update round the learned theta (bottles standing, one carried), and random arm poses."""
    rng = np.random.default_rng(7)
    thetas = np.load(LEARNED) + rng.normal(0.0, 3 * env.task.scales.exploration_std, (4, env.n_params))
    _, qpos, _ = _stacked(env, thetas)
    qpos = qpos[::3]
    tr = env.tracker
    wild = np.tile(qpos[rng.integers(0, qpos.shape[0], 150)], (1, 1))
    wild[:, tr.qadr] += rng.normal(0.0, 0.4, (150, 6))  # some through the column, the table, the bottles
    qpos = np.concatenate([qpos, wild, np.repeat(wild[:5], 4, axis=0)])  # runs of a repeated pose too
    return qpos, tr.kinematics.geom_positions(qpos)


def _oracle(obst: ArmObstacles, qpos: np.ndarray) -> dict[str, np.ndarray]:
    """Every pair, every pose, MuJoCo's own kinematics: the smallest distance, capped at the cutoff."""
    m, d = obst.model, mujoco.MjData(obst.model)
    arm = obst._arm_geoms
    out = {name: np.full(qpos.shape[0], obst.cutoff) for name in obst.names}
    for t, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for name, geoms in obst._obstacle_geoms.items():
            for a in arm.tolist():
                for o in geoms:
                    out[name][t] = min(out[name][t], mujoco.mj_geomDistance(m, d, a, o, obst.cutoff, None))
    return out


def _groups(env: UR5eDMPEnv) -> dict[str, ArmObstacles]:
    env.reset(seed=0)
    env.step_batch(np.load(LEARNED)[None])  # builds the bottles' measurement
    tr = env.tracker
    return {"obstacles": tr.obstacles, "table": tr.table, "pads": tr.pads_table, "bottles": env._bottles,
            "carried B": env._carried_table("B")}


@pytest.mark.parametrize("group", ["obstacles", "table", "pads", "bottles", "carried B"])
def test_clearances_equal_every_pair_measured_at_every_pose(env, group: str) -> None:
    obst = _groups(env)[group]
    qpos, G = _poses(env)
    got = obst.clearances(qpos, G)
    want = _oracle(obst, qpos)
    assert got.keys() == want.keys()
    for name in want:
        # Where a geom sinks deep into an obstacle (its centre inside the obstacle's box) the
        # bounding-sphere bound can exceed MuJoCo's penetration depth and skip the deepest pair:
        # the sign, and so every verdict, is right, the depth may be under-reported (as before issue 18).
        apart = want[name] >= 0.0
        np.testing.assert_allclose(got[name][apart], want[name][apart], rtol=0.0, atol=1e-12, err_msg=name)
        np.testing.assert_array_equal(got[name] < 0.0, want[name] < 0.0, err_msg=name)
        assert np.all(got[name] >= want[name] - 1e-12), name
    assert min(c.min() for c in want.values()) < obst.cutoff  # the poses come near, not only far


def test_a_pair_standing_still_over_a_run_is_measured_once(env, monkeypatch) -> None:
    """A bottle standing by the column: one mj_geomDistance for the whole run, the same value at every step."""
    obst = env.tracker.obstacles
    qpos, _ = _poses(env)
    still = np.repeat(qpos[:1], 50, axis=0)
    calls = []
    real = mujoco.mj_geomDistance
    monkeypatch.setattr(mujoco, "mj_geomDistance", lambda *a: calls.append(a[2:4]) or real(*a))
    got = obst.clearances(still, env.tracker.kinematics.geom_positions(still))["O"]
    assert np.all(got == got[0])
    assert len(calls) == len(set(calls))  # no pair twice
    np.testing.assert_array_equal(got[:1], _oracle(obst, still[:1])["O"])


def test_where_leaves_the_other_steps_at_the_cutoff(env) -> None:
    obst = _groups(env)["bottles"]
    qpos, G = _poses(env)
    mask = np.arange(qpos.shape[0]) % 3 == 0
    every = obst.clearances(qpos, G)
    some = obst.clearances(qpos, G, where={"A": mask})
    np.testing.assert_array_equal(some["A"][mask], every["A"][mask])
    assert np.all(some["A"][~mask] == obst.cutoff)
    np.testing.assert_array_equal(some["B"], every["B"])


def test_a_stacked_measurement_equals_each_episode_measured_alone(env) -> None:
    thetas = np.load(LEARNED) + np.random.default_rng(8).normal(0.0, 0.1, (3, env.n_params))
    stacked, _, _ = _stacked(env, thetas)
    for theta, res in zip(thetas, stacked):
        alone = _stacked(env, theta[None])[0][0]
        for field in ("ee_positions", "qpos", "table_clearance", "pads_table_clearance", "self_clearance",
                      "geom_centres"):
            np.testing.assert_array_equal(getattr(res, field), getattr(alone, field), err_msg=field)
        assert res.contacts == alone.contacts
        for name in alone.clearances:
            np.testing.assert_array_equal(res.clearances[name], alone.clearances[name])


def test_contacts_in_a_batch_stay_in_their_episode(env) -> None:
    """Into the column with the bottle between clean episodes: it alone reports the contact, batched or alone."""
    thetas = np.stack([_theta(env, ROUTE_B), _theta(env, INTO_O), np.load(LEARNED), _theta(env, OVER_A)])
    env.reset(seed=0)
    batch = env.step_batch(thetas)[-1]
    clean, column, learned, over_a = batch
    assert column["contacts"] > 0 and column["clearances"]["O"].min() < 0.0 and not column["satisfied"]
    for info in (clean, learned, over_a):
        assert info["contacts"] == 0 and info["disturbed"] == [] and info["clearances"]["O"].min() > 0.0
    assert learned["solved"] and clean["solved"] and over_a["solved"]
    for theta, info in zip(thetas, batch):
        env.reset(seed=0)
        alone = env.step(theta)[-1]
        assert (alone["contacts"], alone["disturbed"], alone["robustness"]) == (
            info["contacts"], info["disturbed"], info["robustness"])


def _every_bound(obst: ArmObstacles, G: np.ndarray) -> np.ndarray:
    """The bounds of every pair at every pose, sphere to box (or sphere), as before issue 18's one-axis test."""
    arm, geoms = obst._arm_geoms, np.flatnonzero(obst._is_obstacle)
    p = G[:, arm, None, :]
    if obst._filter == "spheres":
        gap = p - G[:, None, geoms, :]
        d = np.sqrt(np.einsum("...i,...i->...", gap, gap)) - obst._arm_radius[:, None] - obst._obst_radius
    else:
        gap = np.maximum(np.abs(p - obst._obst_center) - obst._obst_half, 0.0)
        d = np.sqrt(np.einsum("...i,...i->...", gap, gap)) - obst._arm_radius[:, None]
    return d - 1e-6


@pytest.mark.parametrize("group", ["obstacles", "table", "pads", "bottles", "carried B"])
def test_the_one_axis_test_keeps_every_bound_below_the_cutoff_to_the_last_bit(env, group: str) -> None:
    """The bounds a measurement reads (below the cutoff, at or below 0 for a contact) are every pair's, bit for bit."""
    obst = _groups(env)[group]
    qpos, G = _poses(env)
    got, want = obst._lower_bounds(G), _every_bound(obst, G)
    near = want < obst.cutoff
    assert near.any() and (~np.isfinite(got)).any()  # both sides of the test are exercised
    np.testing.assert_array_equal(got < obst.cutoff, near)
    assert np.array_equal(got[near].view(np.int64), want[near].view(np.int64))
    np.testing.assert_array_equal(got <= 0.0, want <= 0.0)
