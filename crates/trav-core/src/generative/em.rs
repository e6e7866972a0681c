//! Fitting the generative model by expectation–maximisation (§2.6).
//!
//! * **E-step.** The responsibility of "traversable" for superpixel `k` is
//!   its posterior under the current model (eq. 1–2, naive Bayes over the
//!   active cues times the prior): `r₁ₖ = 1 / (1 + e^{−Lₖ})`, `r₂ₖ = 1 − r₁ₖ`.
//! * **M-step.** For each active cue `j`: `g_j = max_k x_jk` over the
//!   superpixels of positive weight — the maximum-likelihood truncation
//!   point (both likelihoods decrease with `g` once it bounds the data) —
//!   then each class's rate from its responsibility- and size-weighted mean
//!   `x̄ = Σ rₖ|Sₖ| xₖ / Σ rₖ|Sₖ|` (eq. 7), by [`Truncation`]. The row
//!   prior's λ becomes `Σ r₁ₖ|Sₖ| / Σ r₁ₖ|Sₖ| Cₖ` (§2.4).
//! * **Convergence.** Stop when no rate moves by more than `tol` relative
//!   to `max(|α|, 1/g)` (the floor keeps a nearly uniform class, whose rate
//!   is near 0, from blocking the test), or after `max_iter` M-steps. The
//!   result's posterior is computed with the final parameters.
//!
//! # Degenerate data
//!
//! A cue whose values are all equal over the superpixels of positive weight
//! (every superpixel equally (dis)similar to the safe window, e.g. a single
//! superpixel or a uniform image) carries no information and would drive
//! one class to a point mass: it is left out of the likelihood (its factor
//! is 1 for both classes) and reported ([`Note::ConstantCue`]). With no
//! informative cue at all EM does nothing ([`Note::NoInformativeCue`]); with
//! no superpixel of positive weight, neither ([`Note::NoSamples`]). A rate
//! that runs to 0 is the uniform density (a valid member of the family); a
//! rate that runs to infinity (a class with all its weight at one end of
//! `[0, g]`) stops at `MAX_DECAY / g` ([`Note::RateAtBound`]); a class with
//! no weight keeps its rates ([`Note::EmptyClass`]); λ stays within the
//! row prior's bounds ([`Note::LambdaAtBound`]).
//!
//! # Initialisation
//!
//! [`initial_model`]: `Init::Fixed` starts from the one piece of supervision
//! the method has, the safe window: a first M-step takes each superpixel's
//! share of pixels inside the window as its traversable responsibility (the
//! window's pixels traversable, every other pixel not) and gives the starting
//! rates, `g_max` and λ. Without the window's overlap (or when no superpixel
//! touches it) `Init::Fixed` starts from uniform likelihoods, so that the
//! first E-step sees the row prior alone, with `λ₀ = 1/C̄` over all
//! superpixels (the M-step of λ with every responsibility ½); `Init::Uniform`
//! always starts so. `Init::Random` draws, as the paper's §3.1.2 experiment
//! does, every rate uniformly in [0.01, 10.01], on the scale of each cue's
//! largest value (the paper's normalised cues, Fig. 4a): `α = ã / max_k x_jk`.
//! Drawn rates have the printed signs (`α > 0`). The paper draws `g_max` too;
//! here `g_max` is always the data's maximum, from the first E-step on: that
//! is its maximum-likelihood value whatever the rates and responsibilities,
//! so the first M-step would set it anyway, and a drawn `g_max` above the
//! data (the usual case with draws up to 10 times the largest cue) only
//! squeezes the cues towards 0 for the first E-step, which then calls nearly
//! everything traversable (measured in `docs/generative.md`). A `g_max`
//! given explicitly to [`fit`] is used for the first E-step if it bounds the
//! data (and raised to the data's maximum otherwise); from the first M-step
//! on `g` is the data's maximum.

