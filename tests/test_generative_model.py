"""The generative model's equations (row prior, truncated exponentials,
posterior, EM) against NumPy/SciPy references written here."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

import travrs

# ----------------------------------------------------------------------------
# References
# ----------------------------------------------------------------------------


def ref_row_prior(c, lam, height):
    """Eq. 4 with Y1, Y2 summed over the rows."""
    rows = np.arange(height)
    y1 = np.exp(-lam * rows).sum()
    y2 = (1 - np.exp(-lam * rows)).sum()
    return 1.0 / (1.0 + (y1 / y2) * (np.exp(lam * np.asarray(c, float)) - 1.0))


def ref_log_lik(x, a1, a2, g):
    """ln of eq. 5 and eq. 6 (a rate of 0 is the uniform density; a negative
    eq. 6 rate a density decreasing towards g)."""

    def f(x, a):  # α e^{αx} / (e^{αg} − 1), the limit 1/g at α = 0
        if a == 0:
            return np.full_like(x, -np.log(g))
        return np.log(np.abs(a)) + a * x - np.log(np.abs(np.expm1(a * g)))

    return f(x, -a1), f(x, a2)  # eq. 5 is eq. 6 with α → −α₁


def ref_log_ratio(x, rates, g, rows, height, lam):
    p1 = ref_row_prior(rows, lam, height)
    lr = np.log(p1) - np.log1p(-p1)
    for j in range(x.shape[1]):
        l1, l2 = ref_log_lik(x[:, j], rates[j][0], rates[j][1], g[j])
        lr = lr + l1 - l2
    return lr


def truncated_mean_fraction(u):
    """Mean of x/g for density ∝ e^{−u x/g} on [0, g]."""
    return 0.5 if u == 0 else 1.0 / u - 1.0 / np.expm1(u)


def ref_mle_rate(mean, g, allow_negative=False):
    """Solve x̄ = 1/α − g/(e^{αg} − 1) with brentq (α for e^{−αx})."""
    rho = mean / g
    if rho >= 0.5 and not allow_negative:
        return 0.0
    u = brentq(lambda u: truncated_mean_fraction(u) - rho, -700.0, 700.0, xtol=1e-14, rtol=1e-14)
    return u / g


def sample_truncated(rng, rate, g, n, increasing=False):
    """Inverse-CDF draws of α e^{−αx}/(1 − e^{−αg}) on [0, g] (mirrored to
    the increasing density of eq. 6 when ``increasing``)."""
    p = rng.random(n)
    x = -np.log1p(-p * (1 - np.exp(-rate * g))) / rate
    return g - x if increasing else x


# ----------------------------------------------------------------------------
# Row prior and posterior
# ----------------------------------------------------------------------------


def test_row_prior_is_equation_4():
    c = np.array([0.0, 0.5, 3.0, 17.2, 60.0, 119.0])
    for lam in (1e-3, 0.02, 0.05, 0.4):
        np.testing.assert_allclose(travrs.row_prior(c, lam, 120), ref_row_prior(c, lam, 120), rtol=1e-9, atol=1e-300)
    p = travrs.row_prior(c, 0.05, 120)
    assert p[0] == 1.0 and np.all(np.diff(p) < 0) and np.all((p > 0) & (p <= 1))


def test_log_ratio_is_naive_bayes_with_row_prior(rng):
    n, j = 50, 3
    g = np.array([5.0, 2.0, 9.0])
    x = rng.random((n, j)) * g
    rates = np.array([[3.0, 2.0], [0.7, -0.4], [0.2, 0.0]])
    rows = rng.random(n) * 100
    got = travrs.generative_log_ratio(x, rates, g, rows, 120, 0.04)
    np.testing.assert_allclose(got, ref_log_ratio(x, rates, g, rows, 120, 0.04), rtol=1e-9, atol=1e-9)
    # a left-out cue contributes nothing
    part = travrs.generative_log_ratio(x, rates, g, rows, 120, 0.04, use_cues=[True, False, True])
    np.testing.assert_allclose(part, ref_log_ratio(x[:, [0, 2]], rates[[0, 2]], g[[0, 2]], rows, 120, 0.04), rtol=1e-9, atol=1e-9)
    # fixed prior
    p = rng.random(n) * 0.8 + 0.1
    got = travrs.generative_log_ratio(x, rates, g, prior=p)
    ref = np.log(p) - np.log1p(-p)
    for c in range(j):
        l1, l2 = ref_log_lik(x[:, c], rates[c, 0], rates[c, 1], g[c])
        ref += l1 - l2
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-9)


def test_log_ratio_is_finite_at_the_extremes():
    x = np.array([[0.0], [5.0], [2.5]])
    rates = np.array([[2e5, 2e5]])  # decays of 1e6 at g = 5
    got = travrs.generative_log_ratio(x, rates, [5.0], [0.0, 119.0, 50.0], 120, 1e3)
    assert np.all(np.isfinite(got))
    assert got[0] > 0 > got[1]
    # Decays that overflow float64 (α·g = 1e600) were NaN; they are read as
    # the EM's bound of 1000, as the docstring says.
    x = np.array([[0.0], [0.5e300], [1e300]])
    for rates in ([[1e300, 1e300]], [[1e308, -1e308]]):
        got = travrs.generative_log_ratio(x, rates, [1e300], prior=[0.5, 0.5, 0.5])
        # ln of b e^{b t} / (e^b − 1) on t = x/g in [0, 1], overflow-free; the
        # classes' densities are e^{−u t} with decays u = α₁g and −α₂g, clipped.
        def log_density(t, b):
            return np.log(abs(b)) + (b * (t - 1) - np.log(-np.expm1(-b)) if b > 0 else b * t - np.log(-np.expm1(b)))

        u1, u2 = np.clip([rates[0][0] * 1e300, -rates[0][1] * 1e300], -1000, 1000)
        t = x[:, 0] / 1e300
        want = log_density(t, -u1) - log_density(t, -u2)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


def test_paint(rng):
    labels = rng.integers(-1, 7, (9, 13))
    values = rng.random(7)
    got = travrs.paint_superpixels(labels, values, fill=-3.0)
    np.testing.assert_array_equal(got, np.where(labels >= 0, values[np.maximum(labels, 0)], -3.0))
    with pytest.raises(ValueError, match="label"):
        travrs.paint_superpixels(labels, values[:3])


# ----------------------------------------------------------------------------
# EM
# ----------------------------------------------------------------------------


def mixture(rng, a1, a2, g, n):
    x1 = sample_truncated(rng, a1, g, n // 2)
    x2 = sample_truncated(rng, a2, g, n - n // 2, increasing=True)
    return np.concatenate([x1, x2]), np.r_[np.ones(n // 2, bool), np.zeros(n - n // 2, bool)]


@pytest.mark.parametrize("truncation", ["mle", "paper"])
def test_em_recovers_a_known_mixture(truncation, rng):
    """Rates 3 and 2 on [0, 5], 10,000 samples. Truncation is negligible here
    (αg = 15 and 10), so the printed eq. 8 step and the exact MLE agree."""
    x, _ = mixture(rng, 3.0, 2.0, 5.0, 10_000)
    n = x.size
    for init in [dict(rates=[[1.0, 1.0]], g_max=[5.0]), dict(init="random", seed=3), dict(init="random", seed=11)]:
        r = travrs.fit_generative_model(
            x[:, None], np.ones(n), prior=np.full(n, 0.5), max_iter=500, tol=1e-10, truncation=truncation, **init
        )
        assert r["converged"]
        a1, a2 = r["rates"][0]
        assert a1 == pytest.approx(3.0, rel=0.04), init
        assert a2 == pytest.approx(2.0, rel=0.04), init
        assert r["g_max"][0] == pytest.approx(x.max())
        assert np.all(np.isfinite(r["log_ratio"]))


def test_truncation_matters_where_eq8_cannot_recover(rng):
    """Rate 0.5 on [0, 5] (αg = 2.5): the truncated mean is well below 1/α.
    With the classes known (a near-certain prior), the exact MLE recovers the
    rates; the printed eq. 8 step moves them up, beyond even 1/x̄."""
    n = 20_000
    x, trav = mixture(rng, 0.5, 0.5, 5.0, n)
    prior = np.where(trav, 1 - 1e-12, 1e-12)
    mle = travrs.fit_generative_model(x[:, None], np.ones(n), prior=prior, max_iter=50, tol=1e-12)
    paper = travrs.fit_generative_model(x[:, None], np.ones(n), prior=prior, max_iter=50, tol=1e-12, truncation="paper")
    g = x.max()
    assert mle["rates"][0][0] == pytest.approx(0.5, rel=0.05)
    assert mle["rates"][0][1] == pytest.approx(0.5, rel=0.05)
    inv_mean1 = 1.0 / x[trav].mean()
    inv_mean2 = 1.0 / (g - x[~trav]).mean()
    assert paper["rates"][0][0] > inv_mean1 > 1.2 * 0.5
    assert paper["rates"][0][1] > inv_mean2 > 1.2 * 0.5


def test_one_em_step_matches_reference(rng):
    """max_iter=1 from a given model: the E-step (eq. 1-4) and the M-step
    (eq. 7, g = max x, exact truncated MLE, λ = 1/C̄) redone in NumPy."""
    n, j, height = 60, 2, 120
    x = np.c_[rng.random(n) * 4.0, rng.random(n) ** 2 * 7.0]
    w = rng.integers(100, 600, n).astype(float)
    rows = rng.random(n) * 110
    rates0 = np.array([[1.5, 0.5], [0.8, -0.2]])
    g0 = np.array([4.5, 8.0])
    lam0 = 0.03
    r = travrs.fit_generative_model(x, w, rows, height, rates=rates0, g_max=g0, lam=lam0, max_iter=1, tol=0.0)
    lr = ref_log_ratio(x, rates0, g0, rows, height, lam0)
    r1 = 1.0 / (1.0 + np.exp(-lr))
    g = x.max(0)
    for c in range(j):
        m1 = np.sum(r1 * w * x[:, c]) / np.sum(r1 * w)
        m2 = np.sum((1 - r1) * w * x[:, c]) / np.sum((1 - r1) * w)
        assert r["rates"][c][0] == pytest.approx(ref_mle_rate(m1, g[c]), rel=1e-7, abs=1e-12)
        # class 2 (free sign): α₂ of eq. 6 is minus the decay of its mean
        assert r["rates"][c][1] == pytest.approx(-ref_mle_rate(m2, g[c], allow_negative=True), rel=1e-7, abs=1e-12)
    assert r["lambda"] == pytest.approx(np.sum(r1 * w) / np.sum(r1 * w * rows), rel=1e-10)
    np.testing.assert_allclose(r["g_max"], g)
    assert r["iterations"] == 1


def test_one_em_step_with_the_printed_eq8_matches_reference(rng):
    """truncation="paper", max_iter=1: each rate is eq. 8 as printed, one step
    from α₀ = 1/x̄ (eq. 7): x̄′ = 1/α₀ − g/(e^{α₀g} − 1), α = 1/x̄′; the
    non-traversable class on the mirrored cue g − x (its α₂ > 0, eq. 6).
    The E-step is the NumPy reference's, as in the test above."""
    n, height = 80, 120
    x = np.c_[rng.random(n) * 4.0, rng.random(n) ** 2 * 7.0]
    w = rng.integers(100, 600, n).astype(float)
    rows = rng.random(n) * 110
    rates0 = np.array([[1.5, 0.5], [0.8, 0.3]])
    g0 = np.array([4.5, 8.0])
    r = travrs.fit_generative_model(
        x, w, rows, height, rates=rates0, g_max=g0, lam=0.03, max_iter=1, tol=0.0, truncation="paper"
    )
    r1 = 1.0 / (1.0 + np.exp(-ref_log_ratio(x, rates0, g0, rows, height, 0.03)))
    g = x.max(0)

    def eq8(mean, g):
        a0 = 1.0 / mean
        return 1.0 / (1.0 / a0 - g / (np.exp(a0 * g) - 1.0))

    for c in range(2):
        m1 = np.sum(r1 * w * x[:, c]) / np.sum(r1 * w)
        m2 = np.sum((1 - r1) * w * (g[c] - x[:, c])) / np.sum((1 - r1) * w)
        # the step matters here: at least 2 % away from 1/x̄
        assert eq8(m1, g[c]) > 1.02 / m1 and eq8(m2, g[c]) > 1.02 / m2
        assert r["rates"][c][0] == pytest.approx(eq8(m1, g[c]), rel=1e-9)
        assert r["rates"][c][1] == pytest.approx(eq8(m2, g[c]), rel=1e-9)
    # by hand: x̄ = 2 on [0, 5] (α₀ = 0.5): x̄′ = 2 − 5/(e^2.5 − 1) = 1.5528726, α = 0.6439678
    one = travrs.fit_generative_model(
        np.array([[0.0], [2.0], [4.0], [5.0]]), np.ones(4), prior=[1 - 1e-12, 1 - 1e-12, 1 - 1e-12, 1e-12],
        rates=[[0.0, 0.0]], g_max=[5.0], max_iter=1, truncation="paper",
    )
    assert one["rates"][0][0] == pytest.approx(1 / (2 - 5 / (np.exp(2.5) - 1)), rel=1e-6)
    assert one["rates"][0][0] == pytest.approx(0.6439678, rel=1e-6)


