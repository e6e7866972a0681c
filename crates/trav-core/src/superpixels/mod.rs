//! Over-segmentation of an image into superpixels.
//!
//! Both methods return a row-major `height × width` label map, contiguous
//! from 0 (see [`crate::labels`]).

pub mod connectivity;
pub mod edge_order;
pub mod felzenszwalb;
pub mod grid_graph;
pub mod runs;
pub mod slic;
pub mod union_find;
