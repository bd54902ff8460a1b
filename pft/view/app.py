"""The live 3D web view (``pft view``): a viser server drawing what the bus carries.

:class:`ViewApp` owns a :class:`viser.ViserServer` (the page and its client code come inside
the viser wheel; nothing is downloaded) and a :class:`pft.view.feed.Feed`. Every frame, at
most ``rate`` times a second, it takes the feed's newest snapshot and draws what changed:

- the robot at the newest state (its URDF's meshes, or a stick model:
  :mod:`pft.view.robot_mesh`); states that arrived between two frames are skipped, never
  queued, so the view never falls behind the robot;
- the tube (its mean as a dashed blue line, its covariance ellipsoids at the boundary distance
  2.80 as translucent blue shells, :mod:`pft.view.tube_mesh`) and the environment's objects
  (orange spheres with their names), when a tube arrives;
- the tool's executed path, coloured by the executor's Mahalanobis distance at each point
  (green inside, yellow at the boundary, red at twice it);
- the box (a brown cube whose top centre is the simulator's box position, ``pft/<robot>/sim``);
- the panels: mode, progress along the tube, distance, solve and tick time, the smallest joint
  limit margin, the last error, and whether the learner, executor and robot are alive
  (their liveliness tokens).

Controls act through the bus like any client (:class:`pft.view.feed.Feed`): dragging an
environment object's gizmo publishes the new environment when the drag ends (the learner
re-learns, the executor switches tubes from the nearest point); "Push the arm" puts a tool
force on ``pft/<robot>/disturb``; "Pause"/"Resume" puts ``pft/<robot>/pause``; "Use this set"
asks the learner for the tube of another demonstration set and puts it on ``pft/<robot>/tube``.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Final, cast

import numpy as np
import pinocchio as pin

from pft import bus
from pft.sim import disturbance
from pft.view import robot_mesh, tube_mesh
from pft.view.feed import Feed, Snapshot, ViewError
from robot_models import FloatArray, Robot

log = logging.getLogger("pft.view")

MEAN_COLOUR: Final = (30, 90, 230)
"""sRGB of the tube's mean line (dashed: the executed path shows between the dashes)."""
ELLIPSOID_COLOUR: Final = (70, 130, 255)
"""sRGB of the tube's ellipsoids (drawn at opacity :data:`ELLIPSOID_OPACITY`)."""
ELLIPSOID_OPACITY: Final = 0.3
OBJECT_COLOUR: Final = (255, 140, 0)
"""sRGB of an environment object's marker."""
BOX_COLOUR: Final = (150, 95, 45)
"""sRGB of the box."""
PATH_PERIOD: Final = 0.2
"""Shortest time between two redraws of the executed path [s]."""


@dataclass(frozen=True)
class ViewSettings:
    """How the view runs.

    Attributes:
        host: the address the web server listens on ("127.0.0.1": this machine only).
        port: its TCP port (0: any free port; a port in use: the next free one).
        rate: most frames drawn per second [Hz], > 0.
        geometry: which robot geometry to draw (:data:`pft.view.robot_mesh.GEOMETRIES`).
        labels: demonstration sets the user may choose from (the tube's own is added).
        n_ellipsoids: about how many covariance ellipsoids to draw along the tube.
        push_speed: the default push moves the tool at about this speed [m/s] (the
            simulator's admittance model), sideways (+y) for ``push_duration``.
        push_duration: how long the default push acts [s].
    """

    host: str = "127.0.0.1"
    port: int = 8080
    rate: float = 25.0
    geometry: robot_mesh.Geometry = "auto"
    labels: tuple[str, ...] = ()
    n_ellipsoids: int = 40
    push_speed: float = 0.3
    push_duration: float = 0.3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise ViewError(f"view rate {self.rate!r}: must be a positive number [Hz]")
        if not 0 <= int(self.port) <= 65535:
            raise ViewError(f"view port {self.port!r}: must be in 0..65535")
        if self.geometry not in robot_mesh.GEOMETRIES:
            raise ViewError(
                f"geometry {self.geometry!r}: not one of {', '.join(robot_mesh.GEOMETRIES)}"
            )