def test_convergence_is_relative_to_the_larger_of_rate_and_one_over_g():
    """The stopping rule: no rate moves by more than tol relative to
    max(|α|, 1/g). From uniform rates (α = 0) on g = 10 the first M-step's
    change is therefore g·max|α_new|, not max|α_new|: converged iff tol is at
    least that, with the new rates from the NumPy MLE reference."""
    x = np.array([0.0, 0.5, 1.0, 2.0, 3.0, 6.0, 7.5, 9.0, 9.5, 10.0])[:, None]
    prior = np.where(np.arange(10) < 5, 0.9, 0.1)
    m1 = np.sum(prior * x[:, 0]) / prior.sum()
    m2 = np.sum((1 - prior) * x[:, 0]) / (1 - prior).sum()
    g = 10.0
    change = g * max(abs(ref_mle_rate(m1, g)), abs(ref_mle_rate(m2, g, allow_negative=True)))
    assert change > 1.5  # so that the two rules disagree below
    for tol, converged in [(0.99 * change, False), (1.01 * change, True), (0.99 * change / g, False)]:
        r = travrs.fit_generative_model(x, np.ones(10), prior=prior, rates=[[0.0, 0.0]], g_max=[g], max_iter=1, tol=tol)
        assert r["iterations"] == 1
        assert r["converged"] == converged, tol


