"""The demo's report, summary and figures from a real run of the executor on a simulated UR5.

A short box task (descend to the box, carry it, release it over the platform) is run by the
executor daemon's core on the plant; its states, statuses and tube fill a
:class:`pft.demo_report.Recording` as the demo's subscribers would, with one push.
"""

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

import robot_models
from executor.config import ExecutorConfig
from executor.state import Status
from learner.demonstration import Environment
from learner.io.tube_file import tube_to_json
from learner.tube import Tube
from pft import codec
from pft.demo_report import (
    PushTimeline,
    Recording,
    build_report,
    decode_run,
    distance_figure,
    joints_figure,
    path_figure,
    summary_lines,
    write_figures,
)
from pft.demo_settings import DemoSettings
from pft.services.executor import DaemonCore, DaemonSettings
from pft.sim import box_task
from pft.sim.disturbance import JointImpulse
from pft.sim.plant import Plant

DT = 0.02
NO_DEADLINE = ExecutorConfig(deadline_ms=1e6)


def box_tube(p0: np.ndarray, box: np.ndarray, release: np.ndarray, env: Environment) -> Tube:
    """From ``p0`` down to the box, carried (contact 1) to ``release``, then up 3 cm [m]."""
    legs = [
        np.linspace(p0, box, 15),
        np.linspace(box, release, 15)[1:],
        np.linspace(release, release + np.array([0, 0, 0.03]), 6)[1:],
    ]
    mean = np.vstack(legs)
    n = mean.shape[0]
    contact = np.zeros(n, np.int8)
    contact[15 : 15 + 14] = 1
    return Tube(
        label="box_to_platform", dt=0.1, frame="world", mean=mean,
        covariance=np.repeat((4e-4 * np.eye(3))[None], n, axis=0), contact=contact,
        key_steps=[0, 14, 28, n - 1], variables=[], environment=env, n_demonstrations=5,
        created="2025-01-01T00:00:00.000Z",
    )  # fmt: skip


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    robot = robot_models.load("ur5")
    scene = box_task.scene_for("ur5")
    q0 = robot.configuration("ready")
    kin = robot_models.Kinematics(robot)
    kin.update(q0)
    p0 = np.asarray(kin.position(robot.tool_frame), dtype=float)
    box = p0 + np.array([0.0, 0.0, -0.08])
    release = p0 + np.array([0.0, 0.10, -0.06])
    platform = release - np.array([0.0, 0.0, scene.box_height])  # its top: the box's height under
    env = Environment(positions={"box": box, "platform": platform})
    tube = box_tube(p0, box, release, env)
    payload = tube_to_json(tube)
    # no deadline: a loaded machine's late ticks would brake and change the run
    core = DaemonCore(robot, DaemonSettings(robot="ur5"), exec_config=NO_DEADLINE)
    record = Recording()
    for _ in range(3):  # the executor waits for its tube: a normal start-up
        record.statuses.append((0.0, core.idle_status(0.0)))
    assert core.offer_tube(payload, "test")
    record.tubes.append(payload)
    plant = Plant(robot, q0)
    push = PushTimeline()
    for tick in range(600):
        raw_state = codec.encode_state(plant.state)
        record.states.append((tick * DT, raw_state))
        _, raw_status = core.control(codec.decode_state(raw_state), 0.0)
        record.statuses.append((tick * DT, raw_status))
        s = codec.decode_status(raw_status).status
        if push.started is not None and push.ended is not None:
            push.left_tube = push.left_tube or not s.inside
            if push.left_tube and s.inside and push.back_inside is None:
                push.back_inside = s.stamp
        if s.mode == "done" and not s.gripper_closed:
            break
        assert core.last_command is not None
        plant.step(core.last_command, DT)
        if push.started is None and s.mode == "tracking" and s.progress > 0.5:
            names = robot.limits.names
            plant.apply(JointImpulse(joints=(names[1], names[2]), delta_v=(1.0, 1.0)))
            push.started, push.ended = s.stamp, s.stamp + DT
    assert s.mode == "done", s
    out = tmp_path_factory.mktemp("demo_out")
    settings = DemoSettings(out=out, robot="ur5", progress=False)
    facts = {"box_position": release.tolist(), "metrics": {"box_state": "platform"}}
    report = build_report(settings, record, push, facts, {}, True, False, 12.0)
    return {
        "robot": robot, "scene": scene, "settings": settings, "record": record, "push": push,
        "report": report, "tube": tube, "payload": payload, "release": release,
        "platform": platform, "box": box, "out": out,
    }  # fmt: skip


def legend_texts(ax: Any) -> list[str]:
    legend = ax.get_legend()
    return [] if legend is None else [t.get_text() for t in legend.get_texts()]


def caption(fig: Any) -> str:
    return " ".join(" ".join(t.get_text().split()) for t in fig.texts)


def test_start_up_is_no_error_in_the_report_or_the_summary(run: dict[str, Any]) -> None:
    report = run["report"]
    assert report["startup"] == [{"note": "waiting for a tube", "ticks": 3}]
    assert all("waiting" not in e["error"] for e in report["errors"])
    lines = summary_lines(report)
    assert "normal states, not errors: waiting for a tube (3 ticks)" in lines
    assert not [x for x in lines if x.startswith("status error") and "waiting" in x]


def test_a_report_of_an_older_version_gets_its_start_up_moved_out_of_the_errors(
    run: dict[str, Any],
) -> None:
    old = dict(run["report"])
    del old["startup"]
    old["errors"] = [
        {"error": "waiting for a tube", "ticks": 13},
        {"error": "QP maximum iterations reached after 300 it", "ticks": 2},
    ]
    lines = summary_lines(old)
    assert "normal states, not errors: waiting for a tube (13 ticks)" in lines
    assert "status error (2 ticks): QP maximum iterations reached after 300 it" in lines


