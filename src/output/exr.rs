//! Linear OpenEXR output: the beauty image as R, G, B (32-bit float) plus
//! AOV layers `albedo.{R,G,B}`, `normal.{X,Y,Z}` (world-space shading
//! normal) and `depth.Z` (distance along the camera ray; infinity where
//! nothing was hit).

use super::{OutputError, write_atomic_with};
use exr::prelude::*;
use glam::Vec3;
use std::path::Path;

/// The images the film produces, all row-major, `width * height` long.
pub struct ExrLayers<'a> {
    pub width: usize,
    pub height: usize,
    pub color: &'a [Vec3],
    pub albedo: Option<&'a [Vec3]>,
    pub normal: Option<&'a [Vec3]>,
    pub depth: Option<&'a [f32]>,
}

fn vec3_channels(prefix: &str, names: [&str; 3], data: &[Vec3]) -> Vec<AnyChannel<FlatSamples>> {
    (0..3)
        .map(|c| {
            let samples: Vec<f32> = data.iter().map(|v| v[c]).collect();
            let name = if prefix.is_empty() {
                names[c].to_string()
            } else {
                format!("{prefix}.{}", names[c])
            };
            AnyChannel::new(name.as_str(), FlatSamples::F32(samples))
        })
        .collect()
}

/// Writes the layers to one multi-channel EXR file, atomically.
pub fn write_exr(path: &Path, layers: &ExrLayers) -> std::result::Result<(), OutputError> {
    let mut channels = vec3_channels("", ["R", "G", "B"], layers.color);
    if let Some(a) = layers.albedo {
        channels.extend(vec3_channels("albedo", ["R", "G", "B"], a));
    }
    if let Some(n) = layers.normal {
        channels.extend(vec3_channels("normal", ["X", "Y", "Z"], n));
    }
    if let Some(d) = layers.depth {
        channels.push(AnyChannel::new("depth.Z", FlatSamples::F32(d.to_vec())));
    }
    let channels = AnyChannels::sort(channels.into_iter().collect());
    let layer = Layer::new(
        (layers.width, layers.height),
        LayerAttributes::named("sylva"),
        Encoding::SMALL_LOSSLESS,
        channels,
    );
    write_image(path, &Image::from_layer(layer))
}

/// One flat-channel EXR image, as the writers here build it.
pub type FlatImage = Image<Layer<AnyChannels<FlatSamples>>>;

/// Writes an image atomically, naming the path in an error.
pub fn write_image(path: &Path, image: &FlatImage) -> std::result::Result<(), OutputError> {
    let mut encode_error = None;
    write_atomic_with(path, |w| {
        image.write().to_buffered(w).map_err(|e| {
            let msg = e.to_string();
            encode_error = Some(msg.clone());
            std::io::Error::other(msg)
        })
    })
    .map_err(|source| match encode_error.take() {
        Some(message) => OutputError::Encode {
            path: path.to_path_buf(),
            message,
        },
        None => OutputError::Io {
            path: path.to_path_buf(),
            source,
        },
    })
}

/// Most pixels [`read_exr_rgb`] accepts (2^27, e.g. 16384 x 8192): the
/// pixels are allocated from the header's size.
pub const MAX_READ_PIXELS: usize = 1 << 27;

/// Pixels per byte of file [`read_exr_rgb`] accepts beyond the first 2^22:
/// above what EXR's compressions reach (deflate stops near 1032:1 of the
/// raw bytes, and a pixel takes at least 6), so a small file cannot claim
/// a huge image.
pub const MAX_PIXELS_PER_BYTE: usize = 1024;

/// Checks an EXR file's header before its pixels are read: every layer's
/// size against the file's (see [`read_exr_rgb`]). For readers that let
/// the `exr` crate allocate from the header.
pub fn check_exr_file(path: &Path) -> std::result::Result<(), String> {
    let bytes = crate::input::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    check_header(&bytes).map_err(|e| format!("{}: {e}", path.display()))
}

/// Checks every layer's size in an EXR header against the file's length.
pub fn check_header(bytes: &[u8]) -> std::result::Result<(), String> {
    let meta = exr::meta::MetaData::read_from_buffered(bytes, false).map_err(|e| e.to_string())?;
    for h in &meta.headers {
        check_pixels(h.layer_size.width(), h.layer_size.height(), bytes.len())?;
    }
    Ok(())
}

