import numpy as np
import pytest

import robot_models
from learner.construction import build_pft, learn_pft
from learner.io.demo_files import check_demonstration, read_demo_set
from learner.keytimes import key_times
from learner.motion_vars import identify_motion_variables
from pft.errors import PftError
from pft.sim import box_task
from robot_models import Kinematics, load, polygon_margin, solve_positions


@pytest.fixture(scope="module")
def demos():
    return box_task.generate(5, seed=0)


@pytest.fixture(scope="module")
def scenes():
    rng = np.random.default_rng(42)
    return [box_task.random_environment(rng) for _ in range(8)]


ROBOTS = robot_models.available()


def reach_limb1(robot, kin, target):
    """Independent check: Pinocchio IK of the tool alone, chassis fixed, from manipulate."""
    q0 = robot.configurations["manipulate"]
    result = solve_positions(kin, {robot.tool_frame: target}, q0, move_base=False, tol=1e-4)
    return result


def check_placement(robot, scenes):
    """The documented placement rules; returns the box-to-platform headings [deg]."""
    scene = box_task.scene_for(robot)
    reach = box_task.reach_for(robot)
    headings = []
    for env in scenes:
        box, platform = env.positions["box"], env.positions["platform"]
        assert box.shape == (3,) and platform.shape == (3,)
        # the grasp point is the top of a box standing on the task surface
        assert box[2] == pytest.approx(scene.support_height + scene.box_height)
        assert platform[2] == pytest.approx(scene.support_height + scene.platform_height)
        apart = np.linalg.norm(platform[:2] - box[:2])
        assert scene.separation[0] <= apart <= scene.separation[1]
        # the footprints cannot overlap in any orientation: their circumscribed circles are apart
        assert apart > np.sqrt(2.0) * (scene.box_half_size + scene.platform_half_size)
        for p in (box, platform):
            out = p[:2] - reach.shoulder[:2]
            r = np.linalg.norm(out)
            assert scene.radial[0] <= r <= scene.radial[1]
            off = np.angle(np.exp(1j * (np.arctan2(out[1], out[0]) - scene.heading)))
            assert abs(off) <= scene.azimuth
            if reach.wheels.size:
                wheels = reach.wheels[:, :2]
                assert np.min(np.linalg.norm(wheels - p[:2], axis=1)) >= scene.wheel_clearance
            if reach.hull is not None:  # outside the stance polygon, footprint and all
                assert polygon_margin(p, reach.hull) < -np.sqrt(2.0) * scene.box_half_size
        headings.append(np.rad2deg(np.arctan2(*(platform[1::-1] - box[1::-1]))))
    return np.array(headings)


def test_scenes_are_placed_as_documented(scenes):
    headings = check_placement("athlete", scenes)
    # the platform is on either side of the box, not only within 40 degrees of +y (the
    # robot's left): these 8 scenes carry towards 103, -91, -74, -126, 26, 98, -73 and -90
    # degrees
    assert np.sum(headings < 0.0) >= 3 and np.sum(headings > 0.0) >= 3
    assert np.sum(np.abs(headings - 90.0) > 40.0) >= 5


def test_athletes_derived_scene_is_its_tuned_scene():
    """ATHLETE's scene follows from its model: the scale factors are its tuned scene over R."""
    scene = box_task.scene_for("athlete")
    assert scene.reach == pytest.approx(1.82) and scene.chain_length == pytest.approx(1.82)
    assert scene.configuration == "manipulate"
    assert scene.heading == pytest.approx(0.0, abs=1e-9)  # limb 1 points along +x
    assert scene.ground == 0.0 and scene.support_height == 0.0  # the wheels stand on z = 0
    tuned = {
        "box_height": 0.30,
        "box_half_size": 0.20,
        "platform_height": 0.40,
        "platform_half_size": 0.30,
        "radial": (0.55, 1.25),
        "separation": (0.75, 1.3),
        "wheel_clearance": 0.70,
        "clearance": 0.12,
        "approach_height": 0.15,
        "retreat": 0.12,
        "speed": 0.07,
        "tremor": 0.002,
        "start_sigma": 0.01,
        "grasp_sigma": 0.004,
        "place_sigma": 0.02,
        "aim_sigma": 0.02,
        "correction_sigma": 0.01,
        "set_down_sigma": 0.003,
        "reach_margin": 0.10,
        "path_spacing": 0.05,
        "grasp_tolerance": 0.05,
        "place_tolerance": 0.10,
        "place_height_tolerance": 0.03,
        "max_drop": 0.15,
    }
    assert {k: getattr(scene, k) for k in tuned} == tuned
    assert scene.azimuth == pytest.approx(np.deg2rad(65.0))


