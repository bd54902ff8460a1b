"""The approach: straight when it can, planned by CasADi when it cannot; unreachable tubes."""

from __future__ import annotations

import time

import numpy as np
import pytest
from test_executor_panda import make_tube, run

import robot_models
from executor import Executor, ExecutorConfig, PlanningError
from executor.config import ApproachPlanner as ApproachPlannerMode
from executor.planner import ApproachPlanner
from pft.sim.plant import Plant, PlantConfig
from pft.tubes import tube_spec


@pytest.fixture(scope="module")
def panda() -> robot_models.Robot:
    return robot_models.load("panda")


def _start(robot: robot_models.Robot) -> tuple[np.ndarray, np.ndarray]:
    q0 = robot.configuration(robot.default_configuration)
    kin = robot_models.Kinematics(robot)
    kin.update(q0)
    return q0, kin.position(robot.tool_frame)


def test_planned_path_reaches_the_target_within_the_limits(panda: robot_models.Robot) -> None:
    q0, p0 = _start(panda)
    cfg = ExecutorConfig()
    target = p0 + np.array([-0.3, 0.2, 0.0])
    cov = 0.01**2 * np.eye(3)
    plan = ApproachPlanner(panda, cfg).plan(q0, target, cov, np.zeros((0, 3)))
    # the last waypoint is inside the first node's ellipsoid shrunk to approach_tolerance / 2
    assert plan.residual <= 0.5 * cfg.approach_tolerance * cfg.radius * 0.01 + 1e-6
    np.testing.assert_allclose(plan.tool_at(np.array([0.0]))[0], p0, atol=1e-9)
    lim = panda.limits
    t = np.arange(0.0, plan.duration + 0.02, 0.01)
    q = plan.q_at(t)
    assert np.all(q >= lim.q_min - 1e-9) and np.all(q <= lim.q_max + 1e-9)
    v = np.diff(q, axis=0) / 0.01
    assert np.all(np.abs(v) <= lim.v_max * 1.01)


def test_unreachable_target_raises(panda: robot_models.Robot) -> None:
    q0, _ = _start(panda)
    kin = robot_models.Kinematics(panda)
    kin.update(q0)
    shoulder = kin.position("panda_joint1")
    # straight up, inside the chain's reach bound (1.09 m) but beyond what the arm can do
    target = shoulder + np.array([0.0, 0.0, 0.98])
    with pytest.raises(PlanningError) as info:
        ApproachPlanner(panda, ExecutorConfig()).plan(
            q0, target, 1e-4 * np.eye(3), np.zeros((0, 3))
        )
    assert info.value.residual > 0.01


@pytest.mark.parametrize("background", [False, True])
@pytest.mark.parametrize("planner", ["always", "auto"])
def test_executor_approaches_then_tracks(
    panda: robot_models.Robot, planner: ApproachPlannerMode, background: bool
) -> None:
    q0, p0 = _start(panda)
    tube = make_tube(p0 + np.array([-0.12, 0.1, 0.05]), np.array([0.0, 0.05, 0.0]), n=20)
    # "auto" with little patience: it plans soon after the straight reference has arrived
    cfg = ExecutorConfig(deadline_ms=1e3, approach_planner=planner, approach_stall_time=0.3)
    ex = Executor(panda, tube_spec(tube), cfg, plan_in_background=background)
    if background and planner == "always":  # the first tick holds while the worker plans
        command, status = ex.step(Plant(panda, q0, PlantConfig(substep=0.005)).state)
        assert status.mode == "approach" and ex.approach_planning
        np.testing.assert_allclose(command.v_target, 0.0, atol=1e-9)
        wait_for_the_planner(ex)
    ticks = run(ex, Plant(panda, q0, PlantConfig(substep=0.005)), 10.0)
    modes = [s.mode for _, s in ticks]
    assert modes[0] == "approach" and modes[-1] == "done"
    if planner == "always":
        assert ex.approach_plan is not None or "tracking" in modes
    first = modes.index("tracking")
    assert all(s.inside for _, s in ticks[first:])


