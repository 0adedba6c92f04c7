//! Camera images into [`GrayImage`] (the detector's input, apprentice-scene's type): PGM/PPM,
//! PNG and JPEG files, and bot_core `image_t` frames.

use crate::error::ImageError;
use apprentice_scene::image::luma;
use apprentice_scene::{BufferSizeError, GrayImage};
use std::path::Path;

/// The default limit on an image's declared decoded size, in bytes: 48 MiB. A 4K camera frame
/// at 4 bytes a pixel (4096 x 2160 x 4 = 35,389,440 bytes, 33.75 MiB) fits with 42 % to spare;
/// a PNG or JPEG whose header declares more is refused ([`ImageError::TooLarge`]) before any
/// pixel buffer is allocated. `--max-image-bytes` of `apprentice-perception` and
/// `apprentice perceive` changes it.
pub const DEFAULT_MAX_IMAGE_BYTES: usize = 48 << 20;

/// Read a PGM/PPM (binary P5/P6, 8-bit), PNG or JPEG file as grey, with the default size limit
/// ([`DEFAULT_MAX_IMAGE_BYTES`]).
pub fn open(path: impl AsRef<Path>) -> Result<GrayImage, ImageError> {
    open_limited(path, DEFAULT_MAX_IMAGE_BYTES)
}

/// [`open`] refusing an image whose header declares more than `max_bytes` decoded bytes.
pub fn open_limited(path: impl AsRef<Path>, max_bytes: usize) -> Result<GrayImage, ImageError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| ImageError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    decode_limited(&bytes, max_bytes)
}

/// Decode PGM/PPM, PNG or JPEG bytes (format from the magic number) with the default size limit.
/// Colour is reduced to luma; JPEG is decoded straight to its Y plane.
pub fn decode(bytes: &[u8]) -> Result<GrayImage, ImageError> {
    decode_limited(bytes, DEFAULT_MAX_IMAGE_BYTES)
}

/// [`decode`] refusing an image whose header declares more than `max_bytes` decoded bytes
/// (width x height x the decoder's bytes per pixel: PNG's output buffer after expansion, JPEG's
/// components, PNM's channels), checked before any pixel buffer is allocated.
pub fn decode_limited(bytes: &[u8], max_bytes: usize) -> Result<GrayImage, ImageError> {
    match bytes {
        [b'P', b'5' | b'6', ..] => decode_pnm(bytes, max_bytes),
        [0x89, b'P', b'N', b'G', ..] => decode_png(bytes, max_bytes),
        [0xff, 0xd8, ..] => decode_jpeg(bytes, max_bytes),
        _ => Err(ImageError::UnknownFormat {
            magic: bytes.iter().take(4).copied().collect(),
        }),
    }
}

/// Convert a camera frame as carried by bot_core `image_t` (`width`, `height`, `row_stride`,
/// `pixelformat`, `data`): GRAY, RGB, BGR, RGBA, BGRA and MJPEG (JPEG bytes) are supported.
/// The default size limit applies ([`from_camera_frame_limited`]).
pub fn from_camera_frame(
    width: usize,
    height: usize,
    row_stride: usize,
    pixelformat: i32,
    data: &[u8],
) -> Result<GrayImage, ImageError> {
    from_camera_frame_limited(
        width,
        height,
        row_stride,
        pixelformat,
        data,
        DEFAULT_MAX_IMAGE_BYTES,
    )
}

/// [`from_camera_frame`] refusing a frame that declares more than `max_bytes` (width x height x
/// bytes per pixel; for MJPEG, what the JPEG header declares) before converting or decoding it.
pub fn from_camera_frame_limited(
    width: usize,
    height: usize,
    row_stride: usize,
    pixelformat: i32,
    data: &[u8],
    max_bytes: usize,
) -> Result<GrayImage, ImageError> {
    let channels = match pixelformat {
        pixel_format::GRAY => 1,
        pixel_format::RGB | pixel_format::BGR => 3,
        pixel_format::RGBA | pixel_format::BGRA => 4,
        pixel_format::MJPEG => {
            let img = decode_jpeg(data, max_bytes)?;
            if (img.width(), img.height()) != (width, height) {
                return Err(ImageError::Unsupported {
                    what: format!(
                        "JPEG is {}x{}, message says {width}x{height}",
                        img.width(),
                        img.height()
                    ),
                });
            }
            return Ok(img);
        }
        other => {
            return Err(ImageError::Unsupported {
                what: format!("image_t pixelformat {other}"),
            })
        }
    };
    check_declared("image_t", width, height, channels, max_bytes)?;
    let row_bytes = width * channels;
    let needed = if height == 0 {
        0
    } else {
        row_stride * (height - 1) + row_bytes
    };
    if row_stride < row_bytes || data.len() < needed {
        return Err(BufferSizeError {
            width,
            height,
            len: data.len(),
            needed,
        }
        .into());
    }
    if channels == 1 {
        return Ok(GrayImage::from_strided(width, height, row_stride, data)?);
    }
    let bgr = matches!(pixelformat, pixel_format::BGR | pixel_format::BGRA);
    let mut out = Vec::with_capacity(width * height);
    for v in 0..height {
        let row = &data[v * row_stride..v * row_stride + row_bytes];
        for p in row.chunks_exact(channels) {
            let (r, g, b) = if bgr {
                (p[2], p[1], p[0])
            } else {
                (p[0], p[1], p[2])
            };
            out.push(luma(r, g, b));
        }
    }
    Ok(GrayImage::from_vec(width, height, out)?)
}

