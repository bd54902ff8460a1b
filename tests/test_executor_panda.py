"""The executor on the fixed-base Panda: closed-loop runs, the clock, the gripper, bad input."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

import robot_models
from executor import (
    CovarianceError,
    Executor,
    ExecutorConfig,
    NonFiniteError,
    RobotState,
    StateError,
    TubeDimensionError,
    TubeInputError,
    TubeSpec,
)
from learner.demonstration import Environment
from learner.tube import Tube
from pft.sim.disturbance import JointImpulse
from pft.sim.plant import Plant, PlantConfig
from pft.tubes import tube_spec

CREATED = "2025-01-01T00:00:00.000Z"

CFG = ExecutorConfig(deadline_ms=1e3)
"""Tests never time anything: the deadline is out of reach, so no outcome depends on the load
of the machine (the late-tick path has its own test)."""


@pytest.fixture(scope="module")
def panda() -> robot_models.Robot:
    return robot_models.load("panda")


def _start(robot: robot_models.Robot) -> tuple[np.ndarray, np.ndarray]:
    q0 = robot.configuration(robot.default_configuration)
    kin = robot_models.Kinematics(robot)
    kin.update(q0)
    return q0, kin.position(robot.tool_frame)


def make_tube(
    start: np.ndarray,
    path: np.ndarray,
    *,
    n: int = 60,
    dt: float = 0.1,
    sigma: float = 0.01,
    contact: np.ndarray | None = None,
    environment: dict[str, np.ndarray] | None = None,
) -> Tube:
    """A straight tube from ``start`` along ``path`` [m], round of standard deviation sigma."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    c = np.zeros(n, np.int8) if contact is None else contact.astype(np.int8)
    keys = sorted({0, n - 1, *[int(k) for k in np.flatnonzero(np.diff(c)) + 1]})
    return Tube(
        label="line",
        dt=dt,
        frame="world",
        mean=start[None, :] + s * path[None, :],
        covariance=np.repeat((sigma**2 * np.eye(3))[None], n, axis=0),
        contact=c,
        key_steps=keys,
        variables=[],
        environment=Environment(positions=environment or {}),
        n_demonstrations=5,
        created=CREATED,
    )


def run(
    ex: Executor,
    plant: Plant,
    seconds: float,
    push: Any = None,
    push_at: float = math.inf,
    until_done: bool = True,
) -> list[tuple[Any, Any]]:
    """Close the loop; return (command, status) per tick."""
    out = []
    dt = ex.config.dt
    state = plant.state
    pushed = False
    for i in range(round(seconds / dt)):
        command, status = ex.step(state)
        out.append((command, status))
        if push is not None and not pushed and i * dt >= push_at:
            plant.apply(push)
            pushed = True
        if until_done and status.mode == "done":
            break
        state = plant.step(command, dt)
    return out


def assert_within_limits(robot: robot_models.Robot, ticks: list[tuple[Any, Any]]) -> None:
    lim = robot.limits
    prev = None
    for command, _ in ticks:
        assert np.all(command.q_target >= lim.q_min - 1e-9)
        assert np.all(command.q_target <= lim.q_max + 1e-9)
        assert np.all(np.abs(command.v_target) <= lim.v_max + 1e-9)
        if prev is not None:
            assert np.all(np.abs(command.v_target - prev) <= lim.a_max * 0.02 + 1e-9)
        prev = command.v_target


def test_undisturbed_run_stays_inside_and_finishes(panda: robot_models.Robot) -> None:
    q0, p0 = _start(panda)
    tube = make_tube(p0 + np.array([0.005, 0.0, 0.0]), np.array([0.0, 0.12, 0.06]))
    ex = Executor(panda, tube_spec(tube), CFG)
    ticks = run(ex, Plant(panda, q0, PlantConfig(substep=0.005)), 12.0)
    modes = [s.mode for _, s in ticks]
    assert modes[-1] == "done"
    following = [s for _, s in ticks if s.mode in ("tracking", "recovering", "done")]
    assert following and all(s.inside for s in following)
    assert "decelerating" not in modes[5:]
    assert ticks[-1][1].progress == pytest.approx(1.0)
    assert max(s.slack for _, s in ticks) < 1e-3  # zero to within the QP tolerance
    assert_within_limits(panda, ticks)


