//! One frame of TARTS segmentation inference (§3.4) after the backbone:
//! superpixel alignment → cosine similarity → min–max normalisation →
//! threshold → painted mask and similarity map, in one call.

use std::time::Instant;

use crate::error::{Result, TravError};
use crate::fallible::{try_collect, try_zeroed};
use crate::image::ImageU8;
use crate::prototype::alignment::{aggregate, align, count_regions, Alignment};
use crate::prototype::grid::{FeatureGrid, PatchGrid};
use crate::labels::paint;
use crate::prototype::similarity::{cosine_scores, min_max_normalise, Prototypes};
use crate::prototype::threshold::{threshold, ThresholdMethod, Weighting};

/// The choices of the matching stage.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MatchParams {
    pub alignment: Alignment,
    pub threshold: ThresholdMethod,
    pub weighting: Weighting,
}

/// Wall time of each stage, in seconds (SLIC is filled in by callers that run it).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StageTimes {
    pub slic: f64,
    pub alignment: f64,
    pub similarity: f64,
    pub threshold: f64,
    pub paint: f64,
}

/// The outcome of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameMatch {
    /// Raw cosine similarity of each label (0 for labels without pixels).
    pub cosine: Vec<f64>,
    /// Min–max normalised score of each label, in `[0, 1]`.
    pub scores: Vec<f32>,
    /// Whether each label is traversable.
    pub positive: Vec<bool>,
    /// The threshold `τ` (1.0 when there is no contrast).
    pub threshold: f64,
    /// False when all superpixels scored the same (see [`match_frame`]).
    pub contrast: bool,
    /// `H × W` traversability mask.
    pub mask: Vec<bool>,
    /// `H × W` normalised similarity of each pixel's superpixel.
    pub similarity: Vec<f32>,
    pub times: StageTimes,
}

/// Matches one frame's superpixels against the prototype(s).
///
/// `labels` is the `height × width` superpixel map (values in
/// `[0, height·width)`; labels without pixels are ignored), `features` the
/// backbone's `h × w × D` grid for the same frame (any `1 ≤ h ≤ height`,
/// `1 ≤ w ≤ width`; see [`PatchGrid`] for the geometry).
///
/// **No contrast.** When every superpixel has the same cosine similarity
/// (within `1e-6`; e.g. one superpixel, a blank image, or a prototype
/// equally unlike everything: the paper's "target absent" case, §5), the
/// normalised scores are undefined. The result is then defined as: nothing
/// traversable, every score 0, `threshold = 1.0`, `contrast = false`.
///
/// # Errors
/// [`TravError::InvalidShape`] for a label map of the wrong size, a grid
/// finer than the image or a dimension that differs from the prototypes';
/// [`TravError::InvalidData`] for bad labels or NaN / infinite features;
/// [`TravError::OutOfMemory`] when the frame is too large for the memory
/// available.
pub fn match_frame(
    labels: &[i32],
    height: usize,
    width: usize,
    features: &FeatureGrid,
    prototypes: &Prototypes,
    params: &MatchParams,
) -> Result<FrameMatch> {
    let t0 = Instant::now();
    let n = count_regions(labels, height, width)?;
    if features.dim() != prototypes.dim() {
        return Err(TravError::shape(
            "features",
            format!("feature dimension {} (the prototype's)", prototypes.dim()),
            features.dim(),
        ));
    }
    features.require_finite("features")?;
    let grid = PatchGrid::new(features.rows(), features.cols(), height, width)?;
    let weights = align(labels, n, &grid, params.alignment)?;
    let regions = aggregate(&weights, features)?;
    let t1 = Instant::now();
    let cosine = cosine_scores(&regions, prototypes)?;
    const WHAT: &str = "matching: the superpixels' scores";
    let present = try_collect(WHAT, weights.pixels.iter().map(|&p| p > 0))?;
    let normalised = min_max_normalise(&cosine, &present)?;
    let t2 = Instant::now();
    let (scores, positive, tau, contrast) = match normalised {
        None => (try_zeroed(WHAT, n)?, try_zeroed(WHAT, n)?, 1.0, false),
        Some(s) => {
            let w = match params.weighting {
                Weighting::Superpixel => try_collect(WHAT, present.iter().map(|&p| p as u8 as f64))?,
                Weighting::Pixel => try_collect(WHAT, weights.pixels.iter().map(|&p| p as f64))?,
            };
            let t = threshold(&s, &w, params.threshold)?;
            let pos = try_collect(WHAT, s.iter().zip(&present).map(|(&c, &p)| p && t.accepts(c)))?;
            (try_collect(WHAT, s.iter().map(|&c| c as f32))?, pos, t.value, true)
        }
    };
    let t3 = Instant::now();
    const MAPS: &str = "matching: the painted mask and similarity";
    let mut mask = try_zeroed::<bool>(MAPS, labels.len())?;
    let mut similarity = try_zeroed::<f32>(MAPS, labels.len())?;
    paint(labels, &positive, false, width, &mut mask)?;
    paint(labels, &scores, 0.0, width, &mut similarity)?;
    let t4 = Instant::now();
    let times = StageTimes {
        slic: 0.0,
        alignment: (t1 - t0).as_secs_f64(),
        similarity: (t2 - t1).as_secs_f64(),
        threshold: (t3 - t2).as_secs_f64(),
        paint: (t4 - t3).as_secs_f64(),
    };
    Ok(FrameMatch { cosine, scores, positive, threshold: tau, contrast, mask, similarity, times })
}