def test_a_cue_above_g_max_is_read_as_g_max():
    """g_max is the maximum over superpixels of positive weight; a superpixel
    of weight 0 (a label without pixels) may lie above it and is read as g
    (posterior docs): its log ratio is that of a cue at g, here the NumPy
    eq. 1-2 reference with x clipped to g, and not an extrapolation."""
    x = np.array([0.0, 0.5, 1.0, 3.0, 4.0, 5.0, 9.0])[:, None]
    w = np.array([1.0, 1, 1, 1, 1, 1, 0])
    prior = np.full(7, 0.5)
    r = travrs.fit_generative_model(x, w, prior=prior, rates=[[1.0, 0.5]], g_max=[5.0], max_iter=1)
    assert r["g_max"][0] == 5.0
    (a1, a2), g = r["rates"][0], r["g_max"][0]
    l1, l2 = ref_log_lik(np.minimum(x[:, 0], g), a1, a2, g)
    np.testing.assert_allclose(r["log_ratio"], l1 - l2, rtol=1e-9, atol=1e-9)
    assert r["log_ratio"][6] == pytest.approx(r["log_ratio"][5], rel=1e-12)


def test_obstacle_rate_constraint():
    """A non-traversable class whose mean lies below g/2: "increasing" gives
    the constrained maximum (uniform, α₂ = 0), "free" a negative α₂."""
    x = np.array([0.0, 0.1, 0.2, 1.0, 1.5, 2.0, 10.0])[:, None]
    prior = np.array([1 - 1e-12] * 3 + [1e-12] * 4)
    w = np.ones(7)
    free = travrs.fit_generative_model(x, w, prior=prior, rates=[[1.0, 1.0]], g_max=[10.0], max_iter=1)
    inc = travrs.fit_generative_model(x, w, prior=prior, rates=[[1.0, 1.0]], g_max=[10.0], max_iter=1, obstacle_rate="increasing")
    m2 = x[3:, 0].mean()
    assert free["rates"][0][1] == pytest.approx(-ref_mle_rate(m2, 10.0, allow_negative=True), rel=1e-7)
    assert free["rates"][0][1] < 0 and inc["rates"][0][1] == 0.0