/// Fails when `w x h` pixels is more than a file of `len` bytes can hold.
fn check_pixels(w: usize, h: usize, len: usize) -> std::result::Result<(), String> {
    let limit = MAX_READ_PIXELS.min((1 << 22) + len.saturating_mul(MAX_PIXELS_PER_BYTE));
    match w.checked_mul(h) {
        Some(n) if n <= limit => Ok(()),
        _ => Err(format!(
            "{w}x{h} pixels is more than the limit of {limit} for a file of {len} bytes"
        )),
    }
}

/// Reads the R, G, B channels of the first layer of an EXR file or pipe
/// (used by tests and by image comparisons). The header's size is checked
/// against the file's size and [`MAX_READ_PIXELS`] before any pixel is
/// allocated.
pub fn read_exr_rgb(path: &Path) -> std::result::Result<(usize, usize, Vec<Vec3>), String> {
    let fail = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let bytes = crate::input::read(path).map_err(|e| fail(&e))?;
    check_header(&bytes).map_err(|e| fail(&e))?;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .rgba_channels(
            |res, _| {
                let (w, h) = (res.width(), res.height());
                (w, h, vec![Vec3::ZERO; w * h])
            },
            |(w, _, px): &mut (usize, usize, Vec<Vec3>),
             pos,
             (r, g, b, _a): (f32, f32, f32, f32)| {
                if let Some(p) = px.get_mut(pos.y() * *w + pos.x()) {
                    *p = Vec3::new(r, g, b);
                }
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_buffered(std::io::Cursor::new(bytes))
        .map_err(|e| fail(&e))?;
    Ok(image.layer_data.channel_data.pixels)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exr_round_trip_is_lossless() {
        let dir = std::env::temp_dir().join(format!("sylva-exr-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("t.exr");
        let color: Vec<Vec3> = (0..6)
            .map(|i| Vec3::new(i as f32 * 0.5, 100.0, 1e-3))
            .collect();
        // Every layer different, so that a swapped or misnamed one shows;
        // depth holds an infinity (a pixel that saw nothing).
        let albedo: Vec<Vec3> = (0..6)
            .map(|i| Vec3::new(0.1, 0.2 * i as f32, 0.3))
            .collect();
        let normal: Vec<Vec3> = (0..6).map(|i| Vec3::new(-1.0, i as f32, 0.25)).collect();
        let depth = vec![1.0f32, 2.5, f32::INFINITY, 4.0, 1e-6, 1e6];
        write_exr(
            &p,
            &ExrLayers {
                width: 3,
                height: 2,
                color: &color,
                albedo: Some(&albedo),
                normal: Some(&normal),
                depth: Some(&depth),
            },
        )
        .unwrap();
        let (w, h, px) = read_exr_rgb(&p).unwrap();
        assert_eq!((w, h), (3, 2));
        assert_eq!(px, color);
        // Each named channel holds its own values, bit for bit.
        let image = read_all_flat_layers_from_file(&p).unwrap();
        let layer = &image.layer_data[0];
        let channel = |name: &str| -> Vec<u32> {
            let c = layer
                .channel_data
                .list
                .iter()
                .find(|c| c.name == *name)
                .unwrap_or_else(|| panic!("no channel {name}"));
            match &c.sample_data {
                FlatSamples::F32(v) => v.iter().map(|x| x.to_bits()).collect(),
                _ => panic!("{name} is not f32"),
            }
        };
        let bits =
            |v: &[Vec3], k: usize| -> Vec<u32> { v.iter().map(|x| x[k].to_bits()).collect() };
        for (k, axis) in ["R", "G", "B"].iter().enumerate() {
            assert_eq!(channel(&format!("albedo.{axis}")), bits(&albedo, k));
        }
        for (k, axis) in ["X", "Y", "Z"].iter().enumerate() {
            assert_eq!(channel(&format!("normal.{axis}")), bits(&normal, k));
        }
        let d: Vec<u32> = depth.iter().map(|x| x.to_bits()).collect();
        assert_eq!(channel("depth.Z"), d);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
