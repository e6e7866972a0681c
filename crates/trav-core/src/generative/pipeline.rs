//! The fused per-frame pipeline of the generative model: superpixels →
//! descriptors (Table 1) → cues (G-statistic) → EM → posterior → painted
//! maps, every buffer kept between frames.
//!
//! [`GenerativePipeline::run`] segments the frame with the core's
//! buffer-reusing Felzenszwalb segmenter (the paper's superpixels);
//! [`GenerativePipeline::run_with_labels`] takes superpixels from the caller
//! (any method; negative labels mark pixels of no superpixel).
//!
//! # Modes
//!
//! * **Single image** (the default): every frame is fitted from the
//!   configured initialisation, up to `max_iter` M-steps (§3.1).
//! * **Temporal** (§3.2, the paper's video mode): the first frame (after
//!   construction or [`GenerativePipeline::reset`]) is fitted like a single
//!   image; every later frame starts from the previous frame's rates and λ
//!   and takes `temporal_steps` M-steps (default 1), so that EM converges
//!   across frames. `g_max` is re-estimated on every frame (it is the
//!   frame's largest cue). A frame on which nothing can be fitted leaves the
//!   carried parameters untouched.
//!
//! # Defined results on degenerate frames
//!
//! * No cue varies over the superpixels (one superpixel, a uniform image,
//!   every superpixel equally dissimilar to the safe window): nothing
//!   separates any superpixel from the safe window's own, which is
//!   traversable by assumption, so **every superpixel is traversable**:
//!   probability 1, log ratio [`CERTAIN`], with the reason reported
//!   ([`Outcome::AllTraversable`]).
//! * No superpixel at all (every label negative): every pixel gets
//!   probability 0, log ratio −[`CERTAIN`], not traversable
//!   ([`Outcome::NoSuperpixels`]).
//!
//! # Why the non-traversable rate is free by default
//!
//! Eq. 6 with `α₂ > 0` makes the non-traversable likelihood increase
//! towards `g_max`. When the non-traversable superpixels' mean cue is below
//! `g_max/2` — as for the texture cues of most images, where obstacles are
//! only mildly dissimilar — the constrained maximum-likelihood fit is the
//! uniform density, which puts too little mass on low dissimilarities; every
//! weakly informative cue then votes "traversable" for most superpixels and
//! their product overrides the row prior (mean accuracy 82% instead of 91%
//! on the static set, see `docs/generative.md`). The truncated exponential
//! family on `[0, g]` contains decreasing members too; fitting `α₂` without
//! the sign constraint is the maximum-likelihood estimate within that family
//! and needs no new parameter. [`super::em::ObstacleRate::Increasing`]
//! restores the printed constraint.

use std::time::Instant;

use rayon::prelude::*;

use super::em::{fit, initial_model, EmOptions, EmWorkspace, FitReport, Init, Note, SplitMix64};
use super::posterior::{probability, CueData, Prior};
use super::prior::MAX_LOG_ODDS;
use super::Model;
use crate::descriptors::{Cue, Histograms, PixelBins, N_CUES};
use crate::dissimilarity::{check_floor, cue_matrix, DEFAULT_FLOOR};
use crate::error::{Result, TravError};
use crate::fallible::{try_collect, try_reserve, try_resize};
use crate::image::ImageU8;
use crate::labels::{count_labels, paint};
use crate::safe_window::Rect;
use crate::superpixels::felzenszwalb::{Felzenszwalb, FelzenszwalbParams};

/// Log posterior ratio painted where the answer is certain by definition
/// (the clamp of the prior odds).
pub const CERTAIN: f64 = MAX_LOG_ODDS;

/// Where the safe window lies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WindowSpec {
    /// The paper's window for each frame's size ([`Rect::paper_default`]).
    Paper,
    /// A fixed rectangle (checked against each frame).
    Fixed(Rect),
}

impl WindowSpec {
    /// The rectangle for a `height × width` frame.
    ///
    /// # Errors
    /// As [`Rect::paper_default`] and [`Rect::validate`].
    pub fn resolve(&self, height: usize, width: usize) -> Result<Rect> {
        let r = match self {
            WindowSpec::Paper => Rect::paper_default(height, width)?,
            WindowSpec::Fixed(r) => *r,
        };
        r.validate(height, width)?;
        Ok(r)
    }
}