def test_a_mean_moving_along_a_wide_tube_is_followed_without_lag(panda: robot_models.Robot) -> None:
    """The velocity term is measured from the feed-forward, so the tool keeps up with the mean.

    The mean moves 0.3 m along y in 3 s (0.1 m/s) where the tube is wide (40 mm; 6 mm across).
    Measured when this test was written: median Mahalanobis distance 0.12 with the feed-forward;
    with the joints' own speed penalised instead (``v_track`` zero) the plan trailed the mean,
    0.40 (1.27 before the braking term).
    """
    q0, p0 = _start(panda)
    n = 31
    s = np.linspace(0.0, 1.0, n)[:, None]
    cov = np.diag([0.006**2, 0.04**2, 0.006**2])
    tube = Tube(
        label="line",
        dt=0.1,
        frame="world",
        mean=p0[None, :] + s * np.array([0.0, 0.3, 0.0])[None, :],
        covariance=np.repeat(cov[None], n, axis=0),
        contact=np.zeros(n, np.int8),
        key_steps=[0, n - 1],
        variables=[],
        environment=Environment(positions={}),
        n_demonstrations=5,
        created=CREATED,
    )
    ex = Executor(panda, tube_spec(tube), CFG)
    ticks = run(ex, Plant(panda, q0, PlantConfig(substep=0.005)), 8.0)
    following = [s.mahalanobis for _, s in ticks if s.mode == "tracking"]
    assert ticks[-1][1].mode == "done"
    assert len(following) > 100
    assert float(np.median(following)) < 0.3
    assert max(following) < 1.0
    assert_within_limits(panda, ticks)


def test_clock_stops_outside_and_resumes(panda: robot_models.Robot) -> None:
    q0, p0 = _start(panda)
    tube = make_tube(p0, np.array([0.0, 0.15, 0.0]), sigma=0.005)
    ex = Executor(panda, tube_spec(tube), CFG)
    push = JointImpulse(joints=("panda_joint2", "panda_joint4"), delta_v=(0.8, -0.8))
    ticks = run(ex, Plant(panda, q0, PlantConfig(substep=0.005)), 10.0, push, push_at=2.0)
    statuses = [s for _, s in ticks]
    outside = [i for i, s in enumerate(statuses) if s.mode == "recovering"]
    assert outside, "the push did not throw the tool out of the tube"
    for i in outside:  # no clock progress while outside (measured at that tick)
        assert statuses[i].step == statuses[i - 1].step
    last_out = outside[-1]
    assert statuses[last_out + 1].inside
    assert statuses[-1].step > statuses[last_out].step  # it carried on afterwards
    assert (last_out - outside[0]) * ex.config.dt < 2.0  # back within 2 s
    assert_within_limits(panda, ticks)


def test_clock_waits_while_the_tool_could_not_stop_inside(panda: robot_models.Robot) -> None:
    """The tool at the tube's mean but moving fast: the clock does not start until it slows.

    panda_joint2 at 1 rad/s (a_max 7.5 rad/s^2, servo lag 0.05 s) needs 1 / 15 + 0.05 = 0.117
    rad to stop, which moves the tool several centimetres: far outside a tube of 1 cm.
    """
    q0, p0 = _start(panda)
    tube = make_tube(p0, np.array([0.0, 0.05, 0.0]))
    still = Executor(panda, tube_spec(tube), CFG)
    _, status = still.step(RobotState(stamp=0.0, q=q0, v=np.zeros(panda.nv)))
    assert status.mode == "tracking" and status.step > 0.0  # at rest: the clock runs
    fast = Executor(panda, tube_spec(tube), CFG)
    v = np.zeros(panda.nv)
    v[1] = 1.0  # panda_joint2 [rad/s]
    _, status = fast.step(RobotState(stamp=0.0, q=q0, v=v))
    assert status.inside and status.mahalanobis < 0.1
    assert status.step == 0.0  # inside, but it would stop outside: the clock waits