def default_push_force(robot: Robot, speed: float) -> FloatArray:
    """A sideways (+y) tool force [N], shape (3,), that moves the tool at about ``speed`` [m/s].

    The simulator maps a tool force ``f`` to joint rates ``A J^T f`` with ``A = v_max /
    effort`` per joint (:mod:`pft.sim.plant`); the force is scaled so that ``|J A J^T f|`` is
    ``speed`` at the robot's default configuration (rounded to two significant digits).
    """
    model = robot.model
    data = model.createData()
    q = robot.configuration(robot.default_configuration)
    fid = robot.frame_id(robot.tool_frame)
    jac = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
    jac = jac[:, robot.joint_slice_v]
    lim = robot.limits
    admittance = np.asarray(lim.v_max) / np.maximum(np.asarray(lim.effort), 1e-9)
    direction = np.array([0.0, 1.0, 0.0])
    v = jac @ (admittance * (jac.T @ direction))
    gain = float(np.linalg.norm(v))
    if not math.isfinite(gain) or gain <= 1e-12:
        return direction * 50.0
    force = speed / gain
    digits = 1 - math.floor(math.log10(force))
    return direction * round(force, digits)


def limit_margin(robot: Robot, q: FloatArray) -> tuple[float, str]:
    """The smallest distance of a joint from its position limits [rad or m], and its name."""
    joints = np.asarray(q)[robot.joint_slice_q]
    lim = robot.limits
    margins = np.minimum(joints - np.asarray(lim.q_min), np.asarray(lim.q_max) - joints)
    k = int(np.argmin(margins))
    return float(margins[k]), lim.names[k]


def _fmt(value: float | None, unit: str = "", digits: int = 2) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    return f"{value:.{digits}f}{unit}"


def status_lines(snap: Snapshot, robot: Robot, roles: Sequence[str]) -> list[str]:
    """The status panel's lines (markdown) for a snapshot."""
    lines = []
    message = snap.status
    if message is None:
        lines.append("**mode** - (no status yet)")
    else:
        s = message.status
        paused = " (paused)" if message.extra.get("paused") else ""
        lines += [
            f"**mode** {s.mode}{paused}",
            f"**progress** {100.0 * s.progress:.1f} %",
            f"**distance** {_fmt(s.mahalanobis)} (boundary {tube_mesh.BOUNDARY_95:.2f})",
            f"**solve** {_fmt(s.solve_time_ms, ' ms')} / **tick** {_fmt(s.tick_time_ms, ' ms')}",
        ]
    if snap.state is not None:
        margin, joint = limit_margin(robot, np.asarray(snap.state.q))
        lines.append(f"**limit margin** {margin:.3f} ({joint})")
    error = None if message is None else message.status.last_error
    lines.append(f"**last error** {error or '-'}")
    alive = " · ".join(f"{r} {'up' if r in snap.alive else 'DOWN'}" for r in roles)
    lines.append(f"**processes** {alive}")
    return lines


