"""Export of a learned UR5e motion: files, frames, limits, replay, the CLI and the ur_rtde streaming script."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
import types
from pathlib import Path

import numpy as np
import pytest

import pibb_tl
from pibb_tl.cli import main
from pibb_tl.export import (
    CSV_NAME, JOINT_NAMES, JSON_NAME, UR5E_LIMITS, ExportedTrajectory, check_limits, export,
    joint_derivatives, read_export_csv, settling_tail,
)

ROOT = Path(__file__).resolve().parent.parent
#: A via-B path of ur5e-reagent (start, bottle B, the rack G): the fitted DMP satisfies the task without
#: contact, grasps bottle B and places it in the rack.
REAGENT_WAYPOINTS = np.array([[0.0, 0.60, 0.33], [1.2, 0.30, 0.22], [2.0, 0.26, 0.10], [3.2, 0.50, -0.30],
                              [4.0, 0.56, -0.33]])
# UR's published DH table of the UR5e (a, d, alpha), the oracle of the pose frame.
DH_A = [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0]
DH_D = [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996]
DH_ALPHA = [math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0]


def _dh_forward(q: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    for qi, a, d, al in zip(q, DH_A, DH_D, DH_ALPHA):
        ct, st, ca, sa = math.cos(qi), math.sin(qi), math.cos(al), math.sin(al)
        T = T @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d],
                          [0, 0, 0, 1]])
    return T


def _quat_to_matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@pytest.fixture(scope="module")
def reagent(tmp_path_factory):
    """The reagent task, a satisfying theta, its export folder, and the episode's info run separately."""
    task = pibb_tl.load_task("ur5e-reagent")
    theta = task.dmp.fit(REAGENT_WAYPOINTS[:, 1:], times=REAGENT_WAYPOINTS[:, 0])
    folder = tmp_path_factory.mktemp("export")
    np.save(folder / "theta.npy", theta)
    report = export(task, theta, folder / "out")
    import gymnasium as gym

    env = gym.make("pibb_tl/UR5eDMP-v0", task=task)
    env.reset(seed=0)
    _, _, _, _, info = env.step(theta.astype(env.action_space.dtype))  # as pibb_tl.training.evaluate
    env.close()
    return task, theta, folder, report, info


def test_export_writes_the_executed_motion_with_units(reagent):
    task, _, folder, report, info = reagent
    assert info["satisfied"] and info["contacts"] == 0 and not report.problems and report.info["export_contacts"] == 0
    header = (folder / "out" / CSV_NAME).read_text().splitlines()[0].split(",")
    assert header[0] == "t_s" and header[1] == "q_shoulder_pan_joint_rad"
    assert "qd_elbow_joint_rad_per_s" in header and "qdd_wrist_3_joint_rad_per_s2" in header
    assert header[19:29] == ["ee_x_m", "ee_y_m", "ee_z_m", "ee_qw", "ee_qx", "ee_qy", "ee_qz",
                             "ee_rx_rad", "ee_ry_rad", "ee_rz_rad"]
    csv = read_export_csv(folder / "out" / CSV_NAME)
    doc = json.loads((folder / "out" / JSON_NAME).read_text())
    tail = int(round(report.info["settle_s"] / task.dt))
    steps = len(info["executed"].ee_positions)  # the DMP samples and the grasp and place primitives
    assert info["solved"] and report.info["motion_samples"] == steps > task.n_steps and tail > 0
    assert csv.times.size == steps + tail and np.allclose(np.diff(csv.times), task.dt)
    # The gripper commands of the episode, then held through the tail (closed at the grasp, open at the place).
    assert np.array_equal(csv.gripper[:steps], info["executed"].gripper) and csv.gripper[-1] == csv.gripper[steps - 1]
    assert header[-1] == "gripper_cmd" and set(np.unique(csv.gripper)) == {0.0, 255.0}
    assert doc["motion_end_s"] == pytest.approx((steps - 1) * task.dt) and doc["settle_s"] == pytest.approx(tail * task.dt)
    assert doc["phases_s"]["grasp.close"][0] > 0 and doc["tcp_offset_m"] > 0.1  # the 2F-85's pinch point
    assert np.abs(csv.velocities[-1]).max() < 0.01  # the exported motion ends at rest
    assert doc["joint_names"] == list(JOINT_NAMES) and doc["units"]["qd"] == "rad/s" and doc["control_dt_s"] == task.dt
    for key, arr in (("q", csv.positions), ("qd", csv.velocities), ("qdd", csv.accelerations),
                     ("ee_position", csv.ee_positions), ("ee_quaternion", csv.ee_quaternions)):
        assert np.allclose(doc[key], arr, rtol=1e-10, atol=1e-11), key
    # The learned part is the training episode's motion (to 1 micrometre: the tracker's IK plan of a path
    # looks a few points ahead) up to its last two intervals, where the episode's servo targets end (its arm
    # is cut off moving: the feedforward differences see no next point) and the export's go on into the tail.
    episode = info["executed"].ee_positions
    assert np.linalg.norm(csv.ee_positions[: steps - 2] - episode[: steps - 2], axis=1).max() < 1e-6
    rows = info["executed"].samples  # the episode's joint rows are one per DMP sample
    assert np.abs(csv.positions[rows[:-2]] - info["joint_positions"][:-2]).max() < 1e-6
    assert doc["limit_check"]["passed"] and doc["replay_error_max_m"] < 1e-6