use super::posterior::{log_ratios, probability, CueData, Prior};
use super::prior::{lambda_estimate, MAX_LAMBDA, MIN_LAMBDA};
use super::truncexp::{mle_decay, paper_decay, Decay};
use super::Model;
use crate::error::{require_iterations, require_non_negative, Result, TravError};
use crate::fallible::{try_collect, try_resize};

/// What EM's buffers are called in an out-of-memory error.
const WHAT: &str = "EM: the superpixels' responsibilities";

/// How a class's rate is obtained from its weighted mean.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Truncation {
    /// Exact maximum likelihood under truncation: solve
    /// `x̄ = 1/α − g/(e^{αg} − 1)` (the default).
    Mle,
    /// The printed eq. 8 step from `α = 1/x̄` (to reproduce the paper).
    Paper,
}

/// Which shapes the non-traversable likelihood may take under
/// [`Truncation::Mle`] (the traversable one is always non-increasing).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObstacleRate {
    /// Any member of the truncated-exponential family: `α₂` of either sign,
    /// the unconstrained maximum-likelihood fit (the default; see the
    /// module documentation of [`super::pipeline`] for why).
    Free,
    /// `α₂ ≥ 0` as printed in eq. 6: increasing towards `g`, or uniform when
    /// the class's mean lies below `g/2`.
    Increasing,
}

/// Options of [`fit`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmOptions {
    /// Largest number of M-steps (the paper: 10).
    pub max_iter: usize,
    /// Convergence threshold on the relative change of the rates.
    pub tol: f64,
    /// Rate estimate.
    pub truncation: Truncation,
    /// Shape constraint of the non-traversable likelihood, for
    /// [`Truncation::Mle`]; [`Truncation::Paper`]'s eq. 8 step always gives
    /// a positive rate.
    pub obstacle_rate: ObstacleRate,
}

impl Default for EmOptions {
    fn default() -> Self {
        Self { max_iter: 10, tol: 1e-3, truncation: Truncation::Mle, obstacle_rate: ObstacleRate::Free }
    }
}

impl EmOptions {
    /// Checks `tol` (finite, ≥ 0) and `max_iter` (≤ [`MAX_ITERATIONS`](crate::error::MAX_ITERATIONS)).
    ///
    /// # Errors
    /// [`TravError::InvalidParameter`] naming the option.
    pub fn validate(&self) -> Result<()> {
        require_non_negative("tol", self.tol)?;
        require_iterations("max_iter", self.max_iter, 0)
    }
}

/// Something [`fit`] had to decide on its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Note {
    /// No superpixel has positive weight: nothing was fitted.
    NoSamples,
    /// This cue has the same value on every superpixel: left out.
    ConstantCue(usize),
    /// No cue varies over the superpixels: nothing was fitted.
    NoInformativeCue,
    /// This rate (cue, class 0 = traversable / 1 = not) stopped at
    /// `±MAX_DECAY / g`: the class's mean is at an end of `[0, g]`.
    RateAtBound { cue: usize, class: usize },
    /// A class (0 or 1) had no weight in an M-step; its rates were kept.
    EmptyClass(usize),
    /// λ stopped at a bound of the row prior.
    LambdaAtBound,
}

impl Note {
    /// A sentence for users.
    pub fn describe(&self, cue_names: &[&str]) -> String {
        let name = |j: usize| cue_names.get(j).map_or_else(|| format!("cue {j}"), |s| s.to_string());
        match *self {
            Note::NoSamples => "no superpixel to fit".to_string(),
            Note::ConstantCue(j) => format!("{} has the same value on every superpixel: left out", name(j)),
            Note::NoInformativeCue => "no cue varies over the superpixels: the model cannot separate them".to_string(),
            Note::RateAtBound { cue, class } => format!(
                "{} rate of the {} class stopped at its bound (the class sits at one end of [0, g_max])",
                name(cue),
                if class == 0 { "traversable" } else { "non-traversable" }
            ),
            Note::EmptyClass(c) => format!("the {} class had no weight; its rates were kept", if c == 0 { "traversable" } else { "non-traversable" }),
            Note::LambdaAtBound => format!("the row prior's rate stopped at a bound [{MIN_LAMBDA}, {MAX_LAMBDA}]"),
        }
    }
}