/// bot_core `image_t` pixel format codes (the Camunits FourCC values) that the converter accepts.
pub mod pixel_format {
    pub const GRAY: i32 = 1497715271;
    pub const RGB: i32 = 859981650;
    pub const BGR: i32 = 861030210;
    pub const RGBA: i32 = 876758866;
    pub const BGRA: i32 = 877807426;
    pub const MJPEG: i32 = 1196444237;
}

/// Refuse an image whose declared `width x height x bytes_per_pixel` exceeds `max_bytes`.
fn check_declared(
    format: &'static str,
    width: usize,
    height: usize,
    bytes_per_pixel: usize,
    max_bytes: usize,
) -> Result<(), ImageError> {
    let bytes = width as u128 * height as u128 * bytes_per_pixel as u128;
    if bytes > max_bytes as u128 {
        return Err(ImageError::TooLarge {
            format,
            width,
            height,
            bytes,
            limit: max_bytes,
        });
    }
    Ok(())
}

fn decode_pnm(bytes: &[u8], max_bytes: usize) -> Result<GrayImage, ImageError> {
    let channels = if bytes.get(1) == Some(&b'6') { 3 } else { 1 };
    // Header: magic, width, height, maxval, separated by whitespace; '#' comments to end of line;
    // exactly one whitespace byte before the raster.
    let mut pos = 2;
    let mut fields = [0usize; 3];
    for field in &mut fields {
        loop {
            match bytes.get(pos) {
                Some(b'#') => {
                    while let Some(&c) = bytes.get(pos) {
                        pos += 1;
                        if c == b'\n' {
                            break;
                        }
                    }
                }
                Some(c) if c.is_ascii_whitespace() => pos += 1,
                Some(_) => break,
                None => {
                    return Err(ImageError::PnmHeader {
                        reason: "header ends early",
                    })
                }
            }
        }
        let start = pos;
        while bytes.get(pos).is_some_and(u8::is_ascii_digit) {
            pos += 1;
        }
        let text = std::str::from_utf8(&bytes[start..pos]).map_err(|_| ImageError::PnmHeader {
            reason: "non-ASCII number",
        })?;
        *field = text.parse().map_err(|_| ImageError::PnmHeader {
            reason: "expected a decimal number",
        })?;
    }
    if !bytes.get(pos).is_some_and(u8::is_ascii_whitespace) {
        return Err(ImageError::PnmHeader {
            reason: "no whitespace after maxval",
        });
    }
    pos += 1;
    let [width, height, maxval] = fields;
    check_declared("PNM", width, height, channels, max_bytes)?;
    if maxval != 255 {
        return Err(ImageError::Unsupported {
            what: format!("PNM maxval {maxval} (only 255 is supported)"),
        });
    }
    let needed = width
        .checked_mul(height)
        .and_then(|n| n.checked_mul(channels))
        .ok_or(ImageError::PnmHeader {
            reason: "image dimensions overflow",
        })?;
    let raster = &bytes[pos..];
    if raster.len() < needed {
        return Err(ImageError::PnmTruncated {
            needed,
            available: raster.len(),
        });
    }
    let raster = &raster[..needed];
    if channels == 3 {
        Ok(GrayImage::from_rgb(width, height, raster)?)
    } else {
        Ok(GrayImage::from_vec(width, height, raster.to_vec())?)
    }
}

fn decode_png(bytes: &[u8], max_bytes: usize) -> Result<GrayImage, ImageError> {
    let png_err = |e: png::DecodingError| ImageError::Png {
        message: e.to_string(),
    };
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    // Expand palettes and low bit depths to 8 bits; strip 16-bit to 8.
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    // read_info reads the chunks up to the first IDAT: the header, not the pixels.
    let mut reader = decoder.read_info().map_err(png_err)?;
    let (declared_w, declared_h) = reader.info().size();
    let (declared_w, declared_h) = (declared_w as usize, declared_h as usize);
    let Some(size) = reader.output_buffer_size() else {
        // The output size overflows usize: far over any limit.
        return Err(ImageError::TooLarge {
            format: "PNG",
            width: declared_w,
            height: declared_h,
            bytes: u128::from(u64::MAX),
            limit: max_bytes,
        });
    };
    if size > max_bytes {
        return Err(ImageError::TooLarge {
            format: "PNG",
            width: declared_w,
            height: declared_h,
            bytes: size as u128,
            limit: max_bytes,
        });
    }
    let mut buf = vec![0u8; size];
    let info = reader.next_frame(&mut buf).map_err(png_err)?;
    let (width, height) = (info.width as usize, info.height as usize);
    let pixels = &buf[..info.buffer_size()];
    let stride = info.line_size;
    let row_pixels = |row: usize| &pixels[row * stride..row * stride + stride];
    let mut data = Vec::with_capacity(width * height);
    let step = match info.color_type {
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Indexed => {
            return Err(ImageError::Unsupported {
                what: "indexed PNG after expansion".to_string(),
            })
        }
    };
    for row in 0..height {
        for p in row_pixels(row).chunks_exact(step).take(width) {
            data.push(if step >= 3 {
                luma(p[0], p[1], p[2])
            } else {
                p[0]
            });
        }
    }
    Ok(GrayImage::from_vec(width, height, data)?)
}

