import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

import robot_models
from pft import recovery as harness
from pft.sim.disturbance import ChassisPush, JointImpulse, ToolForce
from pft.sim.plant import Plant
from robot_models import RobotFileError, UnknownRobot


def result(index, size, **kw):
    kind = None if size == "none" else kw.pop("kind", "tool_force")
    return harness.TrialResult(
        index=index, size=size, kind=kind, target=kw.pop("target", 0.0), **kw
    )


def test_summary_counts_by_size_class():
    results = [
        result(0, "none", box_state="platform"),
        result(1, "large", peak_mahalanobis=6.5, recovery_time=0.8, box_state="platform"),
        result(
            2,
            "large",
            peak_mahalanobis=7.5,
            recovery_time=2.5,
            box_state="platform",
            outside_after_recovery=7,
            re_exits=2,
        ),
        result(
            3,
            "small",
            peak_mahalanobis=1.2,
            recovery_time=0.0,
            box_state="dropped",
            max_limit_excess=2e-7,
            max_wheel_drift=0.001,
            decelerating_ticks=3,
        ),
        result(
            4,
            "large",
            peak_mahalanobis=9.0,
            recovered=False,
            recovery_time=math.nan,
            exception="SolverSetupError: x",
        ),
    ]
    s = harness.summarize(results)
    assert list(s) == ["none", "small", "large", "all"]
    large = s["large"]
    assert large["trials"] == 3
    assert large["recovered"] == pytest.approx(2 / 3)
    assert large["recovered_within_2s"] == pytest.approx(1 / 3)  # 2.5 s is too late
    assert large["recovery_time_median"] == pytest.approx(1.65)  # of 0.8 and 2.5
    assert large["recovery_time_max"] == pytest.approx(2.5)
    assert large["peak_mahalanobis_min"] == pytest.approx(6.5)
    assert large["peak_mahalanobis_median"] == pytest.approx(7.5)
    assert large["unhandled_failures"] == 1
    assert large["box_on_platform"] == pytest.approx(2 / 3)
    a = s["all"]
    assert a["trials"] == 5
    assert a["recovered_within_2s"] == pytest.approx(3 / 5)
    assert a["max_limit_excess"] == pytest.approx(2e-7)
    assert a["max_wheel_drift"] == pytest.approx(0.001)
    assert a["decelerating_ticks"] == 3
    met = harness.check_targets(s)
    assert met == {
        "recovered_within_2s": False,
        "max_limit_excess": True,
        "max_wheel_drift": True,
        "unhandled_failures": False,
        "box_on_platform": False,
        "undisturbed_inside": True,
    }
    assert (large["outside_after_recovery"], large["re_exits"], large["re_exit_trials"]) == (
        7,
        2,
        1,
    )
    rows = harness.table_rows(s)
    assert rows[2][:4] == ["large", 3, "66.7 %", "33.3 %"]
    assert rows[2][-2:] == [7, "2 (1)"]  # ticks outside after recovery; re-exits (trials)
    assert len(rows[2]) == len(harness.TABLE_HEADER)
    assert large["reached_target"] == 1.0  # targets 0 in these made-up results
    report = harness.report(harness.RecoveryConfig(trials=5), results, 1.0)
    text = json.dumps(report, allow_nan=False)  # NaN became null
    assert json.loads(text)["trials"][4]["recovery_time"] is None


def test_config_is_validated():
    with pytest.raises(harness.RecoveryError, match="trials must be >= 1, got 0"):
        harness.RecoveryConfig(trials=0)
    with pytest.raises(UnknownRobot, match="spot"):
        harness.RecoveryConfig(robot="spot")
    with pytest.raises(RobotFileError, match="no such robot file"):
        harness.RecoveryConfig(robot="nowhere/arm.toml")
    with pytest.raises(harness.RecoveryError, match="non-empty subset"):
        harness.RecoveryConfig(classes=("huge",))
    with pytest.raises(harness.RecoveryError, match=r"n_demos must be in \[5, 30\], got 3"):
        harness.RecoveryConfig(n_demos=3)
    # the tolerances follow from the scene's box and platform, which scale with the reach
    athlete = harness.RecoveryConfig()
    assert athlete.plant_config.grasp_tolerance == athlete.executor_config.grasp_tolerance == 0.05
    assert (athlete.plant_config.place_tolerance, athlete.plant_config.max_drop) == (0.10, 0.15)
    assert athlete.plant_config.place_height_tolerance == 0.03
    panda = harness.RecoveryConfig(robot="panda")  # box 0.156 m high, 0.208 m wide
    assert panda.plant_config.grasp_tolerance == panda.executor_config.grasp_tolerance == 0.026
    assert (panda.plant_config.place_tolerance, panda.plant_config.max_drop) == (0.052, 0.078)
    assert panda.executor_config.deadline_ms == harness.SIMULATION_DEADLINE_MS


