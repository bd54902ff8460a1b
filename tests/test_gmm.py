import numpy as np
import pytest

from learner.errors import LearnerError, UnknownLabel
from learner.experiments import gmm


@pytest.fixture(scope="module")
def two_blobs():
    rng = np.random.default_rng(1)
    a = rng.normal([0.0, 0.0], [0.5, 0.5], size=(300, 2))
    b = rng.normal([6.0, 3.0], [1.0, 0.3], size=(200, 2))
    return np.vstack([a, b])


def test_em_recovers_two_separated_gaussians(two_blobs):
    fit = gmm.fit_gmm(two_blobs, 2, seed=0)
    assert fit.converged
    m = fit.model
    order = np.argsort(m.means[:, 0])
    np.testing.assert_allclose(m.weights[order], [0.6, 0.4], atol=0.01)
    np.testing.assert_allclose(m.means[order], [[0.0, 0.0], [6.0, 3.0]], atol=0.15)
    np.testing.assert_allclose(
        np.sqrt(np.diagonal(m.covariances[order], axis1=1, axis2=2)),
        [[0.5, 0.5], [1.0, 0.3]],
        rtol=0.12,
    )


def test_bic_picks_two_components(two_blobs):
    sel = gmm.select_gmm(two_blobs, range(1, 9), seed=0)
    assert sel.best.model.n_components == 2
    assert sorted(sel.bic) == list(range(1, 9))
    assert sel.bic[2] == min(sel.bic.values())
    assert sel.bic[1] > sel.bic[2] + 100  # one Gaussian over two blobs is much worse


def test_fit_is_deterministic_per_seed(two_blobs):
    a = gmm.fit_gmm(two_blobs, 3, seed=4)
    b = gmm.fit_gmm(two_blobs, 3, seed=4)
    np.testing.assert_array_equal(a.model.means, b.model.means)
    assert a.log_likelihood == b.log_likelihood


def test_one_component_log_likelihood_by_hand():
    # the corners of a 2 x 2 square: mean (1, 1), biased covariance I; each corner has squared
    # Mahalanobis distance 2, so the mean log-likelihood is -log(2 pi) - 1
    x = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 2.0], [2.0, 2.0]])
    fit = gmm.fit_gmm(x, 1, reg_covar=1e-12)
    np.testing.assert_allclose(fit.model.means, [[1.0, 1.0]])
    np.testing.assert_allclose(fit.model.covariances[0], np.eye(2), atol=1e-9)
    expected = -np.log(2 * np.pi) - 1.0
    assert fit.model.mean_log_likelihood(x) == pytest.approx(expected, abs=1e-9)
    assert fit.log_likelihood == pytest.approx(4 * expected, abs=1e-8)
    # BIC: p = 0 weights + 2 means + 3 covariance entries = 5
    assert fit.model.n_parameters == 5
    assert fit.bic == pytest.approx(-8 * expected + 5 * np.log(4), abs=1e-8)
    # with the default floor reg = 1e-3 * trace(cov) / d = 1e-3 the covariance is 1.001 I
    fit = gmm.fit_gmm(x, 1)
    assert fit.model.mean_log_likelihood(x) == pytest.approx(
        -np.log(2 * np.pi) - np.log(1.001) - 1.0 / 1.001, abs=1e-9
    )


def test_log_pdf_of_a_given_mixture_by_hand():
    m = gmm.GaussianMixture(
        weights=np.array([0.25, 0.75]),
        means=np.array([[0.0], [10.0]]),
        covariances=np.array([[[1.0]], [[4.0]]]),
    )
    # at 0: 0.25 N(0; 0, 1) + 0.75 N(0; 10, 4), the second is ~e^-12.5 smaller
    p0 = 0.25 / np.sqrt(2 * np.pi) + 0.75 / np.sqrt(8 * np.pi) * np.exp(-100 / 8)
    np.testing.assert_allclose(m.log_pdf(np.array([[0.0]])), [np.log(p0)], rtol=1e-12)
    # far away the log-sum-exp stays finite
    assert np.isfinite(m.log_pdf(np.array([[1e4]]))).all()


def test_empty_component_is_restarted():
    # 3 distinct points, asked for 3 components: every component keeps weight
    x = np.repeat(np.array([[0.0, 0.0], [5.0, 0.0], [0.0, 5.0]]), 20, axis=0)
    fit = gmm.fit_gmm(x, 3, seed=0)
    assert np.all(fit.model.weights > 0.2)


