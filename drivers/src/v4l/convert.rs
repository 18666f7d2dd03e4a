//! Camera pixel formats to the frame types of the device traits: YUYV (BT.601, limited range)
//! and MJPEG to 8-bit RGB, GREY to 8-bit grey RGB, Y16 to 16-bit grey RGB; and the mean level
//! of a frame, which tells when a new exposure is in effect.

use crate::FrameData;

use super::transport::{FourCc, StreamFormat};

/// Why a buffer could not be converted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConvertError {
    #[error("{format} frame of {got} bytes, expected {needed} for {width}x{height}")]
    Short {
        format: &'static str,
        got: usize,
        needed: usize,
        width: u32,
        height: u32,
    },
    #[error("MJPEG frame does not decode: {0}")]
    Jpeg(String),
    #[error("MJPEG frame is {got_w}x{got_h}, the stream is {width}x{height}")]
    JpegSize {
        got_w: u32,
        got_h: u32,
        width: u32,
        height: u32,
    },
}

/// Bytes per line of an uncompressed format: the driver's stride, or the packed width.
fn stride(format: &StreamFormat, bytes_per_pixel: u32) -> usize {
    (format.stride.max(format.width * bytes_per_pixel)) as usize
}

fn check(format: &StreamFormat, data: &[u8], bytes_per_pixel: u32) -> Result<usize, ConvertError> {
    let line = stride(format, bytes_per_pixel);
    let needed = line * (format.height as usize - 1) + (format.width * bytes_per_pixel) as usize;
    if format.height == 0 || data.len() < needed {
        return Err(ConvertError::Short {
            format: format.fourcc.name(),
            got: data.len(),
            needed,
            width: format.width,
            height: format.height,
        });
    }
    Ok(line)
}

fn clamp8(x: f32) -> u8 {
    x.round().clamp(0.0, 255.0) as u8
}

/// BT.601 limited-range YCbCr to RGB.
fn yuv_to_rgb(y: u8, u: u8, v: u8) -> [u8; 3] {
    let c = 1.164_383 * (f32::from(y) - 16.0);
    let d = f32::from(u) - 128.0;
    let e = f32::from(v) - 128.0;
    [
        clamp8(c + 1.596_027 * e),
        clamp8(c - 0.391_762 * d - 0.812_968 * e),
        clamp8(c + 2.017_232 * d),
    ]
}

/// Convert one buffer of `format` into interleaved RGB frame data.
pub fn to_frame_data(format: &StreamFormat, data: &[u8]) -> Result<FrameData, ConvertError> {
    let (w, h) = (format.width as usize, format.height as usize);
    match format.fourcc {
        FourCc::Yuyv => {
            let line = check(format, data, 2)?;
            let mut rgb = Vec::with_capacity(w * h * 3);
            for row in 0..h {
                let r = &data[row * line..row * line + w * 2];
                for x in 0..w {
                    let pair = &r[(x / 2) * 4..(x / 2) * 4 + 4];
                    let y = if x.is_multiple_of(2) {
                        pair[0]
                    } else {
                        pair[2]
                    };
                    rgb.extend_from_slice(&yuv_to_rgb(y, pair[1], pair[3]));
                }
            }
            Ok(FrameData::U8(rgb))
        }
        FourCc::Grey => {
            let line = check(format, data, 1)?;
            let mut rgb = Vec::with_capacity(w * h * 3);
            for row in 0..h {
                for &g in &data[row * line..row * line + w] {
                    rgb.extend_from_slice(&[g, g, g]);
                }
            }
            Ok(FrameData::U8(rgb))
        }
        FourCc::Y16 => {
            let line = check(format, data, 2)?;
            let mut rgb = Vec::with_capacity(w * h * 3);
            for row in 0..h {
                for px in data[row * line..row * line + w * 2].chunks_exact(2) {
                    let g = u16::from_le_bytes([px[0], px[1]]);
                    rgb.extend_from_slice(&[g, g, g]);
                }
            }
            Ok(FrameData::U16(rgb))
        }
        FourCc::Mjpeg => {
            let image = image::load_from_memory_with_format(data, image::ImageFormat::Jpeg)
                .map_err(|e| ConvertError::Jpeg(e.to_string()))?;
            if (image.width(), image.height()) != (format.width, format.height) {
                return Err(ConvertError::JpegSize {
                    got_w: image.width(),
                    got_h: image.height(),
                    width: format.width,
                    height: format.height,
                });
            }
            Ok(FrameData::U8(image.to_rgb8().into_raw()))
        }
    }
}

