//! # trav-core
//!
//! Pure-Rust kernels for monocular traversability segmentation. Nothing here
//! knows about Python; `crates/trav-py` wraps these functions for NumPy.
//!
//! Data flows one way, and the modules follow that flow:
//!
//! image ([`image`]) → superpixels ([`superpixels`]) → per-region features →
//! scores → mask; [`footprint`] feeds the robot's own path back as supervision.
//! TARTS' matching of backbone features to superpixels is in [`prototype`];
//! the generative model's histograms, G-statistic cues and EM are in
//! [`descriptors`], [`dissimilarity`] and [`generative`] (safe window:
//! [`safe_window`]).
//!
//! Every fallible function returns [`error::TravError`], whose variants name
//! the offending argument and what was expected, so that bindings can turn
//! them into precise Python exceptions instead of panicking. Buffers whose
//! size the input decides are allocated through [`fallible`], so that an
//! input too large for the memory available is
//! [`TravError::OutOfMemory`] rather than an abort of the process.

pub mod buffers;
pub mod color;
pub mod descriptors;
pub mod dissimilarity;
pub mod error;
pub mod fallible;
pub mod footprint;
pub mod gaussian;
pub mod generative;
pub mod image;
pub mod kept;
pub mod labels;
pub mod patch_features;
pub mod prototype;
pub mod safe_window;
pub mod simd;
pub mod superpixels;

pub use error::{Result, TravError};

/// Pixels that one parallel task of a per-pixel pass takes at least, so
/// that a small frame (the generative model's 160×120) runs on the calling
/// thread alone, where waking other threads would cost more than they save.
pub(crate) const MIN_TASK_PIXELS: usize = 1 << 16;

/// Images of fewer pixels than this run on the calling thread alone, with
/// no rayon call that could wake a pool, in Felzenszwalb's segmentation,
/// the descriptors and histograms, the cue matrix (up to 511 regions), EM,
/// the posterior and the painting: that is, the whole generative pipeline
/// of such a frame. Callers that would hand such work to a thread pool can
/// run it in place instead (the Python bindings do).
pub const SEQUENTIAL_PIXELS: usize = MIN_TASK_PIXELS;
pub use image::ImageU8;