def test_the_panda_gets_the_same_task_scaled_to_its_reach():
    scene = box_task.scene_for("panda")
    athlete = box_task.scene_for("athlete")
    # the panda's tool reaches 0.945 m from joint 1 (its links add up to 1.09 m)
    assert scene.reach == pytest.approx(0.945) and scene.chain_length == pytest.approx(1.09)
    k = scene.reach / athlete.reach
    for name in ("box_height", "box_half_size", "platform_height", "clearance", "place_sigma"):
        assert getattr(scene, name) == pytest.approx(k * getattr(athlete, name), rel=5e-3)
    assert scene.radial == pytest.approx((0.286, 0.649))
    assert scene.box_height == pytest.approx(0.156)
    # ATHLETE's joints (0.3 rad/s) limit its operator to 0.07 m/s; the panda's do not, and
    # its operator moves 6.3 % of the reach per second
    assert scene.speed == pytest.approx(0.0600, abs=2e-4)
    assert scene.support_height == 0.0 and scene.wheel_clearance == 0.0
    assert scene.heading == pytest.approx(0.0, abs=1e-9)  # the tool rests along +x


@pytest.mark.parametrize("robot", ROBOTS)
def test_every_robot_gets_a_scene_whose_nominal_path_it_reaches(robot):
    """Each shipped robot: a scene drawn for it is reached along the operator's path.

    Checked independently of the scene's own reach check: Pinocchio position IK of the tool
    alone from the task configuration, the base (if floating) held, within the joint limits.
    """
    scene = box_task.scene_for(robot)
    model = load(robot)
    assert scene.configuration == model.default_configuration
    assert 0.0 < scene.reach <= scene.chain_length + 1e-9
    if model.floating_base:  # a support stands on the ground; an arm's may be below its base
        assert scene.support_height >= scene.ground
    rng = np.random.default_rng(42)
    envs = [box_task.random_environment(rng, robot) for _ in range(3)]
    check_placement(robot, envs)
    kin = Kinematics(model)
    q0 = model.configurations[scene.configuration]
    home = box_task.reach_for(robot).home
    for env in envs:
        for point in box_task.nominal_path(env, scene, home):
            result = solve_positions(kin, {model.tool_frame: point}, q0, move_base=False, tol=1e-4)
            assert result.converged, (robot, env.positions, point, result.error)
            assert not model.limits.violations(result.q[model.joint_slice_q], tol=1e-9)
        assert box_task.in_reach(env, robot)


def test_a_support_lifts_the_task_where_the_ground_is_out_of_reach():
    """The B1's Z1 arm cannot point its upper arm below the horizontal: nothing near the ground
    in front of the feet is within reach, so the box and platform stand on a support, and a
    box dropped off the platform lands on it (the plant's ground)."""
    scene = box_task.scene_for("b1_z1")
    assert scene.ground == pytest.approx(0.0, abs=1e-6)  # feet on z = 0
    assert scene.support_height > 0.3
    env = box_task.random_environment(np.random.default_rng(1), "b1_z1")
    assert env.positions["box"][2] == pytest.approx(scene.support_height + scene.box_height)
    assert box_task.scene_for("athlete").support_height == 0.0
    assert box_task.scene_for("panda").support_height == 0.0


def test_scenes_are_within_reach_of_limb_1(scenes):
    robot = load("athlete")
    kin = Kinematics(robot)
    scene = box_task.scene_for("athlete")
    for env in scenes:
        for point in box_task.nominal_path(env, scene, box_task.reach_for("athlete").home):
            result = reach_limb1(robot, kin, point)
            assert result.converged, (env.positions, point, result.error)
            # only limb 1 moved: the stance legs and the chassis stay in manipulate
            q0 = robot.configurations["manipulate"]
            assert np.allclose(result.q[:7], q0[:7])
            assert np.allclose(result.q[13:], q0[13:])
        assert box_task.in_reach(env)


