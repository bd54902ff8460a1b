"""An object carried and put down is no reference of a later key: the retreat after placing
the box on the platform is above the platform in a new scene, not above the box's start."""

import numpy as np

from learner.construction import build_pft
from learner.frame_choice import choose_frames
from learner.motion_vars import analyze_motion_variables
from pft.sim import box_task


def test_the_retreat_after_placing_is_related_to_the_platform():
    demos = box_task.generate(5, 1)
    analysis = analyze_motion_variables(demos)
    got = [(v.kind, v.key, v.object) for v in analysis.variables if v.quantity == "position"]
    assert got == [("abs", 0, None), ("relobj", 1, "box"), ("relobj", 2, "platform"),
                   ("relobj", 3, "platform")]  # fmt: skip
    box_after = next(
        c for c in analysis.candidates
        if c.variable.kind == "relobj" and c.variable.key == 3 and c.variable.object == "box"
        and c.variable.quantity == "position"
    )  # fmt: skip
    assert box_after.status == "trivial" and "put down before key 3" in box_after.note
    env = box_task.random_environment(np.random.default_rng(5))
    frames = choose_frames(demos, analysis.variables)
    tube = build_pft(demos, env, analysis.variables, frames=frames).tube
    release, end = tube.mean[tube.key_steps[2]], tube.mean[tube.key_steps[3]]
    platform, box = env.positions["platform"], env.positions["box"]
    # the tube ends straight above where it released the box, on the platform
    assert np.linalg.norm(end[:2] - release[:2]) < 0.02
    assert 0.05 < end[2] - release[2] < 0.3
    assert np.linalg.norm(end[:2] - platform[:2]) < 0.1
    assert np.linalg.norm(end[:2] - box[:2]) > 0.5 * np.linalg.norm(platform[:2] - box[:2])
