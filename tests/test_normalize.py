import numpy as np
import pytest

from learner.demonstration import EFFECTOR, Demonstration
from learner.errors import NormalizationError
from learner.normalize import RelativeTarget, normalize_demo, resolve_key_targets, segment_transform
from learner.rotations import (
    HEADING_TOL,
    quat_conjugate,
    quat_exp,
    quat_from_matrix,
    quat_log,
    quat_mean,
    quat_multiply,
    rotation_between,
    segment_rotation,
    wrap_angle,
)


def rot_z(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_x(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def angle_of(r):
    """Rotation angle of a 3x3 rotation matrix [rad]."""
    return float(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)))


def demo(eff, contact, **extra):
    eff = np.asarray(eff, dtype=float)
    n = eff.shape[0]
    orientations = extra.pop("orientations", {})
    return Demonstration(
        name="d",
        label="t",
        t=0.1 * np.arange(n),
        positions={EFFECTOR: eff, **{k: np.asarray(v, float) for k, v in extra.items()}},
        contact=np.asarray(contact, dtype=np.int8),
        orientations=orientations,
    )


def test_hand_checked_segment():
    # (0,0)->(1,0) onto (1,1)->(1,3): scale 2, quarter turn counter-clockwise
    tr = segment_transform([0, 0], [1, 0], [1, 1], [1, 3], 1e-9)
    assert tr is not None
    assert tr.scale == pytest.approx(2.0)
    np.testing.assert_allclose(tr.rotation, [[0, -1], [1, 0]], atol=1e-15)
    # (0.5, 0.1) -> (1, 1) + 2 * (-0.1, 0.5) = (0.8, 2.0)
    np.testing.assert_allclose(tr.apply([0.5, 0.1]), [0.8, 2.0], atol=1e-15)


def test_two_segment_demo_lands_on_its_targets():
    eff = [[0, 0], [1, 1], [2, 0], [3, 0], [4, 0]]
    d = demo(eff, [0, 0, 1, 1, 1])  # keys: 0, 2 (grasp), 4 (last)
    out = normalize_demo(d, [[10.0, 10.0], [12.0, 10.0], [12.0, 14.0]])
    e = out.effector
    np.testing.assert_allclose(e[[0, 2, 4]], [[10, 10], [12, 10], [12, 14]], atol=1e-12)
    # first segment: scale 1, no turn: (1, 1) -> (11, 11)
    np.testing.assert_allclose(e[1], [11.0, 11.0], atol=1e-12)
    # second segment (2,0)->(4,0) onto (12,10)->(12,14): scale 2, quarter turn; (3,0)->(12,12)
    np.testing.assert_allclose(e[3], [12.0, 12.0], atol=1e-12)
    assert out.contact.tolist() == d.contact.tolist()
    np.testing.assert_array_equal(out.t, d.t)
    np.testing.assert_array_equal(d.effector, np.asarray(eff, float))  # input untouched


def test_free_keys_keep_their_displacement():
    eff = [[0, 0], [1, 0], [2, 0], [2, 1], [2, 3]]
    d = demo(eff, [0, 0, 1, 1, 0])  # keys 0, 2, 4
    out = normalize_demo(d, [None, [5.0, 5.0], None])
    # start keeps its offset (-2, 0) from the grasp; the end its offset (0, 3) from it
    shifted = np.asarray(eff, float) + np.array([3.0, 5.0])
    np.testing.assert_allclose(out.effector, shifted, atol=1e-12)


def test_relative_target():
    own = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
    t = resolve_key_targets(own, [None, [4.0, 4.0], RelativeTarget(1, np.array([-1.0, 0.0]))])
    np.testing.assert_allclose(t, [[3.0, 4.0], [4.0, 4.0], [3.0, 4.0]])
    # a relative target on a free reference: the free key is resolved from the next anchor
    t = resolve_key_targets(own, [None, RelativeTarget(0, np.array([0.0, 2.0])), [10.0, 0.0]])
    np.testing.assert_allclose(t, [[7.0, 0.0], [7.0, 2.0], [10.0, 0.0]])
    with pytest.raises(NormalizationError, match="must refer to an earlier key"):
        resolve_key_targets(own, [None, RelativeTarget(2, np.zeros(2)), None])
    with pytest.raises(NormalizationError, match="2 key targets given for 3 key times"):
        resolve_key_targets(own, [None, None])