/// Parameters of the pipeline (superpixels excluded).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipelineParams {
    /// Which of the six cues of [`Cue::ALL`] enter the likelihood.
    pub cues: [bool; N_CUES],
    /// The safe window.
    pub window: WindowSpec,
    /// Floor of the G-statistic ([`DEFAULT_FLOOR`]).
    pub floor: f64,
    /// EM options.
    pub em: EmOptions,
    /// Initialisation of single-image fits and of a temporal sequence.
    pub init: Init,
    /// Carry the parameters across frames.
    pub temporal: bool,
    /// M-steps per frame in temporal mode (≥ 1).
    pub temporal_steps: usize,
}

impl Default for PipelineParams {
    fn default() -> Self {
        Self {
            cues: [true; N_CUES],
            window: WindowSpec::Paper,
            floor: DEFAULT_FLOOR,
            em: EmOptions::default(),
            init: Init::Fixed,
            temporal: false,
            temporal_steps: 1,
        }
    }
}

impl PipelineParams {
    /// Checks every parameter.
    ///
    /// # Errors
    /// [`TravError::InvalidParameter`] naming it.
    pub fn validate(&self) -> Result<()> {
        if !self.cues.iter().any(|&c| c) {
            return Err(TravError::param("cues", "at least one cue", "none"));
        }
        check_floor(self.floor)?;
        self.em.validate()?;
        if self.temporal && (self.temporal_steps == 0 || self.temporal_steps > 10_000) {
            return Err(TravError::param("temporal_steps", "an integer in [1, 10000]", self.temporal_steps));
        }
        Ok(())
    }
}

/// How a frame was decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// EM fitted the model (it may not have converged; see the report).
    Fitted,
    /// No cue separates the superpixels: everything is traversable.
    AllTraversable,
    /// The frame has no superpixel.
    NoSuperpixels,
}

/// Seconds spent in each stage of the last frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timings {
    /// Superpixel segmentation (0 when labels were given).
    pub superpixels: f64,
    /// Per-pixel bins and histograms.
    pub descriptors: f64,
    /// G-statistics.
    pub cues: f64,
    /// EM and the posterior.
    pub em: f64,
    /// Painting the maps.
    pub paint: f64,
    /// The sum of the stages: the frame's own work (in
    /// [`GenerativePipeline::run_batch`] frames overlap, so their totals
    /// add up to more than the batch's wall time).
    pub total: f64,
}

/// How [`GenerativePipeline::run`] segments a frame into superpixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Superpixels {
    /// Felzenszwalb–Huttenlocher (the paper's, σ = 0.5, k = 100, min = 100).
    Felzenszwalb(FelzenszwalbParams),
}

impl Default for Superpixels {
    fn default() -> Self {
        Superpixels::Felzenszwalb(FelzenszwalbParams::default())
    }
}

/// A superpixel segmenter that keeps its buffers.
#[derive(Debug, Clone)]
enum Segmenter {
    Felzenszwalb(Box<Felzenszwalb>),
}

impl Segmenter {
    fn new(method: &Superpixels) -> Result<Self> {
        Ok(match method {
            Superpixels::Felzenszwalb(p) => Segmenter::Felzenszwalb(Box::new(Felzenszwalb::new(*p)?)),
        })
    }

    fn segment_into(&mut self, image: ImageU8<'_>, labels: &mut Vec<i32>) -> Result<()> {
        try_resize("felzenszwalb: the labels", labels, image.len(), 0)?;
        match self {
            Segmenter::Felzenszwalb(f) => f.segment_into(image, labels).map(|_| ()),
        }
    }
}

/// The buffers of the per-frame work that does not depend on other frames
/// (superpixels, descriptors, cues). A pipeline keeps one, and one more per
/// thread for [`GenerativePipeline::run_batch`].
#[derive(Debug, Clone)]
struct FrameWorker {
    segmenter: Segmenter,
    bins: PixelBins,
    hists: Histograms,
}

/// What the sequential stage (EM, posterior, painting) needs of a frame:
/// the output of [`FrameWorker::features`].
#[derive(Debug, Clone, Default)]
struct FrameFeatures {
    height: usize,
    width: usize,
    window: Rect,
    n_regions: usize,
    /// The superpixels (computed ones only; see [`GenerativePipeline::labels`]).
    labels: Vec<i32>,
    cues: Vec<f64>,
    sizes: Vec<f64>,
    rows: Vec<f64>,
    /// Share of each superpixel's pixels inside the safe window.
    window_share: Vec<f64>,
    /// Seconds spent on superpixels, descriptors and cues.
    seconds: [f64; 3],
}