def _replayed_flange_path(task, csv: ExportedTrajectory) -> tuple[np.ndarray, np.ndarray]:
    """The flange positions (T, 3) and rotation matrices (T, 3, 3) of a fresh model of ``task``'s scene set to
    the CSV's joints (``mj_kinematics``): the replay, from the files alone."""
    import mujoco

    from pibb_tl.envs.scene import build_model

    model = build_model(task)
    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "attachment_site")
    qadr = [model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in JOINT_NAMES]
    path, frames = [], []
    for q in csv.positions:
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        path.append(data.site_xpos[site].copy())
        frames.append(data.site_xmat[site].reshape(3, 3).copy())
    return np.array(path), np.array(frames)


def test_replaying_the_exported_joints_reproduces_the_executed_path(reagent):
    task, _, folder, report, info = reagent
    csv = read_export_csv(folder / "out" / CSV_NAME)
    replayed, frames = _replayed_flange_path(task, csv)
    rot = [np.abs(m - _quat_to_matrix(*quat)).max() for m, quat in zip(frames, csv.ee_quaternions)]
    executed = report.info["export_ee_positions"]  # the flange path the simulated arm took, as tracked
    assert np.linalg.norm(replayed - executed, axis=1).max() < 1e-3  # the 1 mm
    steps = len(info["executed"].ee_positions)
    assert np.linalg.norm(replayed[: steps - 2] - info["executed"].ee_positions[: steps - 2], axis=1).max() < 1e-3
    assert np.linalg.norm(csv.ee_positions - executed, axis=1).max() < 1e-9
    assert max(rot) < 1e-9
    assert np.allclose(np.linalg.norm(csv.ee_quaternions, axis=1), 1.0) and (csv.ee_quaternions[:, 0] >= 0).all()


#: A learned ur5e-reagent result: the theta.npy of ``pibb-tl train ur5e-reagent --out DIR`` (seed 0, the
#: defaults, commit f1c0960; satisfied, bottle B placed, route B-G). A file, so the test does not depend on
#: the training reproducing it on this CPU.
LEARNED_REAGENT_THETA = ROOT / "tests" / "data" / "ur5e-reagent-learned-theta.npy"


def test_a_learned_reagent_result_exports_within_the_limits_and_replays_to_1_mm(tmp_path: Path):
    """The issue's must-show: ``pibb-tl export ur5e-reagent --theta`` on a learned theta, as a user runs it."""
    out = tmp_path / "export"
    code = main(["export", "ur5e-reagent", "--theta", str(LEARNED_REAGENT_THETA), "--out", str(out)])
    assert code == 0
    doc = json.loads((out / JSON_NAME).read_text())
    assert doc["limit_check"]["passed"] and not doc["limit_check"]["problems"]
    assert doc.get("retimed") is None and not doc.get("forced")  # as learned, not slowed down or forced
    assert doc["satisfied"] and doc["solved"] and doc["grasped"] == "B" and doc["placed"] is True
    speeds = np.abs(np.array(doc["qd"])).max(axis=0)
    assert (speeds <= UR5E_LIMITS.velocity + 1e-12).all()  # the check's verdict, against the published figure
    csv = read_export_csv(out / CSV_NAME)
    replayed, _ = _replayed_flange_path(pibb_tl.load_task("ur5e-reagent"), csv)
    assert np.linalg.norm(replayed - csv.ee_positions, axis=1).max() < 1e-3
    assert np.abs(csv.velocities[-1]).max() < 0.01  # it ends at rest (the settling tail)


