"""Segment frames: the rigid maps, normalisation in a frame, and the choice from the data."""

import numpy as np
import pytest

from learner.construction import build_pft
from learner.demonstration import EFFECTOR, Demonstration, Environment
from learner.demonstrators import loops, sim2d
from learner.errors import NormalizationError, TubeConstructionError
from learner.frame_choice import analyze_frames, critical_ratio
from learner.frames import KEYS_FRAME, SegmentFrame, frame_map, frame_objects
from learner.keytimes import key_times
from learner.motion_vars import identify_motion_variables
from learner.normalize import normalize_demo, normalize_segment


def test_frame_names_round_trip():
    for text in ("keys", "world", "start", "object(bin)"):
        f = SegmentFrame.from_obj(text)
        assert f.describe() == text
        assert SegmentFrame.from_obj(f.to_obj()) == f
    assert KEYS_FRAME.is_keys and not SegmentFrame("world").is_keys
    assert frame_objects([KEYS_FRAME, SegmentFrame("object", "bin"), None]) == ["bin"]
    with pytest.raises(NormalizationError, match="unknown segment frame kind 'table'"):
        SegmentFrame.from_obj("table")
    with pytest.raises(NormalizationError, match="exactly when its kind is 'object'"):
        SegmentFrame("world", "bin")
    with pytest.raises(NormalizationError, match="exactly when its kind is 'object'"):
        SegmentFrame("object")


def test_frame_maps():
    p0, q0 = np.array([1.0, 0.0]), np.array([5.0, 5.0])
    world = frame_map(SegmentFrame("world"), p0, q0)
    np.testing.assert_allclose(world.apply([[2.0, 3.0]]), [[2.0, 3.0]])
    # start: p0 -> q0, the chord (1, 0) -> (0, 2) turned by +90 degrees, not scaled
    start = frame_map(SegmentFrame("start"), p0, q0, own_end=[2.0, 0.0], target_end=[5.0, 7.0])
    np.testing.assert_allclose(start.apply([p0, [2.0, 0.0]]), [q0, [5.0, 6.0]], atol=1e-12)
    # object: the object moves from (0, 0) to (10, 0); the start's bearing turns from 0 to 180
    obj = frame_map(
        SegmentFrame("object", "bin"), p0, [8.5, 0.0], own_origin=[0, 0], new_origin=[10, 0]
    )
    np.testing.assert_allclose(obj.apply([[0.0, 0.0], p0, [0.0, 1.0]]),
                               [[10.0, 0.0], [9.0, 0.0], [10.0, -1.0]], atol=1e-12)  # fmt: skip
    with pytest.raises(NormalizationError, match="needs the object's position"):
        frame_map(SegmentFrame("object", "bin"), p0, q0)
    with pytest.raises(NormalizationError, match="not rigid"):
        frame_map(KEYS_FRAME, p0, q0)


def _loop_demo(center, start_angle, radius, direction, name="d"):
    """Grasp at the box, one loop about the bin, release: keys 0, 10, 110, 119."""
    box = np.asarray(center) + 2.5 * np.array([np.cos(start_angle), np.sin(start_angle)])
    approach = np.linspace(box + np.array([1.0, 1.0]), box, 11)[:-1]
    th = start_angle + direction * np.linspace(0.0, 2 * np.pi, 101)
    r = np.linspace(2.5, radius, 101)
    loop = np.asarray(center) + np.column_stack([r * np.cos(th), r * np.sin(th)])
    rest = np.repeat(loop[-1:], 9, axis=0)
    eff = np.vstack([approach, loop, rest])
    n = eff.shape[0]
    contact = np.zeros(n, np.int8)
    contact[10:110] = 1
    return Demonstration(
        name, "loop", 0.02 * np.arange(n),
        {EFFECTOR: eff, "bin": np.tile(np.asarray(center, float), (n, 1))}, contact,
    )  # fmt: skip


