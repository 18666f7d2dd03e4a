//! Linear f32 RGB images and their EXR and PNG files.

use std::path::Path;

/// Why an image file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    #[error("{path}: {message}")]
    File { path: String, message: String },
    #[error("image is {got_width}×{got_height}, expected {width}×{height}")]
    Size { width: u32, height: u32, got_width: u32, got_height: u32 },
}

/// Row-major linear RGB, f32 per channel.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearImage {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[f32; 3]>,
}

impl LinearImage {
    pub fn new(width: u32, height: u32) -> Self {
        Self { width, height, pixels: vec![[0.0; 3]; width as usize * height as usize] }
    }

    pub fn get(&self, x: u32, y: u32) -> [f32; 3] {
        self.pixels[y as usize * self.width as usize + x as usize]
    }

    pub fn set(&mut self, x: u32, y: u32, value: [f32; 3]) {
        let w = self.width as usize;
        self.pixels[y as usize * w + x as usize] = value;
    }

    /// Write as an RGB f32 OpenEXR file.
    pub fn write_exr(&self, path: &Path) -> Result<(), ImageError> {
        let _ = path;
        todo!()
    }

    /// Read the RGB layer of an OpenEXR file.
    pub fn read_exr(path: &Path) -> Result<Self, ImageError> {
        let _ = path;
        todo!()
    }

    /// Write as an 8-bit sRGB-encoded PNG after multiplying by `scale` (previews).
    pub fn write_preview_png(&self, path: &Path, scale: f32) -> Result<(), ImageError> {
        let _ = (path, scale);
        todo!()
    }
}