def test_degenerate_segment_is_translated():
    # grasp and release at one spot in the demo, apart in the targets: blended translation
    eff = [[0, 0], [1, 0], [1, 0], [1, 0], [2, 0]]
    d = demo(eff, [0, 1, 1, 0, 0])  # keys 0, 1, 3, 4
    out = normalize_demo(d, [None, [1.0, 0.0], [1.0, 2.0], None], degenerate_tol=1e-6)
    np.testing.assert_allclose(out.effector[[1, 2, 3]], [[1, 0], [1, 1], [1, 2]], atol=1e-12)
    np.testing.assert_allclose(out.effector[4], [2.0, 2.0], atol=1e-12)


def test_carried_object_moves_with_the_effector():
    eff = np.array([[0, 0], [1, 0], [2, 0], [3, 0]], float)
    box = np.array([[1, 0], [1, 0], [2, 0], [2, 0]], float)
    d = demo(eff, [0, 1, 1, 0], box=box)  # keys 0, 1, 3
    out = normalize_demo(d, [None, [0.0, 5.0], [0.0, 9.0]])
    np.testing.assert_allclose(out.positions["box"][1:3], out.effector[1:3], atol=1e-12)


def test_yaw_turns_with_the_segment_and_meets_its_target():
    eff = [[0, 0], [1, 0], [2, 0]]
    d = demo(eff, [0, 0, 0], orientations={EFFECTOR: np.array([0.0, 0.1, 0.2])})  # keys 0, 2
    out = normalize_demo(d, [[0.0, 0.0], [0.0, 2.0]])  # quarter turn
    np.testing.assert_allclose(out.orientations[EFFECTOR], np.array([0.0, 0.1, 0.2]) + np.pi / 2)
    out = normalize_demo(d, [[0.0, 0.0], [0.0, 2.0]], orientation_targets=[None, 1.0])
    # the end meets 1.0; the free start keeps its own offset (-0.2) from it
    np.testing.assert_allclose(out.orientations[EFFECTOR], [0.8, 0.9, 1.0], atol=1e-12)


