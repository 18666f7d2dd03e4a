//! One exposure as the camera delivered it: borrowed RGB-interleaved values and the settings the
//! camera really used. Core never sees a device type; the daemon builds these from its frames.

use super::error::HdrError;

/// Row-major RGB-interleaved values of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FrameValues<'a> {
    /// Linear sensor values (RAW-like), DN.
    U16(&'a [u16]),
    /// 8-bit values through the camera's response curve.
    U8(&'a [u8]),
}

impl FrameValues<'_> {
    pub fn len(&self) -> usize {
        match self {
            FrameValues::U16(v) => v.len(),
            FrameValues::U8(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Value `i` (pixel · 3 + channel) as f64.
    pub fn get(&self, i: usize) -> f64 {
        match self {
            FrameValues::U16(v) => f64::from(v[i]),
            FrameValues::U8(v) => f64::from(v[i]),
        }
    }

    /// "16-bit" or "8-bit", for error messages.
    pub fn kind(&self) -> &'static str {
        match self {
            FrameValues::U16(_) => "16-bit",
            FrameValues::U8(_) => "8-bit",
        }
    }
}

/// One exposure of a bracket or one dark frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExposureFrame<'a> {
    pub width: u32,
    pub height: u32,
    pub values: FrameValues<'a>,
    pub exposure_s: f64,
    pub iso: u32,
    /// Value of no light, DN (0 for 8-bit frames).
    pub black_level: f64,
    /// Largest value the camera delivers, DN (255 for 8-bit frames).
    pub white_level: f64,
    /// Sensor temperature where the camera reports it; picks matching darks.
    pub temperature_c: Option<f64>,
}

impl ExposureFrame<'_> {
    /// Number of values: width · height · 3.
    pub fn value_count(&self) -> usize {
        self.width as usize * self.height as usize * 3
    }

    /// DN above black per unit of merged radiance: exposure · ISO/100. Merged radiance is in
    /// ISO-100 DN per second.
    pub fn exposure_factor(&self) -> f64 {
        self.exposure_s * f64::from(self.iso) / 100.0
    }

    /// `Err` unless the values fill the frame and the settings are usable; `index` names it.
    pub fn validate(&self, index: usize) -> Result<(), HdrError> {
        if self.values.len() != self.value_count() {
            return Err(HdrError::ValueCount {
                index,
                width: self.width,
                height: self.height,
                expected: self.value_count(),
                got: self.values.len(),
            });
        }
        if !(self.exposure_s.is_finite() && self.exposure_s > 0.0) {
            return Err(HdrError::Exposure {
                index,
                exposure_s: self.exposure_s,
            });
        }
        if self.iso == 0 {
            return Err(HdrError::Iso { index });
        }
        if !(self.black_level.is_finite()
            && self.white_level.is_finite()
            && self.white_level > self.black_level)
        {
            return Err(HdrError::Levels {
                index,
                black: self.black_level,
                white: self.white_level,
            });
        }
        Ok(())
    }
}

/// Validate every frame and check they share the first frame's size; returns (width, height).
pub(crate) fn check_frames(frames: &[ExposureFrame<'_>]) -> Result<(u32, u32), HdrError> {
    let first = frames.first().ok_or(HdrError::Empty)?;
    for (index, frame) in frames.iter().enumerate() {
        if (frame.width, frame.height) != (first.width, first.height) {
            return Err(HdrError::Size {
                index,
                width: frame.width,
                height: frame.height,
                first_width: first.width,
                first_height: first.height,
            });
        }
        frame.validate(index)?;
    }
    Ok((first.width, first.height))
}

/// The 16-bit values of frame `index`, or `Err(Format)`.
pub(crate) fn u16_values<'a>(
    frame: &ExposureFrame<'a>,
    index: usize,
) -> Result<&'a [u16], HdrError> {
    match frame.values {
        FrameValues::U16(v) => Ok(v),
        other => Err(HdrError::Format {
            index,
            expected: "16-bit",
            got: other.kind(),
        }),
    }
}

/// The 8-bit values of frame `index`, or `Err(Format)`.
pub(crate) fn u8_values<'a>(frame: &ExposureFrame<'a>, index: usize) -> Result<&'a [u8], HdrError> {
    match frame.values {
        FrameValues::U8(v) => Ok(v),
        other => Err(HdrError::Format {
            index,
            expected: "8-bit",
            got: other.kind(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(values: FrameValues<'_>, width: u32) -> ExposureFrame<'_> {
        ExposureFrame {
            width,
            height: 1,
            values,
            exposure_s: 0.5,
            iso: 200,
            black_level: 256.0,
            white_level: 16383.0,
            temperature_c: None,
        }
    }

    #[test]
    fn exposure_factor_is_exposure_times_iso_over_100() {
        let data = [0u16; 6];
        assert!((frame(FrameValues::U16(&data), 2).exposure_factor() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn bad_frames_are_named() {
        let data = [0u16; 6];
        let ok = frame(FrameValues::U16(&data), 2);
        assert_eq!(check_frames(&[ok, ok]), Ok((2, 1)));
        assert_eq!(check_frames(&[]), Err(HdrError::Empty));
        let short = frame(FrameValues::U16(&data[..5]), 2);
        assert_eq!(
            check_frames(&[ok, short]).unwrap_err().to_string(),
            "frame 1 holds 5 values; 2×1 RGB needs 6"
        );
        let small = frame(FrameValues::U16(&data[..3]), 1);
        assert!(matches!(
            check_frames(&[ok, small]),
            Err(HdrError::Size { index: 1, .. })
        ));
        let dark = ExposureFrame {
            exposure_s: 0.0,
            ..ok
        };
        assert_eq!(
            check_frames(&[dark]).unwrap_err().to_string(),
            "frame 0: exposure 0 s must be a positive number of seconds"
        );
        let levels = ExposureFrame {
            white_level: 10.0,
            ..ok
        };
        assert!(matches!(
            levels.validate(3),
            Err(HdrError::Levels { index: 3, .. })
        ));
        let bytes = [0u8; 6];
        assert_eq!(
            u16_values(&frame(FrameValues::U8(&bytes), 2), 4)
                .unwrap_err()
                .to_string(),
            "frame 4 has 8-bit values, this step needs 16-bit values"
        );
        assert_eq!(
            u8_values(&frame(FrameValues::U8(&bytes), 2), 0),
            Ok(&bytes[..])
        );
    }
}
