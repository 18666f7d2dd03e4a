//! Fault injection of simulated devices: pending faults shared (through `FaultHandle`) between
//! a device and whoever injects them, from the configuration, the API or a test.
//!
//! Semantics, per device:
//! - `timeout`: the next `count` commands fail at once with `Timeout` (no time passes).
//! - `busy`: the next `count` commands fail with `Busy` (a wedged camera).
//! - `stall`: the next `count` commands block for `duration_s` in the calling thread (a hung
//!   device), then go on as usual; the caller's timeout has to handle it. Clearing the faults
//!   (from any thread holding the handle) ends a stall at once.
//! - `disconnect`: every command fails with `Disconnected` until the faults are cleared.
//! - `corrupt_frame` (cameras): the next `count` frames arrive damaged: see [`corrupt_frame`].
//! - `stale_exposure` (cameras): the next `count` `configure` calls keep the previous exposure
//!   but read back the requested one; the frame's settings show the exposure really used.
//! - `wedge` (cameras): every command answers `Busy` "PTP Device Busy" until the camera has
//!   been reset (`Camera::reset`) `count` times, as real cameras wedge after many captures.
//!
//! A command is any trait call that returns a `Result` (configure, capture, capture_dark,
//! start_move, status, stop, home, set_speed, lamp set and status, ping).
//! The configuration table `faults = { timeout = 1, busy = 1, stall = 1, stall_s = 5.0,
//! corrupt_frames = 2, stale_exposure = 1, wedge = 0, disconnect = false }` sets faults
//! pending at open (`wedge`: the resets it takes to come back);
//! `stall` defaults to 1 when `stall_s` is given.

use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use lumitexel_drivers::{DeviceError, DeviceErrorKind, Frame, FrameData};
use lumitexel_protocol::{DeviceKind, FaultKind, FaultRequest};
use toml::Table;

use crate::config::{OptionError, Options};

/// Faults pending at open, from a device's `faults` table.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultConfig {
    pub timeout: u32,
    pub busy: u32,
    pub stall: u32,
    pub stall_s: f64,
    pub corrupt_frames: u32,
    pub stale_exposure: u32,
    /// Resets still needed before a wedged camera answers again (0: not wedged).
    pub wedge: u32,
    pub disconnect: bool,
}

impl FaultConfig {
    /// No faults.
    pub fn none() -> Self {
        Self {
            timeout: 0,
            busy: 0,
            stall: 0,
            stall_s: 0.0,
            corrupt_frames: 0,
            stale_exposure: 0,
            wedge: 0,
            disconnect: false,
        }
    }

    /// Read a `faults` table; `context` names it in errors.
    pub fn from_table(table: &Table, context: &str) -> Result<Self, OptionError> {
        let mut o = Options::new(table, context);
        let timeout = o.u32("timeout", 0)?;
        let busy = o.u32("busy", 0)?;
        let stall_s = o.opt_f64("stall_s")?;
        let stall = o.u32("stall", u32::from(stall_s.is_some()))?;
        let corrupt_frames = o.u32("corrupt_frames", 0)?;
        let stale_exposure = o.u32("stale_exposure", 0)?;
        let wedge = o.u32("wedge", 0)?;
        let disconnect = o.bool("disconnect", false)?;
        let stall_s = match stall_s {
            Some(s) if s < 0.0 => {
                return Err(o.invalid("stall_s", format!("{s} s must not be negative")));
            }
            Some(s) => s,
            None if stall > 0 => {
                return Err(o.invalid("stall", "a stall needs `stall_s`, its duration in seconds"));
            }
            None => 0.0,
        };
        o.finish()?;
        Ok(Self {
            timeout,
            busy,
            stall,
            stall_s,
            corrupt_frames,
            stale_exposure,
            wedge,
            disconnect,
        })
    }
}

#[derive(Debug)]
struct Pending {
    kind: DeviceKind,
    faults: FaultConfig,
    /// How many times the faults were cleared; a stall ends when this changes.
    clears: u64,
    /// How many times the device was reset.
    resets: u64,
}

#[derive(Debug)]
struct Shared {
    pending: Mutex<Pending>,
    /// Woken by `clear`, so a stalled command ends early.
    cleared: Condvar,
}

/// The pending faults of one device, shared by the device and by tests or the API.
#[derive(Debug, Clone)]
pub struct FaultHandle {
    shared: Arc<Shared>,
}

impl FaultHandle {
    pub fn new(kind: DeviceKind, faults: FaultConfig) -> Self {
        Self {
            shared: Arc::new(Shared {
                pending: Mutex::new(Pending {
                    kind,
                    faults,
                    clears: 0,
                    resets: 0,
                }),
                cleared: Condvar::new(),
            }),
        }
    }