def test_large_class_starts_three_sigma_outside_the_tube():
    radius = math.sqrt(chi2.ppf(0.95, 3))  # the tube's boundary: 2.7955
    assert radius == pytest.approx(2.7955, abs=1e-4)
    assert harness.SIZE_CLASSES["large"][0] >= radius + 3.0


def test_push_slices_are_sized_to_the_velocity_limits():
    config = harness.RecoveryConfig(trials=1)
    ctx = harness.Context.__new__(harness.Context)  # the robot part only, no demonstrations
    from robot_models import load

    ctx.config = config
    ctx.robot = load("athlete")
    ctx.q0 = np.array(ctx.robot.configurations["manipulate"])
    ctx.tool_joints = [f"limb1_{k}" for k in ("hy", "hp", "kp", "kr", "ap", "ar")]
    plant = Plant(ctx.robot, ctx.q0)
    rng = np.random.default_rng(0)
    force = harness._Pusher(ctx, "tool_force", rng).slice(plant)
    assert isinstance(force, ToolForce)
    assert force.duration == config.push_slice
    rates = plant.tool_force_rates(np.array(force.force))
    assert np.max(np.abs(rates) / ctx.robot.limits.v_max) == pytest.approx(config.force_factor)
    small = harness._Pusher(ctx, "tool_force", rng, strength=0.3).slice(plant)
    rates = plant.tool_force_rates(np.array(small.force))
    assert np.max(np.abs(rates) / ctx.robot.limits.v_max) == pytest.approx(
        0.3 * config.force_factor
    )
    pusher = harness._Pusher(ctx, "joint_impulse", rng)
    impulse = pusher.slice(plant)
    assert isinstance(impulse, JointImpulse)
    assert 1 <= len(impulse.joints) <= 3
    assert set(impulse.joints) <= set(ctx.tool_joints)
    names = list(ctx.robot.limits.names)
    sense = np.sign(plant.tool_force_rates(pusher.direction))
    for j, dv in zip(impulse.joints, impulse.delta_v, strict=True):
        i = names.index(j)
        assert abs(dv) == ctx.robot.limits.v_max[i]
        assert np.sign(dv) == sense[i]  # each joint moves the tool along the push direction
    every = harness._Pusher(ctx, "joint_impulse", rng, all_joints=True).slice(plant)
    assert every.joints == tuple(ctx.tool_joints)
    chassis = harness._Pusher(ctx, "chassis_push", rng).slice(plant)
    assert isinstance(chassis, ChassisPush)
    assert chassis.linear[2] == 0.0
    legs = plant.chassis_push_rates(np.array(chassis.linear), np.zeros(3))
    assert np.max(np.abs(legs) / ctx.robot.limits.v_max) == pytest.approx(config.chassis_factor)
    assert np.all(np.abs(legs[:6]) < 1e-12)  # limb 1 is carried along, not moved


def test_pushes_set_no_joint_faster_than_it_can_stop_in_half_a_second():
    """ATHLETE's and the Panda's pushes are sized by their velocity limits; a UR's 3.15 rad/s
    joints (at 5 rad/s^2) by 2.5 rad/s, what they can brake from in 0.5 s."""
    for name in ("athlete", "panda"):
        robot = robot_models.load(name)
        assert np.array_equal(harness.push_speeds(robot), robot.limits.v_max)
    ur5 = robot_models.load("ur5")
    assert np.max(ur5.limits.v_max) > 3.0
    assert harness.push_speeds(ur5) == pytest.approx(np.full(6, 2.5))


def test_an_impulse_never_drives_a_joint_into_its_limit():
    """panda_joint6 (a_max 20 rad/s^2, servo lag 0.05 s) at rest, pushed at 1.5 rad/s.

    It travels 1.5 (1.5 / 40 + 0.05) = 0.131 rad before its servo stops it: an impulse towards
    a limit 0.05 rad away is left out of the slice, one 0.2 rad away or away from it is not.
    """
    import robot_models

    robot = robot_models.load("panda")
    j = 5
    q_max = robot.limits.q_max[j]
    for gap, dv, overrun in ((0.05, 1.5, True), (0.2, 1.5, False), (0.05, -1.5, False)):
        q0 = robot.configuration("ready")
        q0[j] = q_max - gap
        plant = Plant(robot, q0)
        assert harness.impulse_overruns(plant, [j], np.array([dv])).tolist() == [overrun]


SHORT_SEED = 22
"""Seed of the short harness: its first trials are, on an arm, a medium and a large tool force
and no push; on a floating base a medium chassis push and a large tool force."""


def short_trials(robot):
    """Trials of the short harness, for a test well under 20 s on one core: a trial of an arm
    takes about 3 s, of an 18-joint legged manipulator about 6 s, of the 36-joint ATHLETE about
    10 s (whose 200-trial figures are in the README). 3 trials up to 12 joints, 2 up to 24,
    else 1."""
    return 3 if robot.n_joints <= 12 else 2 if robot.n_joints <= 24 else 1


