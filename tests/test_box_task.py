import numpy as np
import pytest

from learner.construction import build_pft, learn_pft
from learner.io.demo_files import check_demonstration, read_demo_set
from learner.keytimes import key_times
from learner.motion_vars import identify_motion_variables
from pft.errors import PftError
from pft.sim import box_task
from robot_models import Kinematics, load, solve_positions


@pytest.fixture(scope="module")
def demos():
    return box_task.generate(5, seed=0)


@pytest.fixture(scope="module")
def scenes():
    rng = np.random.default_rng(42)
    return [box_task.random_environment(rng) for _ in range(8)]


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
        assert box[2] == scene.box_height  # the grasp point is the top of a box on the ground
        assert platform[2] == scene.platform_height
        apart = np.linalg.norm(platform[:2] - box[:2])
        assert scene.separation[0] <= apart <= scene.separation[1]
        # the footprints cannot overlap in any orientation: their circumscribed circles are apart
        assert apart > np.sqrt(2.0) * (scene.box_half_size + scene.platform_half_size)
        for p in (box, platform):
            out = p[:2] - reach.shoulder[:2]
            r = np.linalg.norm(out)
            assert scene.radial[0] <= r <= scene.radial[1]
            assert abs(np.arctan2(out[1], out[0])) <= scene.azimuth  # the tool limb points along +x
            if reach.wheels.size:
                wheels = reach.wheels[:, :2]
                assert np.min(np.linalg.norm(wheels - p[:2], axis=1)) >= scene.wheel_clearance
        headings.append(np.rad2deg(np.arctan2(*(platform[1::-1] - box[1::-1]))))
    return np.array(headings)


def test_scenes_are_placed_as_documented(scenes):
    headings = check_placement("athlete", scenes)
    # the platform is on either side of the box, not only within 40 degrees of +y (the
    # robot's left): these 8 scenes carry towards 103, -91, -74, -126, 26, 98, -73 and -90
    # degrees
    assert np.sum(headings < 0.0) >= 3 and np.sum(headings > 0.0) >= 3
    assert np.sum(np.abs(headings - 90.0) > 40.0) >= 5


def test_panda_scenes_put_the_platform_all_around_the_box():
    rng = np.random.default_rng(42)
    headings = check_placement(
        "panda", [box_task.random_environment(rng, "panda") for _ in range(8)]
    )
    # 97, 5, -165, 109, -110, 169, 110 and -103 degrees: left and right of the box, towards
    # and away from the robot
    assert np.any(headings > 0.0) and np.any(headings < 0.0)
    assert np.any(np.abs(headings) < 90.0) and np.any(np.abs(headings) > 90.0)
    assert np.sum(np.abs(headings - 90.0) > 40.0) >= 4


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
    with pytest.raises(box_task.UnknownScene, match="available: \\['athlete', 'panda'\\]"):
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
    assert env.positions["box"][2] == pytest.approx(0.06)
    robot = load("panda")
    kin = Kinematics(robot)
    q0 = robot.configurations[box_task.scene_for("panda").configuration]
    for point in (env.positions["box"], env.positions["platform"] + [0, 0, 0.06]):
        result = solve_positions(kin, {robot.tool_frame: point}, q0, tol=1e-4)
        assert result.converged
    demos = box_task.generate(5, seed=1, robot="panda")
    assert all(len(key_times(d)) == 4 for d in demos)
    assert all(np.max(np.abs(d.effector[:, :2])) < 1.0 for d in demos)
