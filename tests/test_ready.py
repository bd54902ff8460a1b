"""robot_models.ready: the ready-pose procedure, on a robot built here and on the shipped files."""

import itertools
import math
import re

import numpy as np
import pinocchio as pin
import pytest

from robot_models import ConfigurationError, Kinematics, RobotModelError, load
from robot_models.erd import robot_file
from robot_models.ready import ANGULAR_WEIGHT, DOWN_CONE, ReadyProblem, choose_ready
from robot_models.robot import Robot, joint_limits_from_model
from robot_models.robot_file import ROBOTS_DIR

# The shipped files whose `ready` comes from choose_ready, with the arguments their comment names.
SHIPPED = {
    "ur3": {},
    "kinova_gen2": {},
    "xarm7": {},
    "z1": {},
    "so101": {},
    "talos_left_arm": {"floor": -math.inf},
    "anymal_kinova": {},
    "b1_z1": {},
}
MARGIN = 0.25  # the margin every shipped ready was chosen with [fraction of the range]
SIGMA_FLOOR = 0.1  # least sigma_min of a shipped ready [-]
NEAR_OPTIMUM = 0.05  # largest distance of a shipped ready from its nearest local optimum [rad]


def _ur3() -> Robot:
    """The UR3 built here straight from example-robot-data's URDF (no robot file)."""
    urdf = robot_file("ur_description/urdf/ur3_robot.urdf")
    model = pin.buildModelFromUrdf(str(urdf))
    return Robot(
        name="ur3_test",
        model=model,
        floating_base=False,
        tool_frame="tool0",
        stance_frames=(),
        limits=joint_limits_from_model(model, False, np.full(6, 5.0)),
        configurations={"zero": np.zeros(6)},
        urdf=urdf,
    )


@pytest.fixture(scope="module")
def ur3() -> Robot:
    return _ur3()


@pytest.fixture(scope="module")
def ur3_ready(ur3: Robot):
    return choose_ready(ur3, starts=8, seed=1)


def _chain_length(robot: Robot, q: np.ndarray) -> float:
    kin = Kinematics(robot)
    kin.update(q)
    names = [robot.limits.names[k] for k in robot.chain_joints(robot.tool_frame)]
    points = [kin.position(n) for n in names] + [kin.position(robot.tool_frame)]
    return float(sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(points)))


# ---------------------------------------------------------------- the problem


def test_chain_length_is_the_same_at_every_configuration(ur3):
    problem = ReadyProblem(ur3)
    rng = np.random.default_rng(5)
    for q in rng.uniform(-3.0, 3.0, size=(3, 6)):
        assert _chain_length(ur3, q) == pytest.approx(problem.length, abs=1e-12)
    # the UR3's chain from the pan joint's origin to tool0 (upper arm 0.244 m, forearm 0.213 m,
    # shoulder, elbow and wrist offsets)
    assert 0.8 < problem.length < 0.9


def test_bounds_keep_the_margin_and_clip_ranges_wider_than_two_pi(ur3):
    problem = ReadyProblem(ur3, margin=0.25)
    # every UR3 joint is +-2 pi except the elbow (+-pi): all become [-pi, pi], 25 % in
    np.testing.assert_allclose(problem.lower, np.full(6, -0.5 * math.pi), atol=1e-12)
    np.testing.assert_allclose(problem.upper, np.full(6, 0.5 * math.pi), atol=1e-12)
    narrow = ReadyProblem(ur3, margin=0.1)
    np.testing.assert_allclose(narrow.upper, np.full(6, 0.8 * math.pi), atol=1e-12)


def test_sigma_min_is_that_of_the_normalised_jacobian(ur3):
    problem = ReadyProblem(ur3)
    kin = Kinematics(ur3)
    for x in np.random.default_rng(2).uniform(-1.5, 1.5, size=(4, 6)):
        kin.update(x)
        jac = kin.jacobian6("tool0")
        jn = np.vstack([jac[:3] / problem.length, ANGULAR_WEIGHT * jac[3:]])
        expected = np.linalg.svd(jn, compute_uv=False)[-1]
        assert problem.evaluate(x).sigma_min == pytest.approx(expected, rel=1e-10)


def test_sigma_min_vanishes_at_the_stretched_singular_pose(ur3):
    # all zeros: the UR arm stretched out with wrist_2 = 0, wrist_1 and wrist_3 axes parallel
    assert ReadyProblem(ur3).evaluate(np.zeros(6)).sigma_min < 1e-9


def test_margin_and_tool_position_are_reported(ur3):
    problem = ReadyProblem(ur3)
    x = np.array([0.0, -1.0, 1.0, -1.0, -1.0, 3.0])
    pose = problem.evaluate(x)
    # wrist_3 = 3.0 of [-pi, pi]: (pi - 3) / (2 pi) of the range from the upper end
    assert pose.margin == pytest.approx((math.pi - 3.0) / (2.0 * math.pi), abs=1e-12)
    kin = Kinematics(ur3)
    kin.update(x)
    np.testing.assert_allclose(pose.tool_position, kin.position("tool0"), atol=1e-12)
    # the default tool axis of tool0 is its z axis (tool0 sits 0.0819 m along it from wrist_3)
    z = kin.rotation("tool0")[:, 2]
    assert pose.down_angle == pytest.approx(math.acos(-z[2]), abs=1e-9)