def test_alike_errors_are_counted_together(run: dict[str, Any]) -> None:
    record = Recording()
    status = codec.decode_status(run["record"].statuses[-1][1]).status
    for k, ms in enumerate((12.97, 11.79, 10.97)):
        late = Status(**{**status.__dict__, "stamp": k * DT,
                         "last_error": f"late tick: {ms:.2f} ms > deadline 10.00 ms"})  # fmt: skip
        record.statuses.append((k * DT, codec.encode_status(late)))
    report = build_report(run["settings"], record, PushTimeline(), None, {}, False, False, 1.0)
    assert report["errors"] == [
        {"error": "late tick: 12.97 ms > deadline 10.00 ms", "ticks": 3, "alike": 3}
    ]
    line = "status error (3 ticks): late tick: 12.97 ms > deadline 10.00 ms (and 2 more like it)"
    assert line in summary_lines(report)


def test_grasp_release_and_push_come_from_the_run(run: dict[str, Any]) -> None:
    data = decode_run(run["robot"], run["record"], run["push"])
    assert set(data.events) == {"start", "grasp", "release", "end", "push"}
    assert data.times["grasp"] < data.times["push"] or data.times["push"] < data.times["release"]
    # the tool is at the box when the gripper closes and over the platform when it opens
    assert np.linalg.norm(data.events["grasp"] - run["box"]) < 0.03
    assert np.linalg.norm(data.events["release"] - run["release"]) < 0.03
    assert data.tool.shape == (len(run["record"].states), 3)


def test_the_path_figure_explains_itself(run: dict[str, Any]) -> None:
    data = decode_run(run["robot"], run["record"], run["push"])
    fig = path_figure(run["settings"], run["robot"], data, run["report"])
    axes: list[Any] = list(fig.axes)
    ax3, ax2 = axes[:2]
    for ax in (ax3, ax2):
        assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
    assert ax3.get_zlabel() == "z [m]"
    legend = legend_texts(ax2)
    for entry in ("tube mean", "executed tool path", "start", "grasp", "release", "end", "push",
                  "platform", "box at the start", "box at the end"):  # fmt: skip
        assert entry in legend, legend
    assert "Black dashed: the mean of the tube" in caption(fig)
    # the tube's mean is drawn over the executed path, in both panels
    for ax in (ax3, ax2):
        lines = {line.get_label(): line for line in ax.get_lines()}
        mean = lines["tube mean"]
        path = [line for line in ax.get_lines() if line.get_color() == "tab:red"]
        assert path and all(mean.get_zorder() > p.get_zorder() for p in path)
    assert ax3.computed_zorder is False
    # the release marker is where the tool let go: the platform's top plus the box's height
    release: Any = next(c for c in ax2.collections if c.get_label() == "release")
    np.testing.assert_allclose(release.get_offsets()[0], data.events["release"][:2])
    assert abs(data.events["release"][2] - (run["platform"][2] + run["scene"].box_height)) < 0.03
    # the platform is drawn where it is: its square centred on the platform point
    platform: Any = next(p for p in ax2.patches if p.get_label() == "platform")
    half = run["scene"].platform_half_size
    np.testing.assert_allclose(platform.get_xy(), run["platform"][:2] - half)
    assert platform.get_width() == pytest.approx(2 * half)
    # the 3-D view reaches down to the platform's foot, so the platform is seen whole
    assert ax3.get_zlim()[0] <= run["platform"][2] - run["scene"].platform_height + 1e-9


def test_the_distance_and_joint_figures_explain_themselves(run: dict[str, Any]) -> None:
    data = decode_run(run["robot"], run["record"], run["push"])
    fig = distance_figure(data, run["push"], run["report"])
    ax, strip = fig.axes[:2]
    legend = legend_texts(ax)
    boundary = run["report"]["containment"]["boundary"]
    assert boundary == pytest.approx(math.sqrt(7.814727903251178))
    for entry in ("tool's Mahalanobis distance to the tube", f"tube boundary {boundary:.2f}",
                  "push", "grasp", "release", "back inside"):  # fmt: skip
        assert entry in legend, legend
    assert ax.get_ylabel() == "Mahalanobis distance [-]"
    assert strip.get_xlabel() == "time [s] (simulated)"
    modes = [t.get_text() for t in fig.legends[0].get_texts()]
    assert {"idle", "tracking", "done"} <= set(modes)
    assert "the executor's mode at each status" in caption(fig)
    fig = joints_figure(run["robot"], data, run["push"])
    ax = fig.axes[0]
    assert legend_texts(ax) == list(run["robot"].limits.names)
    assert ax.get_xlabel() == "time [s] (simulated)" and "[-]" in ax.get_ylabel()
    assert "0 is its lower and 1 its upper position limit" in caption(fig)


def test_write_figures_writes_the_pngs_and_the_executed_tube(run: dict[str, Any]) -> None:
    write_figures(run["settings"], run["record"], run["push"], run["report"])
    out: Path = run["out"]
    assert (out / "tube.json").read_bytes() == run["payload"]
    for name in ("tube_path.png", "mahalanobis.png", "joints.png"):
        with Image.open(out / name) as im:
            assert im.size[0] >= 400 and im.size[1] >= 300
            assert len(np.unique(np.asarray(im.convert("RGB")).reshape(-1, 3), axis=0)) > 50
    # a run without a tube leaves no stale tube.json behind
    empty = Recording(states=run["record"].states, statuses=run["record"].statuses)
    write_figures(run["settings"], empty, run["push"], run["report"])
    assert not (out / "tube.json").exists()
    json.loads(json.dumps(run["report"]))  # the report stays JSON
