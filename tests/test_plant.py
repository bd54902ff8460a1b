import math

import numpy as np
import pinocchio as pin
import pytest

from executor.state import Command
from pft.errors import PftError
from pft.sim.disturbance import ChassisPush, JointImpulse, ToolForce
from pft.sim.plant import Plant, PlantConfig, PlantError, UnknownJoint, UnsupportedDisturbance
from robot_models import load
from robot_models.kinematics import Kinematics

HP = 1  # limb1_hp: a pitch joint, v_max 0.3 rad/s, a_max 0.6 rad/s^2
HY = 0  # limb1_hy: a yaw joint, v_max 0.5 rad/s


@pytest.fixture(scope="module")
def athlete():
    return load("athlete")


@pytest.fixture(scope="module")
def arm():
    """ATHLETE bolted to the world: a fixed-base robot with 36 joints and no chassis."""
    return load("athlete", fixed_base=True)


def hold(robot, q, v=None, closed=False):
    n = robot.n_joints
    qj = np.asarray(q)[robot.joint_slice_q]
    return Command(0.0, qj, np.zeros(n) if v is None else v, closed)


def run(plant, command, seconds, dt=0.02):
    for _ in range(round(seconds / dt)):
        plant.step(command, dt)
    return plant.state


def test_velocity_step_is_a_first_order_lag(arm):
    # kp = 0: the servo is a pure velocity loop, u(t) = w (1 - exp(-t / tau)) below a_max
    q0 = arm.configurations["manipulate"]
    plant = Plant(arm, q0, PlantConfig(kp=0.0, tau=0.05))
    w = 0.02  # initial acceleration w / tau = 0.4 rad/s^2 < a_max = 0.6
    v = np.zeros(arm.n_joints)
    v[HP] = w
    state = run(plant, hold(arm, q0, v), 0.1)
    t, tau = 0.1, 0.05
    assert state.v[HP] == pytest.approx(w * (1 - math.exp(-t / tau)), abs=1e-12)  # 0.0172933
    # position: the integral of the lag, w (t - tau (1 - exp(-t / tau))) = 0.0011353
    assert state.q[HP] - q0[HP] == pytest.approx(w * (t - tau * (1 - math.exp(-2.0))), abs=1e-7)
    others = np.delete(np.arange(arm.n_joints), HP)
    assert np.all(state.v[others] == 0.0)
    assert np.all(state.q[others] == q0[others])


def test_acceleration_and_velocity_saturate(arm):
    q0 = arm.configurations["manipulate"]
    plant = Plant(arm, q0, PlantConfig(kp=0.0))
    v = np.zeros(arm.n_joints)
    v[HP] = 1.0  # far beyond the 0.3 rad/s limit
    state = run(plant, hold(arm, q0, v), 0.2)
    # the lag asks for (0.3 - u) / tau >= 3.6 rad/s^2, so the 0.6 rad/s^2 limit holds: u = 0.6 t
    assert state.v[HP] == pytest.approx(0.6 * 0.2, abs=1e-12)
    state = run(plant, hold(arm, q0, v), 2.0)
    assert state.v[HP] == pytest.approx(0.3, abs=1e-12)
    assert np.all(np.abs(state.v) <= arm.limits.v_max)


def test_position_servo_is_critically_damped_and_reaches_the_target(arm):
    q0 = arm.configurations["manipulate"]
    plant = Plant(arm, q0)  # tau = 0.05 s, kp = 1 / (4 tau) = 5 1/s
    assert plant.config.position_gain == 5.0
    goal = q0[arm.joint_slice_q].copy()
    goal[HY] += 0.01  # small: below every saturation
    command = Command(0.0, goal, np.zeros(arm.n_joints), False)
    # double pole at -1/(2 tau) = -10 1/s: e(t) = e0 (1 + 10 t) exp(-10 t)
    state = run(plant, command, 0.3)
    e = 0.01 * (1 + 3.0) * math.exp(-3.0)
    assert goal[HY] - state.q[HY] == pytest.approx(e, abs=2e-5)
    trace = []
    for _ in range(100):
        trace.append(plant.step(command, 0.02).q[HY])
    assert max(trace) <= goal[HY] + 1e-12  # no overshoot
    assert trace[-1] == pytest.approx(goal[HY], abs=1e-6)


