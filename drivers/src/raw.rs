//! Decoding of camera RAW files (CR2, CR3, NEF, ARW, DNG and the rest rawler knows) into linear
//! photosite values with the black and white levels applied (feature `raw`, through rawler).
//!
//! `decode` gives the Bayer mosaic cropped to the sensor's active area, each photosite scaled
//! by (value − black) / (white − black) with the levels of its CFA position; `half_size_rgb`
//! bins each 2×2 cell into one RGB pixel. Only 2×2 Bayer patterns (RGGB, BGGR, GRBG, GBRG) are
//! handled: X-Trans, four-colour and monochrome sensors are refused with `RawError::Unsupported`.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;

use rawler::decoders::RawDecodeParams;
use rawler::rawimage::{RawImage, RawImageData, RawPhotometricInterpretation};
use rawler::rawsource::RawSource;
use rawler::{CFA, RawlerError};

use crate::DownloadedFile;

/// Why a RAW file could not be decoded; `file` is the name the file came with.
#[derive(Debug, thiserror::Error)]
pub enum RawError {
    /// rawler does not know the format or camera, or the sensor is not a 2×2 Bayer mosaic.
    #[error("{file}: unsupported RAW file: {message}")]
    Unsupported { file: String, message: String },
    /// The file is truncated or its contents are inconsistent.
    #[error("{file}: corrupt RAW file: {message}")]
    Corrupt { file: String, message: String },
}

/// Why `write_dng` could not write a mosaic.
#[derive(Debug, thiserror::Error)]
#[error("writing a DNG: {0}")]
pub struct DngWriteError(pub String);

/// Colour of the filter over one photosite.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CfaColor {
    Red = 0,
    Green = 1,
    Blue = 2,
}

/// A decoded Bayer mosaic: one normalised value per photosite, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct RawMosaic {
    pub width: u32,
    pub height: u32,
    /// Filter colours of the 2×2 cell at the top-left corner, row-major: (0,0), (1,0), (0,1),
    /// (1,1) as (x, y); the pattern repeats over the mosaic.
    pub pattern: [CfaColor; 4],
    /// (value − black) / (white − black) per photosite: 0 at black, 1 at saturation; noise
    /// can make dark values slightly negative (kept, so averages of dark frames stay unbiased).
    pub values: Vec<f32>,
    /// Black level (DN) of each CFA position of the top-left cell, row-major as `pattern`.
    pub black: [f32; 4],
    /// White (saturation) level (DN) of each CFA position, row-major as `pattern`.
    pub white: [f32; 4],
}

/// Linear RGB at half the mosaic's size, row-major, from `RawMosaic::half_size_rgb`.
#[derive(Debug, Clone, PartialEq)]
pub struct HalfSizeRgb {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[f32; 3]>,
}

impl RawMosaic {
    /// Filter colour of the photosite at (x, y).
    pub fn color_at(&self, x: u32, y: u32) -> CfaColor {
        self.pattern[cell_index(x as usize, y as usize)]
    }

    /// Normalised value of the photosite at (x, y).
    pub fn value(&self, x: u32, y: u32) -> f32 {
        self.values[y as usize * self.width as usize + x as usize]
    }

    /// Bin each 2×2 cell into one pixel: its red and blue photosites, and the mean of its two
    /// greens. No interpolation, so no demosaicking artefacts; an odd last row or column is
    /// dropped.
    pub fn half_size_rgb(&self) -> HalfSizeRgb {
        let (width, height) = (self.width / 2, self.height / 2);
        let mut pixels = Vec::with_capacity(width as usize * height as usize);
        for cy in 0..height {
            for cx in 0..width {
                let mut rgb = [0.0f32; 3];
                for (i, color) in self.pattern.iter().enumerate() {
                    let v = self.value(2 * cx + (i as u32 & 1), 2 * cy + (i as u32 >> 1));
                    match color {
                        CfaColor::Red => rgb[0] = v,
                        CfaColor::Green => rgb[1] += 0.5 * v,
                        CfaColor::Blue => rgb[2] = v,
                    }
                }
                pixels.push(rgb);
            }
        }
        HalfSizeRgb {
            width,
            height,
            pixels,
        }
    }
}