def test_state_outside_the_joint_limits(panda: robot_models.Robot) -> None:
    """A joint 0.05 rad beyond its limit: the QP stays feasible and the joint comes back."""
    q0, p0 = _start(panda)
    lim = panda.limits
    j = 3  # panda_joint4
    q0[j] = lim.q_max[j] + 0.05
    tube = make_tube(p0, np.array([0.0, 0.05, 0.0]))
    ex = Executor(panda, tube_spec(tube), CFG)
    plant = Plant(panda, q0, PlantConfig(substep=0.005))
    ticks = run(ex, plant, 3.0, until_done=False)
    assert all(s.mode != "decelerating" for _, s in ticks[2:])
    assert_within_limits(panda, ticks)
    assert plant.state.q[j] <= lim.q_max[j] + 1e-6


def test_unreachable_tube_holds_still(panda: robot_models.Robot) -> None:
    q0, p0 = _start(panda)
    tube = make_tube(p0 + np.array([3.0, 0.0, 0.0]), np.array([0.0, 0.1, 0.0]))
    ex = Executor(panda, tube_spec(tube), CFG)
    ticks = run(ex, Plant(panda, q0, PlantConfig(substep=0.005)), 1.0, until_done=False)
    assert all(s.mode == "unreachable" for _, s in ticks)
    assert "beyond its reach" in (ticks[0][1].last_error or "")
    for command, _ in ticks:
        np.testing.assert_allclose(command.q_target, q0, atol=1e-9)
        np.testing.assert_allclose(command.v_target, 0.0, atol=1e-12)


def test_gripper_closes_only_at_the_object(panda: robot_models.Robot) -> None:
    q0, p0 = _start(panda)
    n = 40
    contact = np.zeros(n, np.int8)
    contact[15:30] = 1
    path = np.array([0.0, 0.1, 0.0])
    grasp = p0 + path * 15 / (n - 1)
    tube = make_tube(p0, path, n=n, contact=contact, environment={"box": grasp})
    ex = Executor(panda, tube_spec(tube), ExecutorConfig(grasp_tolerance=0.01, deadline_ms=1e3))
    assert ex.object_position is not None
    np.testing.assert_allclose(ex.object_position, grasp)
    ticks = run(ex, Plant(panda, q0, PlantConfig(substep=0.005)), 8.0)
    closed = [s for _, s in ticks if s.gripper_closed]
    assert closed and all(15 - 1e-6 <= s.step < 31 for s in closed)
    assert ticks[-1][0].gripper_closed is False
    # the object somewhere else: the clock waits at the grasp, then goes on with it open
    ex = Executor(
        panda,
        tube_spec(tube),
        ExecutorConfig(grasp_tolerance=0.01, grasp_timeout=0.5, deadline_ms=1e3),
    )
    ex.set_object_position(grasp + np.array([0.0, 0.0, 0.2]))
    ticks = run(ex, Plant(panda, q0, PlantConfig(substep=0.005)), 8.0)
    assert not any(s.gripper_closed for _, s in ticks)
    waited = [s for _, s in ticks if abs(s.step - 15.0) < 1e-6]
    assert len(waited) * ex.config.dt >= 0.5 - ex.config.dt
    assert any("grasp" in (s.last_error or "") for _, s in ticks)


def test_set_tube_continues_without_a_jump(panda: robot_models.Robot) -> None:
    q0, p0 = _start(panda)
    path = np.array([0.0, 0.12, 0.0])
    ex = Executor(panda, tube_spec(make_tube(p0, path)), CFG)
    plant = Plant(panda, q0, PlantConfig(substep=0.005))
    ticks = run(ex, plant, 2.0, until_done=False)
    before = ticks[-1][1].step
    new = make_tube(p0 + np.array([0.0, 0.0, 0.004]), path, n=120, dt=0.05)  # twice as many steps
    ex.set_tube(tube_spec(new))
    command, status = ex.step(plant.state)
    assert status.tube_id == new.id()
    assert status.mode == "tracking"
    assert abs(status.step - 2 * before) <= 3.0  # the nearest point of the new tube
    np.testing.assert_allclose(command.q_target, ticks[-1][0].q_target, atol=0.02)


def test_bad_states(panda: robot_models.Robot) -> None:
    q0, p0 = _start(panda)
    ex = Executor(panda, tube_spec(make_tube(p0, np.array([0.0, 0.1, 0.0]))))
    with pytest.raises(StateError, match=r"shape \(6,\), expected \(7,\)"):
        ex.step(RobotState(0.0, q0[:6], np.zeros(7)))
    bad = q0.copy()
    bad[2] = np.nan
    with pytest.raises(StateError, match=r"NaN or infinite numbers at indices \[2\]"):
        ex.step(RobotState(0.0, bad, np.zeros(7)))
    with pytest.raises(StateError, match="v"):
        ex.step(RobotState(0.0, q0, np.full(7, np.inf)))
    with pytest.raises(StateError, match="stamp"):
        RobotState(float("nan"), q0, np.zeros(7))


