//! PNG output: exposure, a filmic tone curve, then the sRGB transfer
//! function, 8 bits per channel.
//!
//! The tone curve is Narkowicz's fit of the ACES reference rendering
//! transform, applied per channel to `exposure * radiance`; it maps 0 to 0,
//! rolls highlights off smoothly and saturates at 1.

use super::{OutputError, write_atomic};
use glam::Vec3;
use std::path::Path;

/// The ACES filmic curve (Narkowicz 2015 fit).
pub fn aces_filmic(x: f32) -> f32 {
    let x = x.max(0.0);
    ((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)).clamp(0.0, 1.0)
}

/// Linear to sRGB-encoded, both in [0, 1].
pub fn srgb_encode(c: f32) -> f32 {
    if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// Tone maps one linear pixel to 8-bit sRGB.
pub fn tone_map(rgb: Vec3, exposure: f32) -> [u8; 3] {
    let f = |c: f32| {
        let c = if c.is_finite() { c } else { 0.0 };
        (srgb_encode(aces_filmic(c * exposure)) * 255.0 + 0.5) as u8
    };
    [f(rgb.x), f(rgb.y), f(rgb.z)]
}

/// Writes a tone-mapped PNG of a row-major linear image.
pub fn write_png(
    path: &Path,
    width: u32,
    height: u32,
    pixels: &[Vec3],
    exposure: f32,
) -> Result<(), OutputError> {
    let mut bytes = Vec::with_capacity(pixels.len() * 3);
    for p in pixels {
        bytes.extend_from_slice(&tone_map(*p, exposure));
    }
    write_png_rgb8(path, width, height, &bytes)
}

/// Writes 8-bit RGB bytes as a PNG, atomically.
pub fn write_png_rgb8(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<(), OutputError> {
    write_png8(path, width, height, 3, rgb)
}

/// Writes 8-bit bytes of `channels` (1 grey, 2 grey + alpha, 3 RGB, 4
/// RGBA) a pixel as a PNG, atomically.
pub fn write_png8(
    path: &Path,
    width: u32,
    height: u32,
    channels: u8,
    bytes: &[u8],
) -> Result<(), OutputError> {
    let colour = match channels {
        1 => image::ExtendedColorType::L8,
        2 => image::ExtendedColorType::La8,
        3 => image::ExtendedColorType::Rgb8,
        _ => image::ExtendedColorType::Rgba8,
    };
    let mut encoded = Vec::new();
    image::codecs::png::PngEncoder::new(&mut encoded)
        .write_image(bytes, width, height, colour)
        .map_err(|e| OutputError::Encode {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
    write_atomic(path, &encoded).map_err(|source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    })
}

use image::ImageEncoder;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tone_curve_endpoints() {
        assert_eq!(tone_map(Vec3::ZERO, 1.0), [0, 0, 0]);
        assert_eq!(tone_map(Vec3::splat(1e6), 1.0), [255, 255, 255]);
        assert_eq!(tone_map(Vec3::splat(f32::NAN), 1.0), [0, 0, 0]);
        // Monotone.
        let mut last = 0.0;
        for i in 0..100 {
            let y = aces_filmic(i as f32 * 0.1);
            assert!(y >= last);
            last = y;
        }
        assert!((srgb_encode(1.0) - 1.0).abs() < 1e-6);
    }
}