/// Linear RGB in 16-bit DN, interleaved and row-major, from `RawMosaic::linear_rgb16`; `black`
/// and `white` are the levels the values refer to, `bit_depth` the bits `white` needs.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearRgb16 {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u16>,
    pub black: f64,
    pub white: f64,
    pub bit_depth: u32,
}

/// Below this span between the levels (float DNGs scaled to 1.0), 16-bit frames use 0 and
/// 65535 instead, so that quantisation keeps the values.
const MIN_DN_SPAN: f64 = 255.0;

impl RawMosaic {
    /// Bilinear demosaicking at full size, centred on the mosaic and cut to `size` (at an even
    /// offset), or None when the mosaic is smaller: each photosite keeps its own colour, and a
    /// missing colour is the mean of that colour's photosites among its 8 neighbours. Values are
    /// DN again against one black level (the mean of the cell's) and one white level (the
    /// lowest), so a file whose levels agree gives back its own DN.
    pub fn linear_rgb16(&self, size: (u32, u32)) -> Option<LinearRgb16> {
        let (width, height) = size;
        if width > self.width || height > self.height {
            return None;
        }
        let x0 = ((self.width - width) / 2) & !1;
        let y0 = ((self.height - height) / 2) & !1;
        let mut black = f64::from(self.black.iter().sum::<f32>() / 4.0).round();
        let mut white = f64::from(self.white.iter().copied().fold(f32::INFINITY, f32::min)).round();
        if white - black < MIN_DN_SPAN {
            (black, white) = (0.0, f64::from(u16::MAX));
        }
        let to_dn = |v: f32| {
            (black + f64::from(v) * (white - black))
                .round()
                .clamp(0.0, 65535.0) as u16
        };
        let (w, h) = (self.width as i64, self.height as i64);
        let mut data = Vec::with_capacity(width as usize * height as usize * 3);
        for y in y0..y0 + height {
            for x in x0..x0 + width {
                let own = self.color_at(x, y);
                let mut sum = [0.0f32; 3];
                let mut count = [0u32; 3];
                for (dx, dy) in NEIGHBOURS {
                    let (nx, ny) = (i64::from(x) + dx, i64::from(y) + dy);
                    if nx < 0 || ny < 0 || nx >= w || ny >= h {
                        continue;
                    }
                    let c = self.color_at(nx as u32, ny as u32) as usize;
                    sum[c] += self.value(nx as u32, ny as u32);
                    count[c] += 1;
                }
                for c in [CfaColor::Red, CfaColor::Green, CfaColor::Blue] {
                    let i = c as usize;
                    let v = if c == own {
                        self.value(x, y)
                    } else if count[i] > 0 {
                        sum[i] / count[i] as f32
                    } else {
                        0.0
                    };
                    data.push(to_dn(v));
                }
            }
        }
        Some(LinearRgb16 {
            width,
            height,
            data,
            black,
            white,
            bit_depth: (u32::BITS - (white as u32).leading_zeros()).clamp(1, 16),
        })
    }
}