/// What [`fit`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct FitReport {
    /// M-steps performed.
    pub iterations: usize,
    /// True when the convergence test passed within `max_iter` steps.
    pub converged: bool,
    /// Per cue: used in the likelihood.
    pub active: Vec<bool>,
    /// Decisions taken on degenerate data (no duplicates).
    pub notes: Vec<Note>,
}

impl FitReport {
    fn note(&mut self, n: Note) {
        if !self.notes.contains(&n) {
            self.notes.push(n);
        }
    }
}

/// How EM starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Init {
    /// The safe-window start (uniform likelihoods without a window).
    Fixed,
    /// Uniform likelihoods: the first E-step is the row prior's.
    Uniform,
    /// The paper's random draws in [0.01, 10.01] from this seed.
    Random { seed: u64 },
}

/// SplitMix64 (Steele, Lea & Flood 2014): a small, seedable generator for
/// the random initialisation, identical on every platform.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator from `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// The range of the paper's random initialisation.
pub const RANDOM_RANGE: (f64, f64) = (0.01, 10.01);

/// Largest cue value over superpixels of positive weight, per cue.
pub fn cue_maxima(data: &CueData<'_>) -> Vec<f64> {
    let mut g = vec![0.0f64; data.n_cues];
    for (k, &w) in data.weights.iter().enumerate() {
        if w > 0.0 {
            for (j, gj) in g.iter_mut().enumerate() {
                *gj = gj.max(data.at(k, j));
            }
        }
    }
    g
}

/// `λ₀ = Σ w / Σ w C` over all superpixels (clamped), or [`MIN_LAMBDA`]
/// without weight.
pub fn lambda_all(weights: &[f64], rows: &[f64]) -> f64 {
    lambda_estimate(weights, rows).unwrap_or(MIN_LAMBDA)
}

/// The starting model of [`fit`] for `data` (see the module documentation).
///
/// `window_share[k]` is the fraction of superpixel `k`'s pixels inside the
/// safe window; with it `Init::Fixed` is the safe-window start (one M-step
/// from those responsibilities), without it (or when no superpixel touches
/// the window) the uniform start. `use_cue` selects the cues whose rates the
/// start estimates. `rng` is used by [`Init::Random`] only; pass the same
/// generator across frames to continue its sequence.
///
/// # Errors
/// [`TravError::OutOfMemory`] when the responsibilities (8 bytes a
/// superpixel) cannot be allocated.
pub fn initial_model(
    data: &CueData<'_>,
    prior: &Prior<'_>,
    init: Init,
    window_share: Option<&[f64]>,
    use_cue: &[bool],
    opts: &EmOptions,
    rng: &mut SplitMix64,
) -> Result<Model> {
    let lambda = match prior {
        Prior::Rows { rows, .. } => lambda_all(data.weights, rows),
        Prior::Fixed { .. } => 1.0,
    };
    let mut m = Model::flat(data.n_cues, lambda);
    match init {
        Init::Uniform => {}
        Init::Random { .. } => {
            // Rates on each cue's scale (its maximum is 1); g_max is the
            // data's maximum, see the module documentation.
            let xmax = cue_maxima(data);
            let (lo, hi) = RANDOM_RANGE;
            for (j, &xm) in xmax.iter().enumerate() {
                let a1 = rng.uniform(lo, hi);
                let a2 = rng.uniform(lo, hi);
                if xm > 0.0 {
                    m.rates[j] = [a1 / xm, a2 / xm];
                }
            }
        }
        Init::Fixed => {
            let Some(share) = window_share else { return Ok(m) };
            if share.len() != data.len() || data.validate().is_err() {
                return Ok(m);
            }
            let r1 = try_collect(WHAT, share.iter().map(|&s| if s.is_finite() { s.clamp(0.0, 1.0) } else { 0.0 }))?;
            let w1: f64 = r1.iter().zip(data.weights).map(|(r, w)| r * w).sum();
            let w2: f64 = r1.iter().zip(data.weights).map(|(r, w)| (1.0 - r) * w).sum();
            if w1 <= 0.0 || w2 <= 0.0 {
                return Ok(m);
            }
            let gmax = cue_maxima(data);
            let varies = informative_cues(data);
            let active: Vec<bool> = (0..data.n_cues).map(|j| varies[j] && use_cue.get(j).copied().unwrap_or(false)).collect();
            m = m_step(data, prior, &r1, &gmax, &active, opts, &m)?.model;
        }
    }
    Ok(m)
}