def test_quaternions_turn_with_a_3d_segment():
    eff = [[0, 0, 0], [1, 0, 0], [2, 0, 0]]
    q = np.tile([1.0, 0.0, 0.0, 0.0], (3, 1))
    d = demo(eff, [0, 0, 0], orientations={EFFECTOR: q})
    out = normalize_demo(d, [[0.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    # a quarter turn about +z: (cos 45, 0, 0, sin 45)
    expected = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    np.testing.assert_allclose(out.orientations[EFFECTOR], np.tile(expected, (3, 1)), atol=1e-12)
    np.testing.assert_allclose(out.effector[1], [0.0, 1.0, 0.0], atol=1e-12)


def test_rotation_between_3d():
    rng = np.random.default_rng(1)
    for _ in range(20):
        u, v = rng.normal(size=3), rng.normal(size=3)
        r = rotation_between(u, v)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0)
        np.testing.assert_allclose(r @ u / np.linalg.norm(u), v / np.linalg.norm(v), atol=1e-12)
        # minimal: the axis u x v is fixed
        axis = np.cross(u, v)
        np.testing.assert_allclose(r @ axis, axis, atol=1e-12)
    np.testing.assert_allclose(rotation_between([0, 0, 2], [0, 0, 5]), np.eye(3))
    # opposite horizontal directions: a half turn about the vertical keeps up up
    r = rotation_between([1, 0, 0], [-1, 0, 0])
    np.testing.assert_allclose(r, np.diag([-1.0, -1.0, 1.0]), atol=1e-12)
    with pytest.raises(NormalizationError, match="non-zero directions"):
        rotation_between([0, 0], [1, 0])


def test_quaternion_helpers():
    v = np.array([0.3, -0.2, 0.5])
    np.testing.assert_allclose(quat_log(quat_exp(v)), v, atol=1e-12)
    q = quat_exp(v)
    np.testing.assert_allclose(quat_multiply(q, quat_conjugate(q)), [1, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(quat_log(-q), v, atol=1e-12)
    r = rotation_between([1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    np.testing.assert_allclose(quat_from_matrix(r), [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    np.testing.assert_allclose(quat_mean(np.stack([q, -q, q])), q, atol=1e-12)
    np.testing.assert_allclose(
        wrap_angle([np.pi, -np.pi, 3 * np.pi / 2]), [np.pi, np.pi, -np.pi / 2]
    )


def test_bad_targets():
    d = demo([[0, 0], [1, 0], [2, 0]], [0, 0, 0])
    with pytest.raises(NormalizationError, match=r"shape \(3,\), expected finite \(2,\)"):
        normalize_demo(d, [None, [1.0, 2.0, 3.0]])
    with pytest.raises(NormalizationError, match="effector has no orientation"):
        normalize_demo(d, [None, None], orientation_targets=[None, 0.5])
    with pytest.raises(NormalizationError, match="strictly increasing"):
        normalize_demo(d, [None, None], keys=[0, 0, 2])


def test_a_lifted_carry_reversed_in_heading_stays_lifted():
    # A carry from (0, 0, 0) up onto (2, 0, 0.4), lifted 0.5 above its chord in the middle,
    # mapped onto a carry towards -x: (0, 0, 0) -> (-2, 0, 0.4).
    u, v = np.array([2.0, 0.0, 0.4]), np.array([-2.0, 0.0, 0.4])
    mid = np.array([1.0, 0.0, 0.7])
    r = segment_rotation(u, v)
    # yaw by pi about z takes u exactly onto v, so there is no tilt: R = diag(-1, -1, 1)
    np.testing.assert_allclose(r, np.diag([-1.0, -1.0, 1.0]), atol=1e-12)
    np.testing.assert_allclose(r @ mid, [-1.0, 0.0, 0.7], atol=1e-12)  # still 0.5 above
    # The minimal rotation (about u x v = (0, -1.6, 0), horizontal) turns by 157.4 degrees
    # and puts the lifted middle at z = -0.26, below both end points (z 0 and 0.4).
    flipped = rotation_between(u, v) @ mid
    np.testing.assert_allclose(flipped, [-1.192308, 0.0, -0.261538], atol=1e-6)


def test_a_pure_change_of_heading_is_the_rotation_about_z():
    u = np.array([2.0, 0.0, 0.4])
    v = np.array([2.0 * np.cos(np.deg2rad(150.0)), 2.0 * np.sin(np.deg2rad(150.0)), 0.4])
    np.testing.assert_allclose(segment_rotation(u, v), rot_z(np.deg2rad(150.0)), atol=1e-12)
    # scale does not matter, only directions
    np.testing.assert_allclose(segment_rotation(u, 3.0 * v), rot_z(np.deg2rad(150.0)), atol=1e-12)


def test_a_change_of_elevation_tilts_about_the_horizontal_axis_across_the_heading():
    # (1, 0, 0) onto (0, 2, 2): yaw 90 degrees, then tilt 45 degrees up about +x, the
    # horizontal axis perpendicular to the new heading +y.
    r = segment_rotation([1.0, 0.0, 0.0], [0.0, 2.0, 2.0])
    np.testing.assert_allclose(r, rot_x(np.pi / 4) @ rot_z(np.pi / 2), atol=1e-12)
    # a point lifted 0.3 above the middle of the source: (0.5, 0, 0.3) -> yaw (0, 0.5, 0.3)
    # -> tilt: y = 0.5 cos 45 - 0.3 sin 45 = 0.1414, z = 0.5 sin 45 + 0.3 cos 45 = 0.5657
    h = np.sqrt(0.5)
    np.testing.assert_allclose(r @ [0.5, 0.0, 0.3], [0.0, 0.2 * h, 0.8 * h], atol=1e-12)
    # up tips back by the elevation change only and stays in the vertical plane of the heading
    np.testing.assert_allclose(r @ [0.0, 0.0, 1.0], [0.0, -h, h], atol=1e-12)


def test_vertical_segments_are_not_yawed():
    np.testing.assert_allclose(segment_rotation([0, 0, 0.3], [0, 0, 0.1]), np.eye(3))
    # A near-vertical lift whose heading is tremor (horizontal fractions 0.025 and 0.019,
    # headings 0 and 153 degrees): no yaw, only the minimal tilt of 2.4 degrees. A yaw by
    # the heading difference would turn the segment's surroundings by 153 degrees.
    r = segment_rotation([0.003, 0.0, 0.12], [-0.002, 0.001, 0.12])
    assert np.rad2deg(angle_of(r)) == pytest.approx(2.434, abs=1e-3)
    # a vertical onto a horizontal: the minimal quarter turn about the horizontal u x v
    r = segment_rotation([0.0, 0.0, 1.0], [0.0, 1.0, 0.0])
    np.testing.assert_allclose(r, rot_x(-np.pi / 2), atol=1e-12)


def test_the_yaw_fades_in_continuously_with_the_horizontal_fraction():
    def rotation(f):  # directions of horizontal fraction f, headings 0 and 90 degrees
        c = np.sqrt(1.0 - f * f)
        return segment_rotation([f, 0.0, c], [0.0, f, c])

    for edge in (HEADING_TOL, 2 * HEADING_TOL):
        np.testing.assert_allclose(rotation(edge - 1e-9), rotation(edge + 1e-9), atol=1e-6)
    # full yaw from twice the tolerance on: same elevation, so exactly a quarter turn about z
    np.testing.assert_allclose(rotation(2 * HEADING_TOL), rot_z(np.pi / 2), atol=1e-12)
    np.testing.assert_allclose(rotation(0.7), rot_z(np.pi / 2), atol=1e-12)
    # up to the tolerance the minimal rotation: cos(angle) = u . v = 1 - f^2 = 0.99 at f = 0.1
    # (8.1 degrees); in between the angle grows monotonically to the quarter turn
    angles = [angle_of(rotation(f)) for f in np.linspace(HEADING_TOL, 2 * HEADING_TOL, 11)]
    assert angles[0] == pytest.approx(np.arccos(1.0 - HEADING_TOL**2))
    assert np.all(np.diff(angles) > 0.0) and angles[-1] == pytest.approx(np.pi / 2)


def test_segment_rotations_are_proper_and_meet_the_target_direction():
    rng = np.random.default_rng(2)
    cases = [(rng.normal(size=3), rng.normal(size=3)) for _ in range(30)]
    cases += [(np.array([0.01, 0.0, 1.0]), rng.normal(size=3)) for _ in range(5)]
    cases += [(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0]))]  # opposite verticals
    for u, v in cases:
        r = segment_rotation(u, v)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0)
        np.testing.assert_allclose(r @ u / np.linalg.norm(u), v / np.linalg.norm(v), atol=1e-12)
    # 2D is the plain rotation by the angle between the directions
    np.testing.assert_allclose(segment_rotation([1, 0], [0, 3]), [[0, -1], [1, 0]], atol=1e-15)
    with pytest.raises(NormalizationError, match=r"heading_tol must be in \(0, 0.5\], got 0.0"):
        segment_rotation([1, 0, 0], [0, 1, 0], heading_tol=0.0)
    with pytest.raises(NormalizationError, match="segment_rotation needs finite non-zero"):
        segment_rotation([0, 0, 0], [0, 1, 0])


def test_a_3d_carry_in_the_opposite_heading_meets_its_keys_and_stays_lifted():
    # grasp at (0, 0, 0.3), carry lifted to z 0.9 over (1, 0), set down at (2, 0, 0.7)
    eff = [[0, 0, 0.5], [0, 0, 0.3], [0, 0, 0.8], [1, 0, 0.9], [2, 0, 0.8], [2, 0, 0.7]]
    q = np.tile([1.0, 0.0, 0.0, 0.0], (6, 1))
    d = demo(eff, [0, 1, 1, 1, 1, 0], orientations={EFFECTOR: q})  # keys 0, 1, 5
    targets = [None, [5.0, 5.0, 0.3], [3.0, 5.0, 0.7]]  # the carry now runs towards -x
    out = normalize_demo(d, targets)
    e = out.effector
    np.testing.assert_allclose(e[[1, 5]], [targets[1], targets[2]], atol=1e-12)
    # yaw by pi about the grasp: (x, y, z) -> (5 - x, 5 - y, z); the lift is kept
    np.testing.assert_allclose(e[2:5], [[5, 5, 0.8], [4, 5, 0.9], [3, 5, 0.8]], atol=1e-12)
    # the free start keeps its offset (0, 0, 0.2) from the grasp
    np.testing.assert_allclose(e[0], [5.0, 5.0, 0.5], atol=1e-12)
    # orientations of the carry turn with it: a half turn about z is (0, 0, 0, 1)
    np.testing.assert_allclose(np.abs(out.orientations[EFFECTOR][2:]), [[0, 0, 0, 1]] * 4,
                               atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(out.orientations[EFFECTOR][:2], q[:2], atol=1e-12)
    tr = segment_transform(eff[1], eff[5], targets[1], targets[2], 1e-9)
    assert tr is not None and tr.scale == pytest.approx(1.0)
    np.testing.assert_allclose(tr.apply(np.array([eff[1], eff[5]])), targets[1:], atol=1e-12)


def test_planar_yaw_of_a_3d_segment_turns_by_the_heading_change():
    eff = [[0, 0, 0], [1, 0, 0.5], [2, 0, 0.2]]
    d = demo(eff, [0, 0, 0], orientations={EFFECTOR: np.array([0.0, 0.3, -0.2])})  # keys 0, 2
    out = normalize_demo(d, [[0.0, 0.0, 0.0], [-2.0, 0.0, 0.2]])  # same elevation, reversed
    np.testing.assert_allclose(out.orientations[EFFECTOR], wrap_angle([np.pi, np.pi + 0.3,
                               np.pi - 0.2]), atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(out.effector[1], [-1.0, 0.0, 0.5], atol=1e-12)
