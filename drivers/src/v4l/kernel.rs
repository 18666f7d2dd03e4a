//! The seam's kernel side: a V4L2 capture device through the v4l crate (feature `v4l`).

use std::io;
use std::time::Duration;

use ::v4l::buffer::Type;
use ::v4l::control::{Control as V4lControl, Value};
use ::v4l::io::mmap::Stream;
use ::v4l::io::traits::CaptureStream;
use ::v4l::video::Capture;
use ::v4l::{Device, FourCC};

use super::transport::{
    Control, ControlRange, FourCc, RawFrame, StreamFormat, V4lDevice, V4lError,
};

/// A `/dev/videoN` capture device.
pub struct KernelV4l {
    device: Device,
    description: String,
    stream: Option<Stream<'static>>,
}

fn call(call: &'static str) -> impl Fn(io::Error) -> V4lError {
    move |e| match e.kind() {
        io::ErrorKind::TimedOut => V4lError::Timeout(Duration::ZERO),
        io::ErrorKind::PermissionDenied => V4lError::PermissionDenied(format!("{call}: {e}")),
        io::ErrorKind::NotFound => V4lError::Disconnected(format!("{call}: {e}")),
        _ if e.raw_os_error() == Some(16) => V4lError::Busy(format!("{call}: {e}")),
        _ if e.raw_os_error() == Some(19) => V4lError::Disconnected(format!("{call}: {e}")),
        _ => V4lError::Call {
            call,
            message: e.to_string(),
        },
    }
}

impl KernelV4l {
    /// Open the device node `path`.
    pub fn open(path: &str) -> Result<Self, V4lError> {
        let device = Device::with_path(path).map_err(call("open"))?;
        let caps = device.query_caps().map_err(call("VIDIOC_QUERYCAP"))?;
        Ok(Self {
            description: format!("{} ({}, {})", caps.card, caps.driver, caps.bus),
            device,
            stream: None,
        })
    }
}

impl V4lDevice for KernelV4l {
    fn describe(&self) -> String {
        self.description.clone()
    }

    fn control_range(&mut self, control: Control) -> Result<ControlRange, V4lError> {
        let all = self
            .device
            .query_controls()
            .map_err(call("VIDIOC_QUERY_EXT_CTRL"))?;
        let d = all
            .into_iter()
            .find(|d| d.id == control.cid())
            .ok_or(V4lError::NoControl(control.name()))?;
        Ok(ControlRange {
            min: d.minimum,
            max: d.maximum,
            step: d.step.max(1) as i64,
            default: d.default,
        })
    }

    fn set_control(&mut self, control: Control, value: i64) -> Result<(), V4lError> {
        self.device
            .set_control(V4lControl {
                id: control.cid(),
                value: Value::Integer(value),
            })
            .map_err(call("VIDIOC_S_EXT_CTRLS"))
    }

    fn get_control(&mut self, control: Control) -> Result<i64, V4lError> {
        let c = self
            .device
            .control(control.cid())
            .map_err(call("VIDIOC_G_EXT_CTRLS"))?;
        match c.value {
            Value::Integer(v) => Ok(v),
            Value::Boolean(b) => Ok(i64::from(b)),
            _ => Err(V4lError::NoControl(control.name())),
        }
    }

    fn set_format(
        &mut self,
        fourcc: FourCc,
        width: u32,
        height: u32,
    ) -> Result<StreamFormat, V4lError> {
        let mut format = self.device.format().map_err(call("VIDIOC_G_FMT"))?;
        format.width = width;
        format.height = height;
        format.fourcc = FourCC::new(&fourcc.code());
        let got = self
            .device
            .set_format(&format)
            .map_err(call("VIDIOC_S_FMT"))?;
        let got_fourcc = FourCc::from_code(got.fourcc.repr).ok_or_else(|| {
            V4lError::NoFormat(format!(
                "{} (it offers {})",
                fourcc.name(),
                String::from_utf8_lossy(&got.fourcc.repr)
            ))
        })?;
        Ok(StreamFormat {
            fourcc: got_fourcc,
            width: got.width,
            height: got.height,
            stride: got.stride,
        })
    }

    fn start_stream(&mut self, buffers: u32) -> Result<(), V4lError> {
        let stream = Stream::with_buffers(&self.device, Type::VideoCapture, buffers)
            .map_err(call("VIDIOC_REQBUFS"))?;
        self.stream = Some(stream);
        Ok(())
    }

    fn next_frame(&mut self, timeout: Duration) -> Result<RawFrame, V4lError> {
        let stream = self.stream.as_mut().ok_or(V4lError::Call {
            call: "VIDIOC_DQBUF",
            message: "stream not started".into(),
        })?;
        stream.set_timeout(timeout);
        let (bytes, meta) = stream.next().map_err(|e| match call("VIDIOC_DQBUF")(e) {
            V4lError::Timeout(_) => V4lError::Timeout(timeout),
            other => other,
        })?;
        let used = (meta.bytesused as usize).min(bytes.len());
        Ok(RawFrame {
            data: bytes[..used].to_vec(),
            sequence: meta.sequence,
        })
    }
}
