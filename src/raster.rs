//! A minimal typed 2D raster (row-major, no padding) for the per-pixel maps that flow between stages:
//! depth (`f32` metres, 0 = invalid), confidences, plane-instance ids, semantic classes.

use serde::{Deserialize, Serialize};

/// Row-major `width × height` grid of `T`; `data[y * width + x]` is pixel (x, y).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Raster<T> {
    width: u32,
    height: u32,
    data: Vec<T>,
}

/// The data length does not match `width × height`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("raster of {width}×{height} needs {expected} values, got {got}")]
pub struct RasterSizeError {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width × height`.
    pub expected: usize,
    /// Length of the data given.
    pub got: usize,
}

impl<T: Clone> Raster<T> {
    /// A raster filled with `value`.
    pub fn filled(width: u32, height: u32, value: T) -> Self {
        Self {
            width,
            height,
            data: vec![value; width as usize * height as usize],
        }
    }
}

impl<T> Raster<T> {
    /// Wraps row-major data, checking its length.
    pub fn from_vec(width: u32, height: u32, data: Vec<T>) -> Result<Self, RasterSizeError> {
        let expected = width as usize * height as usize;
        if data.len() != expected {
            return Err(RasterSizeError {
                width,
                height,
                expected,
                got: data.len(),
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// A raster computed per pixel by `f(x, y)`.
    pub fn from_fn(width: u32, height: u32, mut f: impl FnMut(u32, u32) -> T) -> Self {
        let mut data = Vec::with_capacity(width as usize * height as usize);
        for y in 0..height {
            for x in 0..width {
                data.push(f(x, y));
            }
        }
        Self {
            width,
            height,
            data,
        }
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// `(width, height)`.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// True for a 0-pixel raster.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The row-major pixel data.
    pub fn as_slice(&self) -> &[T] {
        &self.data
    }

    /// The row-major pixel data, mutable.
    pub fn as_mut_slice(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// Consumes the raster, returning its data.
    pub fn into_vec(self) -> Vec<T> {
        self.data
    }

    /// Pixel (x, y); panics outside the raster (an internal bug, not bad input).
    pub fn get(&self, x: u32, y: u32) -> &T {
        &self.data[y as usize * self.width as usize + x as usize]
    }

    /// Mutable pixel (x, y).
    pub fn get_mut(&mut self, x: u32, y: u32) -> &mut T {
        &mut self.data[y as usize * self.width as usize + x as usize]
    }

    /// One row.
    pub fn row(&self, y: u32) -> &[T] {
        let w = self.width as usize;
        &self.data[y as usize * w..(y as usize + 1) * w]
    }
}

/// Depth map: `f32` metres, 0 = invalid.
pub type DepthMap = Raster<f32>;

impl Raster<f32> {
    /// Fraction of pixels with a valid (positive, finite) depth.
    pub fn valid_fraction(&self) -> f64 {
        if self.data.is_empty() {
            return 0.0;
        }
        let valid = self
            .data
            .iter()
            .filter(|d| d.is_finite() && **d > 0.0)
            .count();
        valid as f64 / self.data.len() as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn from_vec_checks_length() {
        assert!(Raster::from_vec(2, 3, vec![0u8; 6]).is_ok());
        let e = Raster::from_vec(2, 3, vec![0u8; 5]).unwrap_err();
        assert_eq!((e.expected, e.got), (6, 5));
    }

    #[test]
    fn indexing_is_row_major() {
        let r = Raster::from_fn(3, 2, |x, y| 10 * y + x);
        assert_eq!(r.as_slice(), &[0, 1, 2, 10, 11, 12]);
        assert_eq!(*r.get(2, 1), 12);
        assert_eq!(r.row(1), &[10, 11, 12]);
    }

    #[test]
    fn valid_fraction_counts_positive_depths() {
        let d = Raster::from_vec(2, 2, vec![0.0, 1.0, f32::NAN, 2.0]).unwrap();
        assert_eq!(d.valid_fraction(), 0.5);
    }
}