/// Scratch buffers of [`fit`], reusable across frames.
#[derive(Debug, Clone, Default)]
pub struct EmWorkspace {
    log_ratio: Vec<f64>,
    r1: Vec<f64>,
}

impl EmWorkspace {
    /// An empty workspace.
    pub fn new() -> Self {
        Self::default()
    }

    /// The log posterior ratios `L_k` of the last [`fit`] (final model).
    pub fn log_ratios(&self) -> &[f64] {
        &self.log_ratio
    }
}

/// Spread below which a cue counts as constant, relative to its largest
/// value (absolute below 1). The cues are G-statistics in nats, at most
/// `2 ln(1/ε) ≈ 27.6`; the closed form that computes them
/// ([`crate::dissimilarity::cue_matrix`]) leaves rounding errors of about
/// 1e-14 where a histogram is exactly the window's in proportion. Counted as
/// a cue, such noise got a rate at the bound (the model is fitted on
/// `x / g`) and outweighed every real cue: a grey image's colour cues
/// decided its mask.
pub const CONSTANT_SPREAD: f64 = 1e-9;

/// Which cues vary over the superpixels of positive weight: by more than
/// [`CONSTANT_SPREAD`] times the larger of 1 and their largest value.
pub fn informative_cues(data: &CueData<'_>) -> Vec<bool> {
    let mut lo = vec![f64::INFINITY; data.n_cues];
    let mut hi = vec![f64::NEG_INFINITY; data.n_cues];
    for (k, &w) in data.weights.iter().enumerate() {
        if w > 0.0 {
            for j in 0..data.n_cues {
                let x = data.at(k, j);
                lo[j] = lo[j].min(x);
                hi[j] = hi[j].max(x);
            }
        }
    }
    lo.iter().zip(&hi).map(|(l, h)| h - l > CONSTANT_SPREAD * h.abs().max(1.0)).collect()
}

