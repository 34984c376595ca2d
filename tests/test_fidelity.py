"""The UR5e's three fidelities, and what "satisfied" means on it (issues 18 and 19).

Oracles: the physics episode of the same theta (the kinematic fidelity must
agree with it where the motion is feasible, and report what it reports where
it is not); the kinematic episode (the plan fidelity measures the same path,
so it can only be as robust or more where no primitive is inserted); the
formula on the DMP path itself; hand-made paths whose geometry is known
(through the column, under the table top, faster than the joints allow, out of
reach).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import pibb_tl.envs  # noqa: F401 - registers the environments
from pibb_tl.envs.ur5e_dmp import JOINT_SPEED_LIMIT, UR5eDMPEnv
from pibb_tl.task import load_task

LEARNED = Path(__file__).parent / "data" / "ur5e-reagent-learned-theta.npy"

TASK_3D = """
name = "ur5e-3d-table-probe"
dimension = 3
robot = "ur5e"
start = [0.45, 0.25, 0.20]
goal = [0.45, -0.25, 0.20]
duration = {duration}
dt = 0.02
formula = "F A & F G"

[regions.A]
shape = "box"
center = [0.45, 0.0, 0.20]
half_size = [0.05, 0.05, 0.05]

[regions.G]
shape = "sphere"
center = [0.45, -0.25, 0.20]
radius = 0.05
"""


def _task_3d(tmp_path: Path, duration: float = 3.0):
    path = tmp_path / f"probe-{duration}.toml"
    path.write_text(TASK_3D.format(duration=duration))
    return load_task(path)


def _through(task, points: list[list[float]]) -> np.ndarray:
    """The DMP theta fitted to the polyline through ``points`` (start ... goal), sampled at the task's steps."""
    P = np.asarray(points, dtype=float)
    s = np.linspace(0.0, 1.0, task.dmp.n_steps)
    knots = np.linspace(0.0, 1.0, len(P))
    Y = np.stack([np.interp(s, knots, P[:, d]) for d in range(P.shape[1])], axis=1)
    return task.dmp.fit(Y)


@pytest.fixture(scope="module")
def reagent():
    envs = {f: UR5eDMPEnv(task="ur5e-reagent", fidelity=f) for f in ("physics", "kinematic")}
    yield envs
    for e in envs.values():
        e.close()


def test_the_kinematic_episode_of_a_learned_result_agrees_with_the_physics(reagent) -> None:
    theta = np.load(LEARNED)
    info = {}
    for f, env in reagent.items():
        env.reset(seed=0)
        info[f] = env.step(theta)[-1]
    phys, kin = info["physics"], info["kinematic"]
    assert kin["fidelity"] == "kinematic" and phys["fidelity"] == "physics"
    assert phys["solved"] and kin["solved"]
    assert kin["grasped"] == phys["grasped"] == "B" and kin["placed"] and phys["placed"]
    assert abs(kin["robustness"] - phys["robustness"]) < 2e-3  # the tracking error of a learned path: ~1 mm
    # the kinematic motion is the plan: its end effector is where the IK put it
    assert kin["tracking_error_max"] < 1e-5


def test_a_path_through_the_column_touches_it_in_both_fidelities(reagent) -> None:
    env = reagent["kinematic"]
    task = env.task
    O = task.regions["O"]
    centre = np.asarray(O.center, dtype=float)[:2]
    theta = _through(task, [task.start, centre, task.goal])
    for f, e in reagent.items():
        e.reset(seed=0)
        info = e.step(theta)[-1]
        assert info["contacts"] > 0, f
        assert info["clearances"]["O"].min() < 0.0, f
        assert not info["satisfied"], f