/// The 8 neighbours of a photosite, as (dx, dy).
const NEIGHBOURS: [(i64, i64); 8] = [
    (-1, -1),
    (0, -1),
    (1, -1),
    (-1, 0),
    (1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];

/// Decode a file downloaded from a camera (see `decode`).
pub fn decode_downloaded(file: &DownloadedFile) -> Result<RawMosaic, RawError> {
    decode(&file.name, &file.data)
}

/// Decode the RAW file `bytes` (named `file` in errors and logs) to its normalised mosaic.
/// rawler panics on some malformed input; that is caught and answered as `Corrupt`.
pub fn decode(file: &str, bytes: &[u8]) -> Result<RawMosaic, RawError> {
    if let Some(message) = tiff_truncation(bytes) {
        return Err(RawError::Corrupt {
            file: file.to_string(),
            message,
        });
    }
    let source = RawSource::new_from_shared_vec(Arc::new(bytes.to_vec())).with_path(file);
    let decoded = catch_unwind(AssertUnwindSafe(|| {
        rawler::decode(&source, &RawDecodeParams::default())
    }));
    let image = match decoded {
        Ok(Ok(image)) => image,
        Ok(Err(RawlerError::Unsupported {
            what, make, model, ..
        })) => {
            let camera = format!("{make} {model}");
            let message = match camera.trim() {
                "" => what,
                camera => format!("{what} (camera {camera})"),
            };
            return Err(RawError::Unsupported {
                file: file.to_string(),
                message,
            });
        }
        Ok(Err(RawlerError::DecoderFailed(message))) => {
            return Err(RawError::Corrupt {
                file: file.to_string(),
                message,
            });
        }
        Err(panic) => {
            let message = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "the decoder panicked".to_string());
            return Err(RawError::Corrupt {
                file: file.to_string(),
                message: format!("the decoder failed: {message}"),
            });
        }
    };
    let mosaic = normalise(file, &image)?;
    tracing::debug!(
        file,
        make = %image.clean_make,
        model = %image.clean_model,
        width = mosaic.width,
        height = mosaic.height,
        black = ?mosaic.black,
        white = ?mosaic.white,
        "decoded RAW file"
    );
    Ok(mosaic)
}

/// Where a TIFF-based RAW file (CR2, NEF, ARW, DNG) points past its end — a directory, a
/// tag's value, or image strips or tiles — in its directory chain and sub-directories; None for
/// files that are whole, or not TIFF. rawler drops tags it cannot read and decodes the rest, so
/// a download cut short would otherwise decode with wrong levels or crop.
fn tiff_truncation(bytes: &[u8]) -> Option<String> {
    let little = match bytes.get(..4)? {
        b"II*\0" => true,
        b"MM\0*" => false,
        _ => return None,
    };
    let len = bytes.len() as u64;
    let word = |at: u64, n: usize| -> Option<u64> {
        let b = bytes.get(usize::try_from(at).ok()?..)?.get(..n)?;
        let fold = |acc: u64, &byte: &u8| (acc << 8) | u64::from(byte);
        Some(if little {
            b.iter().rev().fold(0, fold)
        } else {
            b.iter().fold(0, fold)
        })
    };
    let past = |what: String, end: u64| {
        format!("truncated: {what} ends at byte {end} of a {len}-byte file")
    };
    let mut pending = vec![word(4, 4)?];
    let mut seen = std::collections::HashSet::new();
    while let Some(dir) = pending.pop() {
        if dir == 0 || !seen.insert(dir) || seen.len() > 256 {
            continue;
        }
        let Some(count) = word(dir, 2) else {
            return Some(past(format!("the directory at byte {dir}"), dir + 2));
        };
        let next_at = dir + 2 + 12 * count;
        if next_at + 4 > len {
            return Some(past(format!("the directory at byte {dir}"), next_at + 4));
        }
        let (mut offsets, mut counts) = (Vec::new(), Vec::new());
        for entry in (0..count).map(|i| dir + 2 + 12 * i) {
            let (tag, kind, n) = (word(entry, 2)?, word(entry + 2, 2)?, word(entry + 4, 4)?);
            let unit = match kind {
                1 | 2 | 6 | 7 => 1,
                3 | 8 => 2,
                4 | 9 | 11 | 13 => 4,
                5 | 10 | 12 => 8,
                _ => continue,
            };
            let at = if unit * n > 4 {
                word(entry + 8, 4)?
            } else {
                entry + 8
            };
            if at + unit * n > len {
                return Some(past(format!("tag {tag}"), at + unit * n));
            }
            let values = || (0..n).filter_map(move |i| word(at + i * unit, unit as usize));
            match tag {
                273 | 324 => offsets.extend(values()),
                279 | 325 => counts.extend(values()),
                330 => pending.extend(values()),
                _ => {}
            }
        }
        if let Some(end) = offsets.iter().zip(&counts).map(|(o, c)| o + c).max()
            && end > len
        {
            return Some(past(
                format!("the image data of the directory at byte {dir}"),
                end,
            ));
        }
        pending.push(word(next_at, 4)?);
    }
    None
}