def test_safe_window_start(rng):
    """init="fixed" with window_overlap: the start is one M-step with the
    window share as responsibilities; with max_iter=0 that is the result."""
    n = 40
    x = np.c_[rng.random(n) * 3, rng.random(n) * 5]
    w = rng.integers(50, 200, n).astype(float)
    rows = rng.random(n) * 100
    overlap = np.zeros(n)
    overlap[:5] = w[:5] * 0.5
    r = travrs.fit_generative_model(x, w, rows, 120, window_overlap=overlap, max_iter=0)
    share = overlap / w
    for c in range(2):
        m1 = np.sum(share * w * x[:, c]) / np.sum(share * w)
        assert r["rates"][c][0] == pytest.approx(ref_mle_rate(m1, x[:, c].max()), rel=1e-7)
    assert r["lambda"] == pytest.approx(np.sum(share * w) / np.sum(share * w * rows))
    # Counts outside [0, size] were clamped (NaN as 0) without a word.
    for k, bad in [(0, np.nan), (1, -1.0), (2, w[2] + 1), (3, np.inf)]:
        o = overlap.copy()
        o[k] = bad
        with pytest.raises(ValueError, match=rf"window_overlap: expected pixel counts in \[0, sizes\], got .* superpixel {k} "):
            travrs.fit_generative_model(x, w, rows, 120, window_overlap=o)
    flat = travrs.fit_generative_model(x, w, rows, 120, max_iter=0)
    assert np.all(flat["rates"] == 0.0)
    assert flat["lambda"] == pytest.approx(w.sum() / (w * rows).sum())