def _raw(n: int = 5, frame: str = "world") -> TubeSpec:
    """A tube that skips the learner's own checks (the executor must not)."""
    return TubeSpec(
        id="raw",
        label="raw",
        dt=0.1,
        frame=frame,
        mean=np.zeros((n, 3)) + np.array([0.3, 0.0, 0.5]),
        covariance=np.repeat(1e-4 * np.eye(3)[None], n, axis=0),
        contact=np.zeros(n, np.int8),
    )


def test_bad_tubes(panda: robot_models.Robot) -> None:
    _, p0 = _start(panda)
    flat = Tube(
        label="flat",
        dt=0.1,
        frame="world",
        mean=np.zeros((4, 2)),
        covariance=np.repeat(np.eye(2)[None], 4, axis=0),
        contact=np.zeros(4, np.int8),
        key_steps=[0, 3],
        variables=[],
        environment=Environment(positions={}),
        n_demonstrations=1,
        created=CREATED,
    )
    with pytest.raises(TubeDimensionError) as info:
        Executor(panda, tube_spec(flat))
    assert (info.value.expected, info.value.got) == (3, 2)
    raw = _raw()
    raw.mean[3, 1] = np.nan
    with pytest.raises(NonFiniteError, match=r"tube mean .*\(10,\)"):
        Executor(panda, raw)
    raw = _raw()
    raw.covariance[2] = np.diag([1e-4, 1e-4, -1e-6])
    with pytest.raises(CovarianceError) as cov_info:
        Executor(panda, raw)
    assert cov_info.value.step == 2 and cov_info.value.min_eigenvalue < 0
    raw = _raw()
    raw.covariance[1, 0, 1] = 1e-5  # not symmetric
    with pytest.raises(CovarianceError, match="step 1"):
        Executor(panda, raw)
    raw = _raw(frame="panda_link0")
    with pytest.raises(TubeInputError, match="frame 'panda_link0' is not supported"):
        Executor(panda, raw)
    ex = Executor(panda, tube_spec(make_tube(p0, np.array([0.0, 0.1, 0.0]))))
    with pytest.raises(NonFiniteError):
        ex.set_object_position(np.array([0.0, np.nan, 0.0]))
    bad = _raw()
    bad.covariance[0] = np.zeros((3, 3))
    with pytest.raises(CovarianceError):
        ex.set_tube(bad)
    assert ex.tube.label == "line"  # the old tube is kept


def test_late_and_failed_solves_brake_within_the_limits(panda: robot_models.Robot) -> None:
    q0, p0 = _start(panda)
    tube = make_tube(p0, np.array([0.0, 0.1, 0.0]))
    # every tick late: the executor brakes and says why
    ex = Executor(panda, tube_spec(tube), ExecutorConfig(deadline_ms=1e-6))
    ticks = run(ex, Plant(panda, q0, PlantConfig(substep=0.005)), 0.5, until_done=False)
    assert all(s.mode == "decelerating" for _, s in ticks)
    reason = ticks[-1][1].last_error or ""
    assert "late tick" in reason or "time limit" in reason  # OSQP's own time limit may stop it
    assert_within_limits(panda, ticks)
    np.testing.assert_allclose(ticks[-1][0].v_target, 0.0)
    # every solve failed (an iteration cap far too low to reach the accepted residual)
    cfg = ExecutorConfig(deadline_ms=1e3, osqp_max_iter=10, osqp_accept_residual=1e-12)
    ex = Executor(
        panda, tube_spec(make_tube(p0 + np.array([0.05, 0.0, 0.0]), np.array([0.0, 0.1, 0.0]))), cfg
    )
    moving = Plant(panda, q0, PlantConfig(substep=0.005))
    ticks = run(ex, moving, 0.3, until_done=False)
    assert any(s.mode == "decelerating" and "QP" in (s.last_error or "") for _, s in ticks)
    assert_within_limits(panda, ticks)