/// Index of (x, y) in a row-major 2×2 cell.
fn cell_index(x: usize, y: usize) -> usize {
    (y & 1) * 2 + (x & 1)
}

/// Crop `image` to its active area and scale every photosite by its CFA position's levels.
fn normalise(file: &str, image: &RawImage) -> Result<RawMosaic, RawError> {
    let unsupported = |message: String| RawError::Unsupported {
        file: file.to_string(),
        message,
    };
    let cfa = match &image.photometric {
        RawPhotometricInterpretation::Cfa(config) if image.cpp == 1 => &config.cfa,
        other => {
            return Err(unsupported(format!(
                "not a colour filter array ({other:?}, {} samples per pixel)",
                image.cpp
            )));
        }
    };
    let (full_width, full_height) = (image.width, image.height);
    let samples = full_width * full_height;
    let raw: Vec<f32> = match &image.data {
        RawImageData::Integer(v) if v.len() == samples => v.iter().map(|&d| f32::from(d)).collect(),
        RawImageData::Float(v) if v.len() == samples => v.clone(),
        RawImageData::Integer(v) => return Err(short(file, v.len(), samples)),
        RawImageData::Float(v) => return Err(short(file, v.len(), samples)),
    };

    let area = image.active_area.filter(|a| {
        a.p.x + a.d.w <= full_width && a.p.y + a.d.h <= full_height && a.d.w > 0 && a.d.h > 0
    });
    let (x0, y0, width, height) = match area {
        Some(a) => (a.p.x, a.p.y, a.d.w, a.d.h),
        None => (0, 0, full_width, full_height),
    };
    let pattern = bayer_pattern(cfa, x0, y0).ok_or_else(|| {
        unsupported(format!(
            "CFA pattern {:?} is not a 2×2 Bayer mosaic",
            cfa.name
        ))
    })?;

    // rawler gives a DNG's black levels as the file has them, relative to the active area
    // (DNG 1.6, BlackLevelRepeatDim), and other formats' relative to the sensor's origin.
    let (bx, by) = if image.camera.mode == "dng" {
        (x0, y0)
    } else {
        (0, 0)
    };
    let black_levels = image.blacklevel.as_vec();
    let (bw, bh) = (
        image.blacklevel.width.max(1),
        image.blacklevel.height.max(1),
    );
    if black_levels.len() < bw * bh {
        return Err(RawError::Corrupt {
            file: file.to_string(),
            message: format!("{} black levels for a {bw}×{bh} repeat", black_levels.len()),
        });
    }
    let black_at = |x: usize, y: usize| black_levels[((y - by) % bh) * bw + ((x - bx) % bw)];
    let white_levels = image.whitelevel.as_vec();
    let white_at = |x: usize, y: usize| match white_levels.len() {
        4 => white_levels[cell_index(x, y)],
        _ => white_levels.first().copied().unwrap_or(f32::from(u16::MAX)),
    };

    let mut values = Vec::with_capacity(width * height);
    for y in y0..y0 + height {
        for x in x0..x0 + width {
            let (black, white) = (black_at(x, y), white_at(x, y));
            if white <= black {
                return Err(RawError::Corrupt {
                    file: file.to_string(),
                    message: format!("white level {white} is not above black level {black}"),
                });
            }
            values.push((raw[y * full_width + x] - black) / (white - black));
        }
    }
    let cell =
        |f: &dyn Fn(usize, usize) -> f32| [0, 1, 2, 3].map(|i| f(x0 + (i & 1), y0 + (i >> 1)));
    Ok(RawMosaic {
        width: width as u32,
        height: height as u32,
        pattern,
        values,
        black: cell(&black_at),
        white: cell(&white_at),
    })
}

