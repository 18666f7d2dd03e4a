//! Protocol emulators of real controllers on pseudo-terminals, so real drivers are tested over
//! a real serial port against a device whose state the test can read.

pub mod dmx;
pub mod grbl;
pub mod pty;

pub use dmx::{DmxEmulator, DmxTruth};
pub use grbl::{EmulatedAxis, GrblEmulator, GrblEmulatorConfig, GrblTruth};
