"""``pft view [--robot NAME_OR_FILE] [--port 8080] [--host 127.0.0.1]``: the live 3D web view.

Serves a page (viser) on ``http://HOST:PORT`` that draws the robot as its state arrives, the
tube, the executed path coloured by Mahalanobis distance, the environment's objects and the box,
with panels (mode, progress, distance, solve time, limit margin, last error, liveliness) and
controls that act through the bus (drag an object, push, pause, choose a demonstration set).
See :mod:`pft.view.app` and ``docs/view.md``. Runs until SIGTERM or Ctrl-C.
"""

from __future__ import annotations

import argparse
import logging

from pft import bus
from pft.commands.robot_arg import load_robot


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the view's flags and the shared Zenoh flags."""
    from pft.view.robot_mesh import GEOMETRIES

    parser.add_argument(
        "--port", type=int, default=8080, help="TCP port of the page (default 8080; 0: any free)"
    )
    parser.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to serve on (default 127.0.0.1: this machine only; 0.0.0.0: every interface)",
    )
    parser.add_argument(
        "--rate", type=float, default=25.0, help="most frames drawn per second (default 25)"
    )
    parser.add_argument(
        "--geometry",
        choices=GEOMETRIES,
        default="auto",
        help="robot geometry: the URDF's visual or collision meshes, a stick model, or auto "
        "(visual, else collision, when small enough; default auto)",
    )
    parser.add_argument(
        "--labels",
        nargs="+",
        default=[],
        metavar="LABEL",
        help="demonstration sets the learner serves, to choose from in the page",
    )
    parser.add_argument("--log-level", default="INFO", help="logging level (default INFO)")
    bus.add_bus_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Serve the view until SIGTERM/SIGINT; returns the exit status."""
    from pft.view.app import ViewApp, ViewSettings

    logging.basicConfig(
        level=str(args.log_level).upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    robot = load_robot(args.robot)
    settings = ViewSettings(
        host=args.host,
        port=args.port,
        rate=args.rate,
        geometry=args.geometry,
        labels=tuple(args.labels),
    )
    flag = bus.StopFlag().install()
    with bus.open_session(bus.options_from_args(args)) as session:
        app = ViewApp(robot, session, settings)
        try:
            token = session.liveliness().declare_token(bus.Keys(robot.name).alive("operator"))
            print(f"pft view: {app.url} (robot {robot.name})", flush=True)
            try:
                app.run(flag)
            finally:
                token.undeclare()
        finally:
            app.close()
    return 0