def test_exported_pose_is_the_controllers_forward_kinematics(reagent):
    """World frame = UR's base frame, flange = DH frame 6: the published DH table gives the same pose."""
    _, _, folder, _, _ = reagent
    csv = read_export_csv(folder / "out" / CSV_NAME)
    for k in range(0, csv.times.size, 20):
        T = _dh_forward(csv.positions[k])
        assert np.linalg.norm(T[:3, 3] - csv.ee_positions[k]) < 2e-3  # the model's lengths are rounded to 1 mm
        assert np.abs(T[:3, :3] - _quat_to_matrix(*csv.ee_quaternions[k])).max() < 1e-9
        angle = np.linalg.norm(csv.ee_rotvecs[k])
        axis = csv.ee_rotvecs[k] / angle
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        rodrigues = np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K
        assert np.abs(rodrigues - T[:3, :3]).max() < 1e-9


def test_joint_derivatives_are_exact_on_quadratics_and_second_order_on_smooth_motion():
    t = np.arange(0, 2.0 + 1e-12, 0.02)
    c = np.array([[0.3, -1.0, 0.5, 0.0, 2.0, -0.7], [1.1, 0.2, -0.4, 0.9, 0.0, 0.3], [0.5, -0.25, 0.1, 1.0, -2.0, 0.0]])
    q = c[0] + np.outer(t, c[1]) + np.outer(t**2, c[2])
    qd, qdd = joint_derivatives(q, 0.02)
    assert np.allclose(qd, c[1] + 2 * np.outer(t, c[2]), atol=1e-9) and np.allclose(qdd, 2 * c[2], atol=1e-7)
    errs = []
    for dt in (0.02, 0.01):
        tt = np.arange(0, 2.0 + 1e-12, dt)
        qd, qdd = joint_derivatives(np.sin(3 * tt)[:, None], dt)
        errs.append((np.abs(qd[:, 0] - 3 * np.cos(3 * tt)).max(), np.abs(qdd[:, 0] + 9 * np.sin(3 * tt)).max()))
    assert errs[1][0] < errs[0][0] / 3.5 and errs[1][1] < errs[0][1] / 3.5  # second order: error / 4 per halving


def test_the_settling_tail_is_the_unforced_critically_damped_spring():
    task = pibb_tl.load_task("ur5e-reagent")
    dmp = task.dmp
    theta = dmp.fit(REAGENT_WAYPOINTS[:, 1:], times=REAGENT_WAYPOINTS[:, 0])
    tail = settling_tail(dmp, theta)
    roll = dmp.rollout(theta)
    e0, v0 = roll.positions[-1] - dmp.goal, roll.velocities[-1]
    w = dmp.alpha_z / (2 * dmp.tau)  # beta_z = alpha_z / 4: critically damped
    t = (np.arange(len(tail)) + 1)[:, None] * dmp.dt
    closed = dmp.goal + (e0 + (v0 + w * e0) * t) * np.exp(-w * t)
    assert np.abs(tail - closed).max() < 1e-12
    assert np.abs(tail[-1] - dmp.goal).max() <= 1e-4 and np.abs(v0).max() > 0.05  # it was moving, now it rests
    assert len(settling_tail(dmp, theta, seconds=0.5)) == 25


def _synthetic(**changes) -> ExportedTrajectory:
    T = 101
    base = dict(times=np.arange(T) * 0.01, positions=np.zeros((T, 6)), velocities=np.zeros((T, 6)),
                accelerations=np.zeros((T, 6)), ee_positions=np.zeros((T, 3)),
                ee_quaternions=np.tile([1.0, 0, 0, 0], (T, 1)), ee_rotvecs=np.zeros((T, 3)), torques=np.zeros((T, 6)))
    for key, (t, j, value) in changes.items():
        base[key] = base[key].copy()
        base[key][t, j] = value
    return ExportedTrajectory(**base)