@pytest.mark.parametrize("fidelity", ["physics", "kinematic"])
def test_a_path_under_the_table_top_is_not_satisfied(tmp_path: Path, fidelity: str) -> None:
    task = _task_3d(tmp_path)
    env = UR5eDMPEnv(task=task, fidelity=fidelity)
    try:
        env.reset(seed=0)
        over = env.step(_through(task, [task.start, [0.45, 0.0, 0.20], task.goal]))[-1]
        env.reset(seed=0)
        dip = env.step(_through(task, [task.start, [0.45, 0.0, 0.20], [0.45, -0.12, -0.06], task.goal]))[-1]
    finally:
        env.close()
    assert over["satisfied"] and over["table_contacts"] == 0
    assert over["table_clearance"].min() > 0.0
    # the formula alone holds on the dipping path (it passes A and reaches G) ...
    assert task.robustness(dip["planned_trajectory"]) > 0.0
    # ... the table does not
    assert dip["table_contacts"] > 0 and dip["table_clearance"].min() < 0.0
    assert not dip["satisfied"] and dip["robustness"] <= dip["table_clearance"].min() + 1e-12


@pytest.mark.parametrize("fidelity", ["physics", "kinematic", "plan"])
def test_a_motion_over_the_joint_speed_limit_is_not_satisfied(tmp_path: Path, fidelity: str) -> None:
    slow, fast = _task_3d(tmp_path, 3.0), _task_3d(tmp_path, 0.3)
    out = {}
    for name, task in (("slow", slow), ("fast", fast)):
        env = UR5eDMPEnv(task=task, fidelity=fidelity)
        try:
            env.reset(seed=0)
            out[name] = env.step(_through(task, [task.start, [0.45, 0.0, 0.20], task.goal]))[-1]
        finally:
            env.close()
    assert out["slow"]["satisfied"] and out["slow"]["joint_speed_violations"] == 0
    assert out["slow"]["joint_speed_max"] < JOINT_SPEED_LIMIT
    fast_info = out["fast"]
    assert fast_info["joint_speed_max"] > JOINT_SPEED_LIMIT and fast_info["joint_speed_violations"] > 0
    # the formula holds on the plan; the speed conjunct makes it unsatisfied
    assert fast.robustness(fast_info["planned_trajectory"]) > 0.0
    assert not fast_info["satisfied"]
    band = fast.margin / 0.1 * (1.0 - fast_info["joint_speed_max"] / JOINT_SPEED_LIMIT)
    table = fast_info["table_clearance"].min() if fidelity != "plan" else np.inf  # the plan measures no table
    assert fast_info["implicit_robustness"] == pytest.approx(min(band, table))


@pytest.fixture(scope="module")
def plan_reagent():
    env = UR5eDMPEnv(task="ur5e-reagent", fidelity="plan")
    yield env
    env.close()


def test_the_plan_episode_is_the_dmp_path_and_its_ik(plan_reagent) -> None:
    env, task = plan_reagent, plan_reagent.task
    env.reset(seed=0)
    info = env.step(np.load(LEARNED))[-1]
    assert info["fidelity"] == "plan" and info["solved"] is None and "clearances" not in info
    assert np.array_equal(info["trajectory"], info["planned_trajectory"])
    # the IK's joints put the flange on the lifted path (the closed form's FK against MuJoCo's, below)
    flange = np.array([env.tracker.site_position(q) for q in info["joint_positions"]])
    np.testing.assert_allclose(flange[:, :2], info["planned_trajectory"], atol=1e-9)
    np.testing.assert_allclose(flange[:, 2], task.plane_height, atol=1e-9)
    expected = min(task.robustness(info["planned_trajectory"]), info["joint_speed_margin"])
    assert info["robustness"] == expected and info["satisfied"]