/// Mean of all samples as a fraction of full scale (0 black, 1 white).
pub fn mean_level(data: &FrameData) -> f64 {
    match data {
        FrameData::U8(v) if !v.is_empty() => {
            v.iter().map(|&x| f64::from(x)).sum::<f64>() / (v.len() as f64 * 255.0)
        }
        FrameData::U16(v) if !v.is_empty() => {
            v.iter().map(|&x| f64::from(x)).sum::<f64>() / (v.len() as f64 * 65535.0)
        }
        _ => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn format(fourcc: FourCc, width: u32, height: u32, stride: u32) -> StreamFormat {
        StreamFormat {
            fourcc,
            width,
            height,
            stride,
        }
    }

    #[test]
    fn yuyv_follows_bt601_limited_range() {
        // Black, white, and pure red (Y 81, U 90, V 240) as a 2x2 frame with a padded stride.
        let data = [
            16, 128, 235, 128, 0, 0, //
            81, 90, 81, 240, 0, 0,
        ];
        let FrameData::U8(rgb) = to_frame_data(&format(FourCc::Yuyv, 2, 2, 6), &data).unwrap()
        else {
            panic!("8-bit output");
        };
        assert_eq!(&rgb[0..3], &[0, 0, 0]);
        assert_eq!(&rgb[3..6], &[255, 255, 255]);
        let red = &rgb[6..9];
        assert!(red[0] >= 250 && red[1] <= 3 && red[2] <= 3, "{red:?}");
        assert_eq!(&rgb[6..9], &rgb[9..12]);
    }

    #[test]
    fn grey_and_y16_replicate_into_rgb() {
        let FrameData::U8(g) = to_frame_data(&format(FourCc::Grey, 2, 1, 0), &[7, 200]).unwrap()
        else {
            panic!()
        };
        assert_eq!(g, vec![7, 7, 7, 200, 200, 200]);
        let data = [0x34, 0x12, 0xFF, 0xFF];
        let FrameData::U16(y) = to_frame_data(&format(FourCc::Y16, 2, 1, 0), &data).unwrap() else {
            panic!()
        };
        assert_eq!(
            y,
            vec![0x1234; 3]
                .into_iter()
                .chain([0xFFFF; 3])
                .collect::<Vec<_>>()
        );
        assert!(
            (mean_level(&FrameData::U16(y)) - (0x1234 as f64 + 65535.0) / 2.0 / 65535.0).abs()
                < 1e-12
        );
    }

    #[test]
    fn mjpeg_decodes_to_the_stream_size() {
        let grey = image::GrayImage::from_pixel(16, 8, image::Luma([100]));
        let mut jpeg = Vec::new();
        image::DynamicImage::ImageLuma8(grey)
            .write_to(
                &mut std::io::Cursor::new(&mut jpeg),
                image::ImageFormat::Jpeg,
            )
            .unwrap();
        let data = to_frame_data(&format(FourCc::Mjpeg, 16, 8, 0), &jpeg).unwrap();
        assert!((mean_level(&data) - 100.0 / 255.0).abs() < 0.01);
        assert!(matches!(
            to_frame_data(&format(FourCc::Mjpeg, 8, 8, 0), &jpeg),
            Err(ConvertError::JpegSize { .. })
        ));
        assert!(matches!(
            to_frame_data(&format(FourCc::Mjpeg, 16, 8, 0), &jpeg[..20]),
            Err(ConvertError::Jpeg(_))
        ));
    }

    #[test]
    fn short_buffers_are_refused() {
        let err = to_frame_data(&format(FourCc::Yuyv, 4, 2, 0), &[0; 10]).unwrap_err();
        assert!(
            matches!(err, ConvertError::Short { needed: 16, .. }),
            "{err}"
        );
    }
}
