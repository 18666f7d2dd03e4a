//! The lumitexel daemon as a library: configuration, one actor per device, the capture
//! workflow and its storage, and the HTTP/WebSocket API that `lumitexel serve` runs.
//! `router(state)` is the whole service, so tests can call it without a socket.

pub mod actor;
pub mod api;
pub mod authority;
pub mod camera_files;
pub mod capture;
pub mod config;
pub mod conform;
pub mod darks;
pub mod jobs;
pub mod latch;
pub mod model_output;
pub mod motion;
pub mod prompts;
pub mod reconnector;
pub mod reconstruct_input;
pub mod rig;
pub mod session;
pub mod storage;

#[cfg(test)]
mod fake;

pub use api::{AppState, router};
pub use config::{DEFAULT_RIG_TOML, RigConfig};
pub use rig::Rig;
pub use storage::Storage;