/// The 2×2 cell of `cfa` starting at (x0, y0), if it is a Bayer cell (one red, two greens, one
/// blue).
fn bayer_pattern(cfa: &CFA, x0: usize, y0: usize) -> Option<[CfaColor; 4]> {
    if cfa.width != 2 || cfa.height != 2 {
        return None;
    }
    let mut pattern = [CfaColor::Green; 4];
    for (i, slot) in pattern.iter_mut().enumerate() {
        // rawler's colour indices: 0 red, 1 green, 2 blue.
        *slot = match cfa.color_at(y0 + (i >> 1), x0 + (i & 1)) {
            0 => CfaColor::Red,
            1 => CfaColor::Green,
            2 => CfaColor::Blue,
            _ => return None,
        };
    }
    let count = |c: CfaColor| pattern.iter().filter(|&&p| p == c).count();
    (count(CfaColor::Red) == 1 && count(CfaColor::Green) == 2 && count(CfaColor::Blue) == 1)
        .then_some(pattern)
}

/// A Bayer mosaic for `write_dng`: fixtures of tests and of emulated cameras.
#[derive(Debug, Clone, Copy)]
pub struct DngMosaic<'a> {
    pub width: usize,
    pub height: usize,
    /// CFA colours of the sensor's top-left 2×2 cell, row-major, e.g. "RGGB".
    pub pattern: &'a str,
    /// Black levels (DN) of the sensor's top-left 2×2 cell, row-major.
    pub black: [u16; 4],
    pub white: u16,
    /// (left, top, width, height) of the active area; the whole sensor when None.
    pub active: Option<(usize, usize, usize, usize)>,
    /// Photosites in DN, row-major, `width` × `height`.
    pub data: &'a [u16],
    /// Lossless-JPEG compression instead of none.
    pub lossless: bool,
}

/// Write `mosaic` as a DNG 1.4 with rawler's writer (make "Lumitexel", model "Synthetic").
pub fn write_dng(mosaic: &DngMosaic) -> Result<Vec<u8>, DngWriteError> {
    use rawler::decoders::Camera;
    use rawler::dng::writer::DngWriter;
    use rawler::dng::{CropMode, DNG_VERSION_V1_4, DngCompression, DngPhotometricConversion};
    use rawler::imgop::{Dim2, Point, Rect};
    use rawler::rawimage::{BlackLevel, CFAConfig, WhiteLevel};
    use rawler::{Orientation, cfa::PlaneColor};

    let failed = |e: &dyn std::fmt::Display| DngWriteError(e.to_string());
    if mosaic.data.len() != mosaic.width * mosaic.height {
        return Err(failed(&format!(
            "{} photosites for a {}×{} sensor",
            mosaic.data.len(),
            mosaic.width,
            mosaic.height
        )));
    }
    let cfa = CFA::new(mosaic.pattern);
    let full = Rect::new(Point::new(0, 0), Dim2::new(mosaic.width, mosaic.height));
    let active_area = mosaic.active.map_or(full, |(x, y, w, h)| {
        Rect::new(Point::new(x, y), Dim2::new(w, h))
    });
    let camera = Camera {
        make: "Lumitexel".into(),
        model: "Synthetic".into(),
        clean_make: "Lumitexel".into(),
        clean_model: "Synthetic".into(),
        cfa: cfa.clone(),
        real_bps: 16,
        ..Camera::default()
    };
    let image = RawImage {
        make: camera.make.clone(),
        model: camera.model.clone(),
        clean_make: camera.clean_make.clone(),
        clean_model: camera.clean_model.clone(),
        camera,
        width: mosaic.width,
        height: mosaic.height,
        cpp: 1,
        bps: 16,
        wb_coeffs: [1.0, 1.0, 1.0, f32::NAN],
        whitelevel: WhiteLevel::new(vec![u32::from(mosaic.white)]),
        // rawler holds levels relative to the sensor's origin and shifts them on writing.
        blacklevel: BlackLevel::new(&mosaic.black, 2, 2, 1),
        xyz_to_cam: Default::default(),
        photometric: RawPhotometricInterpretation::Cfa(CFAConfig::new(
            &cfa,
            &PlaneColor::new("RGB"),
        )),
        active_area: Some(active_area),
        crop_area: None,
        blackareas: Vec::new(),
        orientation: Orientation::Normal,
        data: RawImageData::Integer(mosaic.data.to_vec()),
        color_matrix: Default::default(),
        dng_tags: Default::default(),
        fuji_rotation_width: None,
    };
    let compression = if mosaic.lossless {
        DngCompression::Lossless
    } else {
        DngCompression::Uncompressed
    };
    let mut buffer = std::io::Cursor::new(Vec::new());
    let mut dng = DngWriter::new(&mut buffer, DNG_VERSION_V1_4).map_err(|e| failed(&e))?;
    let mut raw = dng.subframe_on_root(0);
    raw.raw_image(
        &image,
        CropMode::ActiveArea,
        compression,
        DngPhotometricConversion::Original,
        1,
    )
    .map_err(|e| failed(&e))?;
    raw.finalize().map_err(|e| failed(&e))?;
    dng.load_base_tags(&image).map_err(|e| failed(&e))?;
    dng.close().map_err(|e| failed(&e))?;
    Ok(buffer.into_inner())
}

