//! Linear f32 RGB images and their EXR and PNG files.

use std::path::Path;

use image::ImageEncoder;

/// Why an image file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    #[error("{path}: {message}")]
    File { path: String, message: String },
    #[error("image is {got_width}×{got_height}, expected {width}×{height}")]
    Size {
        width: u32,
        height: u32,
        got_width: u32,
        got_height: u32,
    },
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
        Self {
            width,
            height,
            pixels: vec![[0.0; 3]; width as usize * height as usize],
        }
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
        write_exr_layers(path, &[("", self)])
    }

    /// Read the RGB layer of an OpenEXR file (channels `R`, `G`, `B`, any sample type).
    pub fn read_exr(path: &Path) -> Result<Self, ImageError> {
        Self::read_exr_layer(path, "")
    }

    /// Read layer `layer` (channels `layer.R`, `layer.G`, `layer.B`; `""` is the RGB layer).
    pub fn read_exr_layer(path: &Path, layer: &str) -> Result<Self, ImageError> {
        let file = std::fs::File::open(path)
            .map_err(|e| file_error(path, format!("cannot read EXR: {e}")))?;
        read_layer(std::io::BufReader::new(file), layer, path)
    }

    /// Read layer `layer` of an OpenEXR file already in memory; `origin` names it in errors.
    pub fn read_exr_layer_bytes(
        bytes: &[u8],
        layer: &str,
        origin: &Path,
    ) -> Result<Self, ImageError> {
        read_layer(std::io::Cursor::new(bytes), layer, origin)
    }

    /// Read a PNG: 16-bit channels as linear values in [0, 1] (camera frames), 8-bit channels
    /// as sRGB-encoded (previews); alpha is dropped, grey becomes three equal channels.
    pub fn read_png(path: &Path) -> Result<Self, ImageError> {
        let decoded =
            image::open(path).map_err(|e| file_error(path, format!("cannot read PNG: {e}")))?;
        let (width, height) = (decoded.width(), decoded.height());
        let sixteen_bit = decoded.color().bytes_per_pixel() > decoded.color().channel_count();
        let pixels = if sixteen_bit {
            decoded
                .into_rgb16()
                .pixels()
                .map(|p| p.0.map(|c| f32::from(c) / 65535.0))
                .collect()
        } else {
            decoded
                .into_rgb8()
                .pixels()
                .map(|p| p.0.map(srgb_to_linear))
                .collect()
        };
        Ok(LinearImage {
            width,
            height,
            pixels,
        })
    }

    /// Read an OpenEXR (`.exr`) or PNG (`.png`) file, chosen by the extension.
    pub fn read(path: &Path) -> Result<Self, ImageError> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("exr") => Self::read_exr(path),
            Some("png") => Self::read_png(path),
            _ => Err(file_error(path, "not an image file; use .exr or .png")),
        }
    }

    /// Write as an 8-bit sRGB-encoded PNG after multiplying by `scale` (previews).
    pub fn write_preview_png(&self, path: &Path, scale: f32) -> Result<(), ImageError> {
        image::save_buffer_with_format(
            path,
            &self.preview_bytes(scale),
            self.width,
            self.height,
            image::ColorType::Rgb8,
            image::ImageFormat::Png,
        )
        .map_err(|e| file_error(path, format!("cannot write PNG: {e}")))
    }

    /// The same preview as an in-memory PNG file.
    pub fn preview_png(&self, scale: f32) -> Result<Vec<u8>, ImageError> {
        let mut png = Vec::new();
        image::codecs::png::PngEncoder::new(&mut png)
            .write_image(
                &self.preview_bytes(scale),
                self.width,
                self.height,
                image::ExtendedColorType::Rgb8,
            )
            .map_err(|e| file_error(Path::new("<preview>"), format!("cannot encode PNG: {e}")))?;
        Ok(png)
    }

    /// Scale that maps the `quantile` (0..1) of the green channel to 0.9: an automatic exposure.
    pub fn auto_exposure_scale(&self, quantile: f64) -> f32 {
        let mut green: Vec<f32> = self
            .pixels
            .iter()
            .map(|p| p[1])
            .filter(|g| g.is_finite() && *g > 0.0)
            .collect();
        if green.is_empty() {
            return 1.0;
        }
        let k = ((green.len() - 1) as f64 * quantile.clamp(0.0, 1.0)) as usize;
        let (_, value, _) = green.select_nth_unstable_by(k, f32::total_cmp);
        0.9 / *value
    }

    fn preview_bytes(&self, scale: f32) -> Vec<u8> {
        self.pixels
            .iter()
            .flat_map(|p| p.map(|c| srgb_byte(c * scale)))
            .collect()
    }
}