impl FrameWorker {
    /// Superpixels, then descriptors and cues, into `out`. The superpixels
    /// are `self`'s own (into `out.labels`) when `labels` is `None`, else
    /// the caller's `(labels, seconds they took)`, and `out.labels` is left
    /// as it was.
    fn features(&mut self, params: &PipelineParams, image: ImageU8<'_>, labels: Option<(&[i32], f64)>, out: &mut FrameFeatures) -> Result<()> {
        let t0 = Instant::now();
        let (h, w) = (image.height(), image.width());
        // The safe window is checked before the segmentation's work.
        let window = params.window.resolve(h, w)?;
        let superpixel_seconds = match labels {
            Some((given, seconds)) => {
                if given.len() != h * w {
                    return Err(TravError::shape("labels", format!("{h}x{w} labels, one per pixel"), format!("{} values", given.len())));
                }
                seconds
            }
            None => {
                self.segmenter.segment_into(image, &mut out.labels)?;
                t0.elapsed().as_secs_f64()
            }
        };
        let t1 = Instant::now();
        let labels = labels.map_or(&out.labels[..], |(given, _)| given);
        let n = count_labels(labels);
        self.bins.compute(image)?;
        self.hists.accumulate(&self.bins, labels, n, &window)?;
        let t2 = Instant::now();
        cue_matrix(&self.hists, params.floor, &mut out.cues)?;
        let hists = &self.hists;
        const WHAT: &str = "generative model: the superpixels' sizes and rows";
        for v in [&mut out.sizes, &mut out.rows, &mut out.window_share] {
            v.clear();
            try_reserve(WHAT, v, n)?;
        }
        out.sizes.extend(hists.sizes().iter().map(|&s| s as f64));
        out.rows.extend((0..n).map(|k| hists.mean_row_from_bottom(k)));
        out.window_share.extend(hists.window_overlap().iter().zip(&out.sizes).map(|(&o, &s)| if s > 0.0 { o as f64 / s } else { 0.0 }));
        (out.height, out.width, out.window, out.n_regions) = (h, w, window, n);
        out.seconds = [superpixel_seconds, (t2 - t1).as_secs_f64(), t2.elapsed().as_secs_f64()];
        Ok(())
    }
}

/// The generative model's per-frame pipeline, with its buffers and (in
/// temporal mode) the parameters carried between frames.
#[derive(Debug, Clone)]
pub struct GenerativePipeline {
    params: PipelineParams,
    worker: FrameWorker,
    /// The last frame's features.
    frame: FrameFeatures,
    /// [`GenerativePipeline::run_batch`]'s per-thread workers and
    /// per-frame features.
    batch_workers: Vec<FrameWorker>,
    batch_frames: Vec<FrameFeatures>,
    em_ws: EmWorkspace,
    rng: SplitMix64,
    state: Option<Model>,
    // Outputs of the last frame.
    log_ratio: Vec<f64>,
    model: Model,
    report: FitReport,
    outcome: Outcome,
    timings: Timings,
    mask: Vec<bool>,
    probability: Vec<f32>,
    log_ratio_map: Vec<f32>,
}

impl GenerativePipeline {
    /// A pipeline with validated parameters, segmenting frames with the
    /// paper's Felzenszwalb superpixels.
    ///
    /// # Errors
    /// As [`PipelineParams::validate`].
    pub fn new(params: PipelineParams) -> Result<Self> {
        Self::with_superpixels(params, Superpixels::default())
    }

