//! Wire types of the lumitexel HTTP/WebSocket API and of the metadata stored beside captures.
//! Serde and OpenAPI schemas only; no logic lives here.

pub mod capture;
pub mod dark;
pub mod device;
pub mod error;
pub mod estop;
pub mod event;
pub mod health;
pub mod incomplete;
pub mod lease;
pub mod prompt;
pub mod session;
pub mod whole;

pub use capture::*;
pub use dark::*;
pub use device::*;
pub use error::*;
pub use estop::*;
pub use event::*;
pub use health::*;
pub use incomplete::*;
pub use lease::*;
pub use prompt::*;
pub use session::*;