def test_the_plan_episode_is_as_robust_as_the_kinematic_one_or_more() -> None:
    """No primitive inserted (no objects): the same path, the obstacles measured on the point only."""
    envs = {f: UR5eDMPEnv(task="ur5e-3d-column", fidelity=f) for f in ("plan", "kinematic")}
    try:
        task = envs["plan"].task
        # down into A, then past the column O (centre x = 0.55, y = -0.12) at 4-15 cm from its axis, to G
        thetas = np.array([_through(task, [task.start, [0.55, 0.12, 0.04], [0.55 + dx, -0.12, 0.15], task.goal])
                           for dx in (-0.15, -0.11, -0.08, -0.06, -0.04, 0.04, 0.06, 0.08, 0.11, 0.15)])
        infos = {}
        for f, env in envs.items():
            env.reset(seed=0)
            infos[f] = env.step_batch(thetas)[1]
    finally:
        for env in envs.values():
            env.close()
    plan = np.array([i["robustness"] for i in infos["plan"]])
    kin = np.array([i["robustness"] for i in infos["kinematic"]])
    assert np.all(plan >= kin - 1e-9)
    assert np.any(plan > kin + 1e-3)  # some samples bring the arm (not the tip) nearer the column


def test_a_plan_episode_out_of_reach_follows_the_flange(tmp_path: Path) -> None:
    task = _task_3d(tmp_path)
    theta = _through(task, [task.start, [1.3, 0.0, 0.20], task.goal])  # 1.3 m out: past the UR5e's reach
    envs = {f: UR5eDMPEnv(task=task, fidelity=f) for f in ("plan", "kinematic")}
    try:
        info = {}
        for f, env in envs.items():
            env.reset(seed=0)
            info[f] = env.step(theta)[-1]
    finally:
        for env in envs.values():
            env.close()
    plan, kin = info["plan"], info["kinematic"]
    assert plan["unreachable"] and plan["ik_failures"] == kin["ik_failures"] > 0
    assert np.abs(plan["ee_positions"] - plan["planned_ee_positions"]).max() > 0.2
    # the flange where the IK's best effort puts it: the kinematic episode's, by MuJoCo's kinematics
    np.testing.assert_allclose(plan["ee_positions"], kin["ee_positions"], atol=1e-9)
    assert plan["robustness"] == min(task.robustness(plan["trajectory"]), plan["joint_speed_margin"])
    assert not plan["satisfied"]


@pytest.mark.parametrize("fidelity", ["kinematic", "plan"])
def test_batches_equal_their_episodes_alone(reagent, plan_reagent, fidelity: str) -> None:
    env = reagent["kinematic"] if fidelity == "kinematic" else plan_reagent
    thetas = np.load(LEARNED) + np.random.default_rng(4).normal(0.0, 0.11, (6, env.n_params))
    alone = []
    for theta in thetas:
        env.reset(seed=0)
        alone.append(env.step(theta)[1])
    env.reset(seed=0)
    rewards, _ = env.step_batch(thetas[::-1])
    np.testing.assert_array_equal(rewards[::-1], alone)


def test_fidelity_is_checked() -> None:
    with pytest.raises(ValueError, match="fidelity must be one of physics, kinematic, plan"):
        UR5eDMPEnv(task="ur5e-reagent", fidelity="fast")


def test_the_export_of_a_path_under_the_table_is_refused_unless_forced(tmp_path: Path, capsys) -> None:
    from pibb_tl.cli import main

    task = _task_3d(tmp_path)
    theta_file = tmp_path / "dip.npy"
    np.save(theta_file, _through(task, [task.start, [0.45, 0.0, 0.20], [0.45, -0.12, -0.06], task.goal]))
    args = ["export", task.source, "--theta", str(theta_file), "--no-retime"]
    assert main([*args, "--out", str(tmp_path / "refused")]) == 2
    err = capsys.readouterr().err
    assert "in the table top at" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "refused" / "trajectory.csv").exists()
    main([*args, "--out", str(tmp_path / "forced"), "--force"])
    import json

    written = json.loads((tmp_path / "forced" / "trajectory.json").read_text())
    assert written["table_contacts"] > 0 and written["limit_check"]["forced"]