def test_check_limits_names_joint_time_and_value():
    assert check_limits(_synthetic()) == []
    assert check_limits(_synthetic(velocities=(50, 4, 3.1))) == []  # 3.1 rad/s < 180 deg/s
    (v,) = check_limits(_synthetic(velocities=(50, 4, -4.0)))
    assert (v.kind, v.joint, v.time, v.value) == ("velocity", "wrist_2_joint", 0.5, -4.0)
    assert v.limit == pytest.approx(math.pi) and "wrist_2_joint velocity -4 rad/s" in v.message()
    assert "t = 0.500 s" in v.message() and "180 deg/s" in v.message()
    (p,) = check_limits(_synthetic(positions=(10, 0, 7.0)))
    assert (p.kind, p.joint) == ("position", "shoulder_pan_joint") and p.limit == pytest.approx(2 * math.pi)
    (tau,) = check_limits(_synthetic(torques=(20, 1, 151.0)))
    assert (tau.kind, tau.joint, tau.limit) == ("torque", "shoulder_lift_joint", 150.0)
    assert check_limits(_synthetic(torques=(20, 3, 27.9))) == [] and check_limits(_synthetic(torques=(20, 3, 28.1)))
    fast = _synthetic(accelerations=(0, 2, 9.0))
    assert check_limits(fast) == []  # UR publishes no acceleration limit: none by default
    (a,) = check_limits(fast, UR5E_LIMITS.with_acceleration(math.radians(180.0)))
    assert (a.kind, a.joint, a.value) == ("acceleration", "elbow_joint", 9.0)
    both = check_limits(_synthetic(velocities=(50, 4, -4.0), positions=(10, 0, 7.0)))
    assert [x.kind for x in both] == ["velocity", "position"]  # worst ratio first (4/pi > 7/2pi)