def test_targets_beyond_the_limits_are_clipped_and_reported(arm):
    q0 = arm.configurations["manipulate"].copy()
    q_max = arm.limits.q_max[HP]
    q0[HP] = q_max - 0.005
    plant = Plant(arm, q0)
    goal = q0[arm.joint_slice_q].copy()
    goal[HP] = q_max + 0.2
    run(plant, Command(0.0, goal, np.zeros(arm.n_joints), False), 3.0)
    assert plant.state.q[HP] <= q_max
    assert plant.state.q[HP] == pytest.approx(q_max, abs=1e-6)
    assert plant.metrics.max_position_excess == 0.0
    assert plant.metrics.max_command_excess == pytest.approx(0.2)


def test_consistent_stance_motion_moves_the_chassis_without_wheel_drift(athlete):
    q0 = athlete.configurations["manipulate"]
    plant = Plant(athlete, q0, PlantConfig(kp=0.0))
    kin = Kinematics(athlete)
    twist_world = np.array([0.02, -0.01, 0.005])  # chassis velocity [m/s], world axes
    # stance-leg rates that carry the chassis at that velocity with the wheels fixed
    for _ in range(50):  # 1 s
        q = plant.state.q
        kin.update(q)
        j = np.vstack([kin.jacobian(f) for f in athlete.stance_frames])
        x, y, z, w = q[3:7]
        r = pin.Quaternion(w, x, y, z).matrix()
        vb = np.concatenate([r.T @ twist_world, np.zeros(3)])
        dq = -np.linalg.pinv(j[:, 6:]) @ (j[:, :6] @ vb)
        plant.step(Command(0.0, q[7:], dq, False), 0.02)
    moved = plant.state.q[:3] - q0[:3]
    # the joints follow their rates with the 50 ms lag: T - tau (1 - exp(-T / tau)) = 0.95 s
    assert moved == pytest.approx(twist_world * (1.0 - 0.05 * (1 - math.exp(-20.0))), abs=1e-4)
    assert plant.metrics.max_wheel_drift < 1e-4
    assert np.max(np.linalg.norm(plant.wheel_offsets(), axis=1)) < 1e-4


def test_inconsistent_stance_motion_is_reported_as_drift(athlete):
    q0 = athlete.configurations["manipulate"]
    plant = Plant(athlete, q0)
    goal = q0[7:].copy()
    goal[6 + HP] += 0.05  # limb 2's hip pitch alone: the other four wheels resist
    run(plant, Command(0.0, goal, np.zeros(athlete.n_joints), False), 1.0)
    assert plant.metrics.max_wheel_drift > 0.01


def test_joint_impulse_decays_with_the_actuator_lag(arm):
    q0 = arm.configurations["manipulate"]
    plant = Plant(arm, q0, PlantConfig(kp=0.0))
    plant.apply(JointImpulse(joints=("limb1_hy",), delta_v=(0.02,)))
    assert plant.state.v[HY] == 0.0  # the measured velocity changes on the next step
    state = run(plant, hold(arm, q0), 0.1)
    # u(t) = 0.02 exp(-t / tau) (deceleration 0.4 < a_max); q = 0.02 tau (1 - exp(-t / tau))
    assert state.v[HY] == pytest.approx(0.02 * math.exp(-2.0), abs=1e-12)
    assert state.q[HY] - q0[HY] == pytest.approx(0.02 * 0.05 * (1 - math.exp(-2.0)), abs=1e-7)