class ViewApp:
    """The web view of one robot on an open bus session.

    Args:
        robot: the robot (its name is the key chunk).
        session: an open Zenoh session.
        settings: how to run.

    Raises:
        ViewError: the web server cannot start.
    """

    ROLES: Final = ("learner", "executor", "robot")
    """The processes whose liveliness the panel shows."""

    def __init__(self, robot: Robot, session: Any, settings: ViewSettings) -> None:
        import viser

        self.robot = robot
        self.settings = settings
        self.feed = Feed(session, robot.name, robot.model.nq, robot.model.nv)
        self.data = robot.model.createData()
        t0 = time.perf_counter()
        self.parts, self.geometry = robot_mesh.robot_parts(robot, settings.geometry)
        q0 = robot.configuration(robot.default_configuration)
        lo, hi = robot_mesh.bounds(robot, q0, self.parts)
        self.scale = float(max(np.max(hi - lo), 0.2))
        """The robot's size [m]: line widths and markers are fractions of it."""
        log.info(
            "robot %s: %s geometry, %d parts, %d triangles (%.1f s)",
            robot.name,
            self.geometry,
            len(self.parts),
            sum(p.n_triangles for p in self.parts),
            time.perf_counter() - t0,
        )
        try:
            self.server = viser.ViserServer(
                host=settings.host,
                port=int(settings.port),
                label=f"pft view: {robot.name}",
                verbose=False,
            )
        except OSError as exc:
            raise ViewError(f"cannot serve on {settings.host}:{settings.port}: {exc}") from exc
        self.port = int(self.server.get_port())
        self._lock = threading.Lock()
        self._seen = {"state": 0, "status": 0, "tube": 0, "sim": 0}
        self._tube: Any = None
        self._environment_handles: list[Any] = []
        self._box_height: float | None = None
        self._box: Any = None
        self.path = tube_mesh.Path(spacing=0.002 * self.scale)
        self._path_drawn = -1
        self._path_nodes: set[str] = set()
        self._path_time = 0.0
        self._texts: dict[str, str] = {}
        self.frames = 0
        """Frames drawn (robot moved) so far."""
        self.states_drawn = 0
        self._labels = list(dict.fromkeys(settings.labels))
        self._chosen_label: str | None = None
        self._scene(q0, lo, hi)
        self._gui()
        threading.Thread(target=self._find_box_height, daemon=True).start()

    # ------------------------------------------------------------------ set-up

    @property
    def url(self) -> str:
        """The page's address."""
        host = "127.0.0.1" if self.settings.host in ("0.0.0.0", "") else self.settings.host
        return f"http://{host}:{self.port}"

    def _scene(self, q0: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        scene = self.server.scene
        scene.set_up_direction("+z")
        size = max(4.0 * self.scale, 1.0)
        cell = 10 ** math.floor(math.log10(size / 10.0))
        scene.add_grid(
            "/ground",
            width=size,
            height=size,
            plane="xy",
            cell_size=cell,
            section_size=10 * cell,
            position=(float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2), 0.0),
        )
        self.part_handles = [
            scene.add_mesh_simple(
                f"/robot/{part.name}",
                part.vertices,
                part.faces,
                color=part.colour,
                opacity=None if part.opacity >= 1.0 else part.opacity,
            )
            for part in self.parts
        ]
        self._pose(q0)
        centre = (lo + hi) / 2.0
        distance = 1.15 * self.scale + 0.2
        self._framed = False
        self._aim(centre, distance)
        self._centre = np.asarray(centre, dtype=float)
        self.server.on_client_connect(self._on_connect)

    def _aim(self, centre: FloatArray, distance: float, clients: bool = False) -> None:
        """Look at ``centre`` [m] from ``distance`` [m], from the front right and above.

        Sets the camera new pages start with, and with ``clients`` that of open pages too.
        """
        direction = np.array([0.75, -0.9, 0.55])
        look_at = np.asarray(centre, dtype=float)
        position = look_at + distance * direction / np.linalg.norm(direction)
        self._camera = (position, look_at)
        initial = self.server.initial_camera
        initial.position = position
        initial.look_at = look_at
        initial.up = (0.0, 0.0, 1.0)
        if clients:
            for client in self.server.get_clients().values():
                self._aim_client(client)

    def _aim_client(self, client: Any) -> None:
        """Point an open page's camera as :meth:`_aim` last did (position first, then look_at)."""
        position, look_at = self._camera
        with self.server.atomic():
            client.camera.position = position
            client.camera.look_at = look_at

    def _on_connect(self, client: Any) -> None:
        """A page connected: once the task is framed, show it the task."""
        if self._framed:
            self._aim_client(client)

    def _gui(self) -> None:
        gui = self.server.gui
        gui.configure_theme(show_share_button=False, show_logo=False)  # sharing: a remote host
        gui.add_markdown(f"**robot** {self.robot.name} ({self.geometry} geometry)")
        self.progress = gui.add_progress_bar(0.0)
        self.status_md = gui.add_markdown("**mode** - (no status yet)")
        self.rates_md = gui.add_markdown("")
        with gui.add_folder("Controls"):
            self.pause_button = gui.add_button("Pause")
            self.pause_button.on_click(lambda _: self._toggle_pause())
            force = default_push_force(self.robot, self.settings.push_speed)
            self.push_force = gui.add_vector3(
                "Push force [N]", np.asarray(force, dtype=float), step=0.1
            )
            self.push_duration = gui.add_number(
                "Push duration [s]", self.settings.push_duration, min=0.01, max=5.0, step=0.01
            )
            self.push_button = gui.add_button("Push the arm")
            self.push_button.on_click(lambda _: self._push())
            self.clear_button = gui.add_button("Clear the path")
            self.clear_button.on_click(lambda _: self._clear_path())
            self.show_ellipsoids = gui.add_checkbox("Covariance ellipsoids", True)
            self.show_ellipsoids.on_update(lambda _: self._ellipsoid_visibility())
        self.sets_folder = gui.add_folder("Demonstration set", visible=False)
        with self.sets_folder:
            self.set_dropdown = gui.add_dropdown("Set", ("-",))
            self.set_button = gui.add_button("Use this set")
            self.set_button.on_click(lambda _: self._use_set())
        self.action_md = gui.add_markdown("")
        self._update_sets()

    def _find_box_height(self) -> None:
        """The box's height from the robot's task scene (in the background: it runs IK)."""
        try:
            from pft.sim import box_task

            self._box_height = float(
                box_task.scene_for(self.robot.source or self.robot.name).box_height
            )
        except Exception as exc:  # no task scene for this robot: a box of 10 % of its size
            log.info(
                "no task scene for %s (%s); the box is drawn 10 %% of its size",
                self.robot.name,
                exc,
            )
            self._box_height = 0.1 * self.scale

    # ------------------------------------------------------------------ controls

    def _say(self, text: str) -> None:
        log.info(text)
        self._set_text(self.action_md, "action", text)

    def _toggle_pause(self) -> None:
        status = self.feed.snapshot().status
        paused = bool(status is not None and status.extra.get("paused"))
        self.feed.send_pause(not paused)
        self._say("resume sent" if paused else "pause sent")

    def _push(self) -> None:
        force = tuple(float(x) for x in self.push_force.value)
        try:
            push = disturbance.ToolForce(
                force=(force[0], force[1], force[2]), duration=float(self.push_duration.value)
            )
        except disturbance.DisturbanceError as exc:
            self._say(f"push not sent: {exc}")
            return
        self.feed.send_push(push)
        self._say(
            f"push sent: tool force ({force[0]:g}, {force[1]:g}, {force[2]:g}) N "
            f"for {push.duration:g} s"
        )

    def _clear_path(self) -> None:
        with self._lock:
            self.path.clear()

    def _ellipsoid_visibility(self) -> None:
        handle = getattr(self, "_ellipsoids", None)
        if handle is not None:
            handle.visible = bool(self.show_ellipsoids.value)

    def _update_sets(self) -> None:
        labels = list(self._labels)
        if self._tube is not None and self._tube.label not in labels:
            labels.insert(0, self._tube.label)
        if len(labels) >= 2:
            self.set_dropdown.options = tuple(labels)
            current = self._chosen_label or (self._tube.label if self._tube else labels[0])
            if current in labels:
                cast(Any, self.set_dropdown).value = current
        self.sets_folder.visible = len(labels) >= 2

    def _environment_payload(self, moved: dict[str, FloatArray]) -> bytes:
        from learner.demonstration import Environment
        from learner.io.environment_file import environment_to_json

        env = self._tube.environment
        positions = {k: np.array(v, dtype=float) for k, v in env.positions.items()}
        for name, p in moved.items():
            positions[name] = np.asarray(p, dtype=float)[: env.dim]
        return environment_to_json(Environment(positions, dict(env.orientations)))

    def _use_set(self) -> None:
        label = str(self.set_dropdown.value)
        if self._tube is None:
            self._say("no tube yet: nothing to make another set's tube for")
            return
        self._chosen_label = label
        self._say(f"asking the learner for the tube of {label} ...")
        threading.Thread(target=self._fetch_tube, args=(label, None), daemon=True).start()

    def _fetch_tube(self, label: str, environment: bytes | None) -> None:
        try:
            payload = self.feed.ask_tube(label, environment)
            self.feed.send_tube(payload)
        except (ViewError, bus.BusError) as exc:
            self._say(f"tube of {label} not sent: {exc}")
            return
        self._say(f"tube of {label} sent to the executor ({len(payload)} bytes)")

    def _drag_handler(self, name: str, handle: Any) -> Callable[[Any], None]:
        """The gizmo callback of environment object ``name``."""

        def on_update(event: Any) -> None:
            self._on_drag(name, handle, event)

        return on_update

    def _on_drag(self, name: str, handle: Any, event: Any) -> None:
        if getattr(event, "phase", "end") != "end" or self._tube is None:
            return
        position = np.asarray(handle.position, dtype=float)
        payload = self._environment_payload({name: position})
        label = self._chosen_label
        where = ", ".join(f"{x:.3f}" for x in position)
        if label is not None and label != self._tube.label:
            self._say(f"{name} moved to ({where}); asking for the tube of {label}")
            threading.Thread(target=self._fetch_tube, args=(label, payload), daemon=True).start()
            return
        self.feed.send_environment(payload)
        self._say(f"{name} moved to ({where}) m: environment sent, the learner re-learns")

    # ------------------------------------------------------------------ drawing

    def _set_text(self, handle: Any, key: str, text: str) -> None:
        if self._texts.get(key) != text:
            self._texts[key] = text
            handle.content = text

    def _pose(self, q: FloatArray) -> None:
        positions, wxyz = robot_mesh.part_poses(self.robot, self.data, q, self.parts)
        with self.server.atomic():
            for k, handle in enumerate(self.part_handles):
                handle.position = positions[k]
                handle.wxyz = wxyz[k]

    def _draw_tube(self, payload: bytes) -> None:
        from learner.errors import LearnerError
        from learner.io.tube_file import tube_from_json

        try:
            tube = tube_from_json(payload, "pft/<robot>/tube")
        except LearnerError as exc:
            self._say(f"tube not drawn: {exc}")
            return
        self._tube = tube
        scene = self.server.scene
        width = 0.004 * self.scale
        scene.add_line_segments(
            "/tube/mean",
            tube_mesh.dashed(tube_mesh.mean_segments(tube.mean)),
            MEAN_COLOUR,
            thickness=1.5 * width,
        )
        steps = tube_mesh.ellipsoid_steps(tube.n_steps, self.settings.n_ellipsoids)
        vertices, faces = tube_mesh.ellipsoids(tube.mean, tube.covariance, steps)
        self._ellipsoids = scene.add_mesh_simple(
            "/tube/ellipsoids",
            vertices,
            faces,
            color=ELLIPSOID_COLOUR,
            opacity=ELLIPSOID_OPACITY,
            side="double",
            cast_shadow=False,
            receive_shadow=False,
            visible=bool(self.show_ellipsoids.value),
        )
        for handle in self._environment_handles:
            handle.remove()
        self._environment_handles = []
        radius = 0.015 * self.scale
        extent = float(np.max(np.ptp(tube_mesh.as_3d(tube.mean), axis=0)))
        gizmo_scale = 0.25 * max(extent, 0.1 * self.scale)
        for name, position in sorted(tube.environment.positions.items()):
            p = tube_mesh.as_3d(np.asarray(position, dtype=float)[None, :])[0]
            gizmo = scene.add_transform_controls(
                f"/environment/{name}",
                scale=gizmo_scale,
                disable_rotations=True,
                position=np.asarray(p, dtype=float),
            )
            marker = scene.add_icosphere(
                f"/environment/{name}/marker", radius=radius, color=OBJECT_COLOUR
            )
            label = scene.add_label(f"/environment/{name}/name", name, position=(0, 0, 2 * radius))
            gizmo.on_update(self._drag_handler(name, gizmo))
            self._environment_handles += [label, marker, gizmo]
        if not self._framed:  # the first tube: the task is what to watch (later: the user's view)
            mean = tube_mesh.as_3d(tube.mean)
            centre = 0.75 * (mean.min(axis=0) + mean.max(axis=0)) / 2.0 + 0.25 * self._centre
            self._aim(
                centre, 2.0 * max(extent, 0.05 * self.scale) + 0.15 * self.scale, clients=True
            )
            self._framed = True
        self._update_sets()
        self._say(f"tube {tube.id()} ({tube.label}, {tube.n_steps} steps, {tube.duration:.1f} s)")

    def _draw_box(self, facts: dict[str, Any]) -> None:
        position = facts.get("box_position")
        if not isinstance(position, list) or len(position) != 3 or self._box_height is None:
            return
        h = self._box_height
        centre = np.asarray(position, dtype=float) - np.array([0.0, 0.0, h / 2.0])
        if self._box is None:
            self._box = self.server.scene.add_box(
                "/box", color=BOX_COLOUR, dimensions=(h, h, h), position=tuple(centre)
            )
        else:
            self._box.position = centre

    def _draw_path(self, now: float) -> None:
        with self._lock:
            if self.path.version == self._path_drawn or now - self._path_time < PATH_PERIOD:
                return
            groups = self.path.binned()
            self._path_drawn = self.path.version
        self._path_time = now
        drawn = set()
        with self.server.atomic():
            for colour, segments in groups:
                name = f"/path/{colour[0]}_{colour[1]}_{colour[2]}"
                drawn.add(name)
                self.server.scene.add_line_segments(
                    name, segments, colour, thickness=0.005 * self.scale
                )
            for name in self._path_nodes - drawn:
                self.server.scene.remove_by_name(name)
        self._path_nodes = drawn

    def frame(self, now: float | None = None) -> bool:
        """Draw what changed since the last frame; True when the robot moved.

        Args:
            now: ``time.monotonic()`` [s] (now when None).
        """
        now = time.monotonic() if now is None else now
        snap = self.feed.snapshot()
        seen = self._seen
        if snap.tube_seq != seen["tube"] and snap.tube is not None:
            seen["tube"] = snap.tube_seq
            self._draw_tube(snap.tube)
        moved = False
        if snap.state_seq != seen["state"] and snap.state is not None:
            self.states_drawn += 1
            seen["state"] = snap.state_seq
            q = np.asarray(snap.state.q)
            self._pose(q)
            status = snap.status
            d = math.nan if status is None else status.status.mahalanobis
            tool = robot_mesh.tool_position(self.robot, self.data)
            with self._lock:
                self.path.add(tool, d)
            self.frames += 1
            moved = True
        if snap.sim_seq != seen["sim"] and snap.sim is not None:
            seen["sim"] = snap.sim_seq
            self._draw_box(snap.sim)
        self._draw_path(now)
        if snap.status is not None:
            cast(Any, self.progress).value = float(100.0 * snap.status.status.progress)
            paused = bool(snap.status.extra.get("paused"))
            label = "Resume" if paused else "Pause"
            if self.pause_button.label != label:
                self.pause_button.label = label
        self._set_text(
            self.status_md, "status", "  \n".join(status_lines(snap, self.robot, self.ROLES))
        )
        skipped = max(0, snap.state_seq - self.states_drawn)
        self._set_text(
            self.rates_md,
            "rates",
            f"states {snap.state_seq}, drawn {self.states_drawn}, skipped {skipped}",
        )
        return moved

    def run(self, stop: bus.StopFlag) -> None:
        """Draw at most ``rate`` frames a second until ``stop`` is set."""
        period = 1.0 / self.settings.rate
        next_frame = time.monotonic()
        while not stop.is_set():
            self.frame()
            next_frame += period
            delay = next_frame - time.monotonic()
            if delay < -period:
                next_frame = time.monotonic()
            elif delay > 0:
                stop.wait(delay)

    def close(self) -> None:
        """Stop the web server and leave the bus."""
        self.feed.close()
        self.server.stop()