BAXTER_LOCKED = (
    "head_pan",
    *(f"left_{k}" for k in ("s0", "s1", "e0", "e1", "w0", "w1", "w2")),
    *(f"{s}_gripper_{f}_finger_joint" for s in "lr" for f in "lr"),
)


def baxter_file(folder):
    """Baxter's right arm (example-robot-data ships it; this project does not), its head,
    left arm and fingers locked, in a robot file of the documented format."""
    locked = ", ".join(f"{j} = 0.0" for j in BAXTER_LOCKED)
    path = folder / "robots" / "baxter_right.toml"
    path.parent.mkdir(parents=True)
    path.write_text(
        f"""name = "baxter_right"
urdf = "erd:baxter_description/urdf/baxter.urdf"
base = "fixed"
tool_frame = "right_gripper"
stance_frames = []
locked_joints = {{ {locked} }}
default_configuration = "ready"
[configurations.ready]  # elbow bent, the hand forward and down, away from the limits
right_s0 = 0.6
right_s1 = -0.6
right_e1 = 1.5
right_w1 = 0.7
[limits]
acceleration = 4.0
"""
    )
    return path


@pytest.fixture(scope="module")
def short_runs(tmp_path_factory):
    """``pft recovery --check`` with the short harness on every shipped robot and on the Baxter
    file, as processes, two at a time (the suite's longest block, CPU-bound: the two cores
    halve it): robot argument -> (exit status, what it printed, the JSON report)."""
    folder = tmp_path_factory.mktemp("short_harness")
    arguments = [*robot_models.available(), str(baxter_file(folder))]
    runs = {}
    pending = list(arguments)
    running = {}
    while pending or running:
        while pending and len(running) < 2:
            arg = pending.pop(0)
            n = short_trials(robot_models.load(arg))
            out = folder / f"{Path(arg).stem}.json"
            argv = ["recovery", "--robot", arg, "--trials", str(n), "--seed", str(SHORT_SEED)]
            running[arg] = (
                subprocess.Popen(
                    [sys.executable, "-m", "pft", *argv, "--json", str(out), "--no-progress",
                     "--check"],
                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                ),
                out,
            )  # fmt: skip
        for arg, (proc, out) in list(running.items()):
            if proc.poll() is not None:
                printed = proc.stdout.read()
                report = json.loads(out.read_text()) if out.exists() else None
                runs[arg] = (proc.returncode, printed, report)
                del running[arg]
        time.sleep(0.05)
    return runs


def check_short_harness(robot_arg, runs):
    code, printed, report = runs[robot_arg]
    robot = robot_models.load(robot_arg)
    n = short_trials(robot)
    assert f"pft recovery: {robot.name}, {n} trials, seed {SHORT_SEED}" in printed, printed
    assert report is not None, printed
    assert report["scene"]["configuration"] == robot.default_configuration
    trials = report["trials"]
    assert len(trials) == n
    for t in trials:
        assert t["exception"] is None, t
        assert t["undisturbed_outside"] == 0, t
        assert t["max_limit_excess"] <= 1e-6, t
        assert t["max_wheel_drift"] <= 0.005, t
        assert t["box_placed"], t
        if t["kind"] is not None:
            if t["size"] == "large":  # a joint impulse or a tool force, at full strength
                assert t["reached_target"], t
            assert t["recovered"] and t["recovery_time"] <= 2.0, t
    if not robot.stance_frames:
        assert all(t["kind"] != "chassis_push" for t in trials)
        assert all(t["max_wheel_drift"] == 0.0 for t in trials)
    assert report["targets_met"] == dict.fromkeys(report["targets_met"], True)
    assert code == 0, printed
    return report


@pytest.mark.parametrize("robot", robot_models.available())
def test_a_short_harness_meets_every_target_on_each_shipped_robot(robot, short_runs):
    report = check_short_harness(robot, short_runs)
    kinds = {t["kind"] for t in report["trials"]}
    if robot_models.load(robot).stance_frames:
        assert "chassis_push" in kinds  # a floating base is pushed on its chassis too


def test_a_robot_file_written_outside_the_project_meets_every_target(short_runs):
    """Baxter's right arm in a robot file of the documented format (:func:`baxter_file`)."""
    (path,) = [arg for arg in short_runs if arg.endswith(".toml")]
    report = check_short_harness(path, short_runs)
    assert report["config"]["robot"] == path
    scene = report["scene"]
    # Baxter's URDF has its origin in the torso: the arm's reach sets the scene
    assert scene["reach"] == pytest.approx(1.2, abs=0.01)
    assert 0.0 < scene["radial"][0] < scene["radial"][1] < scene["reach"]
