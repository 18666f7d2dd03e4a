//! A Pololu Tic emulated behind the driver's USB seam ([`TicUsb`]): it decodes the same vendor
//! control transfers, keeps the variables and settings blocks at their documented offsets,
//! and moves a motor along trapezoidal profiles against a real or manual clock (a move speeds
//! up and brakes at max accel; stops, and halts on a soft error, brake at max decel). Homing
//! runs in reverse only, toward a configured switch; forward homing stalls.
//!
//! Modelled from the Tic user's guide: soft errors (kill switch, command timeout, safe start)
//! decelerate to hold; hard ones (motor driver error, low VIN) and `de-energize` drop the
//! current at once and make the position uncertain; any error latches `safe start violation`
//! until `exit safe start` arrives with no other error; the command timeout fires when no
//! resetting command (moves, halts, energize, exit safe start, reset, reset command timeout)
//! came within the timeout — reading variables does not count. Commands it does not know
//! answer with a stall, as the firmware does for unknown requests.

use std::collections::HashMap;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use lumitexel_drivers::tic::protocol::{
    self, MAX_ALLOWED_SPEED, MAX_BLOCK_READ, MIN_ALLOWED_ACCEL, OperationState, PlanningMode,
    TicErrorBit, cmd, flags, setting, var,
};
use lumitexel_drivers::tic::{TicAxisConfig, TicError, TicFactory, TicUsb, UsbError, UsbIdentity};

use crate::motion::{Clock, MotionState, Profile};

/// How the emulated Tic is set up (speeds in the Tic's units: steps per 10 000 s, steps per
/// 100 s²).
#[derive(Debug, Clone, PartialEq)]
pub struct TicEmulatorConfig {
    pub product_id: u16,
    pub serial_number: String,
    pub control_mode: u8,
    pub disable_safe_start: bool,
    /// 0 disables the command timeout.
    pub command_timeout_ms: u16,
    pub max_speed: u32,
    pub max_accel: u32,
    pub max_decel: u32,
    /// Counted position at power-up.
    pub start_position: i32,
    /// Where the reverse homing switch sits, in steps of the power-up count; `None`: not wired.
    pub home_switch: Option<i32>,
    /// Homing speed, steps per 10 000 s.
    pub homing_speed: u32,
    pub vin_mv: u16,
    /// Freeze real time: only `advance` moves the emulator's clock.
    pub manual_clock: bool,
}

impl TicEmulatorConfig {
    /// A Tic T825 with the factory command timeout (1 s), safe start on, 2000 steps/s and
    /// 20 000 steps/s², no homing switch, real time.
    pub fn quick() -> Self {
        Self {
            product_id: 0x00B3,
            serial_number: "00112233".into(),
            control_mode: protocol::CONTROL_MODE_SERIAL,
            disable_safe_start: false,
            command_timeout_ms: 1000,
            max_speed: 2000 * 10_000,
            max_accel: 20_000 * 100,
            max_decel: 20_000 * 100,
            start_position: 0,
            home_switch: None,
            homing_speed: 1000 * 10_000,
            vin_mv: 12_000,
            manual_clock: false,
        }
    }
}

/// What the input asks of the motor (`Serial / I²C / USB` mode).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Input {
    Halt,
    Position(i32),
    Velocity(i32),
}

/// What the emulated Tic really is and did, for tests to compare drivers against.
#[derive(Debug, Clone, PartialEq)]
pub struct TicTruth {
    /// The position the Tic counts, steps.
    pub position: i32,
    /// Where the shaft really is, in steps of the power-up count.
    pub physical: f64,
    /// Steps per second.
    pub velocity: f64,
    pub moving: bool,
    pub energized: bool,
    pub state: OperationState,
    /// `error status` bits.
    pub errors: u16,
    pub position_uncertain: bool,
    pub homing: bool,
    pub max_speed: u32,
    /// `reset command timeout` commands received.
    pub keepalives: u32,
    /// Command bytes of every OUT request received, in order (keep-alives included).
    pub commands: Vec<u8>,
    /// Seconds on the emulator's clock.
    pub now: f64,
}

impl TicTruth {
    pub fn has(&self, bit: TicErrorBit) -> bool {
        self.errors & bit.mask() != 0
    }
}

