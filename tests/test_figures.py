import numpy as np
import pytest
from PIL import Image
from scipy.stats import chi2

from learner.demonstrators import sim2d
from learner.experiments import figures
from learner.experiments.figures import TubeCase


def _tube_case(title="case"):
    demo = sim2d.generate("to_bin", 1, seed=4)[0]
    n = 40
    mean = np.linspace(demo.effector[0], demo.effector[-1], n)
    cov = np.tile(np.diag([0.04, 0.01]), (n, 1, 1))
    return TubeCase(title, demo, mean, cov)


def _check_png(path, width, height):
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(path) as im:
        im.verify()
    with Image.open(path) as im:
        assert im.size == (width, height)
        pixels = np.asarray(im.convert("RGB"))
    # something was drawn: not a blank canvas
    assert len(np.unique(pixels.reshape(-1, 3), axis=0)) > 20


def test_table1_figure_is_a_png_of_the_expected_size(tmp_path):
    out = figures.plot_table1_cases(
        [_tube_case("a"), _tube_case("b"), _tube_case("c")], tmp_path / "sub" / "fig4.png"
    )
    assert out == tmp_path / "sub" / "fig4.png"
    _check_png(out, 3 * 400, 540)


def test_encircle_figure(tmp_path):
    mu = np.array([[3.0, 3.0], [6.0, 6.0]])
    cov = np.array([np.eye(2) * 0.5, np.eye(2) * 0.2])
    out = figures.plot_encircle_case(_tube_case(), mu, cov, tmp_path / "fig6.png")
    _check_png(out, 1000, 640)


def test_lasa_figure_grid(tmp_path):
    out = figures.plot_lasa_case([_tube_case() for _ in range(5)], tmp_path / "lasa.png")
    _check_png(out, 4 * 320, 2 * 320 + 120)


def test_covariance_ellipse_by_hand():
    k = chi2.ppf(0.95, df=2)  # 5.991...
    c, w, h, ang = figures.covariance_ellipse(np.array([1.0, 2.0]), np.diag([4.0, 1.0]))
    np.testing.assert_allclose(c, [1.0, 2.0])
    assert w == pytest.approx(2 * np.sqrt(4 * k))
    assert h == pytest.approx(2 * np.sqrt(k))
    assert ang % 180 == pytest.approx(0.0, abs=1e-9)
    _, w, h, ang = figures.covariance_ellipse(np.zeros(2), np.diag([1.0, 4.0]), level=0.5)
    assert w == pytest.approx(2 * np.sqrt(4 * chi2.ppf(0.5, 2)))
    assert ang % 180 == pytest.approx(90.0)


def test_bad_figure_inputs():
    demo = sim2d.generate("to_x", 1, seed=4)[0]
    with pytest.raises(figures.FigureError, match=r"tube mean has shape \(5, 3\)"):
        TubeCase("t", demo, np.zeros((5, 3)), np.zeros((5, 3, 3)))
    with pytest.raises(figures.FigureError, match=r"covariance has shape \(4, 2, 2\)"):
        TubeCase("t", demo, np.zeros((5, 2)), np.zeros((4, 2, 2)))
    with pytest.raises(figures.FigureError, match="no case"):
        figures.plot_table1_cases([], "x.png")
    with pytest.raises(figures.FigureError, match=r"level must be in \(0, 1\)"):
        figures.covariance_ellipse(np.zeros(2), np.eye(2), level=1.0)


@pytest.fixture
def drawn(monkeypatch):
    """The figures the plot functions save (kept after saving, for their texts)."""
    figs = []
    original = figures._save

    def keep(fig, path):
        figs.append(fig)
        return original(fig, path)

    monkeypatch.setattr(figures, "_save", keep)
    return figs


def _texts(fig):
    legends = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    caption = " ".join(" ".join(t.get_text().split()) for t in fig.texts)
    return legends, caption


def test_every_paper_figure_has_a_legend_units_and_a_caption(tmp_path, drawn):
    cases = [_tube_case("a"), _tube_case("b"), _tube_case("c")]
    figures.plot_table1_cases(cases, tmp_path / "fig4.png")
    mu = np.array([[3.0, 3.0], [6.0, 6.0]])
    figures.plot_encircle_case(_tube_case(), mu, np.array([np.eye(2)] * 2), tmp_path / "f6.png")
    figures.plot_lasa_case([_tube_case() for _ in range(5)], tmp_path / "lasa.png")
    table1, encircle, lasa = drawn
    legend, caption = _texts(table1)
    assert legend == ["test demonstration", "its start", "tube mean", "tube, 95 % ellipses",
                      "box (where it starts)", "bin", "mark x"]  # fmt: skip
    assert caption.startswith("Fig. 4 after Dong & Williams (ICRA 2011)")
    assert "95 % covariance ellipses at up to 30 evenly spaced steps (blue)" in caption
    for ax in table1.axes:
        assert (ax.get_xlabel(), ax.get_ylabel()) == ("x [region units]", "y [region units]")
    legend, caption = _texts(encircle)
    assert "GMM component mean" in legend and "GMM component, 95 %" in legend
    assert "tube mean" in legend and "mark x" in legend
    assert "Fig. 6 after Dong & Williams" in caption and "GMM baseline" in caption
    assert all(ax.get_xlabel() == "x [region units]" for ax in encircle.axes)
    legend, caption = _texts(lasa)
    assert legend == ["test demonstration", "its start", "tube mean", "tube, 95 % ellipses"]
    assert caption.startswith("LASA handwriting shapes [mm]")
    shown = [ax for ax in lasa.axes if ax.axison]
    assert len(shown) == 5 and all(ax.get_ylabel() == "y [mm]" for ax in shown)