def test_joint_impulse_is_clipped_at_the_velocity_limit(arm):
    q0 = arm.configurations["manipulate"]
    plant = Plant(arm, q0, PlantConfig(kp=0.0))
    plant.apply(JointImpulse(joints=("limb1_hp",), delta_v=(5.0,)))
    state = plant.step(hold(arm, q0), 0.001)
    # 0.3 rad/s, then one 1 ms sub-step of braking at 0.6 rad/s^2
    assert state.v[HP] == pytest.approx(0.3 - 0.6 * 0.001, abs=1e-12)


def test_tool_force_moves_the_tool_through_the_admittance(arm):
    q0 = arm.configurations["manipulate"]
    plant = Plant(arm, q0, PlantConfig(kp=0.0))
    kin = Kinematics(arm)
    kin.update(q0)
    jac = kin.jacobian(arm.tool_frame)
    lim = arm.limits
    k = lim.v_max / lim.effort
    k[6:] = 0.0  # only the tool limb yields
    force = np.array([0.0, 0.0, -200.0])  # 200 N down
    rates = k * (jac.T @ force)
    assert np.max(np.abs(rates) / lim.v_max) < 1.0  # no saturation
    assert plant.tool_force_rates(force) == pytest.approx(rates, abs=1e-15)
    p0 = plant.tool_position()
    plant.apply(ToolForce(force=tuple(force), duration=0.1))
    run(plant, hold(arm, q0), 0.1)
    expected = jac @ rates * 0.1  # straight-line estimate, good to second order
    assert plant.tool_position() - p0 == pytest.approx(expected, abs=2e-4)
    assert expected[2] < -0.001  # it does go down
    # the force is over: the joints stop where they are (kp = 0, no servo pull-back)
    q_end = plant.state.q.copy()
    run(plant, hold(arm, q0), 0.1)
    assert plant.state.q == pytest.approx(q_end, abs=1e-12)


def test_chassis_push_moves_the_chassis_with_the_wheels_fixed(athlete):
    q0 = athlete.configurations["manipulate"]
    plant = Plant(athlete, q0, PlantConfig(kp=0.0))
    tool0 = plant.tool_position()
    plant.apply(ChassisPush(linear=(0.05, 0.0, 0.0), angular=(0.0, 0.0, 0.0), duration=0.4))
    run(plant, hold(athlete, q0), 0.6)
    moved = plant.state.q[:3] - q0[:3]
    assert moved == pytest.approx([0.05 * 0.4, 0.0, 0.0], abs=3e-4)
    assert plant.metrics.max_wheel_drift < 1e-4
    # the tool limb's joints did not move, so the tool went with the chassis
    assert plant.state.q[7:13] == pytest.approx(q0[7:13], abs=1e-12)
    assert plant.tool_position() - tool0 == pytest.approx([0.02, 0.0, 0.0], abs=3e-4)


def test_box_is_grasped_carried_and_placed_on_the_platform(arm):
    q0 = arm.configurations["manipulate"]
    plant = Plant(arm, q0, box=np.zeros(3), platform=np.zeros(3))
    tool = plant.tool_position()
    platform = tool + np.array([0.0, 0.0, -0.30 - 0.02])  # box 0.3 m high, held 2 cm up
    plant.reset(q0, box=tool + np.array([0.01, 0.0, 0.0]), platform=platform, box_height=0.30)
    assert plant.box_state == "ground"
    plant.step(hold(arm, q0, closed=True), 0.02)  # 1 cm away: within the 5 cm tolerance
    assert plant.box_state == "held"
    goal = q0.copy()
    goal[HY] += 0.01
    run(plant, hold(arm, goal, closed=True), 2.0)
    assert plant.box_position == pytest.approx(plant.tool_position() + np.array([0.01, 0.0, 0.0]))
    plant.step(hold(arm, goal, closed=False), 0.02)
    assert plant.box_state == "platform"
    assert plant.box_placed
    assert plant.box_position[2] == pytest.approx(platform[2] + 0.30)
    assert plant.metrics.grasps == 1