struct Model {
    config: TicEmulatorConfig,
    clock: Clock,
    /// Motion of the counted position, steps.
    profile: Profile,
    /// Physical position minus counted position.
    offset: f64,
    input: Input,
    homing: bool,
    max_speed: u32,
    max_accel: u32,
    max_decel: u32,
    deenergized: bool,
    driver_error: bool,
    low_vin: bool,
    kill_switch: bool,
    command_timeout: bool,
    safe_start: bool,
    position_uncertain: bool,
    last_reset: f64,
    errors_occurred: u32,
    unplugged: bool,
    keepalives: u32,
    commands: Vec<u8>,
}

impl Model {
    fn new(config: TicEmulatorConfig) -> Self {
        let mut clock = Clock::real();
        if config.manual_clock {
            clock.set_manual();
        }
        let now = clock.now();
        let start = f64::from(config.start_position);
        Self {
            profile: Profile::at_rest(start, now),
            offset: 0.0,
            input: Input::Halt,
            homing: false,
            max_speed: config.max_speed,
            max_accel: config.max_accel,
            max_decel: config.max_decel,
            deenergized: false,
            driver_error: false,
            low_vin: false,
            kill_switch: false,
            command_timeout: false,
            safe_start: !config.disable_safe_start,
            position_uncertain: true,
            last_reset: now,
            errors_occurred: 0,
            unplugged: false,
            keepalives: 0,
            commands: Vec::new(),
            clock,
            config,
        }
    }

    fn error_status(&self) -> u16 {
        let mut bits = 0;
        for (on, bit) in [
            (self.deenergized, TicErrorBit::IntentionallyDeenergized),
            (self.driver_error, TicErrorBit::MotorDriverError),
            (self.low_vin, TicErrorBit::LowVin),
            (self.kill_switch, TicErrorBit::KillSwitchActive),
            (self.command_timeout, TicErrorBit::CommandTimeout),
            (self.safe_start, TicErrorBit::SafeStartViolation),
        ] {
            if on {
                bits |= bit.mask();
            }
        }
        bits
    }

    fn hard_error(&self) -> bool {
        self.driver_error || self.low_vin || self.deenergized
    }

    fn state(&self) -> OperationState {
        if self.driver_error || self.low_vin {
            OperationState::Reset
        } else if self.deenergized {
            OperationState::Deenergized
        } else if self.error_status() != 0 {
            OperationState::SoftError
        } else {
            OperationState::Normal
        }
    }

    fn motion(&self, now: f64) -> MotionState {
        self.profile.state_at(now)
    }

    fn speed(units: u32) -> f64 {
        f64::from(units) / protocol::SPEED_UNITS_PER_HZ
    }

    fn accel(units: u32) -> f64 {
        f64::from(units.max(MIN_ALLOWED_ACCEL)) / protocol::ACCEL_UNITS_PER_HZ2
    }

    /// Re-plan the motion from where the motor is at `now`, after any change of input,
    /// limits or errors.
    fn replan(&mut self, now: f64) {
        let state = self.motion(now);
        let decel = Self::accel(self.max_decel);
        if self.hard_error() {
            let here = MotionState {
                velocity: 0.0,
                ..state
            };
            self.profile = Profile::stop(here, now, decel);
            return;
        }
        if self.state() != OperationState::Normal {
            self.profile = Profile::stop(state, now, decel);
            return;
        }
        let accel = Self::accel(self.max_accel);
        self.profile = if self.homing {
            let switch = self.config.home_switch.map_or(0.0, f64::from) - self.offset;
            Profile::to_target(
                state,
                now,
                switch,
                Self::speed(self.config.homing_speed),
                accel,
            )
        } else {
            match self.input {
                Input::Halt => Profile::stop(state, now, decel),
                Input::Position(p) => {
                    Profile::to_target(state, now, f64::from(p), Self::speed(self.max_speed), accel)
                }
                Input::Velocity(0) => Profile::stop(state, now, decel),
                Input::Velocity(v) => {
                    let far = f64::from(v.signum()) * f64::from(i32::MAX);
                    let speed = (f64::from(v) / protocol::SPEED_UNITS_PER_HZ)
                        .abs()
                        .min(Self::speed(self.max_speed));
                    Profile::to_target(state, now, far, speed, accel)
                }
            }
        };
    }

    /// Let time pass up to `now`: command timeout, end of homing.
    fn advance(&mut self, now: f64) {
        let timeout = f64::from(self.config.command_timeout_ms) / 1000.0;
        if timeout > 0.0 && !self.command_timeout && now > self.last_reset + timeout {
            let at = self.last_reset + timeout;
            self.raise(|m| m.command_timeout = true, at);
        }
        if self.homing && self.profile.end_time() <= now {
            let at = self.profile.end_time();
            let physical = self.profile.end() + self.offset;
            self.offset = physical;
            self.profile = Profile::at_rest(0.0, at);
            self.homing = false;
            self.position_uncertain = false;
            self.input = Input::Position(0);
        }
    }