def test_explain_names_the_table_and_draws_the_plan_beside_the_motion(tmp_path: Path, capsys) -> None:
    from pibb_tl.cli import main

    task = _task_3d(tmp_path)
    theta_file = tmp_path / "dip.npy"
    np.save(theta_file, _through(task, [task.start, [0.45, 0.0, 0.20], [0.45, -0.12, -0.06], task.goal]))
    plot = tmp_path / "explain.png"
    assert main(["explain", task.source, "--theta", str(theta_file), "--out", str(plot)]) == 1
    out = capsys.readouterr().out
    lines = [line.strip() for line in out.splitlines()]
    # the table binds first: the formula alone is satisfied by this path
    assert lines[1].startswith("table: the robot") and "into the table top" in lines[1]
    assert any(line.startswith("tracking: error up to") for line in lines)
    assert plot.stat().st_size > 10_000


def test_the_self_clearance_agrees_with_mujocos_own_collision_detection() -> None:
    """Oracle: mj_collision's contacts between robot geoms of the full scene, at random arm poses."""
    import mujoco

    env = UR5eDMPEnv(task="ur5e-reagent")
    try:
        m, tr = env.model, env.tracker
        robot = tr.robot_geoms
        pairs = {tuple(p) for p in tr.self_clearance.pairs.tolist()}
        rng = np.random.default_rng(0)
        Q = rng.uniform(tr.q_low, tr.q_high, (400, 6))
        Q[:, 2] = rng.uniform(-3.1, 3.1, 400)  # the elbow folded often: where the wrists meet the upper arm
        qpos = tr.planned_qpos(Q)
        G = tr.kinematics.geom_positions(qpos)
        measured = tr.self_clearance.clearance(qpos, G)
        d = mujoco.MjData(m)
        touching = np.zeros(len(Q), dtype=bool)
        for t, q in enumerate(qpos):
            d.qpos[:] = q
            mujoco.mj_forward(m, d)
            for c in d.contact[: d.ncon]:
                a, b = sorted((int(c.geom[0]), int(c.geom[1])))
                if robot[a] and robot[b] and c.dist < 0:
                    assert (a, b) in pairs  # every self contact MuJoCo finds is a pair measured
                    touching[t] = True
        assert 5 < touching.sum() < len(Q) - 5  # the sample has both kinds of pose
        assert np.all(measured[touching] < 0.0)
        assert np.all(measured[~touching] > -1e-9)
    finally:
        env.close()


def test_a_trained_result_is_what_its_physics_episode_says(tmp_path: Path) -> None:
    """Two fidelities: the reported figures are those of a physics episode of the result (pibb-tl eval)."""
    import json

    from pibb_tl.cli import main

    out = tmp_path / "run"
    code = main(["train", "ur5e-3d-column", "--out", str(out), "--quiet"])
    result = json.loads((out / "result.json").read_text())
    assert result["restarts"][result["best_restart"]]["fidelity"]["training"] == "plan"
    assert code == (0 if result["solved"] else 1)
    env = UR5eDMPEnv(task="ur5e-3d-column")
    try:
        env.reset(seed=0)
        info = env.step(np.load(out / "theta.npy"))[-1]
    finally:
        env.close()
    assert info["fidelity"] == "physics"
    assert info["robustness"] == result["robustness"] and info["satisfied"] == result["satisfied"]
    assert info["solved"] == result["solved"]
    gap = result["restarts"][result["best_restart"]]["fidelity"]
    assert gap["first_result"]["physics"] == result["robustness"] or gap["went_on"]


