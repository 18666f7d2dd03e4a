//! Why frames, darks, curves or calibration regions cannot be used.

/// Why an HDR step cannot run on its input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HdrError {
    #[error("no frames given")]
    Empty,
    #[error("frame {index} holds {got} values; {width}×{height} RGB needs {expected}")]
    ValueCount {
        index: usize,
        width: u32,
        height: u32,
        expected: usize,
        got: usize,
    },
    #[error("frame {index} is {width}×{height}, frame 0 is {first_width}×{first_height}")]
    Size {
        index: usize,
        width: u32,
        height: u32,
        first_width: u32,
        first_height: u32,
    },
    #[error("frame {index}: exposure {exposure_s} s must be a positive number of seconds")]
    Exposure { index: usize, exposure_s: f64 },
    #[error("frame {index}: iso must be positive")]
    Iso { index: usize },
    #[error("frame {index}: white level {white} must exceed black level {black}")]
    Levels {
        index: usize,
        black: f64,
        white: f64,
    },
    #[error("frame {index} has {got} values, this step needs {expected} values")]
    Format {
        index: usize,
        expected: &'static str,
        got: &'static str,
    },
    #[error(
        "dark frame {index} was taken at {exposure_s} s, iso {iso}; frame 0 at {first_exposure_s} s, iso {first_iso}"
    )]
    DarkSettings {
        index: usize,
        exposure_s: f64,
        iso: u32,
        first_exposure_s: f64,
        first_iso: u32,
    },
    #[error(
        "master dark for frame {index} is {width}×{height}, the frame is {frame_width}×{frame_height}"
    )]
    DarkSize {
        index: usize,
        width: u32,
        height: u32,
        frame_width: u32,
        frame_height: u32,
    },
    #[error("no master dark at iso {iso}{}; take darks at this iso and temperature", temperature_note(*temperature_c))]
    NoDark {
        iso: u32,
        temperature_c: Option<f64>,
    },
    #[error("response recovery needs frames of at least 2 different exposures, got {0}")]
    TooFewExposures(usize),
    #[error(
        "region at ({x}, {y}) of {width}×{height} is empty or outside the {image_width}×{image_height} image"
    )]
    Region {
        x: u32,
        y: u32,
        width: u32,
        height: u32,
        image_width: u32,
        image_height: u32,
    },
    #[error(
        "gray card reads {value} in channel {channel}; it must be positive and finite (is the region on the card?)"
    )]
    CardValue { channel: usize, value: f64 },
    #[error("{name} {value} is out of range: {expected}")]
    Parameter {
        name: &'static str,
        value: f64,
        expected: &'static str,
    },
}

fn temperature_note(temperature_c: Option<f64>) -> String {
    temperature_c.map_or_else(String::new, |t| format!(" near {t} °C"))
}

/// `Err(Parameter)` unless `value` is finite and `ok(value)` holds.
pub(crate) fn check_parameter(
    name: &'static str,
    value: f64,
    expected: &'static str,
    ok: impl Fn(f64) -> bool,
) -> Result<(), HdrError> {
    if value.is_finite() && ok(value) {
        Ok(())
    } else {
        Err(HdrError::Parameter {
            name,
            value,
            expected,
        })
    }
}