    /// Turn an error condition on at `now`: safe start latches, hard errors drop the current.
    fn raise(&mut self, set: impl FnOnce(&mut Self), now: f64) {
        let before = self.error_status();
        set(self);
        let after = self.error_status();
        self.errors_occurred |= u32::from(after);
        if after & !before != 0 {
            self.homing = false;
            if !self.config.disable_safe_start {
                self.safe_start = true;
                self.errors_occurred |= u32::from(TicErrorBit::SafeStartViolation.mask());
            }
        }
        if self.hard_error() {
            self.position_uncertain = true;
        }
        self.replan(now);
    }

    fn resets_timeout(command: u8) -> bool {
        matches!(
            command,
            cmd::SET_TARGET_POSITION
                | cmd::SET_TARGET_VELOCITY
                | cmd::HALT_AND_SET_POSITION
                | cmd::HALT_AND_HOLD
                | cmd::ENERGIZE
                | cmd::EXIT_SAFE_START
                | cmd::RESET
                | cmd::RESET_COMMAND_TIMEOUT
        )
    }

    fn control_out(&mut self, request: u8, value: u16, index: u16) -> Result<(), UsbError> {
        if self.unplugged {
            return Err(UsbError::Disconnected);
        }
        let now = self.clock.now();
        self.advance(now);
        self.commands.push(request);
        let data = u32::from(value) | (u32::from(index) << 16);
        let before = self.plan_inputs();
        if Self::resets_timeout(request) {
            self.last_reset = now;
            self.command_timeout = false;
        }
        match request {
            cmd::RESET_COMMAND_TIMEOUT => self.keepalives += 1,
            cmd::SET_TARGET_POSITION => {
                self.homing = false;
                self.input = Input::Position(data as i32);
            }
            cmd::SET_TARGET_VELOCITY => {
                self.homing = false;
                self.input = Input::Velocity(data as i32);
            }
            cmd::HALT_AND_SET_POSITION => {
                let here = self.motion(now).position.round();
                self.offset += here - f64::from(data as i32);
                self.profile = Profile::at_rest(f64::from(data as i32), now);
                self.position_uncertain = false;
                self.homing = false;
                self.input = Input::Halt;
            }
            cmd::HALT_AND_HOLD => {
                let here = self.motion(now).position.round();
                self.profile = Profile::at_rest(here, now);
                self.homing = false;
                self.input = Input::Halt;
            }
            cmd::GO_HOME => {
                if self.config.home_switch.is_none() || value & 1 != 0 {
                    return Err(UsbError::Stall(request));
                }
                self.homing = true;
            }
            cmd::DEENERGIZE => self.raise(|m| m.deenergized = true, now),
            cmd::ENERGIZE => self.deenergized = false,
            cmd::EXIT_SAFE_START => {
                let others = self.error_status() & !TicErrorBit::SafeStartViolation.mask();
                if others == 0 {
                    self.safe_start = false;
                }
            }
            cmd::ENTER_SAFE_START => {
                self.safe_start = !self.config.disable_safe_start;
            }
            cmd::SET_MAX_SPEED => self.max_speed = data.min(MAX_ALLOWED_SPEED),
            cmd::SET_MAX_ACCEL => self.max_accel = data.max(MIN_ALLOWED_ACCEL),
            cmd::SET_MAX_DECEL => self.max_decel = data.max(MIN_ALLOWED_ACCEL),
            _ => return Err(UsbError::Stall(request)),
        }
        if self.plan_inputs() != before {
            self.replan(now);
        }
        Ok(())
    }

    /// What the motion plan depends on; a command that changes none of it (a keep-alive)
    /// leaves the plan alone.
    fn plan_inputs(&self) -> (Input, bool, u16, u32, u32, u32) {
        (
            self.input,
            self.homing,
            self.error_status(),
            self.max_speed,
            self.max_accel,
            self.max_decel,
        )
    }

