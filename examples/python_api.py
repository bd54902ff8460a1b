"""The Python API in one page: learn a tube, write and read it, step the executor on a robot.

Run it from the repository root (``.venv/bin/python examples/python_api.py [OUT_DIR]``); it
takes under a minute and writes ``OUT_DIR/demos/`` (five demonstrations), ``OUT_DIR/tube.json``
and ``OUT_DIR/tube.png`` (default ``OUT_DIR``: ``example_out``). The same steps on the command
line are ``pft learn``, ``pft show-tube`` and ``pft send tube`` (README, "A first hour").

1. Demonstrations: five scripted demonstrations of the box-to-platform task for a UR5 arm, as a
   teleoperator would record them (:mod:`pft.sim.box_task`), each in its own scene, written as
   CSV files and read back (:mod:`learner.io.demo_files`).
2. Learning (the paper's Algorithms 2 and 3): the motion variables of the set, then the tube
   for a new scene (:func:`learner.construction.make_pft`), written and read back as
   ``pft.tube/1`` JSON (:mod:`learner.io.tube_file`).
3. Execution: the MPC executor (:class:`executor.controller.Executor`) on a simulated UR5 that
   carries the box (:class:`pft.sim.plant.Plant`), one control tick per 20 ms of simulated time
   until the tube is done. The plant waits for each command, so the executor runs without its
   deadline (a tick slower than ``deadline_ms``, 10 ms by default, brakes the joints: right on a
   real robot, which does not wait; here it would only make the run depend on the machine).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import robot_models
from executor.config import ExecutorConfig
from executor.controller import Executor
from learner.construction import make_pft
from learner.io.demo_files import read_demo_set
from learner.io.tube_file import read_tube, write_tube
from learner.motion_vars import identify_motion_variables
from pft.figures import tube_figure
from pft.sim import box_task
from pft.sim.plant import Plant
from pft.tubes import tube_spec

ROBOT = "ur5"
DT = 0.02
"""Control period [s]."""


def main(out: Path) -> dict[str, object]:
    """Run the three steps; return what happened (also printed)."""
    # 1. demonstrations, five scenes of the task, as CSV files
    box_task.write_set(out / "demos", 5, seed=1, robot=ROBOT)
    demos = read_demo_set(out / "demos" / box_task.LABEL)

    # 2. the tube for a new scene, written and read back
    scene = box_task.random_environment(np.random.default_rng(7), ROBOT)
    variables = identify_motion_variables(demos)
    write_tube(out / "tube.json", make_pft(demos, scene, variables))
    tube = read_tube(out / "tube.json")
    tube_figure(tube, out / "tube.png", demos)
    print(f"tube {tube.id()}: {tube.n_steps} steps, {tube.duration:.1f} s, for {scene.positions}")

    # 3. the executor steps the simulated robot along the tube, the box in its scene
    robot = robot_models.load(ROBOT)
    task = box_task.scene_for(ROBOT)
    plant = Plant(
        robot, robot.configuration(robot.default_configuration), box_task.plant_config(task),
        box=scene.positions["box"], platform=scene.positions["platform"],
        box_height=task.box_height, ground=task.support_height,
    )  # fmt: skip
    executor = Executor(robot, tube_spec(tube), ExecutorConfig(dt=DT, deadline_ms=1e9))
    inside = ticks = 0
    status = None
    while ticks < int(3 * tube.duration / DT):
        command, status = executor.step(plant.state)
        plant.step(command, DT)
        ticks += 1
        inside += status.inside
        if status.mode == "done" and not status.gripper_closed:
            break
    assert status is not None
    result: dict[str, object] = {
        "mode": status.mode,
        "ticks": ticks,
        "inside": inside / ticks,
        "box": plant.box_state,
        "simulated_s": plant.time,
    }
    print(
        f"executed: {result['mode']} after {ticks} ticks ({plant.time:.1f} s simulated), tool "
        f"inside the tube {100 * inside / ticks:.1f} % of them, box {plant.box_state}"
    )
    return result


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "example_out"))
