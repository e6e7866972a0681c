"""travrs.plots: the overlay's pixels, the colour map, the truncated
exponential densities (against eq. 5-6 as printed) and that every figure
renders."""

from __future__ import annotations

import numpy as np
import pytest

import travrs
from travrs import metrics, plots, synth


def test_overlay_tints_the_mask_and_nothing_else(rng):
    img = rng.integers(0, 256, (40, 60, 3), dtype=np.uint8)
    mask = np.zeros((40, 60), bool)
    mask[20:, 10:50] = True
    out = plots.overlay(img, mask, alpha=0.5)
    np.testing.assert_array_equal(out[~mask], img[~mask])
    inner = np.zeros_like(mask)
    inner[22:-2, 12:48] = True  # away from the outline
    expected = 0.5 * img[inner].astype(np.float64) + 0.5 * np.array(plots.TRAVERSABLE, np.float64)
    np.testing.assert_allclose(out[inner], expected, atol=0.51)  # rounded to the nearest integer
    assert out.dtype == np.uint8 and out.shape == img.shape
    boxed = plots.overlay(img, None, safe_window=(5, 5, 10, 8))
    assert (boxed[5, 5:15] != img[5, 5:15]).any() and (boxed[30:, 30:] == img[30:, 30:]).all()


def test_overlay_bad_input():
    with pytest.raises(ValueError, match="image"):
        plots.overlay(np.zeros((4, 4), np.uint8), None)
    with pytest.raises(ValueError, match="mask"):
        plots.overlay(np.zeros((4, 4, 3), np.uint8), np.zeros((3, 4), bool))


def test_plot_arguments_are_checked_and_small_frames_work(rng):
    img = rng.integers(0, 256, (10, 10, 3), dtype=np.uint8)
    full = np.ones((10, 10), bool)
    for alpha in (float("nan"), 5.0, -0.1):  # NaN painted white; 5 saturated
        with pytest.raises(ValueError, match="^alpha: expected a finite number >= 0 and <= 1"):
            plots.overlay(img, full, alpha=alpha)
    with pytest.raises(TypeError, match="^caption: expected a string"):
        plots.overlay(img, None, caption=5)
    with pytest.raises(ValueError, match="^image: expected an H×W×3 uint8 RGB array"):
        plots.overlay(np.zeros((0, 0, 3), np.uint8), None)
    # A huge window is clipped, not an OpenCV error; one outside draws nothing.
    big = plots.overlay(img, None, safe_window=(0, 0, 2**40, 2**40))
    assert (big[0] != img[0]).any()
    np.testing.assert_array_equal(plots.overlay(img, None, safe_window=(50, 50, 5, 5)), img)
    # The inset on frames narrower than its 16-px minimum (a broadcast error before).
    for shape in ((10, 10, 3), (40, 12, 3), (1, 40, 3)):
        frame = rng.integers(0, 256, shape, dtype=np.uint8)
        out = plots.inset(frame, img, None)
        assert out.shape == frame.shape and out.dtype == np.uint8
    with pytest.raises(ValueError, match="^past: expected"):
        plots.inset(img, np.zeros((0, 4, 3), np.uint8), None)
    with pytest.raises(ValueError, match="^images: expected at least one image"):
        plots.side_by_side([])
    with pytest.raises(ValueError, match="^gap: expected an integer in"):
        plots.side_by_side([img, img], gap=-1)
    with pytest.raises(ValueError, match="^cmap: expected a matplotlib colour map name"):
        plots.colourize(np.zeros((2, 2)), 0, 1, "nope")


def test_colourize_ends_and_nan():
    from matplotlib import colormaps

    v = np.array([[0.0, 1.0, 5.0, np.nan]])
    out = plots.colourize(v, 0.0, 1.0, "viridis")
    lut = np.asarray(colormaps["viridis"](np.linspace(0, 1, 256)))[:, :3] * 255
    np.testing.assert_allclose(out[0, 0], lut[0], atol=0.51)
    np.testing.assert_allclose(out[0, 1], lut[-1], atol=0.51)
    np.testing.assert_array_equal(out[0, 2], out[0, 1])  # clipped
    np.testing.assert_array_equal(out[0, 3], [0, 0, 0])
    with pytest.raises(ValueError, match="vmin"):
        plots.colourize(v, 1.0, 1.0)


@pytest.mark.parametrize("rate, g", [(3.0, 5.0), (0.2, 5.0), (40.0, 27.6), (1e-12, 2.0)])
def test_truncated_exponential_densities_are_the_papers(rate, g):
    x = np.linspace(0, g, 20001)
    f1 = plots.truncated_exponential_pdf(x, rate, g, 1)
    # eq. 5: α e^{-αx} / (1 - e^{-αg})
    ref1 = rate * np.exp(-rate * x) / (1 - np.exp(-rate * g)) if rate > 1e-9 else np.full_like(x, 1 / g)
    np.testing.assert_allclose(f1, ref1, rtol=1e-9)
    # eq. 6 with α₂ > 0: α₂ e^{α₂x} / (e^{α₂g} - 1); written for α₂ = rate / 10 to stay finite
    a2 = rate / 10
    f2 = plots.truncated_exponential_pdf(x, a2, g, 2)
    ref2 = a2 * np.exp(a2 * x) / (np.exp(a2 * g) - 1) if a2 > 1e-9 else np.full_like(x, 1 / g)
    np.testing.assert_allclose(f2, ref2, rtol=1e-9)
    for f in (f1, f2):
        assert float(np.sum((f[1:] + f[:-1]) / 2 * np.diff(x))) == pytest.approx(1.0, rel=2e-3)  # trapezoids
    assert plots.truncated_exponential_pdf(np.array([-1.0, g + 1]), rate, g, 1).tolist() == [0.0, 0.0]


def test_negative_obstacle_rate_is_a_decreasing_density():
    x = np.linspace(0, 4, 5)
    f = plots.truncated_exponential_pdf(x, -0.5, 4.0, 2)  # "free" α₂ < 0: u = 2
    ref = 0.5 * np.exp(-0.5 * x) / (1 - np.exp(-2.0))
    np.testing.assert_allclose(f, ref, rtol=1e-12)


def test_every_figure_renders(tmp_path):
    seq = synth.default_sequence(3, width=96, height=72)
    f = seq[2]
    g = travrs.GenerativeSegmenter().segment(f.image)
    t = travrs.PrototypeSegmenter(travrs.HandcraftedBackbone(16), seq.reference_image()).segment(f.image)
    roc = metrics.roc_curve(g.log_ratio, f.mask)
    figs = {
        "cues": plots.cue_histograms_figure(g),
        "posterior": plots.posterior_figure(f.image, g),
        "similarity": plots.similarity_figure(f.image, t),
        "roc": plots.roc_figure({"generative": roc}, {"generative": (0.1, 0.9)}),
        "series": plots.series_figure({"a": [0.5, 0.6]}, "IoU", "t", spans=[(0, 1, "x")]),
        "adaptation": plots.adaptation_figure(f.image, seq[0].image, f.mask),
    }
    for name, fig in figs.items():
        p = plots.save_figure(fig, tmp_path / f"{name}.png")
        img = travrs.io.read_image(p)
        assert img.shape[0] > 100 and img.shape[1] > 100
        assert img.std() > 5  # not blank
        assert plots.figure_as_image(fig).shape[2] == 3
