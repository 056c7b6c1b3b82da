//! Textures: the closed set of what a material field can read at a hit
//! point, and the set of a world's textures, each file loaded once.
//!
//! A material field that takes a colour or a number takes a texture in
//! its place: a file name (relative to the scene file), or a table naming
//! the file and how to read it:
//!
//! ```toml
//! [[material]]
//! name = "bark"
//! type = "diffuse"
//! color = "textures/bark.png"      # sRGB-decoded, repeats
//! normal_map = "textures/bark_n.png"  # tangent space, linear
//!
//! [[material]]
//! name = "twig"
//! type = "leaf"
//! color = { file = "textures/twig.png", wrap = "clamp" }
//! alpha = "textures/twig.png"      # cut-out: the PNG's alpha (or grey)
//! alpha_threshold = 0.5            # a hit below it is no hit; in [0, 1]
//! roughness = { file = "r.png", encoding = "linear" }   # (conductor)
//! ```
//!
//! Colour fields (`color`, `transmittance`, `back_color`,
//! `back_transmittance`, `ka`, `kd`, `ks`, `kr`, `kt`) decode a PNG's
//! values from sRGB by default (`encoding = "linear"` reads them as
//! stored); `roughness`, `roughness_v`, `alpha` and `normal_map` read
//! data, linear. EXR files are linear. Scalars read the first channel.
//!
//! Lookups are trilinear (`mipmap.rs`) at the level the hit's ray cone
//! asks for (`cone.rs`); the alpha test reads the finest level
//! bilinearly, so that whether a ray hits does not depend on its path.

pub mod cone;
pub mod image;
pub mod mipmap;
pub mod normal_map;

pub use cone::Footprint;
pub use image::{Encoding, MAX_TEXTURE_PIXELS, MAX_TEXTURE_SIDE, srgb_to_linear};
pub use mipmap::{MipMap, Wrap};

use glam::{Vec2, Vec4};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Why a texture could not be made; names its file.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TextureError {
    #[error("{}: {message}", path.display())]
    File { path: PathBuf, message: String },
}

/// The closed set of textures. Procedural kinds join as variants here,
/// evaluated by the same `eval`.
#[derive(Clone, Debug, PartialEq)]
pub enum Texture {
    /// The same RGBA everywhere.
    Constant(Vec4),
    /// An image file with its mip chain.
    Image(MipMap),
}

/// Index of a texture in its [`TextureSet`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TextureId(pub u32);

impl Texture {
    /// Filtered RGBA at `uv` for a hit of footprint `fp`.
    #[inline]
    pub fn eval(&self, uv: Vec2, fp: Footprint) -> Vec4 {
        match self {
            Texture::Constant(c) => *c,
            Texture::Image(m) => m.trilinear(uv, fp.lod(m.width(), m.height())),
        }
    }

    /// The finest level's bilinear value (the alpha test's lookup).
    #[inline]
    pub fn eval_sharp(&self, uv: Vec2) -> Vec4 {
        match self {
            Texture::Constant(c) => *c,
            Texture::Image(m) => m.bilinear(0, uv),
        }
    }

    /// The cut-out coverage at `uv`: the alpha channel of an image that
    /// has one, else its first channel (a grey mask).
    #[inline]
    pub fn coverage(&self, uv: Vec2) -> f32 {
        let v = self.eval_sharp(uv);
        match self {
            Texture::Image(m) if m.channels() % 2 == 1 => v.x,
            _ => v.w,
        }
    }

    pub fn memory_bytes(&self) -> usize {
        match self {
            Texture::Constant(_) => std::mem::size_of::<Vec4>(),
            Texture::Image(m) => m.memory_bytes(),
        }
    }
}

/// A world's textures. Image files are loaded once each, keyed by their
/// canonical path, encoding and wrap mode, and shared by every material
/// and instance that names them.
#[derive(Clone, Debug, Default)]
pub struct TextureSet {
    textures: Vec<Texture>,
    files: HashMap<(PathBuf, Encoding, Wrap), TextureId>,
    /// Textures drawn at load (`[[texture]]`), by name: their 8-bit
    /// texels, turned into a mip chain per encoding and wrap on first use.
    drawn: HashMap<String, crate::texgen::Image>,
}

impl TextureSet {
    pub fn new() -> Self {
        Self::default()
    }

    /// The texture of image file `path`, loaded on first use.
    pub fn load(
        &mut self,
        path: &Path,
        encoding: Encoding,
        wrap: Wrap,
    ) -> Result<TextureId, TextureError> {
        let canonical = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
        let key = (canonical, encoding, wrap);
        if let Some(&id) = self.files.get(&key) {
            return Ok(id);
        }
        let map = image::load(path, encoding, wrap)?;
        let id = self.add(Texture::Image(map));
        self.files.insert(key, id);
        Ok(id)
    }

    /// Registers a drawn texture under `name` (a `[[texture]]` table).
    pub fn add_drawn(&mut self, name: &str, image: crate::texgen::Image) {
        self.drawn.insert(name.to_string(), image);
    }

    /// The drawn texture named `name`, if there is one.
    pub fn drawn(&self, name: &str) -> Option<&crate::texgen::Image> {
        self.drawn.get(name)
    }

    /// The texture of the drawn texture `name`, read with `encoding` and
    /// `wrap`: the same texels as its PNG loaded with [`TextureSet::load`].
    /// `None` when no texture is drawn under that name.
    pub fn load_drawn(&mut self, name: &str, encoding: Encoding, wrap: Wrap) -> Option<TextureId> {
        let key = (PathBuf::from(format!("[[texture]] {name}")), encoding, wrap);
        if let Some(&id) = self.files.get(&key) {
            return Some(id);
        }
        let img = self.drawn.get(name)?;
        let channels = img.channels as usize;
        let texels = image::texels_from_u8(&img.data, channels, encoding);
        let map = MipMap::new(img.width, img.height, channels, texels, wrap);
        let id = self.add(Texture::Image(map));
        self.files.insert(key, id);
        Some(id)
    }

    /// Adds a texture made in memory (a constant, a procedural one).
    pub fn add(&mut self, t: Texture) -> TextureId {
        self.textures.push(t);
        TextureId(self.textures.len() as u32 - 1)
    }

    #[inline]
    pub fn get(&self, id: TextureId) -> &Texture {
        &self.textures[id.0 as usize]
    }

    pub fn len(&self) -> usize {
        self.textures.len()
    }

    pub fn is_empty(&self) -> bool {
        self.textures.is_empty()
    }

    /// The file texture `id` was loaded from (canonical path), with its
    /// encoding and wrap mode; `None` for a texture made in memory.
    pub fn source(&self, id: TextureId) -> Option<(&Path, Encoding, Wrap)> {
        self.files
            .iter()
            .find(|(_, v)| **v == id)
            .map(|((p, e, w), _)| (p.as_path(), *e, *w))
    }

    /// Image files loaded.
    pub fn file_count(&self) -> usize {
        self.files.len()
    }

    /// Bytes held by every texture, mip levels included.
    pub fn memory_bytes(&self) -> usize {
        self.textures.iter().map(Texture::memory_bytes).sum()
    }
}
