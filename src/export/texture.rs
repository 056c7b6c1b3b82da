//! The texture files of an export: every image a material reads for its
//! colour, its alpha cut-out or its normal map, copied once into
//! `textures/` (the bytes as they are; a texture Sylva draws, `[[texture]]`,
//! as the PNG `sylva texture` would write), and each cut-out as a grey PNG
//! mask (`NAME_mask.png`): 1 where the coverage Sylva's alpha test reads
//! (the texel's alpha, or its first channel when the image has no alpha)
//! is at least the threshold, else 0. Mitsuba's `mask` and pbrt-v4's
//! `alpha` read one channel as an opacity, stochastically where it is
//! between 0 and 1; a mask of 0 and 1 keeps Sylva's threshold (only the
//! bilinear edge between texels is blended).
//!
//! A texture a target has no slot for (a textured transmittance, a
//! specular or roughness map) is listed as unmapped by the exporter that
//! meets it ([`MaterialMaps::others`]).

use super::{Export, ExportError, ExportReport};
use crate::render::material::{MaterialTextures, TexturedField};
use crate::render::texture::{Encoding, Texture, TextureId, Wrap};
use std::collections::HashMap;

/// One written texture file.
#[derive(Clone, Debug, PartialEq)]
pub struct TextureFile {
    /// Relative to the output folder, `/`-separated (`textures/bark.png`).
    pub path: String,
    pub encoding: Encoding,
    pub wrap: Wrap,
    /// The image has an alpha channel (2 or 4 channels).
    pub has_alpha: bool,
}

impl TextureFile {
    /// Whether the values are read as stored (not sRGB-decoded).
    pub fn linear(&self) -> bool {
        self.encoding == Encoding::Linear || self.path.ends_with(".exr")
    }
}

/// An alpha cut-out: hits where the coverage is below `threshold` pass
/// through.
#[derive(Clone, Debug, PartialEq)]
pub struct AlphaMap {
    /// The file the material names.
    pub source: TextureFile,
    /// Its coverage thresholded, one channel of 0 or 1.
    pub mask: TextureFile,
    pub threshold: f32,
    /// The cut-out reads the alpha channel of the colour texture's own file.
    pub in_color: bool,
}

/// The texture maps of one material.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MaterialMaps {
    /// Diffuse or leaf-front colour, conductor F0, dielectric tint, Phong kd.
    pub color: Option<TextureFile>,
    pub alpha: Option<AlphaMap>,
    /// Tangent-space normal map (linear RGB, `(n + 1) / 2`).
    pub normal: Option<TextureFile>,
    /// Fields read from a texture that have no slot above.
    pub others: Vec<TexturedField>,
}

impl MaterialMaps {
    pub fn is_empty(&self) -> bool {
        self.color.is_none() && self.alpha.is_none() && self.normal.is_none()
    }
}

/// Copies every texture the materials read and writes the coverage
/// images; returns the maps of each material (by material index; all
/// empty when no material reads a texture).
pub fn write(ex: &Export, report: &mut ExportReport) -> Result<Vec<MaterialMaps>, ExportError> {
    let bound = &ex.built.textures.materials;
    let mut files = Files {
        ex,
        copied: HashMap::new(),
        by_source: HashMap::new(),
        masks: HashMap::new(),
        names: Vec::new(),
    };
    let mut maps = Vec::with_capacity(ex.built.materials.len());
    for m in 0..ex.built.materials.len() {
        maps.push(match bound.get(m) {
            Some(t) if !t.is_empty() => files.material(t, report)?,
            _ => MaterialMaps::default(),
        });
    }
    Ok(maps)
}

/// The files written so far, each once.
struct Files<'a, 'b> {
    ex: &'a Export<'b>,
    copied: HashMap<TextureId, TextureFile>,
    /// The name each source file was copied to.
    by_source: HashMap<std::path::PathBuf, String>,
    masks: HashMap<(TextureId, u32), TextureFile>,
    /// Names taken under `textures/`.
    names: Vec<String>,
}

impl Files<'_, '_> {
    fn material(
        &mut self,
        t: &MaterialTextures,
        report: &mut ExportReport,
    ) -> Result<MaterialMaps, ExportError> {
        let mut maps = MaterialMaps::default();
        let mut color_id = None;
        for &(field, id) in &t.fields {
            match field {
                TexturedField::Color | TexturedField::Kd if color_id.is_none() => {
                    color_id = Some(id);
                    maps.color = Some(self.copy(id, report)?);
                }
                // Leaf backs follow the front when not given: same texture.
                TexturedField::BackColor | TexturedField::BackTransmittance
                    if t.fields.iter().any(|&(f, i)| i == id && f != field) => {}
                _ => maps.others.push(field),
            }
        }
        if let Some(cut) = t.alpha {
            let source = self.copy(cut.texture, report)?;
            let mask = self.mask(cut.texture, cut.threshold, report)?;
            let in_color =
                color_id.is_some_and(|c| same_file(self.ex, c, cut.texture)) && source.has_alpha;
            maps.alpha = Some(AlphaMap {
                source,
                mask,
                threshold: cut.threshold,
                in_color,
            });
        }
        if let Some(id) = t.normal_map {
            maps.normal = Some(self.copy(id, report)?);
        }
        Ok(maps)
    }

