//! Prototype matching of TARTS (Shi & Zeng 2026, §3.3–3.4): a reference
//! prototype, patch-level alignment of the backbone's feature grid to
//! superpixels, cosine similarity, adaptive thresholds.
//!
//! One idea per module, in the order data flows:
//!
//! * [`grid`]: the `h × w × D` feature grid and its geometry over the image;
//! * [`reference`](mod@reference): the prototype `p₀` (eq. 2), or several by k-means;
//! * [`alignment`]: superpixel features from patches (coverage rule, the
//!   authors' code rule, bilinear upsampling; Table 4);
//! * [`similarity`]: cosine similarity, min–max normalised;
//! * [`threshold`]: median, mean, Otsu, valley-emphasis Otsu (Table 3);
//! * painting per-superpixel values onto pixels: [`crate::labels::paint`];
//! * [`segment`]: all of the above for one frame, in one call, optionally
//!   after the superpixels ([`segment_frame`]).

pub mod alignment;
pub mod grid;
pub mod reference;
pub mod segment;
pub mod similarity;
pub mod threshold;

pub use alignment::Alignment;
pub use grid::{FeatureGrid, PatchGrid};
pub use segment::{match_frame, segment_frame, FrameMatch, MatchParams, StageTimes};
pub use similarity::Prototypes;
pub use threshold::{ThresholdMethod, Weighting};