fn short(file: &str, got: usize, expected: usize) -> RawError {
    RawError::Corrupt {
        file: file.to_string(),
        message: format!("{got} photosites decoded, the header promises {expected}"),
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A synthetic sensor: its photosites in DN, its levels, and where its active area lies.
    pub(crate) struct Sensor {
        pub(crate) width: usize,
        pub(crate) height: usize,
        pub(crate) pattern: &'static str,
        /// Black level per position of the 2×2 cell at the active area's origin.
        pub(crate) black: [u16; 4],
        pub(crate) white: u16,
        /// (left, top, width, height) of the active area; the whole sensor when None.
        pub(crate) active: Option<(usize, usize, usize, usize)>,
        /// Where set, photosites of colour c (0 red, 1 green, 2 blue) hold
        /// `black + planes[c][0] + planes[c][1]·x + planes[c][2]·y` DN instead of the ramp.
        pub(crate) planes: Option<[[u16; 3]; 3]>,
    }

    impl Sensor {
        fn origin(&self) -> (usize, usize) {
            self.active.map_or((0, 0), |(x, y, _, _)| (x, y))
        }

        /// rawler's colour index (0 red, 1 green, 2 blue) of photosite (x, y).
        pub(crate) fn color(&self, x: usize, y: usize) -> usize {
            CFA::new(self.pattern).color_at(y, x)
        }

        fn black_at(&self, x: usize, y: usize) -> u16 {
            let (x0, y0) = self.origin();
            self.black[cell_index(x.wrapping_sub(x0), y.wrapping_sub(y0))]
        }

        /// Photosite (x, y) in DN: a ramp over the whole range above its black level.
        pub(crate) fn dn(&self, x: usize, y: usize) -> u16 {
            if let Some(planes) = self.planes {
                return self.black_at(x, y) + plane_dn(planes, self.color(x, y), x, y);
            }
            let span = usize::from(self.white - self.black_at(x, y));
            self.black_at(x, y) + ((x * 37 + y * 101) % (span + 1)) as u16
        }

        /// The ground truth of `decode`: (dn − black) / (white − black).
        fn expected(&self, x: usize, y: usize) -> f32 {
            let black = f32::from(self.black_at(x, y));
            (f32::from(self.dn(x, y)) - black) / (f32::from(self.white) - black)
        }

        /// The sensor written as a DNG by rawler's own writer.
        pub(crate) fn dng(&self, lossless: bool) -> Vec<u8> {
            let data: Vec<u16> = (0..self.height)
                .flat_map(|y| (0..self.width).map(move |x| (x, y)))
                .map(|(x, y)| self.dn(x, y))
                .collect();
            write_dng(&DngMosaic {
                width: self.width,
                height: self.height,
                pattern: self.pattern,
                black: [0, 1, 2, 3].map(|i| self.black_at(i & 1, i >> 1)),
                white: self.white,
                active: self.active,
                data: &data,
                lossless,
            })
            .unwrap()
        }
    }

    const GRBG_WITH_BORDER: Sensor = Sensor {
        width: 20,
        height: 14,
        pattern: "GRBG",
        black: [256, 260, 264, 268],
        white: 4000,
        active: Some((3, 1, 16, 12)),
        planes: None,
    };

    /// Check `mosaic` photosite by photosite, and its binning cell by cell, against `sensor`.
    fn assert_matches(sensor: &Sensor, mosaic: &RawMosaic) {
        let (x0, y0) = sensor.origin();
        let (w, h) = sensor
            .active
            .map_or((sensor.width, sensor.height), |(_, _, w, h)| (w, h));
        assert_eq!((mosaic.width, mosaic.height), (w as u32, h as u32));
        let cfa = CFA::new(sensor.pattern);
        let colors = [CfaColor::Red, CfaColor::Green, CfaColor::Blue];
        let pattern = [0, 1, 2, 3].map(|i| colors[cfa.color_at(y0 + (i >> 1), x0 + (i & 1))]);
        assert_eq!(mosaic.pattern, pattern);
        assert_eq!(
            mosaic.black,
            [0, 1, 2, 3].map(|i| f32::from(sensor.black_at(x0 + (i & 1), y0 + (i >> 1))))
        );
        assert_eq!(mosaic.white, [f32::from(sensor.white); 4]);
        // One DN of the narrowest range, in normalised units.
        let dn = 1.0 / f32::from(sensor.white - sensor.black.iter().max().unwrap());
        for y in 0..h {
            for x in 0..w {
                let (got, want) = (
                    mosaic.value(x as u32, y as u32),
                    sensor.expected(x0 + x, y0 + y),
                );
                assert!(
                    (got - want).abs() <= dn,
                    "photosite ({x}, {y}): {got} ≠ {want}"
                );
            }
        }
        let rgb = mosaic.half_size_rgb();
        assert_eq!((rgb.width, rgb.height), (w as u32 / 2, h as u32 / 2));
        for cy in 0..h / 2 {
            for cx in 0..w / 2 {
                let mut want = [0.0f32; 3];
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let (x, y) = (x0 + 2 * cx + dx, y0 + 2 * cy + dy);
                    match cfa.color_at(y, x) {
                        0 => want[0] = sensor.expected(x, y),
                        1 => want[1] += sensor.expected(x, y) / 2.0,
                        _ => want[2] = sensor.expected(x, y),
                    }
                }
                let got = rgb.pixels[cy * rgb.width as usize + cx];
                for c in 0..3 {
                    assert!(
                        (got[c] - want[c]).abs() <= dn,
                        "cell ({cx}, {cy}) channel {c}: {got:?} ≠ {want:?}"
                    );
                }
            }
        }
    }

    /// DN above black of colour `c` at sensor position (x, y) of `planes`.
    fn plane_dn(planes: [[u16; 3]; 3], c: usize, x: usize, y: usize) -> u16 {
        let [offset, dx, dy] = planes[c];
        offset + dx * x as u16 + dy * y as u16
    }

    #[test]
    fn bilinear_demosaicking_keeps_each_photosite_and_interpolates_planes_exactly() {
        // Three colour planes linear in x and y: bilinear interpolation reproduces them inside
        // the mosaic, so every channel of every inner pixel has a known value in DN.
        let planes = [[900, 7, 3], [2000, 5, 11], [300, 2, 9]];
        let sensor = Sensor {
            width: 24,
            height: 18,
            pattern: "RGGB",
            black: [512; 4],
            white: 16383,
            active: Some((2, 2, 20, 14)),
            planes: Some(planes),
        };
        let mosaic = decode("plane.dng", &sensor.dng(false)).unwrap();
        let rgb = mosaic.linear_rgb16((16, 10)).unwrap();
        assert_eq!(
            (rgb.width, rgb.height, rgb.black, rgb.white, rgb.bit_depth),
            (16, 10, 512.0, 16383.0, 14)
        );
        assert_eq!(rgb.data.len(), 16 * 10 * 3);
        // (20 − 16) / 2 and (14 − 10) / 2 photosites cut on each side of the active area.
        let (cx, cy) = (2 + 2, 2 + 2);
        for y in 0..10 {
            for x in 0..16 {
                let (sx, sy) = (cx + x, cy + y);
                for c in 0..3 {
                    let want = 512 + plane_dn(planes, c, sx, sy);
                    let got = rgb.data[(y * 16 + x) * 3 + c];
                    assert!(
                        got.abs_diff(want) <= 1,
                        "pixel ({x}, {y}) channel {c}: {got} ≠ {want}"
                    );
                }
            }
        }
        assert!(
            mosaic.linear_rgb16((21, 14)).is_none(),
            "wider than the mosaic"
        );
    }

    #[test]
    fn unequal_levels_share_one_black_and_the_lowest_white() {
        let sensor = GRBG_WITH_BORDER;
        let mosaic = decode("levels.dng", &sensor.dng(false)).unwrap();
        let rgb = mosaic.linear_rgb16((16, 12)).unwrap();
        // Mean of 256, 260, 264, 268; the one white level; 4000 needs 12 bits.
        assert_eq!((rgb.black, rgb.white, rgb.bit_depth), (262.0, 4000.0, 12));
        let (x0, y0) = sensor.origin();
        for y in 0..12 {
            for x in 0..16 {
                let c = sensor.color(x0 + x, y0 + y);
                let want = 262.0 + f64::from(sensor.expected(x0 + x, y0 + y)) * (4000.0 - 262.0);
                let got = f64::from(rgb.data[(y * 16 + x) * 3 + c]);
                assert!((got - want).abs() <= 1.0, "({x}, {y}): {got} ≠ {want}");
            }
        }
    }

    #[test]
    fn uncompressed_dng_decodes_to_its_normalised_mosaic_and_bins() {
        let sensor = GRBG_WITH_BORDER;
        let mosaic = decode("synthetic.dng", &sensor.dng(false)).unwrap();
        assert_matches(&sensor, &mosaic);
    }

    #[test]
    fn lossless_jpeg_dng_without_border_decodes_exactly() {
        let sensor = Sensor {
            width: 16,
            height: 10,
            pattern: "BGGR",
            black: [1024, 1000, 1010, 1020],
            white: 16383,
            active: None,
            planes: None,
        };
        let file = DownloadedFile {
            name: "DSC_0001.dng".into(),
            data: sensor.dng(true),
        };
        assert_matches(&sensor, &decode_downloaded(&file).unwrap());
    }

    #[test]
    fn every_truncation_of_a_dng_is_corrupt_and_named() {
        let bytes = GRBG_WITH_BORDER.dng(false);
        // From the header on, cutting any number of bytes off the end loses part of the file.
        for len in 8..bytes.len() {
            match decode("IMG_0042.dng", &bytes[..len]) {
                Err(e @ RawError::Corrupt { .. }) => {
                    let message = e.to_string();
                    assert!(message.starts_with("IMG_0042.dng: corrupt RAW file: truncated"));
                }
                other => panic!("{len} of {} bytes: {other:?}", bytes.len()),
            }
        }
    }

    #[test]
    fn a_dng_that_makes_rawler_panic_is_corrupt() {
        let mut bytes = GRBG_WITH_BORDER.dng(false);
        // PhotometricInterpretation (tag 262, SHORT, 1 value) CFA → 2 (RGB), which rawler's DNG
        // decoder does not expect.
        let entry = [0x06, 0x01, 0x03, 0x00, 0x01, 0x00, 0x00, 0x00, 0x23, 0x80];
        let at = bytes.windows(10).position(|w| w == entry).unwrap();
        bytes[at + 8..at + 10].copy_from_slice(&[2, 0]);
        match decode("odd.dng", &bytes) {
            Err(e @ RawError::Corrupt { .. }) => {
                assert!(
                    e.to_string().starts_with("odd.dng: corrupt RAW file: "),
                    "{e}"
                );
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_file_that_is_no_raw_is_refused_by_name() {
        let err = decode("notes.txt", b"not a camera file at all").unwrap_err();
        assert!(err.to_string().starts_with("notes.txt: "), "{err}");
    }
}