def test_random_start_bounds_the_data(rng):
    x = rng.random((30, 2)) * [3.0, 12.0]
    r = travrs.fit_generative_model(x, np.ones(30), rng.random(30) * 50, 60, init="random", seed=5, max_iter=0)
    assert np.all(r["g_max"] >= x.max(0) - 1e-12)
    s = travrs.fit_generative_model(x, np.ones(30), rng.random(30) * 50, 60, init="random", seed=5, max_iter=0)
    np.testing.assert_array_equal(r["rates"], s["rates"])


# ----------------------------------------------------------------------------
# Degenerate data and bad input
# ----------------------------------------------------------------------------


def test_constant_cues_are_left_out():
    x = np.c_[np.full(6, 2.0), [0.0, 0.1, 0.3, 3.0, 4.0, 5.0]]
    rows = np.array([1.0, 2, 3, 50, 60, 70])
    r = travrs.fit_generative_model(x, np.ones(6), rows, 80)
    assert r["active"] == [False, True]
    assert any("cue 0" in s for s in r["reasons"])
    assert np.all(np.isfinite(r["log_ratio"]))
    same = travrs.fit_generative_model(np.ones((4, 2)), np.ones(4), np.arange(4.0), 10)
    assert same["active"] == [False, False] and same["iterations"] == 0
    assert any("no cue varies" in s for s in same["reasons"])


