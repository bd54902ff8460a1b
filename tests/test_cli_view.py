"""The web view's parts without a browser: shapes, robot meshes, panels, flags, the pause codec."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pinocchio as pin
import pytest

import robot_models
from executor.state import Status
from pft import codec
from pft.bus import Keys
from pft.cli import main
from pft.commands.demo import _timeout
from pft.commands.status import alive_text, status_line
from pft.services.executor import PauseError, decode_pause, encode_pause
from pft.view import robot_mesh, tube_mesh
from pft.view.app import default_push_force, limit_margin, status_lines
from pft.view.feed import Snapshot


def test_ellipsoids_lie_on_the_tube_boundary():
    rng = np.random.default_rng(1)
    mean = rng.normal(size=(30, 3))
    a = rng.normal(size=(30, 3, 3))
    cov = a @ a.transpose(0, 2, 1) * 0.01 + 1e-4 * np.eye(3)
    steps = tube_mesh.ellipsoid_steps(30, 7)
    assert steps[0] == 0 and steps[-1] == 29 and len(steps) == 7
    vertices, faces = tube_mesh.ellipsoids(mean, cov, steps)
    per = len(vertices) // len(steps)
    assert faces.shape == (80 * len(steps), 3) and faces.max() < len(vertices)
    for k, step in enumerate(steps):
        p = vertices[k * per : (k + 1) * per].astype(float) - mean[step]
        d2 = np.einsum("ni,ij,nj->n", p, np.linalg.inv(cov[step]), p)
        np.testing.assert_allclose(np.sqrt(d2), tube_mesh.BOUNDARY_95, rtol=1e-4)


def test_a_2d_tube_is_drawn_in_the_plane_z_0():
    mean = np.array([[0.0, 0.0], [1.0, 0.5], [2.0, 0.0]])
    cov = np.tile(np.eye(2) * 0.01, (3, 1, 1))
    vertices, _ = tube_mesh.ellipsoids(mean, cov, np.array([1]))
    assert np.max(np.abs(vertices[:, 2])) < 1e-3
    segments = tube_mesh.mean_segments(mean)
    assert segments.shape == (2, 2, 3) and np.all(segments[..., 2] == 0)


def test_distance_colours_go_green_yellow_red():
    b = tube_mesh.BOUNDARY_95
    colours = tube_mesh.distance_colours(np.array([0.0, b, 2 * b, 10 * b, math.nan]))
    assert colours.tolist() == [
        [0, 170, 60],
        [240, 200, 0],
        [220, 30, 30],
        [220, 30, 30],
        [150, 150, 150],
    ]


def test_path_keeps_points_apart_and_colours_segments():
    path = tube_mesh.Path(spacing=0.01, max_points=5)
    assert path.add(np.zeros(3), 0.0)
    assert not path.add(np.array([0.005, 0, 0]), 1.0)  # closer than the spacing
    for k in range(1, 7):
        assert path.add(np.array([0.02 * k, 0, 0]), 3.0 * k)
    assert len(path.points) == 5  # the oldest dropped
    segments, colours = path.segments()
    assert segments.shape == (4, 2, 3) and colours.shape == (4, 2, 3)
    assert colours[-1, 0].tolist() == [220, 30, 30]
    version = path.version
    path.clear()
    assert path.version == version + 1 and path.segments()[0].shape == (0, 2, 3)


@pytest.mark.parametrize("name", ["ur5", "athlete"])
def test_robot_parts_follow_the_kinematics(name):
    robot = robot_models.load(name)
    parts, kind = robot_mesh.robot_parts(robot)
    assert kind == "visual"
    assert parts and all(p.faces.max() < len(p.vertices) for p in parts)
    assert len({p.name for p in parts}) == len(parts)
    q = robot.configuration(robot.default_configuration)
    data = robot.model.createData()
    positions, wxyz = robot_mesh.part_poses(robot, data, q, parts)
    np.testing.assert_allclose(np.linalg.norm(wxyz, axis=1), 1.0, atol=1e-9)
    kin = robot_models.Kinematics(robot)
    kin.update(q)
    np.testing.assert_allclose(
        robot_mesh.tool_position(robot, data), kin.position(robot.tool_frame), atol=1e-12
    )
    for part, p in zip(parts, positions, strict=True):
        np.testing.assert_allclose(p, data.oMi[part.joint].translation)


def test_ur5_meshes_are_its_size_and_auto_falls_back_under_the_bound():
    robot = robot_models.load("ur5")
    parts, _ = robot_mesh.robot_parts(robot, "visual")
    lo, hi = robot_mesh.bounds(robot, robot.configuration("ready"), parts)
    assert 0.4 < float(np.max(hi - lo)) < 1.2  # a UR5 reaches 0.85 m
    visual = sum(p.n_triangles for p in parts)
    collision_parts, kind = robot_mesh.robot_parts(robot, max_triangles=visual - 1)
    assert kind == "collision" and sum(p.n_triangles for p in collision_parts) < visual
    sticks, kind = robot_mesh.robot_parts(robot, max_triangles=10)
    assert kind == "skeleton" and sticks
    with pytest.raises(robot_mesh.ViewGeometryError, match="geometry 'wire'"):
        robot_mesh.robot_parts(robot, "wire")  # type: ignore[arg-type]


def test_skeleton_reaches_the_tool():
    robot = robot_models.load("panda")
    parts = robot_mesh.skeleton_parts(robot)
    q = robot.configuration(robot.default_configuration)
    lo, hi = robot_mesh.bounds(robot, q, parts)
    kin = robot_models.Kinematics(robot)
    kin.update(q)
    tool = kin.position(robot.tool_frame)
    assert np.all(tool > lo - 1e-6) and np.all(tool < hi + 1e-6)


def test_default_push_moves_the_tool_at_the_asked_speed():
    robot = robot_models.load("ur5")
    force = default_push_force(robot, 0.3)
    assert force[0] == 0 and force[2] == 0 and force[1] > 0
    q = robot.configuration("ready")
    fid = robot.frame_id(robot.tool_frame)
    data = robot.model.createData()
    jac = pin.computeFrameJacobian(robot.model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
    a = np.asarray(robot.limits.v_max) / np.asarray(robot.limits.effort)
    speed = float(np.linalg.norm(jac @ (a * (jac.T @ force))))
    assert speed == pytest.approx(0.3, rel=0.05)  # two significant digits


def _status(**changes):
    values = {
        "stamp": 12.345,
        "mode": "tracking",
        "tube_id": "abc",
        "progress": 0.4123,
        "step": 10.0,
        "mahalanobis": 1.234,
        "inside": True,
        "slack": 0.0,
        "solve_time_ms": 0.91,
        "iterations": 12,
        "last_error": None,
    }
    values.update(changes)
    return codec.StatusMessage(Status(**values), {"paused": False})


def test_status_line_is_one_line_with_liveliness():
    line = status_line("ur5", _status(), {"executor", "robot"})
    assert line == (
        "ur5 t=12.35 s tracking progress 41.2 % d=1.23 solve=0.91 ms error=- | "
        "learner DOWN, executor up, robot up"
    )
    paused = codec.StatusMessage(
        _status(mode="decelerating", mahalanobis=math.nan, last_error="paused").status,
        {"paused": True},
    )
    assert " decelerating (paused) " in status_line("ur5", paused, set())
    assert " d=- " in status_line("ur5", paused, set())
    assert alive_text(["learner"]) == "learner up, executor DOWN, robot DOWN"


def test_panel_lines_and_limit_margin():
    robot = robot_models.load("ur5")
    q = np.array(robot.configuration("ready"))
    margin, joint = limit_margin(robot, q)
    lim = robot.limits
    k = list(lim.names).index(joint)
    assert margin == pytest.approx(min(q[k] - lim.q_min[k], lim.q_max[k] - q[k]))
    empty = status_lines(Snapshot(), robot, ("learner", "executor", "robot"))
    assert empty[0] == "**mode** - (no status yet)"
    assert empty[-1] == "**processes** learner DOWN · executor DOWN · robot DOWN"
    lines = status_lines(
        Snapshot(status=_status(last_error="late tick"), alive=frozenset({"robot"})),
        robot,
        ("learner", "executor", "robot"),
    )
    assert "**mode** tracking" in lines and "**progress** 41.2 %" in lines
    assert "**last error** late tick" in lines


def test_pause_payload_round_trip_and_its_mistakes():
    assert decode_pause(encode_pause(True)) is True
    assert decode_pause(encode_pause(False)) is False
    assert Keys("arm_a").pause == "pft/arm_a/pause"
    for payload, named in [
        (b"{", "invalid JSON"),
        (b'{"schema": "pft.pause/2", "paused": true}', "schema"),
        (b'{"schema": "pft.pause/1", "paused": 1}', "expected true or false"),
        (b'{"schema": "pft.pause/1", "paused": true, "why": 1}', "unknown key"),
        (b"x" * 2000, "2000 bytes"),
    ]:
        with pytest.raises(PauseError, match=named):
            decode_pause(payload)


def test_view_flags_and_a_wrong_robot(capsys):
    from pft.commands import view

    parser = argparse.ArgumentParser()
    view.add_arguments(parser)
    args = parser.parse_args([])
    assert (args.port, args.host, args.geometry, args.robot) == (
        8080,
        "127.0.0.1",
        "auto",
        "athlete",
    )
    assert main(["view", "--robot", "no_such_robot"]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("pft view: error: ") and "no_such_robot" in line


def test_demo_timeout_external_runs_until_the_task_ends():
    assert _timeout(None, external=False) == 58.0
    assert _timeout(None, external=True) == math.inf
    assert _timeout(30.0, external=True) == 30.0