def test_the_train_verdict_line_names_what_keeps_a_result_from_a_real_arm(tmp_path: Path, capsys) -> None:
    """Trained from a demonstration that dips under the table, with no update: the verdict says so, exit 1."""
    from pibb_tl.cli import main

    task = _task_3d(tmp_path)
    demo = tmp_path / "dip.csv"
    points = np.array([task.start, [0.45, 0.0, 0.20], [0.45, -0.12, -0.06], task.goal])
    s = np.linspace(0.0, 1.0, 60)
    knots = np.linspace(0.0, 1.0, len(points))
    rows = np.column_stack([s * task.duration, *(np.interp(s, knots, points[:, d]) for d in range(3))])
    demo.write_text("t,x,y,z\n" + "\n".join(",".join(f"{v:.6f}" for v in r) for r in rows) + "\n")
    code = main(["train", task.source, "--init", str(demo), "--out", str(tmp_path / "run"), "--quiet",
                 "--max-updates", "0"])
    line = capsys.readouterr().out.splitlines()[0]
    assert code == 1 and "NOT satisfied" in line
    assert "in the table at" in line and "tracking error" in line


@pytest.mark.parametrize("first, went_on", [("kinematic", ["physics"]), ("plan", ["kinematic", "physics"])])
def test_where_the_fidelities_disagree_the_restart_goes_on_in_the_next(tmp_path: Path, monkeypatch, first: str,
                                                                       went_on: list[str]) -> None:
    """The disagreement rule, forced: every cheaper judge says satisfied, the physics refuses every result but
    that of a physics phase, so the restart goes on from each result in the next fidelity (plan, kinematic,
    physics), each phase checkpointed, its figures added."""
    import pibb_tl.training._train as training

    calls = {"physics": 0, "kinematic": 0, "plan": 0}

    class Disagreeing(training.Evaluator):
        def __call__(self, theta):
            info = super().__call__(theta)
            fidelity = self.kwargs.get("fidelity")
            calls[fidelity] += 1
            if fidelity != "physics":
                return {**info, "satisfied": True}
            if calls["physics"] <= len(went_on):  # the physics judgement of a cheaper fidelity's result
                return {**info, "satisfied": False, "solved": False}
            return info

    monkeypatch.setattr(training, "Evaluator", Disagreeing)
    out = tmp_path / "run"
    kwargs = dict(out_dir=out, progress=False, restarts=1, extra_restarts=0, max_updates=2, patience=2,
                  branch_routes=False, fidelity=first)
    result = training.train("ur5e-3d-column", **kwargs)
    summary = result.restarts[0]
    phases = len(went_on) + 1
    assert calls == {"physics": phases, **{f: 1 for f in ("plan", "kinematic")[-len(went_on):]},
                     **{f: 0 for f in ("plan", "kinematic")[:2 - len(went_on)]}}
    assert summary.fidelity["training"] == first and summary.fidelity["went_on"] == went_on
    for fidelity in went_on:
        assert (out / "checkpoints" / f"restart-0-{fidelity}.npz").is_file()
    assert summary.updates == 2 * phases and summary.rollouts == 2 * phases * 21
    # started again, the finished run trains nothing and ends where it ended, every phase included
    calls.update(physics=0, kinematic=0, plan=0)
    again = training.train("ur5e-3d-column", **kwargs)
    assert np.array_equal(again.theta, result.theta) and again.restarts[0].updates == 2 * phases
    assert again.wall_time_s == result.wall_time_s


@pytest.mark.parametrize("fidelity", ["plan", "kinematic", "physics"])
def test_the_cli_trains_in_the_fidelity_asked_for(tmp_path: Path, fidelity: str) -> None:
    import json

    from pibb_tl.cli import main

    out = tmp_path / "run"
    main(["train", "ur5e-3d-column", "--fidelity", fidelity, "--restarts", "1", "--max-updates", "2", "--out",
          str(out), "--quiet"])
    result = json.loads((out / "result.json").read_text())
    chosen = result["restarts"][result["best_restart"]]
    assert result["settings"]["fidelity"] == fidelity and chosen["fidelity"]["training"] == fidelity
    assert set(chosen["fidelity"]["first_result"]) == {fidelity, "physics"}
