"""Conditioning a tube on via-points and a goal with the demonstrations' temporal correlation."""

import numpy as np
import pytest

from learner.conditioning import (
    ViaPoint,
    condition_build,
    condition_pft,
    correlation_length,
    via_points_from_obj,
)
from learner.construction import build_pft
from learner.demonstration import EFFECTOR, Demonstration, Environment
from learner.demonstrators import sim2d
from learner.errors import TubeConstructionError
from learner.io.tube_file import tube_from_json, tube_to_json
from learner.motion_vars import identify_motion_variables

N = 101


def _strokes(rng, bump_sd, offset_sd, k=12):
    """Strokes from (0, 0) to (10, 0). Every stroke's deviation is a sum of narrow bumps of
    independent heights (bump_sd) every 0.05 of the way, so nearby steps vary together and
    distant ones do not, plus a shift of its whole inner part (offset_sd)."""
    u = np.linspace(0.0, 1.0, N)
    centres = np.linspace(0.1, 0.9, 17)
    shape = np.exp(-0.5 * ((u[None, :] - centres[:, None]) / 0.03) ** 2)  # (17, N)
    out = []
    for j in range(k):
        y = rng.normal(0.0, bump_sd, size=centres.size) @ shape
        y = y + rng.normal(0.0, offset_sd) * np.sin(np.pi * u) ** 0.25
        eff = np.column_stack([10.0 * u, y])
        out.append(Demonstration(f"s{j}", "stroke", 0.01 * np.arange(N), {EFFECTOR: eff},
                                 np.zeros(N, np.int8)))  # fmt: skip
    return out


def _build(demos):
    variables = identify_motion_variables(demos)
    return build_pft(demos, Environment({}), variables, start=[0.0, 0.0], length=N)


def _sd(tube):
    return np.sqrt(np.linalg.eigvalsh(tube.covariance)[:, -1])


def test_a_via_point_is_met_and_narrows_the_tube_only_where_the_strokes_co_vary():
    build = _build(_strokes(np.random.default_rng(0), bump_sd=1.0, offset_sd=0.0))
    tube = build.tube
    target = tube.mean[50] + np.array([0.0, 1.2])
    out = condition_build(build, [ViaPoint(0.5, target)])
    new = out.tube
    np.testing.assert_allclose(new.mean[50], target, atol=1e-6)
    assert out.residuals[0] < 1e-4
    sd0, sd1 = _sd(tube), _sd(new)
    floor = float(np.sqrt(np.min(np.linalg.eigvalsh(tube.covariance))))
    assert sd0[50] > 5 * floor and sd1[50] == pytest.approx(floor, rel=1e-6)
    ell = out.correlation_length
    assert 2.0 <= ell <= 10.0  # bumps of 3 steps' standard deviation, 5 steps apart
    far = np.abs(np.arange(N) - 50) > 4 * ell
    np.testing.assert_allclose(sd1[far], sd0[far], rtol=1e-3)
    np.testing.assert_allclose(new.mean[far], tube.mean[far], atol=1e-3)
    near = np.abs(np.arange(N) - 50) <= 0.5 * ell
    assert np.all(new.mean[near, 1] > tube.mean[near, 1] + 0.25)  # its neighbours move along
    assert new.label == tube.label and new.key_steps == tube.key_steps
    assert tube_from_json(tube_to_json(new)) == new


def test_strokes_that_shift_as_a_whole_move_and_narrow_everywhere_with_reason():
    build = _build(_strokes(np.random.default_rng(1), bump_sd=0.0, offset_sd=1.0))
    assert correlation_length(build.aligned) > 50  # the whole inner part varies together
    tube = build.tube
    out = condition_build(build, [ViaPoint(0.5, tube.mean[50] + [0.0, 1.0])])
    sd0, sd1 = _sd(tube), _sd(out.tube)
    inner = slice(15, 86)
    assert np.all(sd1[inner] < 0.5 * sd0[inner])
    assert np.all(out.tube.mean[inner, 1] > tube.mean[inner, 1] + 0.5)


def test_a_goal_ends_the_tube_there_and_via_points_combine():
    demos = sim2d.generate("to_x", 12, 3)
    variables = identify_motion_variables(demos)
    env = demos[0].initial_environment()
    start = demos[0].effector[0]
    base = build_pft(demos, env, variables, start=start).tube
    goal = base.mean[-1] + np.array([0.3, -0.2])
    via = ViaPoint(0.75, base.mean[int(0.75 * (base.n_steps - 1))] + np.array([-0.2, 0.2]))
    out = condition_pft(demos, env, variables, [via], goal=goal, start=start, tolerance=0.05)
    t = out.tube
    np.testing.assert_allclose(t.mean[-1], goal, atol=1e-4)
    assert max(out.residuals) < 1e-4 and len(out.via) == 2
    assert _sd(t)[-1] == pytest.approx(0.05, rel=1e-6)
    np.testing.assert_allclose(t.mean[0], start, atol=1e-3)


def test_bad_via_points_are_named():
    build = _build(_strokes(np.random.default_rng(2), bump_sd=1.0, offset_sd=0.2))
    with pytest.raises(TubeConstructionError, match="at least one via-point"):
        condition_build(build, [])
    with pytest.raises(TubeConstructionError, match=r"via-point 0: phase must be in \[0, 1\]"):
        condition_build(build, [ViaPoint(1.5, np.zeros(2))])
    with pytest.raises(TubeConstructionError, match="expected 2 finite numbers"):
        condition_build(build, [ViaPoint(0.5, np.zeros(3))])
    with pytest.raises(TubeConstructionError, match=r"less than one of the tube's 101 steps apart"):
        condition_build(build, [ViaPoint(0.5, np.zeros(2)), ViaPoint(0.5, np.ones(2))])
    got = via_points_from_obj([{"phase": 0.5, "point": [1, 2], "tolerance": 0.1}], 2)
    assert got[0].phase == 0.5 and got[0].point.tolist() == [1.0, 2.0]
    assert got[0].to_obj() == {"phase": 0.5, "point": [1.0, 2.0], "tolerance": 0.1}
    with pytest.raises(TubeConstructionError, match=r"via\[0\]: needs 'phase' and 'point'"):
        via_points_from_obj([{"phase": 0.5}], 2)
    with pytest.raises(TubeConstructionError, match="via-points must be a list"):
        via_points_from_obj({"phase": 0.5}, 2)