def wait_for_the_planner(ex: Executor, seconds: float = 60.0) -> None:
    """Wait (wall time) until the worker thread's plan is done."""
    deadline = time.monotonic() + seconds
    while ex.approach_planning and ex._approach._job.is_alive():
        assert time.monotonic() < deadline, "the planner did not finish"
        time.sleep(0.01)


def test_a_plan_in_the_background_is_the_plan_of_the_tick(panda: robot_models.Robot) -> None:
    """The worker thread's plan is the one the tick would have made, from the same state; the
    ticks meanwhile hold the tool where it was."""
    q0, p0 = _start(panda)
    tube = make_tube(p0 + np.array([-0.12, 0.1, 0.05]), np.array([0.0, 0.05, 0.0]), n=20)
    cfg = ExecutorConfig(deadline_ms=1e3, approach_planner="always")
    state = Plant(panda, q0, PlantConfig(substep=0.005)).state
    inline = Executor(panda, tube_spec(tube), cfg)
    inline.step(state)
    background = Executor(panda, tube_spec(tube), cfg, plan_in_background=True)
    for _ in range(3):
        command, status = background.step(state)
        assert status.mode == "approach"
        np.testing.assert_allclose(command.v_target, 0.0, atol=1e-9)
    wait_for_the_planner(background)
    background.step(state)
    assert not background.approach_planning
    a, b = inline.approach_plan, background.approach_plan
    assert a is not None and b is not None
    np.testing.assert_allclose(b.waypoints, a.waypoints, atol=1e-9)
    assert b.duration == pytest.approx(a.duration)


def test_a_plan_in_the_background_for_a_replaced_tube_is_dropped(
    panda: robot_models.Robot,
) -> None:
    q0, p0 = _start(panda)
    cfg = ExecutorConfig(deadline_ms=1e3, approach_planner="always")
    first = make_tube(p0 + np.array([-0.12, 0.1, 0.05]), np.array([0.0, 0.05, 0.0]), n=20)
    second = make_tube(p0 + np.array([0.05, -0.1, 0.0]), np.array([0.0, -0.05, 0.0]), n=20)
    ex = Executor(panda, tube_spec(first), cfg, plan_in_background=True)
    plant = Plant(panda, q0, PlantConfig(substep=0.005))
    ex.step(plant.state)
    ex.set_tube(tube_spec(second))
    assert not ex.approach_planning  # the first tube's plan is no longer wanted
    ex._approach._job.join()
    ex.step(plant.state)  # plans for the second tube
    wait_for_the_planner(ex)
    ex.step(plant.state)
    plan = ex.approach_plan
    assert plan is not None
    assert np.linalg.norm(plan.tool[-1] - second.mean[0]) < 0.01


@pytest.mark.parametrize("background", [False, True])
def test_unreachable_first_node_is_reported(panda: robot_models.Robot, background: bool) -> None:
    q0, _ = _start(panda)
    kin = robot_models.Kinematics(panda)
    kin.update(q0)
    top = kin.position("panda_joint1") + np.array([0.0, 0.0, 0.98])
    tube = make_tube(top, np.array([0.0, 0.0, -0.3]), n=20)
    cfg = ExecutorConfig(deadline_ms=1e3, approach_planner="always")
    ex = Executor(panda, tube_spec(tube), cfg, plan_in_background=background)
    plant = Plant(panda, q0, PlantConfig(substep=0.005))
    if background:
        ex.step(plant.state)
        wait_for_the_planner(ex)
    ticks = run(ex, plant, 0.5, until_done=False)
    assert ticks[-1][1].mode == "unreachable"
    assert "no approach" in (ticks[-1][1].last_error or "")
    np.testing.assert_allclose(ticks[-1][0].v_target, 0.0, atol=1e-12)
