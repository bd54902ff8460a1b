"""The executor on ATHLETE (36 joints, floating base, five stance wheels): runs and recoveries."""

from __future__ import annotations

import numpy as np
import pytest
from test_executor_panda import assert_within_limits, make_tube, run

import robot_models
from executor import Executor, ExecutorConfig, RobotState, StateError
from pft.sim.disturbance import ChassisPush, JointImpulse, ToolForce
from pft.sim.plant import Plant, PlantConfig
from pft.tubes import tube_spec

CFG = ExecutorConfig(deadline_ms=1e3)  # tests never time anything (see test_executor_panda)


@pytest.fixture(scope="module")
def athlete() -> robot_models.Robot:
    return robot_models.load("athlete")


def _start(robot: robot_models.Robot) -> tuple[np.ndarray, np.ndarray]:
    q0 = robot.configuration("manipulate")
    kin = robot_models.Kinematics(robot)
    kin.update(q0)
    return q0, kin.position(robot.tool_frame)


def test_undisturbed_run_inside_every_tick(athlete: robot_models.Robot) -> None:
    q0, p0 = _start(athlete)
    tube = make_tube(
        p0 + np.array([0.01, 0.0, -0.01]), np.array([-0.1, 0.2, 0.1]), n=50, sigma=0.02
    )
    ex = Executor(athlete, tube_spec(tube), CFG)
    plant = Plant(athlete, q0, PlantConfig(substep=0.004))
    ticks = run(ex, plant, 10.0)
    assert ticks[-1][1].mode == "done"
    following = [s for _, s in ticks if s.mode != "approach"]
    assert following and all(s.inside for s in following)
    assert all(s.mode != "decelerating" for _, s in ticks[1:])
    assert_within_limits(athlete, ticks)
    m = plant.metrics
    assert m.max_wheel_drift < 1e-3  # [m]
    assert m.max_position_excess == 0.0


@pytest.mark.parametrize(
    "push",
    [
        JointImpulse(joints=("limb1_hy", "limb1_hp", "limb1_kp"), delta_v=(0.5, 0.3, -0.3)),
        ToolForce(force=(0.0, 1500.0, 0.0), duration=0.3),
        ChassisPush(linear=(0.0, 0.25, 0.0), angular=(0.0, 0.0, 0.0), duration=0.5),
    ],
    ids=["joint_impulse", "tool_force", "chassis_push"],
)
def test_short_recovery(athlete: robot_models.Robot, push: object) -> None:
    """Pushed out of the tube mid-way: back inside within 2 s, limits and wheels held."""
    q0, p0 = _start(athlete)
    tube = make_tube(
        p0 + np.array([0.01, 0.0, -0.01]), np.array([-0.1, 0.2, 0.1]), n=60, sigma=0.01
    )
    ex = Executor(athlete, tube_spec(tube), CFG)
    plant = Plant(athlete, q0, PlantConfig(substep=0.004))
    ticks = run(ex, plant, 9.0, push, push_at=2.0)
    statuses = [s for _, s in ticks]
    out = [i for i, s in enumerate(statuses) if s.mode != "approach" and not s.inside]
    assert out, "the push did not throw the tool out of the tube"
    assert (out[-1] - out[0] + 1) * ex.config.dt <= 2.0 + 0.4  # push duration + 2 s
    assert statuses[-1].inside
    assert_within_limits(athlete, ticks)
    m = plant.metrics
    assert m.max_position_excess <= 1e-6
    assert m.max_wheel_drift < 5e-3


def test_bad_base_quaternion(athlete: robot_models.Robot) -> None:
    q0, p0 = _start(athlete)
    ex = Executor(athlete, tube_spec(make_tube(p0, np.array([0.0, 0.1, 0.0]))), CFG)
    q = q0.copy()
    q[3:7] *= 1.1
    with pytest.raises(StateError, match="quaternion"):
        ex.step(RobotState(0.0, q, np.zeros(athlete.nv)))