    fn control_in(&mut self, request: u8, index: u16, length: u16) -> Result<Vec<u8>, UsbError> {
        if self.unplugged {
            return Err(UsbError::Disconnected);
        }
        if length == 0 || length > MAX_BLOCK_READ {
            return Err(UsbError::Stall(request));
        }
        let now = self.clock.now();
        self.advance(now);
        let block = match request {
            cmd::GET_VARIABLE | cmd::GET_VARIABLE_AND_CLEAR_ERRORS_OCCURRED => {
                let block = self.variables(now);
                if request == cmd::GET_VARIABLE_AND_CLEAR_ERRORS_OCCURRED {
                    self.errors_occurred = u32::from(self.error_status());
                }
                block
            }
            cmd::GET_SETTING => self.settings(),
            _ => return Err(UsbError::Stall(request)),
        };
        let start = (index as usize).min(block.len());
        let end = (start + length as usize).min(block.len());
        Ok(block[start..end].to_vec())
    }

    fn variables(&self, now: f64) -> Vec<u8> {
        let mut b = vec![0u8; var::SIZE as usize];
        let m = self.motion(now);
        let state = self.state();
        let put32 = |b: &mut Vec<u8>, at: u16, v: u32| {
            b[at as usize..at as usize + 4].copy_from_slice(&v.to_le_bytes());
        };
        b[var::OPERATION_STATE as usize] = state.to_byte();
        let mut misc = 0;
        if !matches!(state, OperationState::Reset | OperationState::Deenergized) {
            misc |= flags::ENERGIZED;
        }
        if self.position_uncertain {
            misc |= flags::POSITION_UNCERTAIN;
        }
        if self.homing {
            misc |= flags::HOMING_ACTIVE;
        }
        b[var::MISC_FLAGS1 as usize] = misc;
        b[2..4].copy_from_slice(&self.error_status().to_le_bytes());
        put32(&mut b, var::ERRORS_OCCURRED, self.errors_occurred);
        let (mode, target, velocity) = match self.input {
            Input::Halt => (PlanningMode::Off, 0, 0),
            Input::Position(p) => (PlanningMode::TargetPosition, p, 0),
            Input::Velocity(v) => (PlanningMode::TargetVelocity, 0, v),
        };
        b[var::PLANNING_MODE as usize] = mode.to_byte();
        put32(&mut b, var::TARGET_POSITION, target as u32);
        put32(&mut b, var::TARGET_VELOCITY, velocity as u32);
        put32(&mut b, var::MAX_SPEED, self.max_speed);
        put32(&mut b, var::MAX_DECEL, self.max_decel);
        put32(&mut b, var::MAX_ACCEL, self.max_accel);
        let position = m.position.round() as i32;
        put32(&mut b, var::CURRENT_POSITION, position as u32);
        let v = (m.velocity * protocol::SPEED_UNITS_PER_HZ).round() as i32;
        put32(&mut b, var::CURRENT_VELOCITY, v as u32);
        put32(&mut b, var::ACTING_TARGET_POSITION, position as u32);
        b[var::VIN_VOLTAGE as usize..var::VIN_VOLTAGE as usize + 2]
            .copy_from_slice(&self.config.vin_mv.to_le_bytes());
        put32(&mut b, var::UP_TIME, (now * 1000.0) as u32);
        b
    }

    fn settings(&self) -> Vec<u8> {
        let mut b = vec![0u8; setting::SIZE as usize];
        b[setting::CONTROL_MODE as usize] = self.config.control_mode;
        b[setting::DISABLE_SAFE_START as usize] = u8::from(self.config.disable_safe_start);
        let at = setting::COMMAND_TIMEOUT as usize;
        b[at..at + 2].copy_from_slice(&self.config.command_timeout_ms.to_le_bytes());
        b
    }

    fn truth(&mut self) -> TicTruth {
        let now = self.clock.now();
        self.advance(now);
        let m = self.motion(now);
        let state = self.state();
        TicTruth {
            position: m.position.round() as i32,
            physical: m.position + self.offset,
            velocity: m.velocity,
            moving: m.moving,
            energized: !matches!(state, OperationState::Reset | OperationState::Deenergized),
            state,
            errors: self.error_status(),
            position_uncertain: self.position_uncertain,
            homing: self.homing,
            max_speed: self.max_speed,
            keepalives: self.keepalives,
            commands: self.commands.clone(),
            now,
        }
    }
}

struct Shared {
    model: Mutex<Model>,
    changed: Condvar,
}

/// An emulated Tic; clones share the device. Hand [`TicEmulator::port`] to the driver.
#[derive(Clone)]
pub struct TicEmulator {
    shared: Arc<Shared>,
}

impl TicEmulator {
    pub fn new(config: TicEmulatorConfig) -> Self {
        Self {
            shared: Arc::new(Shared {
                model: Mutex::new(Model::new(config)),
                changed: Condvar::new(),
            }),
        }
    }

