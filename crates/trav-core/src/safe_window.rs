//! The safe window: the image rectangle assumed traversable.
//!
//! The generative traversability model (Sapienza & Camilleri, §3 and
//! Table 2) compares every superpixel with a rectangle just in front of the
//! robot, `W/3` wide and `H/8` high, whose top-left corner is at
//! `(W/3, H − H/7)` (the paper's "top left corner at W/3, H/7" is measured
//! from the bottom of the image; it ends just above the bottom rows).

use crate::error::{Result, TravError};

/// A pixel rectangle: columns `x..x + width`, rows `y..y + height`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Rect {
    /// Left column.
    pub x: usize,
    /// Top row.
    pub y: usize,
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
}

impl Rect {
    /// The paper's safe window for an image of `height × width` pixels,
    /// with integer division: `x = W/3`, `y = H − H/7`, `width = W/3`,
    /// `height = H/8` (at 160×120: x 53, y 103, 53 × 15 pixels).
    ///
    /// # Errors
    /// [`TravError::InvalidShape`] when the image is too small for the
    /// window to hold a pixel (fewer than 3 columns or 8 rows).
    pub fn paper_default(height: usize, width: usize) -> Result<Rect> {
        let r = Rect { x: width / 3, y: height - height / 7, width: width / 3, height: height / 8 };
        if r.width == 0 || r.height == 0 {
            return Err(TravError::shape(
                "image",
                "at least 3 columns and 8 rows, so that the safe window (W/3 × H/8) holds a pixel",
                format!("{height}x{width}"),
            ));
        }
        Ok(r)
    }

    /// Number of pixels.
    #[inline]
    pub fn area(&self) -> usize {
        self.width * self.height
    }

    /// True when pixel `(x, y)` lies inside.
    #[inline]
    pub fn contains(&self, x: usize, y: usize) -> bool {
        x >= self.x && x < self.x + self.width && y >= self.y && y < self.y + self.height
    }

    /// Checks that the rectangle is non-empty and lies inside an image of
    /// `height × width` pixels.
    ///
    /// # Errors
    /// [`TravError::InvalidParameter`] naming `safe_window`.
    pub fn validate(&self, height: usize, width: usize) -> Result<()> {
        let got = format!("(x={}, y={}, width={}, height={}) in a {height}x{width} image", self.x, self.y, self.width, self.height);
        if self.width == 0 || self.height == 0 {
            return Err(TravError::param("safe_window", "a rectangle of at least one pixel", got));
        }
        let fits = self.x.checked_add(self.width).is_some_and(|e| e <= width)
            && self.y.checked_add(self.height).is_some_and(|e| e <= height);
        if !fits {
            return Err(TravError::param("safe_window", "a rectangle inside the image", got));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_window_at_160x120() {
        let r = Rect::paper_default(120, 160).unwrap();
        assert_eq!(r, Rect { x: 53, y: 103, width: 53, height: 15 });
        assert!(r.validate(120, 160).is_ok());
        assert_eq!(r.area(), 795);
        let r = Rect::paper_default(480, 640).unwrap();
        assert_eq!(r, Rect { x: 213, y: 412, width: 213, height: 60 });
        assert!(r.y + r.height < 480);
    }

    #[test]
    fn rejects_tiny_images_and_outside_windows() {
        assert!(Rect::paper_default(7, 100).is_err());
        assert!(Rect::paper_default(100, 2).is_err());
        assert!(Rect::paper_default(8, 3).is_ok());
        let r = Rect { x: 150, y: 0, width: 20, height: 5 };
        assert!(r.validate(120, 160).is_err());
        let r = Rect { x: 0, y: 0, width: 0, height: 5 };
        assert!(r.validate(120, 160).is_err());
        let r = Rect { x: usize::MAX, y: 0, width: 2, height: 5 };
        assert!(r.validate(120, 160).is_err());
    }
}