/// Write several same-sized images into one OpenEXR file as f32 channels: the layer named ""
/// as `R`, `G`, `B`, the others as `name.R`, `name.G`, `name.B` (the OpenEXR layer convention).
pub fn write_exr_layers(path: &Path, layers: &[(&str, &LinearImage)]) -> Result<(), ImageError> {
    use exr::prelude::*;
    let Some((_, first)) = layers.first() else {
        return Err(file_error(path, "no layers to write"));
    };
    let (width, height) = (first.width, first.height);
    if let Some((_, other)) = layers
        .iter()
        .find(|(_, l)| (l.width, l.height) != (width, height))
    {
        return Err(ImageError::Size {
            width,
            height,
            got_width: other.width,
            got_height: other.height,
        });
    }
    let mut channels = SmallVec::new();
    for (name, image) in layers {
        for (k, channel) in ["R", "G", "B"].into_iter().enumerate() {
            let full = if name.is_empty() {
                channel.to_string()
            } else {
                format!("{name}.{channel}")
            };
            let samples = image.pixels.iter().map(|p| p[k]).collect();
            channels.push(AnyChannel::new(full.as_str(), FlatSamples::F32(samples)));
        }
    }
    let layer = Layer::new(
        (width as usize, height as usize),
        LayerAttributes::default(),
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(channels),
    );
    Image::from_layer(layer)
        .write()
        .to_file(path)
        .map_err(|e| file_error(path, format!("cannot write EXR: {e}")))
}

