//! A GRBL 1.1 controller emulated on the master side of a pseudo-terminal, so the real `grbl`
//! driver runs unchanged against it: `start` returns the `/dev/pts/N` path to open.
//!
//! It answers lines with `ok`/`error:N`, realtime `?` `!` `~` Ctrl-X, `$$ $H $X $I $G $N=v`,
//! G0/G1/G90/G91/G20/G21/G53/G92/G92.1 with F, soft limits (ALARM:2, then locked with error:9
//! until `$X` or `$H`), and moves four axes along trapezoidal profiles in real time. Blocks run
//! one after the other from rest (no junction blending). Opening the port reboots it, like an
//! Arduino's DTR reset, when `reset_on_open` is set. Fault knobs: an `error:N` for the next
//! line, a pushed alarm, silence, a power cycle now or halfway through the next move.

mod gcode;
mod machine;

use std::io::{self, Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use serialport::{SerialPort, TTYPort};

use machine::Machine;

/// One emulated axis, in controller units (mm or degrees).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmulatedAxis {
    /// `$11x`, units per minute.
    pub max_rate: f64,
    /// `$12x`, units per second squared.
    pub acceleration: f64,
    /// Soft-limit travel (min, max) in machine coordinates.
    pub travel: (f64, f64),
    /// Machine position of the home switch, where homing leaves the axis.
    pub home: f64,
}

/// How the emulated controller is set up.
#[derive(Debug, Clone, PartialEq)]
pub struct GrblEmulatorConfig {
    /// Printed in the banner, e.g. `1.1h`.
    pub version: String,
    pub axes: [EmulatedAxis; 4],
    /// `$22`: homing enabled (and so the alarm lock at power-up).
    pub homing: bool,
    /// `$20`: soft limits.
    pub soft_limits: bool,
    /// `$10=0`: report WPos instead of MPos.
    pub report_work_position: bool,
    /// G54 offset (work = machine − G54 − G92).
    pub work_offset: [f64; 4],
    /// Where the carriages stand at power-up (machine coordinates).
    pub start_position: [f64; 4],
    /// `$25`, homing feed, units per minute.
    pub homing_rate: f64,
    /// Reboot when the host opens the port (DTR reset).
    pub reset_on_open: bool,
    /// Time from power-up to the banner.
    pub boot_delay: Duration,
}

impl GrblEmulatorConfig {
    /// A quick four-axis machine for tests: 0–300 mm travel on X, Y, Z, ±720° on A, homing
    /// enabled, soft limits off, MPos reports, reboot on open after 50 ms.
    pub fn quick() -> Self {
        let linear = EmulatedAxis {
            max_rate: 60_000.0,
            acceleration: 20_000.0,
            travel: (0.0, 300.0),
            home: 0.0,
        };
        Self {
            version: "1.1h".into(),
            axes: [
                linear,
                linear,
                linear,
                EmulatedAxis {
                    max_rate: 360_000.0,
                    acceleration: 100_000.0,
                    travel: (-720.0, 720.0),
                    home: 0.0,
                },
            ],
            homing: true,
            soft_limits: false,
            report_work_position: false,
            work_offset: [0.0; 4],
            start_position: [0.0; 4],
            homing_rate: 60_000.0,
            reset_on_open: true,
            boot_delay: Duration::from_millis(50),
        }
    }
}

/// What the emulated machine really is and did, for tests to compare drivers against.
#[derive(Debug, Clone, PartialEq)]
pub struct GrblTruth {
    /// State as a status report would name it (`Idle`, `Run`, `Hold:0`, ...), or `Booting`.
    pub state: String,
    /// Where the carriages really are, in machine coordinates of a homed machine.
    pub physical: [f64; 4],
    /// MPos as the controller counts it (differs from `physical` after a power cycle).
    pub machine: [f64; 4],
    /// WPos as the controller computes it.
    pub work: [f64; 4],
    /// The controller trusts its position (homed, no position-losing alarm since).
    pub homed: bool,
    pub moving: bool,
    pub alarm: Option<u8>,
    /// Waiting for a soft reset after a hard or soft limit.
    pub critical: bool,
    pub soft_resets: u32,
    /// Power-ups, the first included.
    pub boots: u32,
    pub feed_holds: u32,
    /// Lines received and executed, in order.
    pub lines: Vec<String>,
}

struct Shared {
    machine: Mutex<Machine>,
    changed: Condvar,
    stop: AtomicBool,
    epoch: Instant,
}

