//! Parametric plant generators beside the L-systems: Weber and Penn's
//! trees (`weber_penn/`) and Vogel's phyllotaxis of flower heads
//! (`phyllotaxis.rs`).
//!
//! A generator is a pure `fn(params, seed) -> Skeleton`: stems as
//! polylines with a radius at every point, leaves and florets as cards.
//! The skeleton is meshed at any [`Detail`](crate::lsystem::Detail), the
//! knob set the L-system tessellator answers, so a species from either
//! generator gets the same level-of-detail chain (fewer ring sides, merged
//! joints, thin stems pruned, cards thinned with area compensation).
//!
//! ```toml
//! [[species]]
//! name = "aspen"
//! generator = "weber-penn"
//! preset = "quaking_aspen"
//! variants = 3
//! materials = { bark = "bark", leaf = "aspen_leaf" }
//! [species.overrides]
//! levels = 2
//! leaf_uv = [0.0, 0.0, 0.5, 0.5]     # the cards' cell in the leaf atlas
//! ```

pub mod phyllotaxis;
mod rng;
pub mod skeleton;
pub mod weber_penn;

pub use skeleton::{Card, Skeleton, StemInfo};

/// A generator's parameters were refused: the field and why.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct ParamError {
    /// The parameter's name, as written in `[species.overrides]`.
    pub field: String,
    pub message: String,
}

impl ParamError {
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        ParamError {
            field: field.into(),
            message: message.into(),
        }
    }
}

/// Why a generator could not grow a plant.
#[derive(Debug, thiserror::Error)]
pub enum GrowError {
    #[error("unknown {generator} preset \"{name}\" (one of: {known})")]
    UnknownPreset {
        generator: &'static str,
        name: String,
        known: String,
    },
    #[error("overrides: {0}")]
    Param(#[from] ParamError),
    #[error("overrides: {0}")]
    Overrides(String),
    #[error(
        "the plant would have more than {limit} {what}: lower levels, branches, leaves or \
         seg_splits"
    )]
    TooLarge { what: &'static str, limit: usize },
}

/// The generators a `[[species]]` entry can name in `generator = ".."`.
pub const GENERATORS: [&str; 3] = ["lsystem", "weber-penn", "phyllotaxis"];

/// Grows `preset` of `generator` with `overrides` applied: the entry point
/// of species building and `sylva grow --preset`.
pub fn grow(
    generator: &str,
    preset: &str,
    overrides: Option<&toml::Table>,
    seed: u64,
) -> Result<Skeleton, GrowError> {
    match generator {
        "weber-penn" => {
            let p = weber_penn::Params::preset_with(preset, overrides)?;
            weber_penn::grow(&p, seed)
        }
        "phyllotaxis" => {
            let p = phyllotaxis::Params::preset_with(preset, overrides)?;
            Ok(phyllotaxis::grow(&p, seed))
        }
        other => Err(GrowError::UnknownPreset {
            generator: "plant",
            name: other.to_string(),
            known: GENERATORS[1..].join(", "),
        }),
    }
}

/// Reads a preset's overrides table into `T` (a struct of optional fields,
/// unknown names refused).
pub(crate) fn parse_overrides<T: serde::de::DeserializeOwned + Default>(
    overrides: Option<&toml::Table>,
) -> Result<T, GrowError> {
    match overrides {
        None => Ok(T::default()),
        Some(t) => toml::Value::Table(t.clone())
            .try_into()
            .map_err(|e: toml::de::Error| GrowError::Overrides(e.message().to_string())),
    }
}