def test_bad_inputs_are_reported():
    with pytest.raises(gmm.GMMError, match=r"shape \(5,\), expected \(n, d\)"):
        gmm.fit_gmm(np.zeros(5), 1)
    with pytest.raises(gmm.GMMError, match=r"in \[1, n = 3\], got 4"):
        gmm.fit_gmm(np.zeros((3, 2)), 4)
    with pytest.raises(gmm.GMMError, match="non-finite value at sample 1, coordinate 0"):
        gmm.fit_gmm(np.array([[0.0], [np.nan]]), 1)
    with pytest.raises(gmm.GMMError, match=r"covariances has shape \(1, 2\), expected"):
        gmm.GaussianMixture(np.ones(1), np.zeros((1, 2)), np.zeros((1, 2)))
    with pytest.raises(gmm.GMMError, match="not positive definite"):
        gmm.GaussianMixture(np.ones(1), np.zeros((1, 1)), -np.ones((1, 1, 1)))
    assert issubclass(gmm.GMMError, LearnerError)


def test_gmr_of_one_gaussian_is_the_linear_regression():
    # E[v | u] = mu_v + S_vu / S_uu (u - mu_u) = 1 + 0.5 (u - 2)
    m = gmm.GaussianMixture(
        np.ones(1), np.array([[2.0, 1.0]]), np.array([[[1.0, 0.5], [0.5, 1.0]]])
    )
    u = np.array([[0.0], [2.0], [4.0]])
    np.testing.assert_allclose(gmm.gmr(m, u, 1), [[0.0], [1.0], [2.0]])
    with pytest.raises(gmm.GMMError, match=r"n_in must be in \[1, 1\]"):
        gmm.gmr(m, u, 2)


@pytest.fixture(scope="module")
def small_recognizer():
    from learner.demonstrators import sim2d

    train = {m: sim2d.generate(m, 8, seed=21) for m in ("to_bin", "to_x")}
    tests = [d for m in ("to_bin", "to_x") for d in sim2d.generate(m, 11, seed=21)[8:]]
    return gmm.GMMRecognizer(train), tests


def test_recognizer_scores_like_the_pft_recognizer(small_recognizer):
    from learner.recognition import Score

    rec, tests = small_recognizer
    assert rec.labels == ["to_bin", "to_x"]
    right = 0
    for d in tests:
        scores = rec.scores(d)
        assert all(isinstance(s, Score) for s in scores)
        assert sorted(s.label for s in scores) == ["to_bin", "to_x"]
        assert scores[0].log_likelihood >= scores[1].log_likelihood
        assert np.isfinite(scores[0].log_likelihood)
        right += rec.classify(d) == d.label
    assert right >= 5  # of 6: the two motions go to different places


def test_recognizer_models_reproduction_and_errors(small_recognizer):
    rec, tests = small_recognizer
    d = tests[0]
    env, start = d.initial_environment(), d.effector[0]
    (model,) = rec.models("to_bin", env, start)
    assert 1 <= model.gmm.n_components <= 8
    assert model.selection.bic[model.gmm.n_components] == min(model.selection.bic.values())
    path = rec.reproduce("to_bin", env, start)
    mean = model.build.aligned.mean(axis=0)
    assert path.shape == mean.shape
    # GMR follows the aligned demonstrations' mean to within a fraction of the scene
    assert np.sqrt(np.mean(np.sum((path - mean) ** 2, axis=1))) < 0.5
    with pytest.raises(UnknownLabel, match="'spin'; trained labels: to_bin, to_x"):
        rec.models("spin", env)
    with pytest.raises(gmm.GMMError, match="1 pattern group"):
        rec.reproduce("to_bin", env, start, group=3)


def test_recognizer_rejects_other_contact_structure(small_recognizer):
    from learner.demonstration import Demonstration

    rec, tests = small_recognizer
    d = tests[0]
    never = Demonstration(d.name, d.label, d.t, d.positions, np.zeros_like(d.contact))
    scores = rec.scores(never)
    assert all(s.log_likelihood == -np.inf for s in scores)
    assert "2 key times" in scores[0].reason
    with pytest.raises(gmm.GMMError, match="no label explains"):
        rec.classify(never)