    fn lock(&self) -> MutexGuard<'_, Pending> {
        self.shared
            .pending
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// What is pending now.
    pub fn pending(&self) -> FaultConfig {
        self.lock().faults.clone()
    }

    /// Add a fault; frame and exposure faults only apply to cameras.
    pub fn inject(&self, device: &str, fault: &FaultRequest) -> Result<(), DeviceError> {
        let mut pending = self.lock();
        let count = fault.count.unwrap_or(1);
        let camera_only = matches!(
            fault.fault,
            FaultKind::CorruptFrame | FaultKind::StaleExposure | FaultKind::Wedge
        );
        if camera_only && pending.kind != DeviceKind::Camera {
            return Err(DeviceError::unsupported(
                device,
                format!(
                    "fault {:?} only applies to cameras, not {:?} devices",
                    fault.fault, pending.kind
                ),
            ));
        }
        let f = &mut pending.faults;
        match fault.fault {
            FaultKind::Timeout => f.timeout = f.timeout.saturating_add(count),
            FaultKind::Busy => f.busy = f.busy.saturating_add(count),
            FaultKind::Disconnect => f.disconnect = true,
            FaultKind::CorruptFrame => f.corrupt_frames = f.corrupt_frames.saturating_add(count),
            FaultKind::StaleExposure => f.stale_exposure = f.stale_exposure.saturating_add(count),
            FaultKind::Wedge => f.wedge = f.wedge.saturating_add(count.max(1)),
            FaultKind::Stall => {
                let duration = match fault.duration_s {
                    Some(d) if d.is_finite() && d >= 0.0 => d,
                    Some(d) => {
                        return Err(DeviceError::out_of_range(
                            device,
                            format!(
                                "stall duration_s {d} must be a non-negative number of seconds"
                            ),
                        ));
                    }
                    None => {
                        return Err(DeviceError::out_of_range(
                            device,
                            "a stall fault needs duration_s, in seconds",
                        ));
                    }
                };
                f.stall = f.stall.saturating_add(count);
                f.stall_s = duration;
            }
        }
        Ok(())
    }

    /// Remove every pending fault, reconnect, and end a stall in progress.
    pub fn clear(&self) {
        self.clear_pending();
    }

    fn clear_pending(&self) {
        let mut pending = self.lock();
        pending.faults = FaultConfig::none();
        pending.clears = pending.clears.wrapping_add(1);
        self.shared.cleared.notify_all();
    }

    /// Gate every command: stall (until the duration passes or the faults are cleared), then
    /// fail if disconnected, timing out or busy.
    pub fn before_command(&self, device: &str) -> Result<(), DeviceError> {
        let mut pending = self.lock();
        let f = &mut pending.faults;
        if !f.disconnect && f.stall > 0 {
            f.stall -= 1;
            let duration = Duration::try_from_secs_f64(f.stall_s).unwrap_or(Duration::MAX);
            let clears = pending.clears;
            let until = Instant::now().checked_add(duration);
            while pending.clears == clears {
                let left = match until {
                    Some(until) => until.saturating_duration_since(Instant::now()),
                    None => Duration::MAX,
                };
                if left.is_zero() {
                    break;
                }
                pending = self
                    .shared
                    .cleared
                    .wait_timeout(pending, left)
                    .unwrap_or_else(|poisoned| poisoned.into_inner())
                    .0;
            }
        }
        let f = &mut pending.faults;
        if f.disconnect {
            return Err(DeviceError::new(
                DeviceErrorKind::Disconnected,
                device,
                "simulated disconnect: device not found; clear faults to reconnect",
            ));
        }
        if f.timeout > 0 {
            f.timeout -= 1;
            return Err(DeviceError::new(
                DeviceErrorKind::Timeout,
                device,
                "simulated timeout: no answer from device",
            ));
        }
        if f.wedge > 0 {
            return Err(DeviceError::new(
                DeviceErrorKind::Busy,
                device,
                "PTP Device Busy (simulated wedge: the camera answers again once reset)",
            ));
        }
        if f.busy > 0 {
            f.busy -= 1;
            return Err(DeviceError::new(
                DeviceErrorKind::Busy,
                device,
                "simulated busy: device busy, try again",
            ));
        }
        Ok(())
    }

    /// A reset of the device (`Camera::reset`): fails while disconnected, otherwise brings a
    /// wedge one reset nearer its end.
    pub fn reset(&self, device: &str) -> Result<(), DeviceError> {
        let mut pending = self.lock();
        pending.resets += 1;
        if pending.faults.disconnect {
            return Err(DeviceError::new(
                DeviceErrorKind::Disconnected,
                device,
                "simulated disconnect: nothing to reset; clear faults to reconnect",
            ));
        }
        pending.faults.wedge = pending.faults.wedge.saturating_sub(1);
        Ok(())
    }