def test_a_point_out_of_reach_is_refused():
    reach = box_task.reach_for("athlete")
    far = reach.shoulder + np.array([2.5, 0.0, -1.0])  # beyond the 1.82 m limb
    assert not reach.reaches_path(far[None, :])
    _, err = reach.solve(far)
    assert err > 0.5


def test_demonstrations_follow_the_csv_contract(demos, tmp_path):
    assert [d.name for d in demos] == [f"box_to_platform_{k:03d}" for k in range(5)]
    for d in demos:
        check_demonstration(d, d.name)
        assert d.label == "box_to_platform"
        assert d.dim == 3
        assert sorted(d.positions) == ["box", "effector", "platform"]
        assert np.all(np.diff(d.t) > 0)
    paths = box_task.write_set(tmp_path, 5, seed=0)
    header = paths[0].read_text().splitlines()[0]
    assert header == (
        "t,effector.x,effector.y,effector.z,box.x,box.y,box.z,"
        "platform.x,platform.y,platform.z,contact"
    )
    back = read_demo_set(tmp_path / "box_to_platform")
    for a, b in zip(demos, back, strict=True):
        assert np.array_equal(a.t, b.t)
        assert np.array_equal(a.effector, b.effector)
        assert np.array_equal(a.contact, b.contact)


def test_contact_structure_grasp_carry_release(demos):
    scene = box_task.scene_for("athlete")
    for d in demos:
        keys = key_times(d)
        assert len(keys) == 4  # first sample, grasp, release, last sample
        grasp, release = keys[1], keys[2]
        c = d.contact
        assert np.all(c[:grasp] == 0) and np.all(c[grasp:release] == 1)
        assert np.all(c[release:] == 0)
        box, eff = d.positions["box"], d.effector
        platform = d.positions["platform"]
        assert np.all(platform == platform[0])  # the platform never moves
        assert np.all(box[:grasp] == box[0])  # the box waits on the ground
        # grasp: the effector at the box's top centre (aiming error 4 mm + tremor 2 mm)
        assert np.linalg.norm(eff[grasp] - box[0]) < 0.03
        # carried: the box keeps its offset to the effector
        offset = box[grasp:release] - eff[grasp:release]
        assert np.allclose(offset, offset[0])
        # released on the platform: bottom on its top, within the placement scatter
        bottom = box[release] - np.array([0.0, 0.0, scene.box_height])
        assert abs(bottom[2] - platform[0, 2]) < 0.02
        assert np.linalg.norm(bottom[:2] - platform[0, :2]) < 0.08
        assert np.all(box[release:] == box[release])
        # the box is lifted over the platform's edge on the way
        assert np.max(box[grasp:release, 2]) - scene.box_height > platform[0, 2] + 0.05


def test_operator_speeds_are_feasible_for_athlete(demos):
    for d in demos:
        step = np.linalg.norm(np.diff(d.effector, axis=0), axis=1) / np.diff(d.t)
        assert 0.12 < np.max(step) < 0.3  # peaks around 0.1-0.2 m/s
        moving = step[step > 0.03]
        assert 0.05 < np.mean(moving) < 0.12
        assert 30.0 < d.t[-1] < 90.0
        assert np.all(np.abs(np.diff(d.t) - 0.1) <= 0.0101)  # 10 Hz, 10 % jitter
    # the operator hesitates before the grasp: a dwell of at least 5 samples at rest
    for d in demos:
        grasp = key_times(d)[1]
        before = np.linalg.norm(np.diff(d.effector[grasp - 40 : grasp], axis=0), axis=1)
        assert np.sum(before < 0.004) >= 5


def test_generation_is_deterministic_and_bounded():
    a = box_task.generate(5, seed=7)
    b = box_task.generate(5, seed=7)
    c = box_task.generate(5, seed=8)
    assert all(np.array_equal(x.effector, y.effector) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0].effector, c[0].effector)
    with pytest.raises(box_task.BoxTaskError, match=r"must be in \[5, 30\], got 4"):
        box_task.generate(4, seed=0)
    with pytest.raises(box_task.BoxTaskError, match=r"must be in \[5, 30\], got 31"):
        box_task.generate(31, seed=0)
    with pytest.raises(robot_models.UnknownRobot, match="spot"):
        box_task.scene_for("spot")
    assert issubclass(box_task.BoxTaskError, PftError)


