//! The simulator's parameters from the scene file: `[terrain]`, each
//! `[[species]]`'s name, variants and ecology, and `[simulation]`, checked
//! and handed to the ecosystem stage as [`EcosystemParams`]. Both
//! `sylva render` (through [`super::build`]) and `sylva simulate` take them
//! from here, so that they accept the same files.

use super::{LoadedScene, SceneError, SpeciesDesc};
use crate::ecosystem::{EcosystemParams, SpeciesParams, ValidationError};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Material slots of generated plants, in slot order.
pub const PLANT_SLOTS: [&str; 3] = ["bark", "leaf", "flower"];

impl SpeciesDesc {
    /// The checks of the entry that the simulator's parameters do not
    /// carry (its grammar or mesh, material slots and variant count);
    /// `field` is its path, `species[i]`.
    pub fn validate(&self, field: &str) -> Result<(), ValidationError> {
        if self.grammar.is_some() && self.mesh.is_some() {
            return Err(ValidationError::new(
                format!("{field}.grammar"),
                "give a grammar or a mesh, not both",
            ));
        }
        self.validate_generator(field)?;
        if let Some(k) = self
            .materials
            .as_ref()
            .and_then(|t| t.keys().find(|k| !PLANT_SLOTS.contains(&k.as_str())))
        {
            return Err(ValidationError::new(
                format!("{field}.materials"),
                format!("unknown slot \"{k}\" (bark, leaf, flower)"),
            ));
        }
        match (self.variants, self.ecology.variants) {
            (Some(0), _) => Err(ValidationError::new(
                format!("{field}.variants"),
                "must be at least 1",
            )),
            (Some(a), Some(b)) if a != b as u32 => Err(ValidationError::new(
                format!("{field}.ecology.variants"),
                format!("{b} differs from the species' variants = {a}"),
            )),
            (Some(a), _) if a > u16::MAX as u32 => Err(ValidationError::new(
                format!("{field}.variants"),
                "more than 65535",
            )),
            _ => Ok(()),
        }
    }

    /// `generator`, `preset` and `overrides`: a known generator and
    /// preset, every override named and in range.
    fn validate_generator(&self, field: &str) -> Result<(), ValidationError> {
        let Some(g) = &self.generator else {
            if self.preset.is_some() || self.overrides.is_some() {
                return Err(ValidationError::new(
                    format!("{field}.generator"),
                    "preset and overrides need generator = \"weber-penn\" or \"phyllotaxis\"",
                ));
            }
            return Ok(());
        };
        if !crate::plants::GENERATORS.contains(&g.as_str()) {
            return Err(ValidationError::new(
                format!("{field}.generator"),
                format!(
                    "unknown generator \"{g}\" (one of: {})",
                    crate::plants::GENERATORS.join(", ")
                ),
            ));
        }
        if g == "lsystem" {
            return match (&self.grammar, &self.preset, &self.overrides) {
                (None, _, _) => Err(ValidationError::new(
                    format!("{field}.grammar"),
                    "generator = \"lsystem\" needs a grammar",
                )),
                (_, Some(_), _) | (_, _, Some(_)) => Err(ValidationError::new(
                    format!("{field}.preset"),
                    "an L-system takes no preset or overrides: write them in the grammar",
                )),
                _ => Ok(()),
            };
        }
        if self.grammar.is_some() || self.mesh.is_some() {
            return Err(ValidationError::new(
                format!("{field}.generator"),
                format!("generator = \"{g}\" grows the plant: give no grammar or mesh"),
            ));
        }
        let Some(preset) = &self.preset else {
            return Err(ValidationError::new(
                format!("{field}.preset"),
                format!("generator = \"{g}\" needs a preset"),
            ));
        };
        use crate::plants::GrowError;
        let checked = match g.as_str() {
            "weber-penn" => {
                crate::plants::weber_penn::Params::preset_with(preset, self.overrides.as_ref())
                    .map(drop)
            }
            _ => crate::plants::phyllotaxis::Params::preset_with(preset, self.overrides.as_ref())
                .map(drop),
        };
        checked.map_err(|e| match e {
            GrowError::UnknownPreset { .. } => {
                ValidationError::new(format!("{field}.preset"), e.to_string())
            }
            GrowError::Param(p) => {
                ValidationError::new(format!("{field}.overrides.{}", p.field), p.message)
            }
            GrowError::Overrides(m) => ValidationError::new(format!("{field}.overrides"), m),
            other => ValidationError::new(format!("{field}.overrides"), other.to_string()),
        })
    }