    /// A pipeline with validated parameters and superpixel method.
    ///
    /// # Errors
    /// As [`PipelineParams::validate`] and the superpixel method's
    /// parameter checks.
    pub fn with_superpixels(params: PipelineParams, superpixels: Superpixels) -> Result<Self> {
        params.validate()?;
        let segmenter = Segmenter::new(&superpixels)?;
        let seed = match params.init {
            Init::Random { seed } => seed,
            Init::Fixed | Init::Uniform => 0,
        };
        Ok(Self {
            params,
            worker: FrameWorker { segmenter, bins: PixelBins::new(), hists: Histograms::new() },
            frame: FrameFeatures::default(),
            batch_workers: Vec::new(),
            batch_frames: Vec::new(),
            em_ws: EmWorkspace::new(),
            rng: SplitMix64::new(seed),
            state: None,
            log_ratio: Vec::new(),
            model: Model::flat(N_CUES, 1.0),
            report: FitReport { iterations: 0, converged: false, active: vec![false; N_CUES], notes: Vec::new() },
            outcome: Outcome::NoSuperpixels,
            timings: Timings::default(),
            mask: Vec::new(),
            probability: Vec::new(),
            log_ratio_map: Vec::new(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &PipelineParams {
        &self.params
    }

    /// Forgets the carried parameters (temporal mode) and restarts the
    /// random initialisation's sequence from its seed.
    pub fn reset(&mut self) {
        self.state = None;
        if let Init::Random { seed } = self.params.init {
            self.rng = SplitMix64::new(seed);
        }
    }

    /// The parameters carried to the next frame (temporal mode), if any.
    pub fn state(&self) -> Option<&Model> {
        self.state.as_ref()
    }

    /// Replaces the carried parameters (temporal mode); `None` forgets them.
    ///
    /// # Errors
    /// As [`Model::validate`] for six cues.
    pub fn set_state(&mut self, model: Option<Model>) -> Result<()> {
        if let Some(m) = &model {
            m.validate(N_CUES)?;
        }
        self.state = model;
        Ok(())
    }

    /// Runs one frame: superpixels (the pipeline's method), then everything
    /// else as [`GenerativePipeline::run_with_labels`].
    ///
    /// # Errors
    /// As the superpixel method and [`GenerativePipeline::run_with_labels`].
    pub fn run(&mut self, image: ImageU8<'_>) -> Result<()> {
        self.worker.features(&self.params, image, None, &mut self.frame)?;
        self.finish_frame(None)
    }

    /// The superpixel labels of the last frame the pipeline segmented
    /// ([`GenerativePipeline::run`] or [`GenerativePipeline::run_batch`]).
    pub fn labels(&self) -> &[i32] {
        &self.frame.labels
    }

    /// Runs one frame on given superpixels: `labels` (row-major, one per
    /// pixel; negative for "no superpixel"), `superpixel_seconds` the time
    /// they took (reported in [`Timings`]). [`GenerativePipeline::labels`]
    /// is left as it was.
    ///
    /// # Errors
    /// [`TravError`] for a label map that does not match the image, a safe
    /// window that does not fit it, or a label beyond 2³¹ − 2.
    pub fn run_with_labels(&mut self, image: ImageU8<'_>, labels: &[i32], superpixel_seconds: f64) -> Result<()> {
        self.worker.features(&self.params, image, Some((labels, superpixel_seconds)), &mut self.frame)?;
        self.finish_frame(Some(labels))
    }

    /// Runs a sequence of frames, in order, calling `each` after each frame
    /// with the pipeline holding that frame's outputs (as after
    /// [`GenerativePipeline::run`]).
    ///
    /// The work that does not depend on other frames — superpixels,
    /// descriptors, cues — is done for all of `images` at once, in
    /// parallel (each thread of the pool takes consecutive frames); EM, the
    /// posterior and the painting then run frame after frame, in order.
    /// The outputs, and the state carried in temporal mode, are therefore
    /// exactly those of calling [`GenerativePipeline::run`] on each frame in
    /// turn; only the throughput differs. Each thread keeps one frame's
    /// buffers, and the batch holds every frame's superpixels and cues.
    ///
    /// # Errors
    /// The first frame's error, in order, as [`GenerativePipeline::run`],
    /// or the first error of `each`: the frames before it have been run
    /// (and passed to `each`), the rest are not.
    pub fn run_batch<E>(&mut self, images: &[ImageU8<'_>], mut each: impl FnMut(&Self) -> std::result::Result<(), E>) -> std::result::Result<(), E>
    where
        E: From<TravError>,
    {
        if images.is_empty() {
            return Ok(());
        }
        let workers = rayon::current_num_threads().clamp(1, images.len());
        while self.batch_workers.len() < workers {
            self.batch_workers.push(self.worker.clone());
        }
        if self.batch_frames.len() < images.len() {
            self.batch_frames.resize_with(images.len(), FrameFeatures::default);
        }
        let per = images.len().div_ceil(workers);
        let params = &self.params;
        let mut status: Vec<Result<()>> = Vec::with_capacity(images.len());
        status.resize_with(images.len(), || Ok(()));
        self.batch_workers[..workers]
            .par_iter_mut()
            .zip(self.batch_frames[..images.len()].par_chunks_mut(per))
            .zip(images.par_chunks(per).zip(status.par_chunks_mut(per)))
            .for_each(|((worker, frames), (images, status))| {
                for ((frame, &image), st) in frames.iter_mut().zip(images).zip(status) {
                    *st = worker.features(params, image, None, frame);
                }
            });
        for (i, st) in status.into_iter().enumerate() {
            st?;
            std::mem::swap(&mut self.frame, &mut self.batch_frames[i]);
            self.finish_frame(None)?;
            each(self)?;
        }
        Ok(())
    }

    /// EM, posterior and painting of the frame in `self.frame`, on the
    /// given superpixels or else on the frame's own.
    fn finish_frame(&mut self, given: Option<&[i32]>) -> Result<()> {
        let t0 = Instant::now();
        self.fit_frame()?;
        let t1 = Instant::now();
        match given {
            Some(labels) => self.paint_maps(labels)?,
            None => {
                let labels = std::mem::take(&mut self.frame.labels);
                let painted = self.paint_maps(&labels);
                self.frame.labels = labels;
                painted?;
            }
        }
        let [superpixels, descriptors, cues] = self.frame.seconds;
        let (em, paint) = ((t1 - t0).as_secs_f64(), t1.elapsed().as_secs_f64());
        self.timings = Timings { superpixels, descriptors, cues, em, paint, total: superpixels + descriptors + cues + em + paint };
        Ok(())
    }

    /// EM on the current cue matrix, with the mode's initialisation.
    fn fit_frame(&mut self) -> Result<()> {
        let f = &self.frame;
        let data = CueData { x: &f.cues, n_cues: N_CUES, weights: &f.sizes };
        let prior = Prior::Rows { rows: &f.rows, height: f.height };
        // g_max is the frame's own (the carried rates are in cue units).
        let carried = if self.params.temporal {
            self.state.clone().map(|mut m| {
                m.g.iter_mut().for_each(|g| *g = 0.0);
                m
            })
        } else {
            None
        };
        let (init, opts) = match carried {
            Some(m) => (m, EmOptions { max_iter: self.params.temporal_steps, ..self.params.em }),
            None => {
                let m = initial_model(&data, &prior, self.params.init, Some(&f.window_share), &self.params.cues, &self.params.em, &mut self.rng)?;
                (m, self.params.em)
            }
        };
        let (model, report) = fit(&data, &prior, &init, &self.params.cues, &opts, &mut self.em_ws)?;
        self.outcome = if report.notes.contains(&Note::NoSamples) {
            Outcome::NoSuperpixels
        } else if report.notes.contains(&Note::NoInformativeCue) {
            Outcome::AllTraversable
        } else {
            Outcome::Fitted
        };
        self.log_ratio.clear();
        const WHAT: &str = "generative model: the superpixels' log ratios";
        match self.outcome {
            Outcome::Fitted => {
                try_reserve(WHAT, &mut self.log_ratio, self.em_ws.log_ratios().len())?;
                self.log_ratio.extend_from_slice(self.em_ws.log_ratios());
                if self.params.temporal {
                    self.state = Some(model.clone());
                }
            }
            Outcome::AllTraversable => try_resize(WHAT, &mut self.log_ratio, self.frame.n_regions, CERTAIN)?,
            Outcome::NoSuperpixels => try_resize(WHAT, &mut self.log_ratio, self.frame.n_regions, -CERTAIN)?,
        }
        self.model = model;
        self.report = report;
        Ok(())
    }

    fn paint_maps(&mut self, labels: &[i32]) -> Result<()> {
        let n = labels.len();
        const WHAT: &str = "generative model: the painted maps";
        let lr32 = try_collect(WHAT, self.log_ratio.iter().map(|&l| l as f32))?;
        let p32 = try_collect(WHAT, self.log_ratio.iter().map(|&l| probability(l) as f32))?;
        let trav = try_collect(WHAT, self.log_ratio.iter().map(|&l| l >= 0.0))?;
        try_resize(WHAT, &mut self.log_ratio_map, n, 0.0)?;
        try_resize(WHAT, &mut self.probability, n, 0.0)?;
        try_resize(WHAT, &mut self.mask, n, false)?;
        let w = self.frame.width;
        paint(labels, &lr32, -CERTAIN as f32, w, &mut self.log_ratio_map)?;
        paint(labels, &p32, 0.0, w, &mut self.probability)?;
        paint(labels, &trav, false, w, &mut self.mask)?;
        Ok(())
    }

    /// Frame size `(height, width)` of the last frame.
    pub fn shape(&self) -> (usize, usize) {
        (self.frame.height, self.frame.width)
    }

    /// The safe window of the last frame.
    pub fn window(&self) -> Rect {
        self.frame.window
    }

    /// Number of superpixels (labels `0..n`) of the last frame.
    pub fn n_regions(&self) -> usize {
        self.frame.n_regions
    }

    /// The cue matrix `X` (row-major, superpixels × six cues).
    pub fn cues(&self) -> &[f64] {
        &self.frame.cues
    }

    /// Superpixel sizes `|S_k|`.
    pub fn sizes(&self) -> &[f64] {
        &self.frame.sizes
    }

    /// Superpixel mean rows from the bottom `C_k`.
    pub fn rows(&self) -> &[f64] {
        &self.frame.rows
    }

    /// Per-superpixel log posterior ratios `L_k`.
    pub fn log_ratios(&self) -> &[f64] {
        &self.log_ratio
    }

    /// The fitted model of the last frame.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// What EM did on the last frame.
    pub fn report(&self) -> &FitReport {
        &self.report
    }

    /// How the last frame was decided.
    pub fn outcome(&self) -> Outcome {
        self.outcome
    }

    /// Stage timings of the last frame.
    pub fn timings(&self) -> Timings {
        self.timings
    }

    /// Painted MAP decision (`L ≥ 0`), row-major.
    pub fn mask(&self) -> &[bool] {
        &self.mask
    }

    /// Painted posterior of "traversable", row-major.
    pub fn probability(&self) -> &[f32] {
        &self.probability
    }

    /// Painted log posterior ratio, row-major.
    pub fn log_ratio_map(&self) -> &[f32] {
        &self.log_ratio_map
    }

    /// The reasons behind the decisions EM took on degenerate data, as
    /// sentences.
    pub fn reasons(&self) -> Vec<String> {
        let names: Vec<&str> = Cue::ALL.iter().map(|c| c.name()).collect();
        let mut out: Vec<String> = self.report.notes.iter().map(|n| n.describe(&names)).collect();
        match self.outcome {
            Outcome::AllTraversable => out.push("every superpixel is traversable: none differs from the safe window's more than another".into()),
            Outcome::NoSuperpixels => out.push("the frame has no superpixel: nothing is traversable".into()),
            Outcome::Fitted => {}
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic scene: a grey "floor" trapezoid at the bottom with fine
    /// texture, coloured "walls" above, on a 16×16-block label grid.
    fn scene(w: usize, h: usize) -> (Vec<u8>, Vec<i32>, Vec<bool>) {
        let mut img = vec![0u8; w * h * 3];
        let mut truth = vec![false; w * h];
        let mut s = 12345u64;
        for y in 0..h {
            for x in 0..w {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let noise = (s >> 60) as u8;
                let floor = y >= h / 2;
                truth[y * w + x] = floor;
                let px = if floor { [120 + noise, 118 + noise, 115 + noise] } else if x < w / 2 { [200, 60 + noise, 40] } else { [40, 90, 200 + noise / 2] };
                img[(y * w + x) * 3..][..3].copy_from_slice(&px);
            }
        }
        let bw = w.div_ceil(16);
        let labels = (0..w * h).map(|i| ((i % w) / 16 + bw * ((i / w) / 16)) as i32).collect();
        (img, labels, truth)
    }

    #[test]
    fn separates_a_synthetic_floor() {
        let (w, h) = (160, 120);
        let (img, labels, truth) = scene(w, h);
        let image = ImageU8::new(&img, h, w, 3).unwrap();
        let mut p = GenerativePipeline::new(PipelineParams::default()).unwrap();
        p.run_with_labels(image, &labels, 0.0).unwrap();
        assert_eq!(p.outcome(), Outcome::Fitted);
        let correct = p.mask().iter().zip(&truth).filter(|(a, b)| a == b).count();
        assert!(correct as f64 / (w * h) as f64 > 0.95, "{correct}");
        assert!(p.log_ratio_map().iter().all(|v| v.is_finite()));
        assert!(p.probability().iter().all(|v| (0.0..=1.0).contains(v)));
    }

    #[test]
    fn results_do_not_depend_on_threads() {
        let (w, h) = (320, 240);
        let (img, labels, _) = scene(w, h);
        let run = |t: usize| {
            rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap().install(|| {
                let mut p = GenerativePipeline::new(PipelineParams::default()).unwrap();
                p.run_with_labels(ImageU8::new(&img, h, w, 3).unwrap(), &labels, 0.0).unwrap();
                (p.cues().to_vec(), p.log_ratios().to_vec(), p.model().clone())
            })
        };
        assert_eq!(run(1), run(4));
    }

    #[test]
    fn degenerate_frames_have_defined_results() {
        let (w, h) = (40, 30);
        let img = vec![77u8; w * h * 3];
        let image = ImageU8::new(&img, h, w, 3).unwrap();
        let mut p = GenerativePipeline::new(PipelineParams::default()).unwrap();
        // One superpixel.
        p.run_with_labels(image, &vec![0; w * h], 0.0).unwrap();
        assert_eq!(p.outcome(), Outcome::AllTraversable);
        assert!(p.mask().iter().all(|&m| m) && p.probability().iter().all(|&v| v == 1.0));
        assert!(!p.reasons().is_empty());
        // A uniform image on many superpixels: every cue is equal.
        let labels: Vec<i32> = (0..w * h).map(|i| ((i % w) / 10) as i32).collect();
        p.run_with_labels(image, &labels, 0.0).unwrap();
        assert_eq!(p.outcome(), Outcome::AllTraversable);
        // No superpixel.
        p.run_with_labels(image, &vec![-1; w * h], 0.0).unwrap();
        assert_eq!(p.outcome(), Outcome::NoSuperpixels);
        assert!(p.mask().iter().all(|&m| !m) && p.log_ratio_map().iter().all(|v| v.is_finite()));
        // Bad input.
        assert!(p.run_with_labels(image, &[0; 5], 0.0).is_err());
        assert!(p.run_with_labels(image, &vec![(w * h) as i32; w * h], 0.0).is_err());
        let tiny = ImageU8::new(&img[..2 * 2 * 3], 2, 2, 3).unwrap();
        assert!(p.run_with_labels(tiny, &[0; 4], 0.0).is_err());
        let params = PipelineParams { window: WindowSpec::Fixed(Rect { x: 35, y: 0, width: 10, height: 3 }), ..Default::default() };
        let mut q = GenerativePipeline::new(params).unwrap();
        assert!(q.run_with_labels(image, &vec![0; w * h], 0.0).is_err());
    }

    #[test]
    fn temporal_mode_carries_the_model() {
        let (w, h) = (160, 120);
        let (img, labels, _) = scene(w, h);
        let image = ImageU8::new(&img, h, w, 3).unwrap();
        let params = PipelineParams { temporal: true, ..Default::default() };
        let mut p = GenerativePipeline::new(params).unwrap();
        p.run_with_labels(image, &labels, 0.0).unwrap();
        let first = p.report().iterations;
        assert!(first >= 1 && p.state().is_some());
        p.run_with_labels(image, &labels, 0.0).unwrap();
        assert_eq!(p.report().iterations, 1);
        p.reset();
        assert!(p.state().is_none());
        p.run_with_labels(image, &labels, 0.0).unwrap();
        assert_eq!(p.report().iterations, first);
    }

    /// Frames of a scene whose floor boundary moves, with per-frame noise.
    fn clip(w: usize, h: usize, n: usize) -> Vec<Vec<u8>> {
        let (base, _, _) = scene(w, h);
        (0..n)
            .map(|t| {
                let mut s = 777 + t as u64;
                let mut img = base.clone();
                for (i, v) in img.iter_mut().enumerate() {
                    s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    let y = i / (3 * w);
                    // The floor rises by a row per frame, and every pixel gets a little noise.
                    let lift = if y + t >= h / 2 && y < h / 2 { 60 } else { 0 };
                    *v = v.saturating_add((s >> 61) as u8 + lift);
                }
                img
            })
            .collect()
    }

    /// Everything a frame's outputs hold, for comparisons.
    #[derive(Debug, PartialEq)]
    struct Outputs {
        labels: Vec<i32>,
        cues: Vec<f64>,
        log_ratios: Vec<f64>,
        model: Model,
        iterations: usize,
        mask: Vec<bool>,
        probability: Vec<f32>,
        log_ratio_map: Vec<f32>,
        state: Option<Model>,
    }

    fn outputs(p: &GenerativePipeline) -> Outputs {
        Outputs {
            labels: p.labels().to_vec(),
            cues: p.cues().to_vec(),
            log_ratios: p.log_ratios().to_vec(),
            model: p.model().clone(),
            iterations: p.report().iterations,
            mask: p.mask().to_vec(),
            probability: p.probability().to_vec(),
            log_ratio_map: p.log_ratio_map().to_vec(),
            state: p.state().cloned(),
        }
    }

    #[test]
    fn a_batch_is_the_frames_run_in_turn() {
        let (w, h) = (96, 72);
        let frames = clip(w, h, 7);
        for params in [
            PipelineParams { temporal: true, ..Default::default() },
            PipelineParams::default(),
            PipelineParams { init: Init::Random { seed: 5 }, temporal: true, ..Default::default() },
        ] {
            let mut one = GenerativePipeline::new(params).unwrap();
            let expected: Vec<_> = frames
                .iter()
                .map(|f| {
                    one.run(ImageU8::new(f, h, w, 3).unwrap()).unwrap();
                    outputs(&one)
                })
                .collect();
            for threads in [1, 2, 3] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                let mut p = GenerativePipeline::new(params).unwrap();
                let mut got = Vec::new();
                let images: Vec<ImageU8> = frames.iter().map(|f| ImageU8::new(f, h, w, 3).unwrap()).collect();
                // Two batches of different lengths: state carries across them too.
                for part in [&images[..4], &images[4..]] {
                    pool.install(|| p.run_batch(part, |q| -> Result<()> {
                        got.push(outputs(q));
                        Ok(())
                    }))
                    .unwrap();
                }
                assert_eq!(got.len(), expected.len());
                for (i, (g, e)) in got.iter().zip(&expected).enumerate() {
                    assert!(g == e, "frame {i}, {threads} threads, {params:?}");
                }
            }
        }
    }

    #[test]
    fn a_batch_stops_at_the_first_bad_frame() {
        let (w, h) = (64, 48);
        let frames = clip(w, h, 4);
        let tiny = vec![0u8; 3 * 2 * 2];
        let mut images: Vec<ImageU8> = frames.iter().map(|f| ImageU8::new(f, h, w, 3).unwrap()).collect();
        images.insert(2, ImageU8::new(&tiny, 2, 2, 3).unwrap());
        let mut p = GenerativePipeline::new(PipelineParams { temporal: true, ..Default::default() }).unwrap();
        let mut seen = 0;
        let err = p.run_batch(&images, |_| -> Result<()> {
            seen += 1;
            Ok(())
        });
        assert!(err.is_err());
        assert_eq!(seen, 2, "the frames before the bad one are run, the rest are not");
        // The pipeline holds the second frame's outputs and goes on from there.
        let mut q = GenerativePipeline::new(PipelineParams { temporal: true, ..Default::default() }).unwrap();
        for f in &images[..2] {
            q.run(*f).unwrap();
        }
        assert!(outputs(&p) == outputs(&q));
        // An error of the callback stops the batch too.
        let mut calls = 0;
        let r = p.run_batch(&images[3..], |_| {
            calls += 1;
            Err(TravError::data("callback", "stop"))
        });
        assert!(r.is_err() && calls == 1);
        assert!(p.run_batch(&[], |_| -> Result<()> { unreachable!() }).is_ok());
    }

    #[test]
    fn given_labels_are_painted_and_leave_the_pipelines_own() {
        let (w, h) = (160, 120);
        let (img, labels, _) = scene(w, h);
        let image = ImageU8::new(&img, h, w, 3).unwrap();
        let mut p = GenerativePipeline::new(PipelineParams::default()).unwrap();
        p.run(image).unwrap();
        let own = p.labels().to_vec();
        p.run_with_labels(image, &labels, 0.0).unwrap();
        assert_eq!(p.labels(), &own[..]);
        // Every block of the given grid is painted with its superpixel's value.
        let lr = p.log_ratios();
        assert!(p.log_ratio_map().iter().zip(&labels).all(|(&m, &l)| m == lr[l as usize] as f32));
    }
}