def test_scene_without_its_points_is_rejected():
    from learner.demonstration import Environment

    rng = np.random.default_rng(0)
    with pytest.raises(box_task.BoxTaskError, match="scene lacks 'platform'"):
        box_task.demonstrate(Environment(positions={"box": np.zeros(3)}), rng)
    with pytest.raises(box_task.BoxTaskError, match=r"'box' has shape \(2,\), expected \(3,\)"):
        box_task.demonstrate(
            Environment(positions={"box": np.zeros(2), "platform": np.zeros(3)}), rng
        )


def test_the_learner_makes_a_3d_tube_from_them(demos, scenes):
    env = scenes[0]
    tube = learn_pft(demos, env)
    assert tube.dim == 3
    assert len(tube.key_steps) == 4
    found = {(v["kind"], v["key"], v["object"]) for v in tube.variables}
    assert ("relobj", 1, "box") in found  # grasp at the box
    assert ("relobj", 2, "platform") in found  # release on the platform
    grasp = tube.key_steps[1]
    assert np.linalg.norm(tube.mean[grasp] - env.positions["box"]) < 0.01
    release = tube.key_steps[2]
    place = env.positions["platform"] + box_task.scene_for("athlete").place_offset
    assert np.linalg.norm(tube.mean[release] - place) < 0.02
    assert list(tube.contact[grasp : grasp + 3]) == [1, 1, 1]


def test_carries_in_any_heading_make_narrow_tubes_that_stay_lifted(demos, scenes):
    # The demonstrations carry towards 36, 36, -62, 82 and 93 degrees, the scenes towards
    # -126 to 103 degrees. Normalised by the minimal rotation between the carry chords, these
    # tubes had largest standard deviations of 0.19-0.52 m and carries that dipped up to 0.48 m
    # below the grasp (into the ground); by yaw and tilt, 0.09-0.14 m (the operator's sideways
    # bow, sd 0.1 of the carry's length) and never more than the tremor below it.
    variables = identify_motion_variables(demos)
    for env in scenes:
        build = build_pft(demos, env, variables)
        largest = np.sqrt(np.max(np.linalg.eigvalsh(build.tube.covariance)))
        assert 0.05 < largest < 0.15
        for nd in build.normalized:
            grasp, release = key_times(nd)[1:3]
            z = nd.effector[grasp : release + 1, 2]
            assert z.min() > min(z[0], z[-1]) - 0.01


def test_panda_scene_is_the_task_scaled_to_the_arm():
    rng = np.random.default_rng(3)
    env = box_task.random_environment(rng, robot="panda")
    assert env.positions["box"][2] == pytest.approx(0.156)
    robot = load("panda")
    kin = Kinematics(robot)
    q0 = robot.configurations[box_task.scene_for("panda").configuration]
    for point in (env.positions["box"], env.positions["platform"] + [0, 0, 0.156]):
        result = solve_positions(kin, {robot.tool_frame: point}, q0, tol=1e-4)
        assert result.converged
    demos = box_task.generate(5, seed=1, robot="panda")
    assert all(len(key_times(d)) == 4 for d in demos)
    assert all(np.max(np.abs(d.effector[:, :2])) < 1.0 for d in demos)


def test_panda_scenes_carry_to_either_side():
    rng = np.random.default_rng(42)
    headings = check_placement(
        "panda", [box_task.random_environment(rng, "panda") for _ in range(8)]
    )
    # 103, -91, -74, -95, -126, 26, 98 and -101 degrees: as on ATHLETE (the same sector scaled),
    # mostly across the arm, to its left and to its right
    assert np.sum(headings < 0.0) >= 3 and np.sum(headings > 0.0) >= 3


def test_a_scene_needs_a_tool_that_moves(tmp_path):
    """A robot file whose tool frame hangs on no joint gets no scene, with a clear message."""
    path = tmp_path / "stiff.toml"
    path.write_text(
        'name = "stiff"\n'
        'urdf = "erd:ur_description/urdf/ur5_robot.urdf"\n'
        'base = "fixed"\n'
        'tool_frame = "base_link"\n'
        'default_configuration = "zero"\n'
        "[configurations.zero]\n"
    )
    with pytest.raises(box_task.UnknownScene, match="no joint moves its tool 'base_link'"):
        box_task.scene_for(str(path))
