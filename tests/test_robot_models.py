"""robot_models: loading, frames, limits, Kinematics (finite differences), IK, support, CLI."""

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

import robot_models
from pft.cli import main as pft
from robot_models import (
    ConfigurationError,
    Kinematics,
    RobotModelError,
    UnknownConfiguration,
    UnknownFrame,
    UnknownRobot,
    convex_hull,
    load,
    polygon_margin,
    solve_positions,
)
from robot_models.erd import robots_dir, srdf_group_states

PANDA_A_MAX = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)  # Franka's published limits [rad/s^2]
UR_READY = (0.0, -0.5 * np.pi, 0.5 * np.pi, -0.5 * np.pi, -0.5 * np.pi, 0.0)

ARMS = ("panda", "ur5", "ur10")


@pytest.fixture(scope="module")
def robots():
    out = {name: load(name) for name in ARMS}
    out["athlete"] = load("athlete")
    out["athlete_fixed"] = load("athlete", fixed_base=True)
    return out


# ---------------------------------------------------------------- loading and names


def test_available_and_unknown_robot():
    names = robot_models.available()
    assert {"athlete", "panda", "ur10", "ur5"} <= set(names) and names == sorted(names)
    with pytest.raises(UnknownRobot) as info:
        load("athelete")
    assert info.value.available == names
    assert str(info.value) == f"unknown robot 'athelete'; available robots: {', '.join(names)}"


def test_unknown_frame_and_configuration_list_the_choices(robots):
    ur5 = robots["ur5"]
    with pytest.raises(UnknownFrame) as info:
        ur5.frame_id("tool1")
    assert "tool0" in info.value.available
    assert "unknown frame 'tool1'; available frames of 'ur5': universe, " in str(info.value)
    assert str(info.value).endswith("tool0")
    with pytest.raises(UnknownConfiguration, match=r"available: ready$"):
        ur5.configuration("home")
    with pytest.raises(UnknownFrame):
        Kinematics(ur5).position("nope")


def test_example_robot_data_found_through_the_distribution():
    root = robots_dir()
    assert root.parts[-3:] == ("share", "example-robot-data", "robots")
    assert (root / "panda_description" / "urdf" / "panda.urdf").is_file()
    states = srdf_group_states(root / "panda_description" / "srdf" / "panda.srdf")
    assert states["default"]["panda_joint4"] == pytest.approx(-2.35619)


@pytest.mark.parametrize(
    ("name", "n", "tool"),
    [("panda", 7, "panda_hand_tcp"), ("ur5", 6, "tool0"), ("ur10", 6, "tool0")],
)
def test_arms_load_with_a_tool_frame(robots, name, n, tool):
    robot = robots[name]
    assert (robot.nq, robot.nv, robot.n_joints) == (n, n, n)
    assert not robot.floating_base and robot.stance_frames == () and robot.stance_height == 0.0
    assert robot.tool_frame == tool
    assert robot.model.frames[robot.frame_id(tool)].name == tool
    assert robot.default_configuration == "ready"
    assert robot.joint_slice_q == slice(0, n) and robot.joint_slice_v == slice(0, n)
    for q in robot.configurations.values():
        assert robot.limits.violations(q) == []


def test_arm_limits_and_configurations(robots):
    panda = robots["panda"]
    assert panda.limits.names == tuple(f"panda_joint{k}" for k in range(1, 8))
    assert panda.limits.a_max.tolist() == list(PANDA_A_MAX)
    assert panda.limits.v_max.tolist() == [2.175] * 4 + [2.61] * 3  # the URDF's
    assert panda.configuration("ready") == pytest.approx(
        [0, -0.785398, 0, -2.35619, 0, 1.5707, 0.785398]
    )
    ur5 = robots["ur5"]
    assert ur5.configuration("ready").tolist() == list(UR_READY)
    assert ur5.limits.a_max.tolist() == [5.0] * 6
    # ready: tool0 points straight down (z axis along -z of the world)
    kin = Kinematics(ur5)
    kin.update(ur5.configuration("ready"))
    assert kin.rotation("tool0")[:, 2] == pytest.approx([0, 0, -1], abs=1e-9)


def test_athlete_slices_and_frames(robots):
    robot = robots["athlete"]
    assert (robot.nq, robot.nv, robot.n_joints) == (43, 42, 36)
    assert robot.joint_slice_q == slice(7, 43) and robot.joint_slice_v == slice(6, 42)
    assert robot.tool_frame == "limb1_tool"
    assert robot.stance_frames == tuple(f"limb{i}_tool" for i in range(2, 7))
    assert robot.stance_height == 0.25
    assert list(robot.configurations) == ["manipulate", "stand"]


