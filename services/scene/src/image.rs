//! 8-bit grey images: the renderer's output and the AprilTag detector's input. Decoding image
//! files and camera frames into one is apprentice-perception's (`apprentice_perception::image`).

use crate::error::BufferSizeError;

/// A grey image, row-major, no padding (stride = width).
#[derive(Clone, PartialEq, Eq)]
pub struct GrayImage {
    width: usize,
    height: usize,
    data: Vec<u8>,
}

impl std::fmt::Debug for GrayImage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "GrayImage({}x{})", self.width, self.height)
    }
}

impl GrayImage {
    /// An image filled with one value.
    pub fn filled(width: usize, height: usize, value: u8) -> Self {
        Self {
            width,
            height,
            data: vec![value; width * height],
        }
    }

    /// Wrap a row-major buffer of exactly `width * height` bytes.
    pub fn from_vec(width: usize, height: usize, data: Vec<u8>) -> Result<Self, BufferSizeError> {
        let needed = width * height;
        if data.len() != needed {
            return Err(BufferSizeError {
                width,
                height,
                len: data.len(),
                needed,
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Copy a buffer with row stride `stride >= width` (bytes per row).
    pub fn from_strided(
        width: usize,
        height: usize,
        stride: usize,
        data: &[u8],
    ) -> Result<Self, BufferSizeError> {
        let needed = if height == 0 {
            0
        } else {
            stride * (height - 1) + width
        };
        if stride < width || data.len() < needed {
            return Err(BufferSizeError {
                width,
                height,
                len: data.len(),
                needed,
            });
        }
        let mut out = Vec::with_capacity(width * height);
        for row in 0..height {
            out.extend_from_slice(&data[row * stride..row * stride + width]);
        }
        Ok(Self {
            width,
            height,
            data: out,
        })
    }

    /// Convert interleaved RGB (3 bytes per pixel) to grey with the integer BT.601 luma weights
    /// (the Y of JPEG): `(77 R + 150 G + 29 B + 128) >> 8`.
    pub fn from_rgb(width: usize, height: usize, rgb: &[u8]) -> Result<Self, BufferSizeError> {
        let needed = width * height * 3;
        if rgb.len() != needed {
            return Err(BufferSizeError {
                width,
                height,
                len: rgb.len(),
                needed,
            });
        }
        let data = rgb
            .chunks_exact(3)
            .map(|p| luma(p[0], p[1], p[2]))
            .collect();
        Ok(Self {
            width,
            height,
            data,
        })
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// Row-major pixels, `width * height` bytes.
    pub fn as_bytes(&self) -> &[u8] {
        &self.data
    }

    pub fn into_vec(self) -> Vec<u8> {
        self.data
    }

    /// Pixel at column `u`, row `v`; `None` outside the image.
    pub fn get(&self, u: usize, v: usize) -> Option<u8> {
        if u < self.width && v < self.height {
            self.data.get(v * self.width + u).copied()
        } else {
            None
        }
    }

    /// Encode as binary PGM (P5, maxval 255).
    pub fn to_pgm(&self) -> Vec<u8> {
        let mut out = format!("P5\n{} {}\n255\n", self.width, self.height).into_bytes();
        out.extend_from_slice(&self.data);
        out
    }
}

/// BT.601 luma of one RGB pixel, integer weights `(77 R + 150 G + 29 B + 128) >> 8`.
pub fn luma(r: u8, g: u8, b: u8) -> u8 {
    let y = (77 * u32::from(r) + 150 * u32::from(g) + 29 * u32::from(b) + 128) >> 8;
    // 77 + 150 + 29 = 256, so y <= 255.
    y.min(255) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buffer_sizes_are_checked() {
        assert_eq!(
            GrayImage::from_vec(2, 2, vec![0; 3]),
            Err(BufferSizeError {
                width: 2,
                height: 2,
                len: 3,
                needed: 4
            })
        );
        assert!(matches!(
            GrayImage::from_strided(2, 2, 1, &[0; 8]),
            Err(BufferSizeError { needed: 3, .. })
        ));
        let img = GrayImage::from_vec(3, 2, vec![0, 1, 2, 250, 254, 255]).unwrap();
        assert_eq!(img.get(2, 1), Some(255));
        assert_eq!(img.get(3, 0), None);
        assert_eq!(&img.to_pgm()[..11], b"P5\n3 2\n255\n");
    }

    #[test]
    fn rgb_to_luma_weights() {
        let img = GrayImage::from_rgb(3, 1, &[255, 0, 0, 0, 255, 0, 255, 255, 255]).unwrap();
        assert_eq!(img.as_bytes(), &[77, 149, 255]);
    }

    #[test]
    fn strided_copy_drops_padding() {
        let img = GrayImage::from_strided(2, 2, 4, &[1, 2, 9, 9, 3, 4]).unwrap();
        assert_eq!(img.as_bytes(), &[1, 2, 3, 4]);
    }
}