impl Shared {
    fn now(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    fn lock(&self) -> MutexGuard<'_, Machine> {
        self.machine.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// A running emulator; dropping it stops its thread.
pub struct GrblEmulator {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl GrblEmulator {
    /// Power up an emulated controller on a new pseudo-terminal; returns it and the path of
    /// the terminal a serial port library opens.
    pub fn start(config: GrblEmulatorConfig) -> io::Result<(Self, String)> {
        let (master, slave) = TTYPort::pair().map_err(io::Error::from)?;
        let path = slave
            .name()
            .ok_or_else(|| io::Error::other("pseudo-terminal without a name"))?;
        // Closing our end of the slave leaves the master hung up until the host opens it.
        drop(slave);
        let reset_on_open = config.reset_on_open;
        let shared = Arc::new(Shared {
            machine: Mutex::new(Machine::new(config, 0.0)),
            changed: Condvar::new(),
            stop: AtomicBool::new(false),
            epoch: Instant::now(),
        });
        let thread = thread::Builder::new().name("grbl-emulator".into()).spawn({
            let shared = shared.clone();
            move || serve(master, &shared, reset_on_open)
        })?;
        Ok((
            Self {
                shared,
                thread: Some(thread),
            },
            path,
        ))
    }

    /// The machine now.
    pub fn truth(&self) -> GrblTruth {
        self.shared.lock().truth(self.shared.now())
    }

    /// Wait up to `timeout` until `done` holds; the truth then, or `None` on timeout.
    pub fn wait_for(
        &self,
        timeout: Duration,
        done: impl Fn(&GrblTruth) -> bool,
    ) -> Option<GrblTruth> {
        let deadline = Instant::now() + timeout;
        let mut machine = self.shared.lock();
        loop {
            let truth = machine.truth(self.shared.now());
            if done(&truth) {
                return Some(truth);
            }
            let left = deadline.checked_duration_since(Instant::now())?;
            machine = self
                .shared
                .changed
                .wait_timeout(machine, left)
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
    }

    /// Answer the next line with `error:code` instead of executing it.
    pub fn inject_error(&self, code: u8) {
        self.shared.lock().faults.next_error = Some(code);
    }

    /// Push `ALARM:code` now, as if a limit switch or probe had tripped.
    pub fn push_alarm(&self, code: u8) {
        self.shared.lock().raise_alarm(code, self.shared.now());
    }

    /// Stop answering anything (a hung controller), or answer again.
    pub fn set_silent(&self, silent: bool) {
        self.shared.lock().faults.silent = silent;
    }

    /// Power cycle now: the controller reboots and forgets its position.
    pub fn power_cycle(&self) {
        self.shared.lock().power_cycle(self.shared.now());
    }

    /// Power cycle once the next move is halfway done.
    pub fn power_cycle_mid_move(&self) {
        self.shared.lock().faults.reboot_mid_move = true;
    }

    /// End the next homing cycle with `ALARM:code` (8 or 9: switch not cleared or not found).
    pub fn fail_next_homing(&self, code: u8) {
        self.shared.lock().faults.homing_alarm = Some(code);
    }

    /// Change `$22` behind the host's back.
    pub fn set_homing_enabled(&self, enabled: bool) {
        self.shared.lock().config_mut().homing = enabled;
    }
}

impl Drop for GrblEmulator {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// The emulator's thread: read the host's bytes, advance the machine, write its output.
fn serve(mut master: TTYPort, shared: &Shared, reset_on_open: bool) {
    let mut buf = [0u8; 512];
    let mut open = false;
    if master.set_timeout(Duration::from_millis(1)).is_err() {
        return;
    }
    while !shared.stop.load(Ordering::Relaxed) {
        let (n, now_open) = match master.read(&mut buf) {
            Ok(n) => (n, true),
            Err(e) if e.kind() == io::ErrorKind::TimedOut => (0, true),
            Err(_) => (0, false),
        };
        let output = {
            let mut machine = shared.lock();
            let now = shared.now();
            if now_open && !open && reset_on_open {
                machine.power_cycle(now);
            }
            machine.input(&buf[..n], now);
            machine.tick(now);
            machine.take_output()
        };
        open = now_open;
        if open && !output.is_empty() {
            let _ = master.write_all(output.as_bytes());
        }
        shared.changed.notify_all();
        if !open {
            thread::sleep(Duration::from_millis(2));
        }
    }
}