    /// Copies texture `id`'s file into `textures/` (once).
    fn copy(
        &mut self,
        id: TextureId,
        report: &mut ExportReport,
    ) -> Result<TextureFile, ExportError> {
        if let Some(f) = self.copied.get(&id) {
            return Ok(f.clone());
        }
        let set = &self.ex.built.textures.set;
        let (src, encoding, wrap) = set
            .source(id)
            .ok_or_else(|| ExportError::Invalid("a texture made in memory has no file".into()))?;
        // A file read twice (as colour and as data) is copied once.
        let name = match self.by_source.get(src) {
            Some(n) => n.clone(),
            None => {
                let dir = self.ex.subdir("textures")?;
                let drawn = src
                    .to_str()
                    .and_then(|p| p.strip_prefix("[[texture]] "))
                    .and_then(|n| set.drawn(n).map(|img| (n, img)));
                let name;
                if let Some((n, img)) = drawn {
                    // A texture Sylva draws: its 8-bit texels as the PNG
                    // `sylva texture` writes.
                    name = self.unique_name(std::path::Path::new(&format!("{n}.png")));
                    report.files.push(self.ex.write_file(&dir.join(&name), |w| {
                        use image::ImageEncoder;
                        let kind = match img.channels {
                            1 => image::ExtendedColorType::L8,
                            2 => image::ExtendedColorType::La8,
                            3 => image::ExtendedColorType::Rgb8,
                            _ => image::ExtendedColorType::Rgba8,
                        };
                        image::codecs::png::PngEncoder::new(w)
                            .write_image(&img.data, img.width, img.height, kind)
                            .map_err(std::io::Error::other)
                    })?);
                } else {
                    name = self.unique_name(src);
                    let mut input = std::fs::File::open(src).map_err(|source| ExportError::Io {
                        path: src.to_path_buf(),
                        source,
                    })?;
                    report.files.push(self.ex.write_file(&dir.join(&name), |w| {
                        std::io::copy(&mut input, w).map(|_| ())
                    })?);
                }
                self.by_source.insert(src.to_path_buf(), name.clone());
                name
            }
        };
        let file = TextureFile {
            path: format!("textures/{name}"),
            encoding,
            wrap,
            has_alpha: channels(self.ex, id).is_multiple_of(2),
        };
        self.copied.insert(id, file.clone());
        Ok(file)
    }

    /// Writes texture `id`'s coverage thresholded at `threshold` as
    /// `textures/NAME_mask.png` (8-bit grey, 0 or 255).
    fn mask(
        &mut self,
        id: TextureId,
        threshold: f32,
        report: &mut ExportReport,
    ) -> Result<TextureFile, ExportError> {
        if let Some(f) = self.masks.get(&(id, threshold.to_bits())) {
            return Ok(f.clone());
        }
        let copied = self.copy(id, report)?;
        let Texture::Image(map) = self.ex.built.textures.set.get(id) else {
            return Err(ExportError::Invalid("a cut-out without an image".into()));
        };
        let stem = copied.path.trim_start_matches("textures/");
        let stem = stem.rsplit_once('.').map_or(stem, |s| s.0).to_string();
        let name = self.unique_name(std::path::Path::new(&format!("{stem}_mask.png")));
        let (w, h) = (map.width(), map.height());
        let odd = map.channels() % 2 == 1;
        let mut grey = Vec::with_capacity(w as usize * h as usize);
        for y in 0..h {
            for x in 0..w {
                let t = map.texel(0, x, y);
                let c = if odd { t.x } else { t.w };
                grey.push(if c >= threshold { 255u8 } else { 0 });
            }
        }
        let image = image::GrayImage::from_raw(w, h, grey).expect("one byte per texel");
        let path = self.ex.subdir("textures")?.join(&name);
        report.files.push(self.ex.write_file(&path, |out| {
            image
                .write_with_encoder(image::codecs::png::PngEncoder::new(out))
                .map_err(std::io::Error::other)
        })?);
        let file = TextureFile {
            path: format!("textures/{name}"),
            encoding: Encoding::Linear,
            wrap: copied.wrap,
            has_alpha: false,
        };
        self.masks.insert((id, threshold.to_bits()), file.clone());
        Ok(file)
    }

    /// The source's file name, with `_2`, `_3`, .. before the extension
    /// when another texture already took it.
    fn unique_name(&mut self, src: &std::path::Path) -> String {
        let file = src
            .file_name()
            .map(|f| {
                f.to_string_lossy()
                    .replace(|c: char| c.is_whitespace(), "_")
            })
            .unwrap_or_else(|| "texture".into());
        let (stem, ext) = file
            .rsplit_once('.')
            .map_or((file.clone(), String::new()), |(s, e)| {
                (s.to_string(), format!(".{e}"))
            });
        let mut name = file.clone();
        let mut k = 2;
        while self.names.contains(&name) {
            name = format!("{stem}_{k}{ext}");
            k += 1;
        }
        self.names.push(name.clone());
        name
    }
}

fn channels(ex: &Export, id: TextureId) -> usize {
    match ex.built.textures.set.get(id) {
        Texture::Image(m) => m.channels(),
        Texture::Constant(_) => 4,
    }
}

/// Whether two textures were loaded from the same file.
fn same_file(ex: &Export, a: TextureId, b: TextureId) -> bool {
    let set = &ex.built.textures.set;
    a == b || matches!((set.source(a), set.source(b)), (Some(x), Some(y)) if x.0 == y.0)
}
