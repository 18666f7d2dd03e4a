//! Typed reading of TOML option tables (`[simulation]`, device options, fault tables): the
//! drivers' option reader, so every error names the key and unknown keys are refused alike.

pub use lumitexel_drivers::options::OptionError;
pub(crate) use lumitexel_drivers::options::Options;
