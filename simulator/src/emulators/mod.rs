//! Protocol emulators of real controllers, so real drivers are tested against a device whose
//! state the test can read: serial ones on pseudo-terminals, USB ones behind the driver's seam.

pub mod dmx;
pub mod grbl;
pub mod pty;
pub mod tic;
pub mod uvc_replay;

pub use dmx::{DmxEmulator, DmxTruth};
pub use grbl::{EmulatedAxis, GrblEmulator, GrblEmulatorConfig, GrblTruth};
pub use tic::{EmulatedTics, TicEmulator, TicEmulatorConfig, TicTruth};
pub use uvc_replay::UvcReplay;