def test_an_object_frame_carries_a_loop_about_the_new_object():
    demo = _loop_demo([0.0, 0.0], 0.0, 1.5, +1)
    keys = key_times(demo)
    assert keys == [0, 10, 110, 119]
    scene = Environment({"bin": np.array([10.0, 4.0])})
    grasp = np.array([10.0, 6.5])  # 2.5 from the new bin, straight above it
    frames = [None, SegmentFrame("object", "bin"), None]
    nd = normalize_demo(demo, [None, grasp, None, None], frames=frames, scene=scene, keys=keys)
    loop = nd.effector[10:111]
    np.testing.assert_allclose(loop[0], grasp, atol=1e-12)
    rel = loop - scene.positions["bin"]
    # the radius shrinks from 2.5 to 1.5 as demonstrated, about the new bin
    np.testing.assert_allclose(np.hypot(rel[:, 0], rel[:, 1]), np.linspace(2.5, 1.5, 101),
                               atol=1e-9)  # fmt: skip
    assert loops.winding_about(loop, scene.positions["bin"]) == pytest.approx(1.0, abs=1e-6)
    # the free release key is where the frame takes it; the rest keeps its displacement
    np.testing.assert_allclose(nd.effector[110:], np.repeat(loop[-1:], 10, axis=0), atol=1e-9)
    seg = normalize_segment(demo, [None, grasp, None, None], 1, degenerate_tol=1e-9, keys=keys,
                            frames=frames, scene=scene)  # fmt: skip
    np.testing.assert_allclose(seg, loop, atol=1e-12)
    with pytest.raises(NormalizationError, match="which the new scene lacks"):
        normalize_demo(demo, [None, grasp, None, None], frames=frames, scene=Environment({}))


def test_a_constrained_end_is_met_in_any_frame():
    demo = _loop_demo([0.0, 0.0], 0.0, 1.5, -1)
    keys = key_times(demo)
    targets = [None, np.array([3.0, 0.5]), np.array([1.0, -1.0]), None]
    for frame in (SegmentFrame("world"), SegmentFrame("start"), SegmentFrame("object", "bin")):
        nd = normalize_demo(demo, targets, frames=[None, frame, None], keys=keys,
                            scene=Environment({"bin": np.array([0.5, 0.0])}))  # fmt: skip
        np.testing.assert_allclose(nd.effector[10], targets[1], atol=1e-12)
        np.testing.assert_allclose(nd.effector[110], targets[2], atol=1e-12)
        assert np.max(np.linalg.norm(np.diff(nd.effector, axis=0), axis=1)) < 0.5


def test_critical_ratio_is_the_f_test():
    # 1 / F(0.999; D - 1, D - 1): tables give F(0.999; 29, 29) = 3.29, F(0.999; 6, 6) = 20.0
    assert critical_ratio(30) == pytest.approx(1 / 3.29, rel=0.01)
    assert critical_ratio(7) == pytest.approx(1 / 20.0, rel=0.01)
    assert critical_ratio(7) < critical_ratio(12) < critical_ratio(30) < 1.0


def test_loops_are_about_the_bin_and_table1_keeps_the_papers_frames():
    demos = loops.generate("loop_ccw", 12, 5)
    analysis = analyze_frames(demos, identify_motion_variables(demos))
    assert [f.describe() for f in analysis.frames] == ["keys", "object(bin)", "keys"]
    carry = {c.frame.describe(): c for c in analysis.candidates[1]}
    assert set(carry) == {"keys", "world", "start", "object(bin)"}  # the box is in the hand
    assert carry["world"].ratio == pytest.approx(1.0)
    # measured 0.04-0.08 of keys's spread on 12 demonstrations; the test asks below 0.129
    assert carry["object(bin)"].spread < analysis.critical_ratio * carry["keys"].spread
    table1 = sim2d.generate("to_bin", 12, 5)
    analysis = analyze_frames(table1, identify_motion_variables(table1))
    assert all(f.is_keys for f in analysis.frames)
    assert [c.frame.describe() for c in analysis.candidates[0]] == [
        "keys", "world", "start", "object(bin)", "object(box)", "object(x)"
    ]  # fmt: skip


def test_a_tube_in_the_bins_frame_loops_about_the_new_bin():
    demos = loops.generate("loop_cw", 12, 6)
    variables = identify_motion_variables(demos)
    frames = analyze_frames(demos, variables).frames
    env = Environment({"box": np.array([2.0, 5.0]), "bin": np.array([5.0, 5.0])})
    build = build_pft(demos, env, variables, start=[1.0, 1.0], frames=frames)
    t = build.tube
    assert build.frames == frames
    loop = t.mean[t.key_steps[1] : t.key_steps[2] + 1]
    assert loops.winding_about(loop, env.positions["bin"]) < -0.9  # clockwise about the bin
    np.testing.assert_allclose(t.mean[0], [1.0, 1.0], atol=1e-9)
    with pytest.raises(TubeConstructionError, match="frame of 'bin'"):
        build_pft(demos, Environment({"box": np.array([2.0, 5.0])}), variables, frames=frames)
    with pytest.raises(TubeConstructionError, match="2 segment frames given"):
        build_pft(demos, env, variables, frames=frames[:2])
