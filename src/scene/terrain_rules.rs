//! `[[terrain.rule]]` and `[terrain.blend]` (documented in
//! `render::terrain_rules`), built for the render: each rule's material
//! looked up, a marker material for the terrain mesh's triangles (a copy
//! of `[terrain] material`, so that only the terrain is resolved by the
//! rules), and the per-vertex fields the rules read.

use super::{LoadedScene, SceneError};
use crate::ecosystem::terrain::TerrainDesc;
use crate::render::material::Material;
use crate::render::terrain_rules::{Range, Rule, TerrainRules, Transition};
use crate::render::world::SurfaceTextures;
use std::collections::HashMap;

/// The terrain's rules with their materials, before the fields are baked.
#[derive(Clone, Debug)]
pub struct RuleBinding {
    pub rules: TerrainRules,
}

/// When the terrain has rules: looks up their materials (an unknown one
/// is an error naming the rule's `material` line), appends the marker
/// material and returns the binding; `None` without rules.
pub fn bind(
    scene: &LoadedScene,
    materials: &mut Vec<Material>,
    textures: &mut SurfaceTextures,
    by_name: &HashMap<String, u32>,
) -> Result<Option<RuleBinding>, SceneError> {
    let Some(terrain) = &scene.file.terrain else {
        return Ok(None);
    };
    let desc = terrain.get_ref();
    if desc.rule.is_empty() {
        return Ok(None);
    }
    let find = |name: &str, field: String| {
        by_name.get(name).copied().ok_or_else(|| {
            let mut known: Vec<&str> = by_name.keys().map(|s| s.as_str()).collect();
            known.sort();
            scene.error_at_field(
                &field,
                terrain.span(),
                format!(
                    "{field}: unknown material \"{name}\" (defined: {})",
                    known.join(", ")
                ),
            )
        })
    };
    let fallback = find(&desc.material, "terrain.material".into())?;
    let mut rules = Vec::with_capacity(desc.rule.len());
    for (i, r) in desc.rule.iter().enumerate() {
        let range = |min, max| Range { min, max };
        rules.push(Rule {
            material: find(&r.material, format!("terrain.rule[{i}].material"))?,
            altitude: range(r.min_altitude, r.max_altitude),
            slope: range(r.min_slope, r.max_slope),
            moisture: range(r.min_moisture, r.max_moisture),
            density: range(r.min_density, r.max_density),
        });
    }
    let marker = materials.len() as u32;
    materials.push(materials[fallback as usize].clone());
    if !textures.materials.is_empty() {
        let copy = textures.materials[fallback as usize].clone();
        textures.materials.push(copy);
    }
    Ok(Some(RuleBinding {
        rules: TerrainRules {
            rules,
            fallback,
            transition: transition(desc),
            marker,
            fields: Vec::new(),
        },
    }))
}

fn transition(desc: &TerrainDesc) -> Transition {
    let d = Transition::default();
    let Some(b) = &desc.blend else {
        return d;
    };
    Transition {
        altitude: b.altitude.unwrap_or(d.altitude),
        slope: b.slope.unwrap_or(d.slope),
        fraction: b.fraction.unwrap_or(d.fraction),
        noise_scale: b.noise_scale.unwrap_or(d.noise_scale),
        noise_amount: b.noise.unwrap_or(d.noise_amount),
        seed: b.seed.unwrap_or(d.seed),
    }
}

impl RuleBinding {
    /// Whether a rule reads the plant density (worth baking only then).
    pub fn reads_density(&self) -> bool {
        self.rules.rules.iter().any(|r| r.density != Range::ANY)
    }

    /// The rules with their per-vertex fields (moisture, density).
    pub fn with_fields(mut self, moisture: Vec<f32>, density: Vec<f32>) -> TerrainRules {
        self.rules.fields = moisture
            .into_iter()
            .zip(density.into_iter().chain(std::iter::repeat(0.0)))
            .map(|(m, d)| [m, d])
            .collect();
        self.rules
    }
}