def test_configurations_are_read_only_copies(robots):
    robot = robots["ur5"]
    with pytest.raises(ValueError, match="read-only"):
        robot.configurations["ready"][0] = 1.0
    q = robot.configuration("ready")
    q[0] = 1.0  # a copy
    assert robot.configurations["ready"][0] == 0.0
    with pytest.raises(ValueError, match="read-only"):
        robot.limits.q_max[0] = 0.0


def test_chain_joints_are_the_joints_that_move_a_frame(robots):
    athlete = robots["athlete"]
    names = athlete.limits.names
    chain = athlete.chain_joints("limb1_tool")
    assert chain == list(range(6))
    assert [names[k] for k in chain] == [
        f"limb1_{j}" for j in ("hy", "hp", "kp", "kr", "ap", "ar")
    ]  # base to tool
    assert athlete.chain_joints("limb3_tool") == list(range(12, 18))
    assert athlete.chain_joints("universe") == []  # the world frame: no joint moves it
    assert robots["athlete_fixed"].chain_joints("limb1_tool") == list(range(6))
    assert robots["panda"].chain_joints("panda_hand_tcp") == list(range(7))
    with pytest.raises(UnknownFrame, match="'nope'"):
        athlete.chain_joints("nope")


def test_robot_validates_what_it_is_given(robots):
    ur5 = robots["ur5"]
    with pytest.raises(UnknownFrame, match="'flange'"):
        dataclasses.replace(ur5, tool_frame="flange")
    high = np.array(UR_READY)
    high[2] = 4.0  # the elbow's limit is pi
    with pytest.raises(ConfigurationError, match=r"elbow_joint = 4 not in \[-3.14159, 3.14159\]"):
        dataclasses.replace(ur5, configurations={"bad": high})
    with pytest.raises(ConfigurationError, match=r"shape \(5,\)"):
        dataclasses.replace(ur5, configurations={"bad": np.zeros(5)})
    with pytest.raises(RobotModelError, match="nq = 6, nv = 6; 6 joints with floating_base=True"):
        dataclasses.replace(ur5, floating_base=True)


# ---------------------------------------------------------------- Kinematics


def sample_configuration(robot, kin, seed):
    """The default configuration moved by a random step, inside the joint limits."""
    rng = np.random.default_rng(seed)
    q = kin.integrate(
        robot.configuration(robot.default_configuration), 0.2 * rng.normal(size=robot.nv)
    )
    s = robot.joint_slice_q
    q[s] = np.clip(q[s], robot.limits.q_min + 1e-3, robot.limits.q_max - 1e-3)
    return q


def frames_of(robot):
    if robot.name == "athlete":
        return [f"limb{i}_tool" for i in range(1, 7)]
    return [robot.tool_frame]


@pytest.mark.parametrize("name", ["athlete", "athlete_fixed", *ARMS])
def test_tool_frame_jacobians_match_finite_differences(robots, name):
    robot = robots[name]
    kin = Kinematics(robot)
    q = sample_configuration(robot, kin, seed=3)
    frames = frames_of(robot)
    kin.update(q)
    jac = {f: kin.jacobian(f) for f in frames}
    jac6 = {f: kin.jacobian6(f) for f in frames}
    com = kin.com()
    jcom = kin.com_jacobian()
    assert kin.com() == pytest.approx(com, abs=1e-15)  # same CoM either way
    h = 1e-6
    for k in range(robot.nv):
        step = np.zeros(robot.nv)
        step[k] = h
        kin.update(kin.integrate(q, step))
        plus = {f: (kin.position(f), kin.rotation(f)) for f in frames}
        com_plus = kin.com()
        kin.update(kin.integrate(q, -step))
        minus = {f: (kin.position(f), kin.rotation(f)) for f in frames}
        com_minus = kin.com()
        for f in frames:
            fd = (plus[f][0] - minus[f][0]) / (2 * h)
            assert fd == pytest.approx(jac[f][:, k], abs=1e-6), (f, k)
            assert jac6[f][:3, k] == pytest.approx(jac[f][:, k], abs=1e-15)
            # angular part: world-axes rate of rotation, from (R+ - R-) R^T / 2h
            omega = pin.log3(plus[f][1] @ minus[f][1].T) / (2 * h)
            assert omega == pytest.approx(jac6[f][3:, k], abs=1e-6), (f, k)
        assert (com_plus - com_minus) / (2 * h) == pytest.approx(jcom[:, k], abs=1e-6)


