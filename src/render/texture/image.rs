//! Image files as textures: PNG (8 or 16 bits per channel; grey, grey +
//! alpha, RGB, RGBA) and EXR (linear RGB). A PNG's size is read from its
//! header and refused above [`MAX_TEXTURE_SIDE`] or [`MAX_TEXTURE_PIXELS`]
//! before anything is decoded; an EXR's header is checked against its
//! file's size the same way (`output::exr`).

use super::TextureError;
use super::mipmap::{MipMap, Wrap};
use std::io::Read;
use std::path::Path;

/// Longest side of a texture, in texels.
pub const MAX_TEXTURE_SIDE: u32 = 16_384;

/// Most texels of one texture (4096 x 4096 x 4, or 8192 x 8192): with four
/// channels and its mip chain about 1.4 GB, the most one file may take.
pub const MAX_TEXTURE_PIXELS: u64 = 1 << 26;

/// How a file's values become linear ones.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Encoding {
    /// Colours: a PNG's R, G, B (or grey) are sRGB-decoded; alpha is linear.
    #[default]
    Srgb,
    /// Data (roughness, normals, alpha): values as stored, scaled to [0, 1].
    Linear,
}

/// The sRGB transfer function's inverse (IEC 61966-2-1).
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.040_45 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Loads an image file into a mip chain (PNG or EXR by extension).
pub fn load(path: &Path, encoding: Encoding, wrap: Wrap) -> Result<MipMap, TextureError> {
    let fail = |message: String| TextureError::File {
        path: path.to_path_buf(),
        message,
    };
    if !path.is_file() {
        return Err(fail("no such file".into()));
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    let (w, h, channels, texels) = match ext.as_deref() {
        Some("png") => load_png(path, encoding).map_err(fail)?,
        Some("exr") => load_exr(path).map_err(fail)?,
        _ => return Err(fail("a texture must be a .png or .exr file".into())),
    };
    Ok(MipMap::new(w, h, channels, texels, wrap))
}

/// Width, height and colour type (0 grey, 2 RGB, 3 palette, 4 grey +
/// alpha, 6 RGBA) from a PNG's IHDR chunk, the file's first 26 bytes.
pub fn png_header(path: &Path) -> Result<(u32, u32, u8), String> {
    let mut head = [0u8; 26];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .map_err(|e| format!("cannot read a PNG header: {e}"))?;
    if &head[..8] != b"\x89PNG\r\n\x1a\n" || &head[12..16] != b"IHDR" {
        return Err("not a PNG file (bad signature or no IHDR chunk)".into());
    }
    let be = |i: usize| u32::from_be_bytes(head[i..i + 4].try_into().expect("4 bytes"));
    Ok((be(16), be(20), head[25]))
}

fn check_size(w: u32, h: u32) -> Result<(), String> {
    if w == 0 || h == 0 {
        return Err(format!("{w}x{h} texels: the image is empty"));
    }
    if w > MAX_TEXTURE_SIDE || h > MAX_TEXTURE_SIDE || w as u64 * h as u64 > MAX_TEXTURE_PIXELS {
        return Err(format!(
            "{w}x{h} texels is more than a texture may hold ({MAX_TEXTURE_SIDE} per side, {MAX_TEXTURE_PIXELS} in all)"
        ));
    }
    Ok(())
}

type Texels = (u32, u32, usize, Vec<f32>);

/// 8-bit texels (`channels` a texel) as floats in [0, 1], decoded as
/// [`load`] decodes a PNG of them: `v / 255`, colour channels then from
/// sRGB when `encoding` says so (alpha stays linear).
pub fn texels_from_u8(bytes: &[u8], channels: usize, encoding: Encoding) -> Vec<f32> {
    let mut texels: Vec<f32> = bytes.iter().map(|&b| b as f32 / u8::MAX as f32).collect();
    decode_srgb(&mut texels, channels, encoding);
    texels
}

/// sRGB-decodes the colour channels of `texels` in place (not alpha, the
/// second of grey + alpha and the fourth of RGBA).
fn decode_srgb(texels: &mut [f32], channels: usize, encoding: Encoding) {
    if encoding != Encoding::Srgb {
        return;
    }
    let colour = if channels.is_multiple_of(2) {
        channels - 1
    } else {
        channels
    };
    for px in texels.chunks_exact_mut(channels) {
        for c in &mut px[..colour] {
            *c = srgb_to_linear(*c);
        }
    }
}

fn load_png(path: &Path, encoding: Encoding) -> Result<Texels, String> {
    let (w, h, _) = png_header(path)?;
    check_size(w, h)?;
    let bytes = crate::input::read(path).map_err(|e| e.to_string())?;
    let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
        .map_err(|e| format!("cannot decode the PNG: {e}"))?;
    let channels = img.color().channel_count() as usize;
    let mut texels = match channels {
        1 => img.to_luma32f().into_raw(),
        2 => img.to_luma_alpha32f().into_raw(),
        3 => img.to_rgb32f().into_raw(),
        _ => img.to_rgba32f().into_raw(),
    };
    let channels = channels.clamp(1, 4);
    decode_srgb(&mut texels, channels, encoding);
    Ok((w, h, channels, texels))
}

fn load_exr(path: &Path) -> Result<Texels, String> {
    let prefix = format!("{}: ", path.display());
    let (w, h, rgb) = crate::output::exr::read_exr_rgb(path)
        .map_err(|e| e.strip_prefix(&prefix).unwrap_or(&e).to_string())?;
    let (w32, h32) = (
        u32::try_from(w).unwrap_or(u32::MAX),
        u32::try_from(h).unwrap_or(u32::MAX),
    );
    check_size(w32, h32)?;
    if rgb.iter().any(|c| !c.is_finite()) {
        return Err("the EXR holds a value that is not finite".into());
    }
    let texels = rgb.iter().flat_map(|c| c.to_array()).collect();
    Ok((w32, h32, 3, texels))
}
