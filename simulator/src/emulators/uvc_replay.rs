//! A UVC camera replayed from a sequence file behind the `v4l` driver's seam: the controls it
//! reports (one of them clamped below its advertised range, as cameras clamp exposure to the
//! frame interval) and the frames it delivered after each change, stale ones, dropped
//! sequence numbers and all. Frames are rendered in the stream's pixel format from their
//! recorded mean level; the exposure each was really taken at is kept for tests to compare.
//!
//! A segment starts when the driver sets the control it names to the value it names (as read
//! back, after clamping), or when streaming starts; a set that departs from the recording is an
//! error, and a segment that runs out answers with a frame timeout, as a stalled camera does.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use lumitexel_drivers::v4l::transport::{
    Control, ControlRange, FourCc, RawFrame, StreamFormat, V4lDevice, V4lError,
};
use serde::Deserialize;

/// The sequence file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sequence {
    pub camera: CameraEntry,
    pub controls: Vec<ControlEntry>,
    pub segments: Vec<Segment>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraEntry {
    pub description: String,
    pub format: String,
    pub width: u32,
    pub height: u32,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlEntry {
    pub name: String,
    pub min: i64,
    pub max: i64,
    pub step: i64,
    pub default: i64,
    pub value: i64,
    /// Where the camera really clamps, below the advertised `max`.
    #[serde(default)]
    pub clamp_max: Option<i64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    /// `stream_on`, or the control whose set starts the segment.
    pub after: String,
    /// The value read back after that set.
    #[serde(default)]
    pub value: Option<i64>,
    pub frames: Vec<RecordedFrame>,
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordedFrame {
    pub sequence: u32,
    /// Exposure the frame was really taken at (100 µs units): ground truth, not sent.
    pub exposure: i64,
    /// Mean level, 0..1.
    pub level: f64,
}

/// Why a sequence file was refused.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("sequence file {path}: {message}")]
    File { path: String, message: String },
}

struct State {
    sequence: Sequence,
    format: StreamFormat,
    values: HashMap<Control, i64>,
    /// Index of the segment playing and of its next frame.
    segment: Option<usize>,
    next: usize,
    delivered: Vec<u32>,
    log: Vec<String>,
}

/// A replayed camera; clones share it, so a test keeps one while the driver holds the other.
#[derive(Clone)]
pub struct UvcReplay {
    state: Arc<Mutex<State>>,
}

impl UvcReplay {
    /// Load `path`, rendering frames as `format` (the file's own when `None`).
    pub fn load(path: &str, format: Option<FourCc>) -> Result<Self, ReplayError> {
        let fail = |message: String| ReplayError::File {
            path: path.to_owned(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| fail(e.to_string()))?;
        let sequence: Sequence = toml::from_str(&text).map_err(|e| fail(e.to_string()))?;
        let fourcc = match format {
            Some(f) => f,
            None => FourCc::from_name(&sequence.camera.format)
                .ok_or_else(|| fail(format!("unknown format `{}`", sequence.camera.format)))?,
        };
        let mut values = HashMap::new();
        for c in &sequence.controls {
            let control = Control::from_name(&c.name)
                .ok_or_else(|| fail(format!("unknown control `{}`", c.name)))?;
            values.insert(control, c.value);
        }
        let (w, h) = (sequence.camera.width, sequence.camera.height);
        let stride = match fourcc {
            FourCc::Yuyv | FourCc::Y16 => w * 2,
            FourCc::Grey => w,
            FourCc::Mjpeg => 0,
        };
        Ok(Self {
            state: Arc::new(Mutex::new(State {
                format: StreamFormat {
                    fourcc,
                    width: w,
                    height: h,
                    stride,
                },
                sequence,
                values,
                segment: None,
                next: 0,
                delivered: Vec::new(),
                log: Vec::new(),
            })),
        })
    }

    fn state(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The recorded frame with `sequence`.
    pub fn recorded(&self, sequence: u32) -> Option<RecordedFrame> {
        let s = self.state();
        s.sequence
            .segments
            .iter()
            .flat_map(|seg| &seg.frames)
            .find(|f| f.sequence == sequence)
            .copied()
    }

    /// The first frame of segment `index` really taken at `exposure`.
    pub fn first_at(&self, index: usize, exposure: i64) -> Option<RecordedFrame> {
        let s = self.state();
        s.sequence
            .segments
            .get(index)?
            .frames
            .iter()
            .find(|f| f.exposure == exposure)
            .copied()
    }

    /// Sequence numbers handed to the driver.
    pub fn delivered(&self) -> Vec<u32> {
        self.state().delivered.clone()
    }

    /// The driver's calls, `set exposure_auto=1` style, in order.
    pub fn log(&self) -> Vec<String> {
        self.state().log.clone()
    }

    /// The control's current value.
    pub fn value(&self, control: Control) -> Option<i64> {
        self.state().values.get(&control).copied()
    }
}

impl State {
    fn entry(&self, control: Control) -> Result<&ControlEntry, V4lError> {
        self.sequence
            .controls
            .iter()
            .find(|c| c.name == control.name())
            .ok_or(V4lError::NoControl(control.name()))
    }

    /// Start the next segment if it begins with `after` = `value`.
    fn advance(&mut self, after: &str, value: Option<i64>) -> Result<(), V4lError> {
        let next = self.segment.map_or(0, |i| i + 1);
        let Some(segment) = self.sequence.segments.get(next) else {
            return Ok(());
        };
        if segment.after != after {
            return Ok(());
        }
        if segment.value != value {
            return Err(V4lError::Call {
                call: "replay",
                message: format!(
                    "driver set {after} to {value:?}; the recording goes on after {after} = {:?}",
                    segment.value
                ),
            });
        }
        self.segment = Some(next);
        self.next = 0;
        Ok(())
    }

    /// A frame of mean `level` in the stream format: a ±10 % checkerboard about the level.
    fn render(&self, level: f64) -> Vec<u8> {
        let f = self.format;
        let (w, h) = (f.width as usize, f.height as usize);
        let at = |x: usize, y: usize| {
            (level * if (x + y).is_multiple_of(2) { 0.9 } else { 1.1 }).clamp(0.0, 1.0)
        };
        match f.fourcc {
            FourCc::Grey => (0..h)
                .flat_map(|y| (0..w).map(move |x| (y, x)))
                .map(|(y, x)| (at(x, y) * 255.0).round() as u8)
                .collect(),
            FourCc::Y16 => (0..h)
                .flat_map(|y| (0..w).map(move |x| (y, x)))
                .flat_map(|(y, x)| ((at(x, y) * 65535.0).round() as u16).to_le_bytes())
                .collect(),
            FourCc::Yuyv => (0..h)
                .flat_map(|y| (0..w).map(move |x| (y, x)))
                .flat_map(|(y, x)| {
                    let luma = (16.0 + at(x, y) * 255.0 / 1.164_383).round().min(255.0) as u8;
                    [luma, 128]
                })
                .collect(),
            FourCc::Mjpeg => {
                let grey = image::GrayImage::from_fn(f.width, f.height, |x, y| {
                    image::Luma([(at(x as usize, y as usize) * 255.0).round() as u8])
                });
                let mut jpeg = Vec::new();
                image::DynamicImage::ImageLuma8(grey)
                    .write_to(
                        &mut std::io::Cursor::new(&mut jpeg),
                        image::ImageFormat::Jpeg,
                    )
                    .expect("JPEG encoding into memory");
                jpeg
            }
        }
    }
}

impl V4lDevice for UvcReplay {
    fn describe(&self) -> String {
        self.state().sequence.camera.description.clone()
    }

    fn control_range(&mut self, control: Control) -> Result<ControlRange, V4lError> {
        let s = self.state();
        let c = s.entry(control)?;
        Ok(ControlRange {
            min: c.min,
            max: c.max,
            step: c.step,
            default: c.default,
        })
    }

    fn set_control(&mut self, control: Control, value: i64) -> Result<(), V4lError> {
        let mut s = self.state();
        let c = s.entry(control)?;
        let top = c.clamp_max.unwrap_or(c.max).min(c.max);
        let stored = value.clamp(c.min, top);
        s.log.push(format!("set {}={value}", control.name()));
        s.values.insert(control, stored);
        s.advance(control.name(), Some(stored))
    }

    fn get_control(&mut self, control: Control) -> Result<i64, V4lError> {
        let s = self.state();
        s.values
            .get(&control)
            .copied()
            .ok_or(V4lError::NoControl(control.name()))
    }

    fn set_format(
        &mut self,
        _fourcc: FourCc,
        _width: u32,
        _height: u32,
    ) -> Result<StreamFormat, V4lError> {
        let mut s = self.state();
        s.log.push("set format".into());
        Ok(s.format)
    }

    fn start_stream(&mut self, buffers: u32) -> Result<(), V4lError> {
        let mut s = self.state();
        s.log.push(format!("stream on ({buffers} buffers)"));
        s.advance("stream_on", None)
    }

    fn next_frame(&mut self, timeout: Duration) -> Result<RawFrame, V4lError> {
        let mut s = self.state();
        let frame = s
            .segment
            .and_then(|i| s.sequence.segments[i].frames.get(s.next))
            .copied()
            .ok_or(V4lError::Timeout(timeout))?;
        s.next += 1;
        s.delivered.push(frame.sequence);
        Ok(RawFrame {
            data: s.render(frame.level),
            sequence: frame.sequence,
        })
    }
}