fn decode_jpeg(bytes: &[u8], max_bytes: usize) -> Result<GrayImage, ImageError> {
    use zune_jpeg::zune_core::bytestream::ZCursor;
    use zune_jpeg::zune_core::colorspace::ColorSpace;
    use zune_jpeg::zune_core::options::DecoderOptions;
    let jpeg_err = |e: zune_jpeg::errors::DecodeErrors| ImageError::Jpeg {
        message: format!("{e:?}"),
    };
    // zune's own side limits (16384 by default) are lifted to the format's maximum so that the
    // byte limit below decides, with its named error.
    let options = DecoderOptions::default()
        .jpeg_set_out_colorspace(ColorSpace::Luma)
        .set_max_width(usize::from(u16::MAX))
        .set_max_height(usize::from(u16::MAX));
    let mut decoder = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(bytes), options);
    decoder.decode_headers().map_err(jpeg_err)?;
    let info = decoder.info().ok_or(ImageError::Jpeg {
        message: "no image header".to_string(),
    })?;
    let (width, height) = (usize::from(info.width), usize::from(info.height));
    // The decoder keeps a plane per component (progressive JPEG: all of them at once).
    check_declared(
        "JPEG",
        width,
        height,
        usize::from(info.components.max(1)),
        max_bytes,
    )?;
    let size = decoder.output_buffer_size().ok_or(ImageError::Jpeg {
        message: "no output size".to_string(),
    })?;
    let mut data = vec![0u8; size];
    decoder.decode_into(&mut data).map_err(jpeg_err)?;
    if data.len() != width * height {
        return Err(ImageError::Unsupported {
            what: format!("JPEG decoded to {} bytes for {width}x{height}", data.len()),
        });
    }
    Ok(GrayImage::from_vec(width, height, data)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pgm_round_trip_with_comment() {
        let img = GrayImage::from_vec(3, 2, vec![0, 1, 2, 250, 254, 255]).unwrap();
        let pgm = img.to_pgm();
        assert_eq!(&pgm[..11], b"P5\n3 2\n255\n");
        assert_eq!(decode(&pgm).unwrap(), img);
        let commented = b"P5 # made by hand\n3\n2 255\n\x00\x01\x02\xfa\xfe\xff".to_vec();
        assert_eq!(decode(&commented).unwrap(), img);
    }

    #[test]
    fn errors_name_the_problem() {
        assert!(matches!(
            decode(b"GIF89a"),
            Err(ImageError::UnknownFormat { .. })
        ));
        assert!(matches!(
            decode(b"P5\n4 4\n255\n\x00\x01"),
            Err(ImageError::PnmTruncated {
                needed: 16,
                available: 2
            })
        ));
        assert!(matches!(
            decode(b"P5\n4 4\n65535\n"),
            Err(ImageError::Unsupported { .. })
        ));
        // A PPM raster converts to luma with the scene crate's weights.
        let ppm = b"P6\n1 1\n255\n\xff\x00\x00";
        assert_eq!(decode(ppm).unwrap().as_bytes(), &[77]);
    }

    #[test]
    fn camera_frames() {
        let gray = from_camera_frame(2, 2, 3, pixel_format::GRAY, &[1, 2, 0, 3, 4]);
        assert_eq!(gray.unwrap().as_bytes(), &[1, 2, 3, 4]);
        let rgb = [255, 0, 0, 0, 0, 255];
        let a = from_camera_frame(2, 1, 6, pixel_format::RGB, &rgb).unwrap();
        let b = from_camera_frame(2, 1, 6, pixel_format::BGR, &rgb).unwrap();
        assert_eq!(a.as_bytes(), &[77, 29]);
        assert_eq!(b.as_bytes(), &[29, 77]);
        assert!(matches!(
            from_camera_frame(2, 2, 2, pixel_format::GRAY, &[0; 3]),
            Err(ImageError::BufferSize(BufferSizeError { needed: 4, .. }))
        ));
        assert!(matches!(
            from_camera_frame(2, 2, 2, 1498831189, &[0; 8]),
            Err(ImageError::Unsupported { .. })
        ));
    }
}