/// The three channels of `layer` (see `write_exr_layers`) read from `source` as f32.
fn read_layer(
    source: impl std::io::Read + std::io::Seek + Send,
    layer: &str,
    origin: &Path,
) -> Result<LinearImage, ImageError> {
    use exr::prelude::*;
    let name = |c: &str| {
        if layer.is_empty() {
            c.to_string()
        } else {
            format!("{layer}.{c}")
        }
    };
    let (r, g, b) = (name("R"), name("G"), name("B"));
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .specific_channels()
        .required(r.as_str())
        .required(g.as_str())
        .required(b.as_str())
        .collect_pixels(
            |size, _| LinearImage::new(size.width() as u32, size.height() as u32),
            |image: &mut LinearImage, at, (r, g, b): (f32, f32, f32)| {
                image.set(at.x() as u32, at.y() as u32, [r, g, b])
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_buffered(source)
        .map_err(|e| file_error(origin, format!("cannot read EXR: {e}")))?;
    Ok(image.layer_data.channel_data.pixels)
}

fn file_error(path: &Path, message: impl std::fmt::Display) -> ImageError {
    ImageError::File {
        path: path.display().to_string(),
        message: message.to_string(),
    }
}

/// An 8-bit sRGB code to its linear value (IEC 61966-2-1).
fn srgb_to_linear(code: u8) -> f32 {
    let c = f32::from(code) / 255.0;
    if c <= 0.040_45 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear value to an 8-bit sRGB code (IEC 61966-2-1), clamped to [0, 1].
fn srgb_byte(linear: f32) -> u8 {
    let c = if linear.is_nan() {
        0.0
    } else {
        linear.clamp(0.0, 1.0)
    };
    let encoded = if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    };
    (encoded * 255.0).round() as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gradient(width: u32, height: u32) -> LinearImage {
        let mut image = LinearImage::new(width, height);
        for y in 0..height {
            for x in 0..width {
                image.set(
                    x,
                    y,
                    [
                        x as f32 * 0.37 + 1e-3,
                        y as f32 * 1.5e4,
                        (x * y) as f32 * -1e-6,
                    ],
                );
            }
        }
        image
    }

    #[test]
    fn exr_round_trip_is_exact() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("hdr.exr");
        let image = gradient(37, 21);
        image.write_exr(&path).unwrap();
        assert_eq!(LinearImage::read_exr(&path).unwrap(), image);
    }

    #[test]
    fn exr_layers_keep_rgb_readable_and_name_the_rest() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("layers.exr");
        let image = gradient(8, 5);
        let mut variance = LinearImage::new(8, 5);
        variance
            .pixels
            .iter_mut()
            .enumerate()
            .for_each(|(i, p)| *p = [i as f32; 3]);
        write_exr_layers(&path, &[("", &image), ("variance", &variance)]).unwrap();
        assert_eq!(LinearImage::read_exr(&path).unwrap(), image);
        assert_eq!(
            LinearImage::read_exr_layer(&path, "variance").unwrap(),
            variance
        );
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(
            LinearImage::read_exr_layer_bytes(&bytes, "variance", &path).unwrap(),
            variance
        );
        assert!(LinearImage::read_exr_layer_bytes(&bytes[..100], "", &path).is_err());
        assert!(LinearImage::read_exr_layer(&path, "signal").is_err());
        let file = exr::prelude::read_all_flat_layers_from_file(&path).unwrap();
        let names: Vec<String> = file.layer_data[0]
            .channel_data
            .list
            .iter()
            .map(|c| c.name.to_string())
            .collect();
        assert_eq!(
            names,
            ["B", "G", "R", "variance.B", "variance.G", "variance.R"]
        );
        let err = write_exr_layers(&path, &[("", &image), ("small", &LinearImage::new(2, 2))])
            .unwrap_err();
        assert_eq!(err.to_string(), "image is 2×2, expected 8×5");
    }

    #[test]
    fn exr_from_other_writers_with_alpha_and_half_floats_is_read() {
        use exr::prelude::*;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rgba16.exr");
        write_rgba_file(&path, 4, 3, |x, y| {
            (
                f16::from_f32(x as f32 * 0.5),
                f16::from_f32(y as f32),
                f16::from_f32(2.0),
                f16::from_f32(1.0),
            )
        })
        .unwrap();
        let image = LinearImage::read_exr(&path).unwrap();
        assert_eq!((image.width, image.height), (4, 3));
        assert_eq!(image.get(3, 2), [1.5, 2.0, 2.0]);
        let err = LinearImage::read_exr(&dir.path().join("missing.exr")).unwrap_err();
        assert!(
            err.to_string().contains("missing.exr: cannot read EXR"),
            "{err}"
        );
    }

    #[test]
    fn png_reads_16_bit_as_linear_and_8_bit_as_srgb() {
        let dir = tempfile::tempdir().unwrap();
        let deep = dir.path().join("frame.png");
        let values: Vec<u16> = vec![0, 1000, 65535, 32768, 7, 12345];
        image::ImageBuffer::<image::Rgb<u16>, _>::from_raw(2, 1, values.clone())
            .unwrap()
            .save(&deep)
            .unwrap();
        let read = LinearImage::read(&deep).unwrap();
        let expected: Vec<f32> = values.iter().map(|v| f32::from(*v) / 65535.0).collect();
        assert_eq!(read.pixels.concat(), expected);
        let preview = dir.path().join("preview.PNG");
        let mut image = LinearImage::new(3, 1);
        image.set(0, 0, [0.0, 0.5, 1.0]);
        image.set(1, 0, [0.001, 0.2, 0.75]);
        image.write_preview_png(&preview, 1.0).unwrap();
        let back = LinearImage::read(&preview).unwrap();
        for (got, want) in back.pixels.concat().iter().zip(image.pixels.concat()) {
            assert!(
                (got - want).abs() <= 0.01 * want.max(0.02),
                "{got} vs {want}"
            );
        }
        let err = LinearImage::read(&dir.path().join("frame.tiff")).unwrap_err();
        assert!(err.to_string().contains("use .exr or .png"), "{err}");
    }

    #[test]
    fn preview_png_is_srgb_encoded() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("preview.png");
        let mut image = LinearImage::new(3, 1);
        image.set(0, 0, [0.0, 0.5, 1.0]);
        image.set(1, 0, [0.001, 0.214_041, 7.0]);
        image.set(2, 0, [-1.0, f32::NAN, 0.1]);
        image.write_preview_png(&path, 2.0).unwrap();
        let png = image::open(&path).unwrap().to_rgb8();
        // 2·0.5 = 1 → 255; 0.002 → 12.92·0.002·255 = 6.6 → 7; 0.428 → 0.6858·255 → 175; 0.2 → 124.
        assert_eq!(png.get_pixel(0, 0).0, [0, 255, 255]);
        assert_eq!(png.get_pixel(1, 0).0, [7, 175, 255]);
        assert_eq!(png.get_pixel(2, 0).0, [0, 0, 124]);
    }
}
