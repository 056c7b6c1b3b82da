//! `[[texture]]` tables: textures Sylva draws at load (`crate::texgen`),
//! registered under their names, which material fields then use in place
//! of a file name (`color = "oak_leaves"`). A name shadows a file of the
//! same name. See `crate::texgen` for the kinds and their parameters.

use super::{LoadedScene, SceneError};
use crate::render::texture::TextureSet;
use crate::texgen::{self, Kind, Params, TexgenError};
use serde::Deserialize;
use std::collections::HashSet;

/// One `[[texture]]` table.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TextureDesc {
    pub name: String,
    /// The kind (`leaf`, `bark-normal`, `rock`, ...).
    pub procedural: String,
    /// Texels per side (default 512).
    pub size: Option<u64>,
    pub seed: Option<u64>,
    pub cells: Option<u32>,
    #[serde(default, deserialize_with = "crate::input::exact_opt")]
    pub color: Option<[f32; 3]>,
}

/// Default side of a drawn texture.
pub const DEFAULT_SIZE: u32 = 512;

impl TextureDesc {
    /// The drawing parameters, checked (sizes before anything is drawn).
    /// Errors name the field.
    pub fn params(&self) -> Result<Params, (&'static str, TexgenError)> {
        let kind = Kind::from_name(&self.procedural).map_err(|e| ("procedural", e))?;
        let size = self.size.unwrap_or(DEFAULT_SIZE as u64);
        texgen::check_size(size).map_err(|e| ("size", e))?;
        let p = Params {
            kind,
            size: size as u32,
            seed: self.seed.unwrap_or(0),
            cells: self.cells,
            color: self.color,
        };
        p.validate().map_err(|e| {
            let field = match &e {
                TexgenError::Cells { .. } => "cells",
                TexgenError::Color { .. } => "color",
                TexgenError::UnusedParam { param, .. } => param,
                TexgenError::Size { .. } => "size",
                TexgenError::UnknownKind { .. } => "procedural",
            };
            (field, e)
        })?;
        Ok(p)
    }
}

/// Draws every `[[texture]]` of the scene into `set`.
pub fn draw_textures(scene: &LoadedScene, set: &mut TextureSet) -> Result<(), SceneError> {
    let mut names = HashSet::new();
    for (i, t) in scene.file.textures.iter().enumerate() {
        let desc = t.get_ref();
        let fail = |field: &str, message: String| {
            scene.error_at_field(
                &format!("texture[{i}].{field}"),
                t.span(),
                format!(
                    "[[texture]] \"{}\": field \"{field}\": {message}",
                    desc.name
                ),
            )
        };
        if !names.insert(desc.name.as_str()) {
            return Err(fail("name", "is defined twice".into()));
        }
        let params = desc
            .params()
            .map_err(|(field, e)| fail(field, e.to_string()))?;
        let image = texgen::generate(&params).map_err(|e| fail("procedural", e.to_string()))?;
        set.add_drawn(&desc.name, image);
    }
    Ok(())
}
