import numpy as np
import pytest

from learner.demonstration import EFFECTOR, Demonstration
from learner.normalize import (
    NormalizationError,
    RelativeTarget,
    normalize_demo,
    quat_conjugate,
    quat_exp,
    quat_from_matrix,
    quat_log,
    quat_mean,
    quat_multiply,
    resolve_key_targets,
    rotation_between,
    segment_transform,
    wrap_angle,
)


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