/// Fits the model to `data` by EM from `init`, using the cues with
/// `use_cue[j]` true; returns the fitted model and a report, and leaves the
/// final log posterior ratios in `ws` ([`EmWorkspace::log_ratios`]).
///
/// # Errors
/// [`TravError`] for invalid data, prior, initial model or options.
pub fn fit(
    data: &CueData<'_>,
    prior: &Prior<'_>,
    init: &Model,
    use_cue: &[bool],
    opts: &EmOptions,
    ws: &mut EmWorkspace,
) -> Result<(Model, FitReport)> {
    data.validate()?;
    prior.validate(data.len())?;
    init.validate(data.n_cues)?;
    opts.validate()?;
    if use_cue.len() != data.n_cues {
        return Err(TravError::shape("use_cue", format!("{} flags", data.n_cues), use_cue.len()));
    }
    let n = data.len();
    let gmax = cue_maxima(data);
    let varies = informative_cues(data);
    let mut report = FitReport { iterations: 0, converged: false, active: vec![false; data.n_cues], notes: Vec::new() };
    let mut model = init.clone();
    for (g, &m) in model.g.iter_mut().zip(&gmax) {
        *g = g.max(m);
    }
    ws.log_ratio.clear();
    try_resize(WHAT, &mut ws.log_ratio, n, 0.0)?;
    ws.r1.clear();
    try_resize(WHAT, &mut ws.r1, n, 0.0)?;
    let total_weight: f64 = data.weights.iter().sum();
    if total_weight <= 0.0 {
        report.note(Note::NoSamples);
        log_ratios(data, prior, &model, &report.active, &mut ws.log_ratio);
        return Ok((model, report));
    }
    for (j, (&wanted, &var)) in use_cue.iter().zip(&varies).enumerate() {
        if wanted {
            if var {
                report.active[j] = true;
            } else {
                report.note(Note::ConstantCue(j));
            }
        }
    }
    if !report.active.iter().any(|&a| a) {
        report.note(Note::NoInformativeCue);
        log_ratios(data, prior, &model, &report.active, &mut ws.log_ratio);
        return Ok((model, report));
    }
    let mut at_bound = vec![[false; 2]; data.n_cues];
    for it in 1..=opts.max_iter {
        // E-step.
        log_ratios(data, prior, &model, &report.active, &mut ws.log_ratio);
        for (r, &l) in ws.r1.iter_mut().zip(&ws.log_ratio) {
            *r = probability(l);
        }
        // M-step.
        let step = m_step(data, prior, &ws.r1, &gmax, &report.active, opts, &model)?;
        for class in 0..2 {
            if step.empty[class] {
                report.note(Note::EmptyClass(class));
            }
        }
        at_bound = step.at_bound;
        let largest_change = step.largest_change;
        let next = step.model;
        model = next;
        report.iterations = it;
        if largest_change <= opts.tol {
            report.converged = true;
            break;
        }
    }
    for (j, b) in at_bound.iter().enumerate() {
        for (class, &hit) in b.iter().enumerate() {
            if hit {
                report.note(Note::RateAtBound { cue: j, class });
            }
        }
    }
    if matches!(prior, Prior::Rows { .. }) && (model.lambda <= MIN_LAMBDA || model.lambda >= MAX_LAMBDA) {
        report.note(Note::LambdaAtBound);
    }
    log_ratios(data, prior, &model, &report.active, &mut ws.log_ratio);
    Ok((model, report))
}

/// The result of one M-step.
struct MStep {
    model: Model,
    /// Largest relative change of a rate (see the module documentation).
    largest_change: f64,
    at_bound: Vec<[bool; 2]>,
    empty: [bool; 2],
}

/// One M-step from traversable responsibilities `r1` (eq. 7 and §2.4):
/// `g_j = gmax[j]`, each class's rate from its weighted mean, λ from the
/// traversable weight. Inactive cues and empty classes keep `model`'s
/// values.
fn m_step(data: &CueData<'_>, prior: &Prior<'_>, r1: &[f64], gmax: &[f64], active: &[bool], opts: &EmOptions, model: &Model) -> Result<MStep> {
    let mut next = model.clone();
    let mut largest_change: f64 = 0.0;
    let mut at_bound = vec![[false; 2]; data.n_cues];
    let (mut w1, mut w2) = (0.0, 0.0);
    for (&r, &w) in r1.iter().zip(data.weights) {
        w1 += r * w;
        w2 += (1.0 - r) * w;
    }
    for j in (0..data.n_cues).filter(|&j| active[j]) {
        let g = gmax[j];
        let (mut s1, mut s2) = (0.0, 0.0);
        for (k, (&r, &w)) in r1.iter().zip(data.weights).enumerate() {
            let wx = w * data.at(k, j);
            s1 += r * wx;
            s2 += (1.0 - r) * wx;
        }
        let rho = [s1 / (w1 * g), s2 / (w2 * g)];
        let decays = class_decays(rho, [w1 > 0.0, w2 > 0.0], opts);
        for (class, decay) in decays.iter().enumerate() {
            let Some(d) = decay else { continue };
            // Decay u → paper-signed rate: α₁ = u/g, α₂ = −u/g.
            let alpha = if class == 0 { d.u / g } else { -d.u / g };
            let old = model.rates[j][class];
            let scale = old.abs().max(1.0 / g);
            largest_change = largest_change.max((alpha - old).abs() / scale);
            next.rates[j][class] = alpha;
            at_bound[j][class] = d.at_bound;
        }
        next.g[j] = g;
    }
    if let Prior::Rows { rows, .. } = prior {
        let w = try_collect(WHAT, r1.iter().zip(data.weights).map(|(r, w)| r * w))?;
        if let Some(l) = lambda_estimate(&w, rows) {
            next.lambda = l;
        }
    }
    Ok(MStep { model: next, largest_change, at_bound, empty: [w1 <= 0.0, w2 <= 0.0] })
}