    /// How many times the device was reset since it was opened.
    pub fn resets(&self) -> u64 {
        self.lock().resets
    }

    /// Whether the frame being made should be corrupted (uses up one).
    pub fn take_corrupt_frame(&self) -> bool {
        take(&mut self.lock().faults.corrupt_frames)
    }

    /// Whether this `configure` should keep the old exposure (uses up one).
    pub fn take_stale_exposure(&self) -> bool {
        take(&mut self.lock().faults.stale_exposure)
    }
}

fn take(counter: &mut u32) -> bool {
    if *counter > 0 {
        *counter -= 1;
        true
    } else {
        false
    }
}

/// First row and row count of the band a corrupted frame carries.
pub fn corrupt_band(height: u32) -> (u32, u32) {
    (height / 2, (height / 8).max(1).min(height - height / 2))
}

/// Damage a frame as a garbled transfer would: the rows of `corrupt_band` alternate sample by
/// sample between 0 and the white level. A RAW frame never holds 0 (black level and read noise
/// keep it above), and no real 8-bit image alternates 0 and 255 over whole rows, so validators
/// can detect it. Sequence, settings and reference radiance are left as they were.
pub fn corrupt_frame(frame: &mut Frame) {
    let (first, rows) = corrupt_band(frame.height);
    let row_len = frame.width as usize * 3;
    let range = first as usize * row_len..(first + rows) as usize * row_len;
    let white = frame.settings.white_level;
    match &mut frame.data {
        FrameData::U16(data) => {
            for (i, v) in data[range].iter_mut().enumerate() {
                *v = if i % 2 == 0 { 0 } else { white as u16 };
            }
        }
        FrameData::U8(data) => {
            for (i, v) in data[range].iter_mut().enumerate() {
                *v = if i % 2 == 0 { 0 } else { 255 };
            }
        }
    }
}

impl lumitexel_drivers::FaultClearer for FaultHandle {
    fn clear_faults(&self) {
        self.clear_pending();
    }
}

/// Implements `FaultInjection` for a simulated device with `info: DeviceInfo` and
/// `faults: FaultHandle` fields: all of them inject, clear and hand out clearers alike.
macro_rules! fault_injection_by_handle {
    ($device:ty) => {
        impl lumitexel_drivers::FaultInjection for $device {
            fn inject(
                &mut self,
                fault: &lumitexel_protocol::FaultRequest,
            ) -> Result<(), lumitexel_drivers::DeviceError> {
                self.faults.inject(&self.info.id, fault)
            }

            fn clear_faults(&mut self) {
                self.faults.clear();
            }

            fn fault_clearer(&self) -> Option<std::sync::Arc<dyn lumitexel_drivers::FaultClearer>> {
                Some(std::sync::Arc::new(self.faults.clone()))
            }
        }
    };
}
pub(crate) use fault_injection_by_handle;

#[cfg(test)]
mod tests {
    use std::time::Instant;

    use lumitexel_protocol::{FrameSettings, PixelFormat};

    use super::*;

    fn request(fault: FaultKind, count: Option<u32>, duration_s: Option<f64>) -> FaultRequest {
        FaultRequest {
            fault,
            count,
            duration_s,
        }
    }

    fn handle(kind: DeviceKind) -> FaultHandle {
        FaultHandle::new(kind, FaultConfig::none())
    }

    #[test]
    fn timeouts_and_busy_fail_the_next_commands_then_pass() {
        let h = handle(DeviceKind::Axis);
        h.inject("ax", &request(FaultKind::Timeout, Some(2), None))
            .unwrap();
        h.inject("ax", &request(FaultKind::Busy, None, None))
            .unwrap();
        let kinds: Vec<_> = (0..4)
            .map(|_| h.before_command("ax").err().map(|e| e.kind))
            .collect();
        assert_eq!(
            kinds,
            [
                Some(DeviceErrorKind::Timeout),
                Some(DeviceErrorKind::Timeout),
                Some(DeviceErrorKind::Busy),
                None
            ]
        );
    }

    #[test]
    fn a_wedge_answers_busy_until_reset_enough_times() {
        let h = handle(DeviceKind::Camera);
        h.inject("cam", &request(FaultKind::Wedge, Some(2), None))
            .unwrap();
        for _ in 0..5 {
            let err = h.before_command("cam").unwrap_err();
            assert_eq!(err.kind, DeviceErrorKind::Busy);
            assert!(
                err.message.starts_with("PTP Device Busy"),
                "{}",
                err.message
            );
        }
        h.reset("cam").unwrap();
        assert!(h.before_command("cam").is_err(), "one reset of two");
        h.reset("cam").unwrap();
        assert!(h.before_command("cam").is_ok());
        assert_eq!(h.resets(), 2);
        assert_eq!(
            handle(DeviceKind::Axis)
                .inject("ax", &request(FaultKind::Wedge, None, None))
                .unwrap_err()
                .kind,
            DeviceErrorKind::Unsupported
        );
        h.inject("cam", &request(FaultKind::Disconnect, None, None))
            .unwrap();
        assert_eq!(
            h.reset("cam").unwrap_err().kind,
            DeviceErrorKind::Disconnected
        );
    }