    fn model(&self) -> MutexGuard<'_, Model> {
        self.shared.model.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Change the device under the lock and wake whoever waits for a change.
    fn with<R>(&self, f: impl FnOnce(&mut Model, f64) -> R) -> R {
        let mut m = self.model();
        let now = m.clock.now();
        m.advance(now);
        let r = f(&mut m, now);
        self.shared.changed.notify_all();
        r
    }

    /// The USB link a driver opens.
    pub fn port(&self) -> EmulatedTicUsb {
        EmulatedTicUsb {
            emulator: self.clone(),
        }
    }

    /// The device now.
    pub fn truth(&self) -> TicTruth {
        self.model().truth()
    }

    /// Move the emulator's clock forward (manual clocks only stand still otherwise).
    pub fn advance(&self, by: Duration) {
        self.with(|m, _| m.clock.advance(by));
        self.with(|_, _| ());
    }

    /// Wait up to `timeout` (wall time) until `done` holds; the truth then, or `None`.
    pub fn wait_for(
        &self,
        timeout: Duration,
        done: impl Fn(&TicTruth) -> bool,
    ) -> Option<TicTruth> {
        let deadline = Instant::now() + timeout;
        let mut m = self.model();
        loop {
            let truth = m.truth();
            if done(&truth) {
                return Some(truth);
            }
            let left = deadline.checked_duration_since(Instant::now())?;
            m = self
                .shared
                .changed
                .wait_timeout(m, left.min(Duration::from_millis(20)))
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
    }

    /// An over-current or over-temperature fault of the motor driver (hard error), or its end.
    pub fn set_motor_driver_error(&self, on: bool) {
        self.with(|m, now| m.raise(|m| m.driver_error = on, now));
    }

    /// VIN below the threshold (hard error), or back.
    pub fn set_low_vin(&self, on: bool) {
        self.with(|m, now| m.raise(|m| m.low_vin = on, now));
    }

    /// A kill switch input active (soft error), or released.
    pub fn set_kill_switch(&self, on: bool) {
        self.with(|m, now| m.raise(|m| m.kill_switch = on, now));
    }

    /// Pull the cable: every transfer fails as disconnected from now on.
    pub fn unplug(&self) {
        self.with(|m, _| m.unplugged = true);
    }
}

/// The emulator's side of the driver's USB seam.
pub struct EmulatedTicUsb {
    emulator: TicEmulator,
}

impl TicUsb for EmulatedTicUsb {
    fn control_out(&mut self, request: u8, value: u16, index: u16) -> Result<(), UsbError> {
        self.emulator
            .with(|m, _| m.control_out(request, value, index))
    }

    fn control_in(
        &mut self,
        request: u8,
        _value: u16,
        index: u16,
        length: u16,
    ) -> Result<Vec<u8>, UsbError> {
        self.emulator
            .with(|m, _| m.control_in(request, index, length))
    }

    fn identity(&self) -> UsbIdentity {
        let m = self.emulator.model();
        UsbIdentity {
            product_id: m.config.product_id,
            serial_number: Some(m.config.serial_number.clone()),
            location: "the simulator's Tic emulator".into(),
        }
    }
}

/// Emulators opened through the `tic` driver with `usb = "emulator"`, by device id.
#[derive(Clone, Default)]
pub struct EmulatedTics {
    opened: Arc<Mutex<HashMap<String, TicEmulator>>>,
}

impl EmulatedTics {
    /// The emulator behind device `id`, once opened.
    pub fn get(&self, id: &str) -> Option<TicEmulator> {
        self.opened
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get(id)
            .cloned()
    }

    /// The `tic` driver with its `emulator` backend: each device opened with
    /// `usb = "emulator"` gets a fresh real-time emulated Tic (a serial number, when the
    /// options give one, is the emulator's).
    pub fn factory(&self) -> TicFactory {
        let opened = self.opened.clone();
        TicFactory::default().with_backend(
            "emulator",
            Box::new(
                move |id: &str, config: &TicAxisConfig| -> Result<Box<dyn TicUsb>, TicError> {
                    let mut emulated = TicEmulatorConfig::quick();
                    if let Some(serial) = &config.serial {
                        emulated.serial_number = serial.clone();
                    }
                    if config.homing == Some(lumitexel_drivers::tic::HomingDirection::Reverse) {
                        emulated.home_switch = Some((config.min * config.steps_per_unit) as i32);
                    }
                    let emulator = TicEmulator::new(emulated);
                    opened
                        .lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .insert(id.to_owned(), emulator.clone());
                    Ok(Box::new(emulator.port()))
                },
            ),
        )
    }
}
