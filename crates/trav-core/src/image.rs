//! Borrowed views of 8-bit images, the input type of every kernel.
//!
//! Pixels are stored row-major and channel-interleaved (the NumPy `H×W×C`
//! C-contiguous layout), so a view over a NumPy array costs nothing.

use crate::error::{Result, TravError};

/// A borrowed, row-major, interleaved 8-bit image with 1 (grey) or 3 (RGB)
/// channels.
#[derive(Debug, Clone, Copy)]
pub struct ImageU8<'a> {
    data: &'a [u8],
    width: usize,
    height: usize,
    channels: usize,
}

impl<'a> ImageU8<'a> {
    /// Wraps `data` (length `height * width * channels`) as an image.
    ///
    /// # Errors
    /// [`TravError::InvalidShape`] when the image is empty, when `channels`
    /// is not 1 or 3, or when the buffer length does not match.
    pub fn new(data: &'a [u8], height: usize, width: usize, channels: usize) -> Result<Self> {
        if channels != 1 && channels != 3 {
            return Err(TravError::shape(
                "image",
                "1 (grey) or 3 (RGB) channels",
                format!("{channels} channels"),
            ));
        }
        if width == 0 || height == 0 {
            return Err(TravError::shape(
                "image",
                "a non-empty image",
                format!("{height}x{width}"),
            ));
        }
        let expected = height
            .checked_mul(width)
            .and_then(|n| n.checked_mul(channels))
            .ok_or_else(|| TravError::shape("image", "a size that fits in memory", format!("{height}x{width}x{channels}")))?;
        if data.len() != expected {
            return Err(TravError::shape(
                "image",
                format!("{expected} bytes for {height}x{width}x{channels}"),
                format!("{} bytes", data.len()),
            ));
        }
        Ok(Self { data, width, height, channels })
    }

    /// Image width in pixels.
    #[inline]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Image height in pixels.
    #[inline]
    pub fn height(&self) -> usize {
        self.height
    }

    /// Number of channels (1 or 3).
    #[inline]
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// Number of pixels, `width * height`.
    #[inline]
    pub fn len(&self) -> usize {
        self.width * self.height
    }

    /// Always false: empty images are rejected by [`ImageU8::new`].
    #[inline]
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The raw interleaved bytes.
    #[inline]
    pub fn data(&self) -> &'a [u8] {
        self.data
    }

    /// The bytes of row `y`.
    #[inline]
    pub fn row(&self, y: usize) -> &'a [u8] {
        let n = self.width * self.channels;
        &self.data[y * n..(y + 1) * n]
    }

    /// The channels of pixel `(x, y)`.
    #[inline]
    pub fn pixel(&self, x: usize, y: usize) -> &'a [u8] {
        let i = (y * self.width + x) * self.channels;
        &self.data[i..i + self.channels]
    }

    /// True for a 3-channel image.
    #[inline]
    pub fn is_rgb(&self) -> bool {
        self.channels == 3
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_shapes() {
        let buf = [0u8; 12];
        assert!(ImageU8::new(&buf, 2, 2, 3).is_ok());
        assert!(ImageU8::new(&buf, 2, 2, 2).is_err());
        assert!(ImageU8::new(&buf, 0, 4, 3).is_err());
        assert!(ImageU8::new(&buf, 2, 3, 3).is_err());
        let img = ImageU8::new(&buf, 2, 2, 3).unwrap();
        assert_eq!(img.pixel(1, 1).len(), 3);
        assert_eq!(img.row(1).len(), 6);
    }
}