    #[test]
    fn disconnect_lasts_until_cleared() {
        let h = handle(DeviceKind::Lamp);
        h.inject("lamp", &request(FaultKind::Disconnect, None, None))
            .unwrap();
        for _ in 0..3 {
            let err = h.before_command("lamp").unwrap_err();
            assert_eq!(
                (err.kind, err.device.as_str()),
                (DeviceErrorKind::Disconnected, "lamp")
            );
        }
        h.clear();
        assert!(h.before_command("lamp").is_ok());
    }

    #[test]
    fn stall_blocks_once_for_its_duration() {
        let h = handle(DeviceKind::Camera);
        h.inject("cam", &request(FaultKind::Stall, Some(1), Some(0.01)))
            .unwrap();
        let start = Instant::now();
        assert!(h.before_command("cam").is_ok());
        assert!(start.elapsed() >= Duration::from_millis(10));
        assert_eq!(h.pending().stall, 0);
        assert!(
            h.inject("cam", &request(FaultKind::Stall, None, None))
                .is_err()
        );
    }

    #[test]
    fn clearing_ends_a_stall_in_progress() {
        let h = handle(DeviceKind::Axis);
        h.inject("ax", &request(FaultKind::Stall, Some(2), Some(3600.0)))
            .unwrap();
        let (done, finished) = std::sync::mpsc::channel();
        let stalled = {
            let h = h.clone();
            std::thread::spawn(move || {
                let _ = done.send(h.before_command("ax").map_err(|e| e.kind));
            })
        };
        // The stall has begun once its count went down.
        while h.pending().stall == 2 {
            std::thread::yield_now();
        }
        h.clear();
        let answer = finished
            .recv_timeout(Duration::from_secs(60))
            .expect("clearing must end an hour-long stall");
        assert_eq!(answer, Ok(()));
        stalled.join().unwrap();
        assert_eq!(
            h.pending(),
            FaultConfig::none(),
            "the second stall is gone too"
        );
        assert!(h.before_command("ax").is_ok());
    }

    #[test]
    fn frame_faults_only_for_cameras() {
        let err = handle(DeviceKind::Axis)
            .inject("ax", &request(FaultKind::CorruptFrame, None, None))
            .unwrap_err();
        assert_eq!(err.kind, DeviceErrorKind::Unsupported);
        let cam = handle(DeviceKind::Camera);
        cam.inject("cam", &request(FaultKind::StaleExposure, Some(1), None))
            .unwrap();
        assert!(cam.take_stale_exposure());
        assert!(!cam.take_stale_exposure());
    }

    #[test]
    fn config_table_sets_pending_faults() {
        let table: Table =
            toml::from_str("timeout = 1\nstall_s = 0.5\ncorrupt_frames = 2").unwrap();
        let c = FaultConfig::from_table(&table, "faults of `cam`").unwrap();
        assert_eq!(
            (c.timeout, c.stall, c.stall_s, c.corrupt_frames),
            (1, 1, 0.5, 2)
        );
        let bad: Table = toml::from_str("stall = 2").unwrap();
        assert_eq!(
            FaultConfig::from_table(&bad, "f").unwrap_err().key(),
            "stall"
        );
        let unknown: Table = toml::from_str("timeouts = 2").unwrap();
        assert_eq!(
            FaultConfig::from_table(&unknown, "f").unwrap_err().key(),
            "timeouts"
        );
    }

    #[test]
    fn corrupt_frame_writes_a_detectable_band() {
        let settings = FrameSettings {
            exposure_s: 0.01,
            iso: 100,
            format: PixelFormat::RawLinear,
            bit_depth: 14,
            black_level: 256.0,
            white_level: 16383.0,
            temperature_c: None,
            lens_capped: false,
        };
        let (w, h) = (4u32, 16u32);
        let mut frame = Frame {
            width: w,
            height: h,
            data: FrameData::U16(vec![300; (w * h * 3) as usize]),
            settings,
            sequence: 5,
            reference_radiance: None,
            original: None,
        };
        corrupt_frame(&mut frame);
        let (first, rows) = corrupt_band(h);
        assert_eq!((first, rows), (8, 2));
        assert_eq!(frame.value(0, 8, 0), 0.0);
        assert_eq!(frame.value(0, 9, 1), 16383.0);
        assert_eq!(frame.value(0, 7, 0), 300.0);
        assert_eq!(frame.value(0, 10, 0), 300.0);
        assert_eq!(frame.sequence, 5);
    }
}