def test_cli_export(reagent, tmp_path: Path, capsys):
    _, _, folder, _, _ = reagent
    out = tmp_path / "cli"
    assert main(["export", "ur5e-reagent", "--theta", str(folder / "theta.npy"), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "limit check passed" in printed and (out / CSV_NAME).is_file() and (out / JSON_NAME).is_file()
    # A plain acceleration bound below the motion's peak refuses it, naming the joint.
    assert main(["export", "ur5e-reagent", "--theta", str(folder / "theta.npy"), "--out", str(tmp_path / "a"),
                 "--max-acceleration", "10"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "acceleration" in err and "_joint" in err and "nothing written" in err
    assert not (tmp_path / "a").exists()
    # Without the settling tail the learned motion ends moving: refused.
    assert main(["export", "ur5e-reagent", "--theta", str(folder / "theta.npy"), "--out", str(tmp_path / "s"),
                 "--settle", "0"]) == 2
    assert "the motion ends moving" in capsys.readouterr().err and not (tmp_path / "s").exists()
    assert main(["export", "case1", "--theta", str(folder / "theta.npy"), "--out", str(tmp_path / "p")]) == 2
    assert "UR5e tasks" in capsys.readouterr().err


def test_cli_export_refuses_a_motion_too_fast_for_the_ur5e_unless_forced(reagent, tmp_path: Path, capsys):
    """The same theta in a quarter of the time: the same path, four times the joint speed."""
    _, _, folder, report, _ = reagent
    text = (ROOT / "pibb_tl" / "tasks" / "ur5e-reagent.toml").read_text().replace("duration = 4.0", "duration = 1.0")
    fast = tmp_path / "fast.toml"
    fast.write_text(text)
    peak = np.abs(report.trajectory.velocities).max()
    assert 1.0 < peak < math.pi < 4 * peak  # within the limit at 4 s, over it at 1 s
    code = main(["export", str(fast), "--theta", str(folder / "theta.npy"), "--out", str(tmp_path / "no"),
                 "--no-retime"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0 and "_joint velocity" in err and "over the limit" in err
    assert "t = " in err and not (tmp_path / "no").exists()
    code = main(["export", str(fast), "--theta", str(folder / "theta.npy"), "--out", str(tmp_path / "yes"), "--force"])
    assert code == 0 and "warning:" in capsys.readouterr().err
    doc = json.loads((tmp_path / "yes" / JSON_NAME).read_text())
    assert not doc["limit_check"]["passed"] and doc["limit_check"]["forced"]
    speeds = [v for v in doc["limit_check"]["violations"] if v["kind"] == "velocity"]
    assert speeds and all(abs(v["value"]) > v["limit"] == pytest.approx(math.pi) for v in speeds)


def test_a_motion_too_fast_is_slowed_down_until_it_passes(reagent, tmp_path: Path, capsys):
    """A quarter of the time: refused with --no-retime; by default re-timed, re-simulated, still solved, within limits."""
    _, _, folder, report, info = reagent
    text = (ROOT / "pibb_tl" / "tasks" / "ur5e-reagent.toml").read_text().replace("duration = 4.0", "duration = 1.0")
    fast = tmp_path / "fast.toml"
    fast.write_text(text)
    args = ["export", str(fast), "--theta", str(folder / "theta.npy")]
    assert main([*args, "--out", str(tmp_path / "no"), "--no-retime"]) == 2
    capsys.readouterr()
    assert main([*args, "--out", str(tmp_path / "yes")]) == 0
    assert "slowed down to" in capsys.readouterr().out
    doc = json.loads((tmp_path / "yes" / JSON_NAME).read_text())
    r = doc["retimed"]
    # at most the 4 s at which this theta passes (the fixture), 4x: the last factor tried
    assert r["from_duration_s"] == 1.0 and 1.0 < r["to_duration_s"] <= 4.0 and "over the limit" in r["first_violation"]
    assert doc["limit_check"]["passed"] and not doc["limit_check"]["forced"]
    assert doc["satisfied"] == info["satisfied"] and doc.get("solved") == info.get("solved")
    assert doc["replay_error_max_m"] < 1e-3
    csv = read_export_csv(tmp_path / "yes" / CSV_NAME)
    assert np.abs(csv.velocities).max() <= math.pi  # every joint within the UR5e's 180 deg/s


# ----------------------------------------------------------------- streaming


def _load_script():
    spec = importlib.util.spec_from_file_location("stream_ur_rtde", ROOT / "scripts" / "stream_ur_rtde.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class _FakeRobot:
    """Stands in for ur_rtde: records the calls, follows commanded joints exactly."""

    def __init__(self, start, fail_at=None):
        self.q = list(start)
        self.calls: list[tuple] = []
        self.fail_at = fail_at

    def modules(self):
        robot = self

        class Control:
            def __init__(self, ip):
                robot.calls.append(("connect", ip))

            def moveJ(self, q, speed, acceleration):
                robot.calls.append(("moveJ", list(q), speed))
                robot.q = list(q)

            def initPeriod(self):
                robot.calls.append(("initPeriod",))
                return len(robot.calls)

            def servoJ(self, q, speed, acceleration, dt, lookahead, gain):
                if robot.fail_at is not None and sum(c[0] == "servoJ" for c in robot.calls) == robot.fail_at:
                    raise RuntimeError("connection lost")
                robot.calls.append(("servoJ", list(q), dt, lookahead, gain))
                robot.q = list(q)

            def waitPeriod(self, t_start):
                robot.calls.append(("waitPeriod", t_start))

            def servoStop(self):
                robot.calls.append(("servoStop",))

            def stopScript(self):
                robot.calls.append(("stopScript",))

        class Receive:
            def __init__(self, ip):
                pass

            def getActualQ(self):
                return list(robot.q)

        return (types.SimpleNamespace(RTDEControlInterface=Control),
                types.SimpleNamespace(RTDEReceiveInterface=Receive))


def test_stream_script_streams_the_resampled_joints_with_servoj(reagent, monkeypatch, tmp_path: Path, capsys):
    _, _, folder, _, _ = reagent
    csv = folder / "out" / CSV_NAME
    script = _load_script()
    assert script.main([str(csv), "--dry-run"]) == 0  # no ur_rtde needed
    assert "the motion commands the gripper (255 at t = " in capsys.readouterr().out
    assert "rtde_control" not in sys.modules or isinstance(sys.modules["rtde_control"], types.SimpleNamespace)
    traj = read_export_csv(csv)
    robot = _FakeRobot(np.zeros(6))
    control, receive = robot.modules()
    monkeypatch.setitem(sys.modules, "rtde_control", control)
    monkeypatch.setitem(sys.modules, "rtde_receive", receive)
    log = tmp_path / "log.csv"
    code = script.main([str(csv), "--robot-ip", "10.0.0.2", "--yes", "--rate", "500", "--settle", "0.1",
                        "--log", str(log)])
    assert code == 0, capsys.readouterr().err
    kinds = [c[0] for c in robot.calls]
    assert kinds[0] == "connect" and kinds[1] == "moveJ" and kinds[-2:] == ["servoStop", "stopScript"]
    assert np.allclose(robot.calls[1][1], traj.positions[0])
    servo = [c for c in robot.calls if c[0] == "servoJ"]
    t500 = np.arange(0, traj.times[-1] + 1e-9, 1 / 500)
    assert len(servo) == t500.size + 50  # the motion at 500 Hz, then 0.1 s holding the last pose
    sent = np.array([c[1] for c in servo])
    expected = np.column_stack([np.interp(t500, traj.times, traj.positions[:, j]) for j in range(6)])
    assert np.allclose(sent[: t500.size], expected) and np.allclose(sent[t500.size:], traj.positions[-1])
    assert all(c[2] == pytest.approx(0.002) and c[3] == 0.1 and c[4] == 300.0 for c in servo)
    assert kinds.count("initPeriod") == kinds.count("waitPeriod") == len(servo)
    assert log.is_file() and "largest measured deviation" in capsys.readouterr().out


def test_stream_script_stops_the_robot_on_an_error_and_refuses_bad_input(reagent, monkeypatch, tmp_path: Path,
                                                                        capsys):
    _, _, folder, _, _ = reagent
    csv = folder / "out" / CSV_NAME
    script = _load_script()
    robot = _FakeRobot(np.zeros(6), fail_at=100)
    control, receive = robot.modules()
    monkeypatch.setitem(sys.modules, "rtde_control", control)
    monkeypatch.setitem(sys.modules, "rtde_receive", receive)
    with pytest.raises(RuntimeError, match="connection lost"):
        script.main([str(csv), "--robot-ip", "10.0.0.2", "--yes"])
    assert [c[0] for c in robot.calls][-2:] == ["servoStop", "stopScript"]
    assert script.main([str(csv), "--robot-ip", "x", "--gain", "5000"]) == 2
    assert script.main([str(csv)]) == 2 and "--robot-ip" in capsys.readouterr().err
    # A file over the speed limit is not streamed.
    traj = read_export_csv(csv)
    rows = csv.read_text().splitlines()
    fast = tmp_path / "fast.csv"
    scaled = np.loadtxt(csv, delimiter=",", skiprows=1)
    scaled[:, 0] /= 8.0  # the same poses in an eighth of the time
    np.savetxt(fast, scaled, delimiter=",", header=rows[0], comments="", fmt="%.12g")
    assert traj.times.size == scaled.shape[0]
    assert script.main([str(fast), "--dry-run"]) == 2 and "not streaming it" in capsys.readouterr().err


def test_joint_torques_match_statics_and_the_last_links_inertia():
    """Oracles by hand: gravity torque = sum of the moments of the link weights; the last joint's inertial
    torque = (moment of inertia of everything it turns about its axis + armature) x acceleration."""
    import mujoco

    from pibb_tl.envs.ur5e_dmp import UR5eDMPEnv
    from pibb_tl.export import joint_torques

    env = UR5eDMPEnv("ur5e-reagent")
    model, tr = env.model, env.tracker
    q = np.array([[0.3, -1.2, 1.4, -1.7, -1.571, 0.4]])
    zero = np.zeros((1, 6))
    static = joint_torques(model, tr.qadr, tr.vadr, q, zero, zero)[0]
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0
    data.qpos[tr.qadr] = q[0]
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    weight = model.opt.gravity
    for j, jid in enumerate(tr.joint_ids):
        body = model.jnt_bodyid[jid]
        axis, anchor = data.xaxis[jid], data.xanchor[jid]
        moved = [b for b in range(model.nbody) if _descends(model, b, body)]
        moment = sum(np.cross(data.xipos[b] - anchor, model.body_mass[b] * weight) for b in moved)
        assert static[j] == pytest.approx(-float(np.dot(moment, axis)), abs=1e-9)  # the joint holds the weight
    qdd = np.zeros((1, 6))
    qdd[0, 5] = 2.0
    jid = tr.joint_ids[5]
    axis, anchor = data.xaxis[jid], data.xanchor[jid]
    inertia = 0.0
    for b in (b for b in range(model.nbody) if _descends(model, b, model.jnt_bodyid[jid])):
        R = data.ximat[b].reshape(3, 3)
        I_world = R @ np.diag(model.body_inertia[b]) @ R.T
        r = data.xipos[b] - anchor
        r_perp = r - np.dot(r, axis) * axis
        inertia += float(axis @ I_world @ axis) + model.body_mass[b] * float(r_perp @ r_perp)
    inertia += model.dof_armature[tr.vadr[5]]
    moving = joint_torques(model, tr.qadr, tr.vadr, q, zero, qdd)[0]
    assert moving[5] - static[5] == pytest.approx(inertia * 2.0, rel=1e-9)
    env.close()


def _descends(model, body: int, ancestor: int) -> bool:
    while body > 0:
        if body == ancestor:
            return True
        body = model.body_parentid[body]
    return ancestor == 0