/// Superpixels of `image` (TARTS §3.4.1: SLIC, K = 400, compactness 30;
/// the bindings pass [`crate::superpixels`]' SLIC) followed by
/// [`match_frame`]: the whole of TARTS' segmentation inference after the
/// backbone, in one call. Returns the label map and the match;
/// `times.slic` is the superpixel time.
///
/// # Errors
/// Those of `superpixels` and of [`match_frame`]; the features and
/// prototypes are checked before the superpixels are computed.
pub fn segment_frame<F>(
    image: ImageU8,
    features: &FeatureGrid,
    prototypes: &Prototypes,
    params: &MatchParams,
    superpixels: F,
) -> Result<(Vec<i32>, FrameMatch)>
where
    F: FnOnce(ImageU8) -> Result<Vec<i32>>,
{
    let (height, width) = (image.height(), image.width());
    if features.dim() != prototypes.dim() {
        return Err(TravError::shape(
            "features",
            format!("feature dimension {} (the prototype's)", prototypes.dim()),
            features.dim(),
        ));
    }
    PatchGrid::new(features.rows(), features.cols(), height, width)?;
    features.require_finite("features")?;
    let t0 = Instant::now();
    let labels = superpixels(image)?;
    let t_slic = t0.elapsed().as_secs_f64();
    let mut r = match_frame(&labels, height, width, features, prototypes, params)?;
    r.times.slic = t_slic;
    Ok((labels, r))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two halves: left patches along x, right along y; labels = halves.
    fn halves() -> (Vec<i32>, Vec<f32>) {
        let (h, w) = (4usize, 8usize);
        let labels: Vec<i32> = (0..h * w).map(|i| ((i % w) / 2) as i32).collect(); // 4 vertical strips
        // 2x4 grid of 2x2-pixel patches; columns 0-1 along x, 2-3 along y
        let mut f = Vec::new();
        for _r in 0..2 {
            for c in 0..4 {
                let v = if c < 2 { [1.0f32, 0.1 * c as f32] } else { [0.2 * c as f32, 1.0] };
                f.extend_from_slice(&v);
            }
        }
        (labels, f)
    }

    #[test]
    fn separates_the_two_halves() {
        let (labels, f) = halves();
        let g = FeatureGrid::new(&f, 2, 4, 2).unwrap();
        let p = [1.0f32, 0.0];
        let protos = Prototypes::new(&p, 1, 2).unwrap();
        for m in [ThresholdMethod::Otsu, ThresholdMethod::Valley, ThresholdMethod::Mean] {
            let params = MatchParams { threshold: m, ..Default::default() };
            let r = match_frame(&labels, 4, 8, &g, &protos, &params).unwrap();
            assert!(r.contrast);
            assert_eq!(r.positive, vec![true, true, false, false], "{m:?}");
            assert_eq!(r.mask[0..8], [true, true, true, true, false, false, false, false]);
            assert_eq!(r.scores[0], 1.0);
            assert!(r.similarity.iter().all(|v| (0.0..=1.0).contains(v)));
        }
    }

    #[test]
    fn segment_frame_runs_superpixels_then_matches() {
        // left half red, right half blue; features follow the halves
        let (h, w) = (32usize, 64usize);
        let mut img = vec![0u8; h * w * 3];
        for y in 0..h {
            for x in 0..w {
                let px = if x < w / 2 { [200, 30, 30] } else { [30, 30, 200] };
                img[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&px);
            }
        }
        let view = ImageU8::new(&img, h, w, 3).unwrap();
        let mut f = Vec::new();
        for _ in 0..2 {
            for c in 0..4 {
                f.extend_from_slice(if c < 2 { &[1.0f32, 0.0] } else { &[0.0f32, 1.0] });
            }
        }
        let g = FeatureGrid::new(&f, 2, 4, 2).unwrap();
        let p = [1.0f32, 0.1];
        let protos = Prototypes::new(&p, 1, 2).unwrap();
        // 8x8-pixel blocks as superpixels
        let blocks = |im: ImageU8| -> Result<Vec<i32>> {
            let (h, w) = (im.height(), im.width());
            Ok((0..h * w).map(|i| ((i / w / 8) * (w / 8) + (i % w) / 8) as i32).collect())
        };
        let (labels, r) = segment_frame(view, &g, &protos, &MatchParams::default(), blocks).unwrap();
        assert_eq!(labels.len(), h * w);
        assert!(r.contrast);
        for y in 0..h {
            for x in 0..w {
                assert_eq!(r.mask[y * w + x], x < w / 2, "({x}, {y})");
            }
        }
        let bad = vec![1.0f32; 3 * 4 * 2];
        let g = FeatureGrid::new(&bad, 3, 4, 2).unwrap();
        let three = Prototypes::new(&[1.0, 0.0, 0.0], 1, 3).unwrap();
        let never = |_: ImageU8| -> Result<Vec<i32>> { panic!("superpixels must not run on bad features") };
        assert!(segment_frame(view, &g, &three, &MatchParams::default(), never).is_err());
        let failing = |_: ImageU8| -> Result<Vec<i32>> { Err(TravError::param("n_segments", "an integer >= 1", 0)) };
        let g = FeatureGrid::new(&f, 2, 4, 2).unwrap();
        assert!(segment_frame(view, &g, &protos, &MatchParams::default(), failing).is_err());
    }

    #[test]
    fn constant_similarity_has_a_defined_answer() {
        let labels = vec![0i32; 16];
        let f = vec![1.0f32; 2 * 2 * 3];
        let g = FeatureGrid::new(&f, 2, 2, 3).unwrap();
        let p = [0.0f32, 1.0, 0.0];
        let protos = Prototypes::new(&p, 1, 3).unwrap();
        let r = match_frame(&labels, 4, 4, &g, &protos, &MatchParams::default()).unwrap();
        assert!(!r.contrast);
        assert_eq!(r.threshold, 1.0);
        assert!(r.mask.iter().all(|&m| !m) && r.similarity.iter().all(|&s| s == 0.0));
    }

    #[test]
    fn same_result_on_any_thread_count() {
        let (h, w) = (61usize, 83usize);
        let labels: Vec<i32> = (0..h * w).map(|i| (((i / w) / 9) * 10 + (i % w) / 9) as i32).collect();
        let f: Vec<f32> = (0..5 * 7 * 16).map(|i| ((i * 7919) % 113) as f32 / 37.0 - 1.4).collect();
        let g = FeatureGrid::new(&f, 5, 7, 16).unwrap();
        let p: Vec<f32> = f[..32].to_vec();
        let protos = Prototypes::new(&p, 2, 16).unwrap();
        for alignment in [Alignment::default(), Alignment::CodeCoverage, Alignment::Bilinear] {
            let params = MatchParams { alignment, ..Default::default() };
            let run = |t: usize| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap();
                let mut r = pool.install(|| match_frame(&labels, h, w, &g, &protos, &params).unwrap());
                r.times = StageTimes::default();
                r
            };
            let one = run(1);
            assert_eq!(one, run(3));
            assert_eq!(one, run(8));
        }
    }

    #[test]
    fn bad_features_are_errors() {
        let labels = vec![0i32; 16];
        let mut f = vec![1.0f32; 12];
        let p = [0.0f32, 1.0, 0.0];
        let protos = Prototypes::new(&p, 1, 3).unwrap();
        f[4] = f32::NAN;
        let g = FeatureGrid::new(&f, 2, 2, 3).unwrap();
        assert!(match_frame(&labels, 4, 4, &g, &protos, &MatchParams::default()).is_err());
        let f = vec![1.0f32; 12];
        let g = FeatureGrid::new(&f, 2, 2, 3).unwrap();
        let p2 = [1.0f32, 0.0];
        let protos2 = Prototypes::new(&p2, 1, 2).unwrap();
        assert!(match_frame(&labels, 4, 4, &g, &protos2, &MatchParams::default()).is_err());
        assert!(match_frame(&labels, 2, 8, &FeatureGrid::new(&f, 4, 1, 3).unwrap(), &protos, &MatchParams::default()).is_err());
    }
}