def test_box_released_away_from_the_platform_drops_to_the_ground(arm):
    q0 = arm.configurations["manipulate"]
    plant = Plant(arm, q0)
    tool = plant.tool_position()
    plant.reset(q0, box=tool, platform=tool + np.array([1.0, 0.0, -0.6]), box_height=0.3)
    plant.step(hold(arm, q0, closed=True), 0.02)
    plant.step(hold(arm, q0, closed=False), 0.02)
    assert plant.box_state == "dropped"
    assert plant.box_position == pytest.approx([tool[0], tool[1], 0.3], abs=1e-9)


def test_box_released_off_the_platform_drops_onto_its_support(arm):
    """On a scene's support (the task surface 0.8 m up), a dropped box lands on the support."""
    q0 = arm.configurations["manipulate"]
    plant = Plant(arm, q0)
    tool = plant.tool_position()
    platform = tool + np.array([1.0, 0.0, -0.6])
    plant.reset(q0, box=tool, platform=platform, box_height=0.3, ground=0.8)
    plant.step(hold(arm, q0, closed=True), 0.02)
    plant.step(hold(arm, q0, closed=False), 0.02)
    assert plant.box_state == "dropped"
    assert plant.box_position == pytest.approx([tool[0], tool[1], 1.1], abs=1e-9)
    with pytest.raises(PlantError, match="ground must be a finite height"):
        plant.reset(q0, box=tool, platform=platform, box_height=0.3, ground=np.nan)


def test_gripper_closing_far_from_the_box_grasps_nothing(arm):
    q0 = arm.configurations["manipulate"]
    plant = Plant(arm, q0)
    tool = plant.tool_position()
    plant.reset(q0, box=tool + np.array([0.08, 0.0, 0.0]), platform=None, box_height=0.3)
    plant.step(hold(arm, q0, closed=True), 0.02)
    assert plant.box_state == "ground"
    assert plant.metrics.failed_grasps == 1


def test_bad_inputs_are_rejected_with_clear_messages(athlete, arm):
    q0 = athlete.configurations["manipulate"]
    plant = Plant(athlete, q0)
    n = athlete.n_joints
    with pytest.raises(
        PlantError, match=r"q_target \(35,\) and v_target \(36,\), expected \(36,\)"
    ):
        plant.step(Command(0.0, np.zeros(35), np.zeros(36), False), 0.02)
    bad = np.zeros(n)
    bad[3] = np.nan
    with pytest.raises(PlantError, match="NaN or infinite"):
        plant.step(Command(0.0, q0[7:], bad, False), 0.02)
    with pytest.raises(PlantError, match="dt must be a positive number"):
        plant.step(Command(0.0, q0[7:], np.zeros(n), False), 0.0)
    with pytest.raises(UnknownJoint, match="unknown joint 'elbow'; available: limb1_hy, "):
        plant.apply(JointImpulse(joints=("elbow",), delta_v=(0.1,)))
    with pytest.raises(PlantError, match=r"q0 has shape \(42,\), expected \(43,\)"):
        Plant(athlete, np.zeros(42))
    with pytest.raises(PlantError, match="box must be 3 finite numbers"):
        Plant(athlete, q0, box=np.array([0.0, np.inf, 0.0]))
    with pytest.raises(UnsupportedDisturbance, match="needs a floating base"):
        Plant(arm, arm.configurations["manipulate"]).apply(
            ChassisPush(linear=(0.1, 0, 0), angular=(0, 0, 0), duration=0.1)
        )
    with pytest.raises(PlantError, match=r"PlantConfig.tau must be a positive number \[s\]"):
        PlantConfig(tau=0.0)
    with pytest.raises(PlantError, match=r"drift_gain must be in \[0, 1\]"):
        PlantConfig(drift_gain=2.0)
    assert issubclass(PlantError, PftError)


def test_state_outside_the_limits_is_reported(arm):
    q0 = arm.configurations["manipulate"].copy()
    q0[HP] = arm.limits.q_max[HP] + 0.01  # start beyond the limit
    plant = Plant(arm, q0)
    assert plant.metrics.max_position_excess == pytest.approx(0.01)