def test_rates_at_their_bounds_are_reported():
    """All traversable weight at x = 0: the MLE rate is infinite; it stops at
    its bound, the reason is given, and every output stays finite."""
    x = np.array([0.0, 0.0, 0.0, 4.0, 5.0, 3.0])[:, None]
    rows = np.array([2.0, 5, 8, 60, 70, 80])
    r = travrs.fit_generative_model(x, np.full(6, 100.0), rows, 100)
    assert any("bound" in s for s in r["reasons"])
    assert np.all(np.isfinite(r["rates"])) and np.all(np.isfinite(r["log_ratio"]))
    assert np.all(r["log_ratio"][:3] > 0) and np.all(r["log_ratio"][3:] < 0)
    assert not np.any(np.isnan(r["probability"]))


def test_no_superpixel_to_fit():
    r = travrs.fit_generative_model(np.zeros((0, 6)), np.zeros(0), np.zeros(0), 120)
    assert r["iterations"] == 0 and r["log_ratio"].shape == (0,)
    assert any("no superpixel" in s for s in r["reasons"])
    r = travrs.fit_generative_model(np.ones((3, 1)), np.zeros(3), np.zeros(3), 120)
    assert any("no superpixel" in s for s in r["reasons"])


def test_model_bad_input():
    x = np.ones((4, 2))
    w = np.ones(4)
    rows = np.arange(4.0)
    with pytest.raises(ValueError, match="cues"):
        travrs.fit_generative_model(np.array([[np.nan, 1.0]] * 4), w, rows, 10)
    with pytest.raises(ValueError, match="cues"):
        travrs.fit_generative_model(-x, w, rows, 10)
    with pytest.raises(ValueError, match="sizes"):
        travrs.fit_generative_model(x, w[:3], rows, 10)
    with pytest.raises(ValueError, match="rows"):
        travrs.fit_generative_model(x, w, rows, None)
    with pytest.raises(ValueError, match="rows"):
        travrs.fit_generative_model(x, w, rows, 10, prior=w * 0.5)
    with pytest.raises(ValueError, match="prior"):
        travrs.fit_generative_model(x, w, prior=w * 2)
    with pytest.raises(ValueError, match="use_cues"):
        travrs.fit_generative_model(x, w, rows, 10, use_cues=[True])
    with pytest.raises(ValueError, match="truncation"):
        travrs.fit_generative_model(x, w, rows, 10, truncation="exact")
    with pytest.raises(ValueError, match="obstacle_rate"):
        travrs.fit_generative_model(x, w, rows, 10, obstacle_rate="up")
    with pytest.raises(ValueError, match="init"):
        travrs.fit_generative_model(x, w, rows, 10, init="zero")
    with pytest.raises(ValueError, match="tol"):
        travrs.fit_generative_model(x, w, rows, 10, tol=-1.0)
    with pytest.raises(ValueError, match="rates"):
        travrs.fit_generative_model(x, w, rows, 10, rates=[[np.inf, 1.0]] * 2, g_max=[1.0, 1.0], lam=0.1)
    with pytest.raises(ValueError, match="rates, g_max"):
        travrs.fit_generative_model(x, w, rows, 10, rates=[[1.0, 1.0]] * 2)
    with pytest.raises(ValueError, match="g_max"):
        travrs.generative_log_ratio(x * 3, [[1.0, 1.0]] * 2, [2.0, 2.0], rows, 10, 0.1)
    with pytest.raises(ValueError, match="lam"):
        travrs.generative_log_ratio(x, [[1.0, 1.0]] * 2, [2.0, 2.0], rows, 10)
    with pytest.raises(ValueError, match="lam"):
        travrs.row_prior(rows, 0.0, 10)
    with pytest.raises(ValueError, match="rows"):
        travrs.row_prior([-1.0], 0.1, 10)
    with pytest.raises(TypeError, match="cues"):
        travrs.fit_generative_model("x", w, rows, 10)
