//! Why a registration could not be computed.

/// Errors of silhouette extraction and pose search, naming the input at fault.
#[derive(Debug, thiserror::Error)]
pub enum RegistrationError {
    #[error("silhouette image: {0}")]
    EmptySilhouette(String),
    #[error("{what} is {got_width}×{got_height}, the image is {width}×{height}")]
    SizeMismatch {
        what: &'static str,
        width: u32,
        height: u32,
        got_width: u32,
        got_height: u32,
    },
    #[error("{field}: {message}")]
    InvalidParameter {
        field: &'static str,
        message: String,
    },
    #[error("mesh: {0}")]
    Mesh(String),
}