/// Decays of the two classes from their mean fractions `rho` (class 2's is
/// the mean of `x/g`, not of the mirrored value); `None` for a class
/// without weight.
fn class_decays(rho: [f64; 2], has_weight: [bool; 2], opts: &EmOptions) -> [Option<Decay>; 2] {
    let d1 = has_weight[0].then(|| match opts.truncation {
        Truncation::Mle => mle_decay(rho[0], true, false),
        Truncation::Paper => paper_decay(rho[0]),
    });
    let d2 = has_weight[1].then(|| match opts.truncation {
        Truncation::Mle => match opts.obstacle_rate {
            ObstacleRate::Free => mle_decay(rho[1], true, true),
            ObstacleRate::Increasing => mle_decay(rho[1], false, true),
        },
        // Eq. 8 on the mirrored variable g − x, whose mean fraction is 1 − ρ.
        Truncation::Paper => {
            let d = paper_decay(1.0 - rho[1]);
            Decay { u: -d.u, at_bound: d.at_bound }
        }
    });
    [d1, d2]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generative::truncexp::{mean_fraction, MAX_DECAY};

    /// Inverse-CDF sample of decay `u` on [0, g].
    fn sample(u: f64, g: f64, p: f64) -> f64 {
        if u.abs() < 1e-12 {
            return p * g;
        }
        // F(t) = (1 − e^{−u t}) / (1 − e^{−u})
        -(1.0 - p * (1.0 - (-u).exp())).ln() / u * g
    }

    fn mixture(n: usize, a1: f64, a2: f64, g: f64, seed: u64) -> (Vec<f64>, Vec<bool>) {
        let mut rng = SplitMix64::new(seed);
        let mut x = Vec::with_capacity(n);
        let mut truth = Vec::with_capacity(n);
        for i in 0..n {
            let trav = i % 2 == 0;
            let p = rng.uniform(0.0, 1.0);
            x.push(if trav { sample(a1 * g, g, p) } else { sample(-a2 * g, g, p) });
            truth.push(trav);
        }
        (x, truth)
    }

    #[test]
    fn recovers_rates_of_a_known_mixture() {
        let (x, _) = mixture(10_000, 3.0, 2.0, 5.0, 1);
        let w = vec![1.0; x.len()];
        let p = vec![0.5; x.len()];
        let data = CueData { x: &x, n_cues: 1, weights: &w };
        let prior = Prior::Fixed { traversable: &p };
        let init = Model { rates: vec![[1.0, 1.0]], g: vec![0.0], lambda: 1.0 };
        for truncation in [Truncation::Mle, Truncation::Paper] {
            let opts = EmOptions { max_iter: 200, tol: 1e-9, truncation, ..Default::default() };
            let (m, rep) = fit(&data, &prior, &init, &[true], &opts, &mut EmWorkspace::new()).unwrap();
            assert!(rep.converged, "{truncation:?}");
            assert!((m.rates[0][0] - 3.0).abs() < 0.1, "{truncation:?} {:?}", m.rates);
            assert!((m.rates[0][1] - 2.0).abs() < 0.1, "{truncation:?} {:?}", m.rates);
        }
    }

    #[test]
    fn degenerate_data_is_reported() {
        let w = vec![1.0, 2.0];
        let rows = vec![3.0, 10.0];
        let x = vec![1.5, 0.0, 1.5, 0.0];
        let data = CueData { x: &x, n_cues: 2, weights: &w };
        let prior = Prior::Rows { rows: &rows, height: 20 };
        let init = initial_model(&data, &prior, Init::Fixed, None, &[true; 2], &EmOptions::default(), &mut SplitMix64::new(0)).unwrap();
        let mut ws = EmWorkspace::new();
        let (_, rep) = fit(&data, &prior, &init, &[true, true], &EmOptions::default(), &mut ws).unwrap();
        assert_eq!(rep.iterations, 0);
        assert!(rep.notes.contains(&Note::ConstantCue(0)) && rep.notes.contains(&Note::NoInformativeCue));
        assert!(ws.log_ratios().iter().all(|l| l.is_finite()));
        let zero = vec![0.0, 0.0];
        let data = CueData { x: &x, n_cues: 2, weights: &zero };
        let (_, rep) = fit(&data, &prior, &init, &[true, true], &EmOptions::default(), &mut ws).unwrap();
        assert_eq!(rep.notes, vec![Note::NoSamples]);
    }

    #[test]
    fn rounding_noise_is_not_a_cue() {
        // Cue 0 varies by rounding error only (what the closed-form G leaves
        // for histograms proportional to the window's); cue 1 by a little
        // more than the tolerance; cue 2 at a large scale, by less than it.
        let x = vec![0.0, 1.0, 20.0, 1.8e-15, 1.0 + 2e-9, 20.0 + 1e-8, 3.6e-15, 1.0, 20.0];
        let w = vec![1.0, 5.0, 2.0];
        let data = CueData { x: &x, n_cues: 3, weights: &w };
        assert_eq!(informative_cues(&data), vec![false, true, false]);
    }

    #[test]
    fn point_mass_stops_at_the_bound() {
        // Traversable superpixels all exactly identical to the window (x = 0).
        let x = vec![0.0, 0.0, 0.0, 4.0, 5.0, 3.0];
        let w = vec![100.0; 6];
        let rows = vec![2.0, 5.0, 8.0, 60.0, 70.0, 80.0];
        let data = CueData { x: &x, n_cues: 1, weights: &w };
        let prior = Prior::Rows { rows: &rows, height: 100 };
        let init = initial_model(&data, &prior, Init::Fixed, None, &[true], &EmOptions::default(), &mut SplitMix64::new(0)).unwrap();
        let mut ws = EmWorkspace::new();
        let (m, rep) = fit(&data, &prior, &init, &[true], &EmOptions::default(), &mut ws).unwrap();
        assert!(rep.notes.contains(&Note::RateAtBound { cue: 0, class: 0 }), "{rep:?}");
        assert!(m.rates[0][0].is_finite() && m.rates[0][0] * m.g[0] <= MAX_DECAY);
        assert!(ws.log_ratios().iter().all(|l| l.is_finite()));
        assert!(ws.log_ratios()[..3].iter().all(|&l| l > 0.0) && ws.log_ratios()[3..].iter().all(|&l| l < 0.0));
    }

    #[test]
    fn random_init_bounds_the_data() {
        let x = vec![0.5, 2.0, 8.0, 1.0];
        let w = vec![1.0; 4];
        let rows = vec![1.0, 2.0, 3.0, 4.0];
        let data = CueData { x: &x, n_cues: 1, weights: &w };
        let prior = Prior::Rows { rows: &rows, height: 10 };
        let mut rng = SplitMix64::new(42);
        for _ in 0..50 {
            let m = initial_model(&data, &prior, Init::Random { seed: 42 }, None, &[true], &EmOptions::default(), &mut rng).unwrap();
            let (lo, hi) = RANDOM_RANGE;
            assert_eq!(m.g[0], 0.0); // taken from the data by `fit`
            assert!(m.rates[0].iter().all(|&a| a * 8.0 >= lo && a * 8.0 < hi));
        }
        assert!((mean_fraction(0.0) - 0.5).abs() < 1e-15);
    }
}