# ---------------------------------------------------------------- the search


def test_choose_ready_keeps_margins_and_meets_the_preferences(ur3, ur3_ready):
    pose = ur3_ready
    problem = ReadyProblem(ur3)
    assert list(pose.joints) == list(ur3.limits.names)
    x = np.array(list(pose.joints.values()))
    assert np.all(x >= problem.lower - 1e-12) and np.all(x <= problem.upper + 1e-12)
    assert pose.margin >= 0.25 - 1e-12
    np.testing.assert_allclose(x, np.round(x, 2), atol=1e-12)  # rounded to 0.01 rad
    assert pose.sigma_min > SIGMA_FLOOR
    assert max(pose.violations.values()) < 0.01
    assert pose.down_angle < DOWN_CONE + math.radians(1.0)
    assert pose.tool_position[0] > 0.25 * problem.length  # in front
    assert 0.25 * problem.length - 0.01 < pose.tool_position[2] < 0.5 * problem.length + 0.01
    assert pose.sigma_min > 10 * problem.evaluate(np.full(6, 0.01)).sigma_min


def test_choose_ready_is_a_local_optimum_and_deterministic(ur3, ur3_ready):
    problem = ReadyProblem(ur3)
    x = np.array(list(ur3_ready.joints.values()))
    polished = problem.polish(x)
    assert np.max(np.abs(polished - x)) < NEAR_OPTIMUM
    assert problem.objective(x) - problem.objective(polished) < 0.01
    again = choose_ready(ur3, starts=8, seed=1)
    assert again.joints == ur3_ready.joints


def test_unrounded_values_are_exact_optima(ur3):
    pose = choose_ready(ur3, starts=4, seed=3, decimals=None)
    problem = ReadyProblem(ur3)
    x = np.array(list(pose.joints.values()))
    assert problem.objective(problem.polish(x)) > problem.objective(x) - 1e-4


def test_fixed_joints_are_held(ur3):
    fixed = {"shoulder_pan_joint": 0.3, "wrist_3_joint": -0.2}
    problem = ReadyProblem(ur3, fixed=fixed)
    assert problem.names == ["shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint"]
    pose = choose_ready(ur3, starts=2, fixed=fixed)
    assert pose.joints["shoulder_pan_joint"] == 0.3
    assert pose.joints["wrist_3_joint"] == -0.2


def test_bad_arguments_are_named(ur3):
    with pytest.raises(ConfigurationError, match="'knee' is not a joint of 'ur3_test'"):
        ReadyProblem(ur3, fixed={"knee": 0.0})
    with pytest.raises(ConfigurationError, match=r"elbow_joint = 4 is outside its limits"):
        ReadyProblem(ur3, fixed={"elbow_joint": 4.0})
    with pytest.raises(ConfigurationError, match="margin"):
        ReadyProblem(ur3, margin=0.5)
    with pytest.raises(RobotModelError, match="no joint left to vary"):
        ReadyProblem(ur3, fixed=dict.fromkeys(ur3.limits.names, 0.0))


# ---------------------------------------------------------------- the shipped files


@pytest.fixture(scope="module", params=sorted(SHIPPED))
def shipped(request):
    name = request.param
    robot = load(name)
    return name, robot, ReadyProblem(robot, **SHIPPED[name])


def test_shipped_ready_keeps_every_chain_joint_inside_the_margin(shipped):
    _, robot, _ = shipped
    q = robot.configuration("ready")[robot.joint_slice_q]
    for k in robot.chain_joints(robot.tool_frame):
        lo, hi = float(robot.limits.q_min[k]), float(robot.limits.q_max[k])
        if hi - lo > 2 * math.pi:
            lo, hi = max(lo, -math.pi), min(hi, math.pi)
        gap = min(q[k] - lo, hi - q[k])
        assert gap >= MARGIN * (hi - lo) - 1e-9, robot.limits.names[k]


def test_shipped_ready_is_dexterous_and_says_so(shipped):
    name, robot, problem = shipped
    pose = problem.evaluate(problem.variables(robot.configuration("ready")))
    assert pose.sigma_min > SIGMA_FLOOR
    text = (ROBOTS_DIR / f"{name}.toml").read_text(encoding="utf-8")
    stated = re.search(r"sigma_min = ([0-9.]+)", text)
    assert stated is not None
    assert float(stated.group(1)) == pytest.approx(pose.sigma_min, abs=5e-4)
    assert f"{problem.length:.3f} m" in text


def test_shipped_ready_is_near_a_local_optimum(shipped):
    _, robot, problem = shipped
    x = problem.variables(robot.configuration("ready"))
    polished = problem.polish(x)
    assert np.max(np.abs(polished - x)) < NEAR_OPTIMUM
    f, best = problem.objective(x), problem.objective(polished)
    assert f - best < 0.01 + 0.05 * abs(best)