def test_update_validates_the_configuration(robots):
    robot = robots["athlete"]
    kin = Kinematics(robot)
    with pytest.raises(ConfigurationError, match=r"q has shape \(36,\), expected \(43,\)"):
        kin.update(np.zeros(36))
    q = robot.configuration("stand")
    q[10] = np.nan
    with pytest.raises(ConfigurationError, match=r"non-finite entries at indices \[10\]"):
        kin.update(q)
    q = robot.configuration("stand")
    q[3:7] = [0.0, 0.0, 0.0, 2.0]
    with pytest.raises(ConfigurationError, match="has norm 2, expected 1"):
        kin.update(q)
    with pytest.raises(ConfigurationError, match=r"dv has shape \(43,\), expected \(42,\)"):
        kin.integrate(robot.configuration("stand"), np.zeros(43))


@pytest.mark.parametrize("name", ["athlete", "panda"])
def test_frame_kinematics_at_matches_update_and_keeps_the_state(robots, name):
    robot = robots[name]
    kin = Kinematics(robot)
    q0 = sample_configuration(robot, kin, seed=5)
    dv = 0.05 * np.random.default_rng(6).normal(size=(4, robot.nv))
    kin.update(q0)
    p0, j0 = kin.position(robot.tool_frame), kin.jacobian(robot.tool_frame)
    pos, jac = kin.frame_kinematics_at(q0, dv, robot.tool_frame)
    fast = kin.frame_kinematics_at(q0, dv, robot.tool_frame, check=False)
    assert kin.q.tolist() == q0.tolist()  # the last update's state is untouched
    assert kin.position(robot.tool_frame).tolist() == p0.tolist()
    assert kin.jacobian(robot.tool_frame).tolist() == j0.tolist()
    assert pos.shape == (4, 3) and jac.shape == (4, 3, robot.nv)
    for k in range(4):
        kin.update(kin.integrate(q0, dv[k]), check=False)
        assert pos[k] == pytest.approx(kin.position(robot.tool_frame), abs=1e-12)
        assert jac[k] == pytest.approx(kin.jacobian(robot.tool_frame), abs=1e-12)
        assert fast[0][k].tolist() == pos[k].tolist()
        assert fast[1][k].tolist() == jac[k].tolist()


def test_frame_kinematics_at_checks_its_input(robots):
    robot = robots["athlete"]
    kin = Kinematics(robot)
    q0 = robot.configuration("stand")
    with pytest.raises(ConfigurationError, match=r"dv has shape \(42,\), expected \(k, 42\)"):
        kin.frame_kinematics_at(q0, np.zeros(42), "limb1_tool")
    dv = np.zeros((3, 42))
    dv[2, 7] = np.inf
    with pytest.raises(
        ConfigurationError, match=r"non-finite entries at \(row, column\) \[\[2, 7\]\]"
    ):
        kin.frame_kinematics_at(q0, dv, "limb1_tool")
    with pytest.raises(ConfigurationError, match="has norm 2, expected 1"):
        kin.frame_kinematics_at(np.r_[q0[:3], 0.0, 0.0, 0.0, 2.0, q0[7:]], dv[:2], "limb1_tool")
    with pytest.raises(UnknownFrame, match="'nope'"):
        kin.frame_kinematics_at(q0, dv[:2], "nope")


def test_queries_refer_to_the_last_update_and_return_copies(robots):
    robot = robots["ur5"]
    kin = Kinematics(robot)
    kin.update(np.zeros(6))
    p = kin.position("tool0")
    p[0] += 10.0  # must not reach the kinematics' data
    assert kin.position("tool0")[0] == pytest.approx(p[0] - 10.0)
    assert kin.q.tolist() == [0.0] * 6
    with pytest.raises(ValueError, match="read-only"):
        kin.q[0] = 1.0


def test_com_is_current_after_com_jacobian_alone(robots):
    robot = robots["athlete"]
    kin = Kinematics(robot)
    kin.update(robot.configuration("stand"))
    stand = kin.com()
    q = robot.configuration("manipulate")
    kin.update(q)
    kin.com_jacobian()  # fills the CoM too; com() must not return the stale stand value
    fresh = pin.centerOfMass(robot.model, robot.create_data(), q)
    assert kin.com() == pytest.approx(fresh, abs=1e-12)
    assert kin.com()[2] != pytest.approx(stand[2])