    /// What the simulator takes of the entry.
    pub fn params(&self) -> SpeciesParams {
        SpeciesParams {
            name: self.name.clone(),
            ecology: self.ecology.clone(),
            variants: self
                .ecology
                .variants
                .or(self.variants.map(|v| v as u16))
                .unwrap_or(1)
                .max(1),
        }
    }
}

impl LoadedScene {
    /// The simulator's parameters, checked; `None` when the file has
    /// neither a `[terrain]` nor a `[[species]]`. Errors name the file and
    /// the line of the wrong field (else of its table).
    pub fn ecosystem_params(&self) -> Result<Option<EcosystemParams>, SceneError> {
        let f = &self.file;
        if f.terrain.is_none() && f.species.is_empty() {
            if let Some(sim) = &f.simulation {
                return Err(self.error_at(
                    sim.span(),
                    "[simulation] needs a [terrain] and at least one [[species]]",
                ));
            }
            return Ok(None);
        }
        let Some(terrain) = &f.terrain else {
            return Err(self.error_at(
                f.species[0].span(),
                "[[species]] need a [terrain] to grow on",
            ));
        };
        let params = EcosystemParams {
            terrain: terrain.get_ref().clone(),
            species: f.species.iter().map(|s| s.get_ref().params()).collect(),
            simulation: f
                .simulation
                .as_ref()
                .map(|s| s.get_ref().clone())
                .unwrap_or_default(),
            base_dir: self.base_dir().to_path_buf(),
        };
        params
            .validate()
            .and_then(|()| {
                f.species
                    .iter()
                    .enumerate()
                    .try_for_each(|(i, s)| s.get_ref().validate(&format!("species[{i}]")))
            })
            .map_err(|e| self.validation_error(&e))?;
        Ok(Some(params))
    }

    /// A validation error at its field's line, else at the line of the
    /// table the field is in.
    pub fn validation_error(&self, e: &ValidationError) -> SceneError {
        self.error_at_field(&e.field, self.table_span(&e.field), e.to_string())
    }

    /// The span of the table a field path (`species[2].ecology.lifespan`,
    /// `simulation.steps`, `terrain.size[0]`) is in.
    pub(super) fn table_span(&self, field: &str) -> Range<usize> {
        let f = &self.file;
        if let Some(rest) = field.strip_prefix("species[") {
            let i: usize = rest
                .split(']')
                .next()
                .and_then(|n| n.parse().ok())
                .unwrap_or(0);
            if let Some(s) = f.species.get(i) {
                return s.span();
            }
        }
        if field.starts_with("simulation")
            && let Some(s) = &f.simulation
        {
            return s.span();
        }
        f.terrain.as_ref().map_or(0..0, |t| t.span())
    }

    /// The files the ecosystem tables name (heightmap, moisture and
    /// density maps, the species' grammars and meshes), resolved.
    pub fn ecosystem_input_files(&self) -> Vec<PathBuf> {
        let f = &self.file;
        let mut out: Vec<&Path> = Vec::new();
        if let Some(t) = &f.terrain {
            let t = t.get_ref();
            out.extend(t.heightmap.as_ref().map(|h| h.path.as_path()));
            out.extend(t.moisture_map.as_deref());
        }
        if let Some(s) = &f.simulation {
            out.extend(s.get_ref().density_map.as_deref());
        }
        for sp in &f.species {
            let sp = sp.get_ref();
            out.extend(sp.grammar.as_deref());
            out.extend(sp.mesh.as_deref());
            out.extend(sp.ecology.density_map.as_deref());
        }
        out.into_iter().map(|p| self.resolve(p)).collect()
    }
}
