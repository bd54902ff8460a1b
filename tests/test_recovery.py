import json
import math

import numpy as np
import pytest
from scipy.stats import chi2

from pft import recovery as harness
from pft.cli import main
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


def test_short_recovery_run_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "recovery.json"
    code = main(
        [
            "recovery",
            "--robot",
            "athlete",
            "--trials",
            "2",
            "--seed",
            "1",
            "--classes",
            "large",
            "--json",
            str(out),
            "--no-progress",
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "pft recovery: athlete, 2 trials, seed 1" in printed
    assert "large" in printed
    report = json.loads(out.read_text())
    trials = report["trials"]
    assert len(trials) == 2
    for t in trials:
        assert t["size"] == "large"
        assert t["exception"] is None
        assert t["peak_mahalanobis"] >= harness.SIZE_CLASSES["large"][0]
        assert t["reached_target"]
        assert t["recovered"] and t["recovery_time"] <= 2.0
        assert t["max_limit_excess"] <= 1e-6
        assert t["max_wheel_drift"] <= 0.005
        assert t["undisturbed_outside"] == 0
        assert t["box_placed"]
    assert report["summary"]["all"]["recovered_within_2s"] == 1.0


def test_the_same_harness_runs_the_panda_arm(tmp_path, capsys):
    out = tmp_path / "panda.json"
    args = ["recovery", "--robot", "panda", "--trials", "1", "--classes", "large"]
    code = main([*args, "--json", str(out), "--no-progress", "--check"])
    report = json.loads(out.read_text())
    (trial,) = report["trials"]
    assert trial["kind"] in ("joint_impulse", "tool_force")  # no chassis on an arm
    assert trial["peak_mahalanobis"] >= harness.SIZE_CLASSES["large"][0]
    assert trial["recovered"] and trial["recovery_time"] <= 2.0
    assert trial["max_limit_excess"] <= 1e-6
    assert trial["max_wheel_drift"] == 0.0
    assert trial["box_placed"]
    assert code == (0 if all(report["targets_met"].values()) else 1)
    assert "pft recovery: panda, 1 trials" in capsys.readouterr().out