def test_integrate_and_difference_are_inverse(robots):
    robot = robots["athlete"]
    kin = Kinematics(robot)
    q0 = robot.configuration("stand")
    dv = np.linspace(-0.3, 0.3, robot.nv)
    q1 = kin.integrate(q0, dv)
    assert np.linalg.norm(q1[3:7]) == pytest.approx(1.0)
    assert kin.difference(q0, q1) == pytest.approx(dv, abs=1e-12)
    # a pure base translation step (local frame = world here up to the -30 deg yaw)
    step = np.zeros(robot.nv)
    step[0] = 1.0
    moved = kin.integrate(q0, step)
    yaw = math.radians(-30.0)
    assert moved[:3] - q0[:3] == pytest.approx([math.cos(yaw), math.sin(yaw), 0.0])


# ---------------------------------------------------------------- IK


def test_ik_moves_the_ur5_tool_to_a_target(robots):
    robot = robots["ur5"]
    kin = Kinematics(robot)
    kin.update(robot.configuration("ready"))
    target = kin.position("tool0") + np.array([0.05, -0.10, 0.08])
    result = solve_positions(kin, {"tool0": target}, robot.configuration("ready"))
    assert result.converged and result.error <= 1e-8
    kin.update(result.q)
    assert kin.position("tool0") == pytest.approx(target, abs=1e-8)
    assert robot.limits.violations(result.q) == []


def test_ik_reports_an_unreachable_target(robots):
    robot = robots["ur5"]
    result = solve_positions(
        Kinematics(robot),
        {"tool0": [3.0, 0.0, 0.5]},
        robot.configuration("ready"),
        max_iterations=50,
    )
    assert not result.converged
    assert result.iterations == 50
    assert result.error > 3.0 - 0.95  # the UR5 reaches about 0.95 m from its shoulder


def test_ik_rederives_athlete_manipulate_from_stand(robots):
    robot = robots["athlete"]
    kin = Kinematics(robot)
    kin.update(robot.configuration("manipulate"))
    frames = ["limb1_tool", *robot.stance_frames]
    targets = {f: kin.position(f) for f in frames}
    start = robot.configuration("stand")
    start[:7] = robot.configuration("manipulate")[:7]  # hold the chassis at manipulate's pose
    result = solve_positions(kin, targets, start, move_base=False)
    assert result.converged, result.error
    assert result.q[:7] == pytest.approx(start[:7])
    assert robot.limits.violations(result.q[7:]) == []


def test_ik_rejects_bad_targets(robots):
    kin = Kinematics(robots["ur5"])
    with pytest.raises(robot_models.IKError, match="targets is empty"):
        solve_positions(kin, {}, np.zeros(6))
    with pytest.raises(robot_models.IKError, match="finite"):
        solve_positions(kin, {"tool0": [0.0, np.inf, 0.0]}, np.zeros(6))


# ---------------------------------------------------------------- support polygon


def test_convex_hull_and_margin_by_hand():
    square = [[0, 0], [2, 0], [2, 2], [0, 2], [1, 1], [1, 0]]  # an inner and an edge point
    hull = convex_hull(square)
    assert hull.tolist() == [[0, 0], [2, 0], [2, 2], [0, 2]]  # counter-clockwise
    assert polygon_margin([1.0, 1.0], hull) == pytest.approx(1.0)
    assert polygon_margin([0.5, 1.2, 7.0], hull) == pytest.approx(0.5)
    assert polygon_margin([3.0, 1.0], hull) == pytest.approx(-1.0)
    with pytest.raises(RobotModelError, match="collinear"):
        convex_hull([[0, 0], [1, 1], [2, 2]])
    with pytest.raises(RobotModelError, match=r"shape \(2, 2\)"):
        convex_hull([[0, 0], [1, 1]])


# ---------------------------------------------------------------- pft show-robot


def test_show_robot_writes_a_png(tmp_path, capsys):
    out = tmp_path / "athlete.png"
    assert (
        pft(["show-robot", "athlete", "--config", "manipulate", "-o", str(out), "--dpi", "40"]) == 0
    )
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {out}" in capsys.readouterr().out
    arm = tmp_path / "ur5.png"
    assert pft(["show-robot", "ur5", "-o", str(arm), "--dpi", "40"]) == 0
    assert arm.stat().st_size > 1000


def test_show_robot_unknown_names_exit_2(tmp_path, capsys):
    assert pft(["show-robot", "athlete", "--config", "sit", "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "unknown configuration 'sit' of 'athlete'; available: manipulate, stand" in err
    assert pft(["show-robot", "hexapod", "-o", str(tmp_path / "x.png")]) == 2
    assert f"available robots: {', '.join(robot_models.available())}" in capsys.readouterr().err
