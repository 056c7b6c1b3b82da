//! Weber and Penn's parameters (1995, table 1), their presets (the
//! paper's species tables) and `[species.overrides]`.
//!
//! Names are the paper's in snake case (`BaseSize` -> `base_size`,
//! `nDownAngleV` -> `down_angle_v`); per-level parameters (the paper's `n`
//! prefix) are lists indexed by level, 0 the trunk: `length = [1.0, 0.3,
//! 0.6, 0.0]`. An override list may be shorter than four: it replaces the
//! first levels only. Angles are in degrees, lengths in metres before the
//! species' height normalisation.
//!
//! Leaves are cards of `leaf_scale` by `leaf_scale * leaf_scale_x`
//! metres textured by a cell of the leaf atlas: `leaf_shape` picks a cell
//! of the 2 x 2 atlas drawn by tools/make_leaf_atlas.py (0 ovate, 1
//! lanceolate, 2 lobed, 3 a needle spray) and `leaf_uv = [u0, v0, u1, v1]`
//! replaces it with any rectangle of any atlas.

use super::shape::{Envelope, SHAPES, Shape};
use crate::plants::{GrowError, ParamError};
use serde::Deserialize;

/// Stems a level may have per parent, leaves per stem, ring segments per
/// stem: bounds that keep a mistyped value from asking for billions.
pub const MAX_BRANCHES: u32 = 2000;
pub const MAX_LEAVES: u32 = 2000;
pub const MAX_CURVE_RES: u32 = 64;
pub const MAX_BASE_SPLITS: u32 = 16;
/// Above 2 clones per segment a stem's clones multiply beyond any tree.
pub const MAX_SEG_SPLITS: f32 = 2.0;

macro_rules! weber_penn_params {
    (
        scalars { $($s:ident : $st:ty = $sdoc:literal),* $(,)? }
        levels { $($l:ident : $lt:ty = $ldoc:literal),* $(,)? }
    ) => {
        /// Every parameter of the model; see the module documentation.
        #[derive(Clone, Debug, PartialEq)]
        pub struct Params {
            $(#[doc = $sdoc] pub $s: $st,)*
            $(#[doc = $ldoc] pub $l: [$lt; 4],)*
            /// The cards' atlas rectangle, when it is not `leaf_shape`'s cell.
            pub leaf_uv: Option<[f32; 4]>,
        }

        /// `[species.overrides]`: any parameter, by name.
        #[derive(Clone, Debug, Default, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct Overrides {
            $(#[serde(default)] pub $s: Option<$st>,)*
            $(#[serde(default)] pub $l: Option<Vec<$lt>>,)*
            #[serde(default, deserialize_with = "crate::input::exact_opt")]
            pub leaf_uv: Option<[f32; 4]>,
        }

        impl Params {
            /// `self` with the given overrides; lists longer than four
            /// levels are refused.
            pub fn apply(&mut self, o: &Overrides) -> Result<(), ParamError> {
                $(if let Some(v) = o.$s { self.$s = v; })*
                $(if let Some(v) = &o.$l {
                    if v.len() > 4 || v.is_empty() {
                        return Err(ParamError::new(stringify!($l), format!(
                            "give 1 to 4 values (one per level, trunk first), not {}", v.len())));
                    }
                    self.$l[..v.len()].copy_from_slice(v);
                })*
                if o.leaf_uv.is_some() { self.leaf_uv = o.leaf_uv; }
                Ok(())
            }
        }
    };
}

weber_penn_params! {
    scalars {
        shape: u32 = "Shape 0..=8: conical, spherical, hemispherical, cylindrical, tapered cylindrical, flame, inverse conical, tend flame, envelope.",
        base_size: f32 = "Fraction of the trunk without branches, [0, 1).",
        scale: f32 = "Tree size in metres: the trunk's length before `length[0]`.",
        scale_v: f32 = "Variation of `scale`.",
        scale0: f32 = "Trunk radius multiplier (the paper's `0Scale`).",
        scale0_v: f32 = "Its variation (`0ScaleV`).",
        levels: u32 = "Levels of recursion, 1..=4 (1: a trunk with leaves).",
        ratio: f32 = "Trunk radius over trunk length.",
        ratio_power: f32 = "Child radius = parent radius (child length / parent length)^ratio_power.",
        lobes: u32 = "Lobes around the trunk.",
        lobe_depth: f32 = "Depth of the lobes, a fraction of the radius.",
        flare: f32 = "Trunk flare at the ground, a multiple of the radius.",
        base_splits: u32 = "Clones of the trunk at its base (`0BaseSplits`).",
        leaves: u32 = "Leaves per stem of the last level.",
        leaf_shape: u32 = "The leaf atlas cell: 0 ovate, 1 lanceolate, 2 lobed, 3 needles.",
        leaf_scale: f32 = "Leaf length in metres.",
        leaf_scale_x: f32 = "Leaf width over length.",
        attraction_up: f32 = "Bend of stems of level 2 and up toward the vertical (negative: down).",
        prune_ratio: f32 = "0: no pruning, 1: every branch inside the envelope.",
        prune_width: f32 = "Envelope width over tree height.",
        prune_width_peak: f32 = "Height of the envelope's widest point, from the top.",
        prune_power_low: f32 = "Envelope curvature above its widest point.",
        prune_power_high: f32 = "Envelope curvature below its widest point.",
    }
    levels {
        length: f32 = "Length of a stem relative to its parent (the trunk: to `scale`).",
        length_v: f32 = "Variation of `length`.",
        taper: f32 = "0: a cylinder, 1: a cone, up to 2: a spherical end, up to 3: periodic.",
        seg_splits: f32 = "Clones per segment, error-diffused, at most 2.",
        split_angle: f32 = "Angle between clones.",
        split_angle_v: f32 = "Its variation.",
        curve_res: u32 = "Segments per stem, 1..=64.",
        curve: f32 = "Total bend of a stem about its x axis.",
        curve_back: f32 = "Bend of the second half (an S curve), 0: none.",
        curve_v: f32 = "Random bend per stem (spread over its segments).",
        down_angle: f32 = "Angle of a child from its parent.",
        down_angle_v: f32 = "Its variation (negative: varies along the parent with the conical shape).",
        rotate: f32 = "Rotation of each child about its parent from the previous one (negative: alternate sides).",
        rotate_v: f32 = "Its variation.",
        branches: u32 = "Children per stem of the level before (level 0 unused).",
    }
}

/// The presets, by name: the paper's species and a fir.
pub const PRESETS: [&str; 6] = [
    "quaking_aspen",
    "black_tupelo",
    "weeping_willow",
    "california_black_oak",
    "sassafras",
    "balsam_fir",
];

/// Cells of the 2 x 2 leaf atlas, `leaf_shape` 0..=3.
pub const LEAF_ATLAS_CELLS: [[f32; 4]; 4] = [
    [0.0, 0.0, 0.5, 0.5],
    [0.5, 0.0, 1.0, 0.5],
    [0.0, 0.5, 0.5, 1.0],
    [0.5, 0.5, 1.0, 1.0],
];

impl Params {
    /// Preset `name` with `overrides` applied and validated.
    pub fn preset_with(name: &str, overrides: Option<&toml::Table>) -> Result<Params, GrowError> {
        let mut p = Params::preset(name).ok_or_else(|| GrowError::UnknownPreset {
            generator: "weber-penn",
            name: name.to_string(),
            known: PRESETS.join(", "),
        })?;
        let o: Overrides = crate::plants::parse_overrides(overrides)?;
        p.apply(&o)?;
        p.validate()?;
        Ok(p)
    }

    /// The paper's quaking aspen (Populus tremuloides).
    pub fn quaking_aspen() -> Params {
        Params {
            shape: 7,
            base_size: 0.4,
            scale: 13.0,
            scale_v: 3.0,
            scale0: 1.0,
            scale0_v: 0.0,
            levels: 3,
            ratio: 0.015,
            ratio_power: 1.2,
            lobes: 5,
            lobe_depth: 0.07,
            flare: 0.6,
            base_splits: 0,
            leaves: 25,
            leaf_shape: 0,
            leaf_scale: 0.17,
            leaf_scale_x: 1.0,
            attraction_up: 0.5,
            prune_ratio: 0.0,
            prune_width: 0.5,
            prune_width_peak: 0.5,
            prune_power_low: 0.5,
            prune_power_high: 0.5,
            length: [1.0, 0.3, 0.6, 0.0],
            length_v: [0.0, 0.0, 0.0, 0.0],
            taper: [1.0, 1.0, 1.0, 1.0],
            seg_splits: [0.0, 0.0, 0.0, 0.0],
            split_angle: [0.0, 0.0, 0.0, 0.0],
            split_angle_v: [0.0, 0.0, 0.0, 0.0],
            curve_res: [3, 5, 3, 1],
            curve: [0.0, -40.0, -40.0, 0.0],
            curve_back: [0.0, 0.0, 0.0, 0.0],
            curve_v: [20.0, 50.0, 75.0, 0.0],
            down_angle: [0.0, 60.0, 45.0, 45.0],
            down_angle_v: [0.0, -50.0, 10.0, 10.0],
            rotate: [0.0, 140.0, 140.0, 77.0],
            rotate_v: [0.0, 0.0, 0.0, 0.0],
            branches: [0, 50, 30, 10],
            leaf_uv: None,
        }
    }

    /// The paper's black tupelo (Nyssa sylvatica).
    pub fn black_tupelo() -> Params {
        Params {
            shape: 4,
            base_size: 0.2,
            scale: 23.0,
            scale_v: 5.0,
            levels: 4,
            ratio: 0.015,
            ratio_power: 1.3,
            lobes: 3,
            lobe_depth: 0.1,
            flare: 1.0,
            leaves: 6,
            leaf_scale: 0.3,
            leaf_scale_x: 0.5,
            length: [1.0, 0.3, 0.6, 0.4],
            length_v: [0.0, 0.05, 0.1, 0.0],
            curve_res: [10, 10, 10, 1],
            curve: [0.0, 0.0, -10.0, 0.0],
            curve_v: [40.0, 90.0, 150.0, 0.0],
            down_angle: [0.0, 60.0, 30.0, 45.0],
            down_angle_v: [0.0, -40.0, 10.0, 10.0],
            rotate: [0.0, 140.0, 140.0, 140.0],
            branches: [0, 50, 25, 12],
            ..Params::quaking_aspen()
        }
    }

    /// The paper's weeping willow (Salix babylonica).
    pub fn weeping_willow() -> Params {
        Params {
            shape: 3,
            base_size: 0.05,
            scale: 15.0,
            scale_v: 5.0,
            levels: 4,
            ratio: 0.03,
            ratio_power: 2.0,
            lobes: 9,
            lobe_depth: 0.03,
            flare: 0.75,
            base_splits: 2,
            leaves: 15,
            leaf_shape: 1,
            leaf_scale: 0.12,
            leaf_scale_x: 0.2,
            attraction_up: -3.0,
            prune_ratio: 1.0,
            prune_width: 0.4,
            prune_width_peak: 0.6,
            prune_power_low: 0.001,
            prune_power_high: 0.5,
            length: [0.8, 0.5, 1.5, 0.1],
            length_v: [0.0, 0.1, 0.0, 0.0],
            seg_splits: [0.1, 0.2, 0.2, 0.0],
            split_angle: [3.0, 30.0, 45.0, 0.0],
            split_angle_v: [0.0, 10.0, 20.0, 0.0],
            curve_res: [8, 16, 12, 1],
            curve: [0.0, 40.0, 0.0, 0.0],
            curve_back: [20.0, 80.0, 0.0, 0.0],
            curve_v: [120.0, 90.0, 0.0, 0.0],
            down_angle: [0.0, 20.0, 30.0, 20.0],
            down_angle_v: [0.0, 10.0, 10.0, 10.0],
            rotate: [0.0, -120.0, -120.0, 140.0],
            rotate_v: [0.0, 30.0, 30.0, 0.0],
            branches: [0, 25, 10, 300],
            ..Params::quaking_aspen()
        }
    }

    /// The paper's California black oak (Quercus kelloggii).
    pub fn california_black_oak() -> Params {
        Params {
            shape: 2,
            base_size: 0.05,
            scale: 10.0,
            scale_v: 10.0,
            levels: 3,
            ratio: 0.018,
            ratio_power: 1.3,
            lobes: 5,
            lobe_depth: 0.1,
            flare: 1.2,
            base_splits: 2,
            leaves: 25,
            leaf_shape: 2,
            leaf_scale: 0.12,
            leaf_scale_x: 0.66,
            attraction_up: 0.8,
            length: [1.0, 0.8, 0.2, 0.4],
            length_v: [0.0, 0.1, 0.05, 0.0],
            seg_splits: [0.4, 0.2, 0.1, 0.0],
            split_angle: [10.0, 10.0, 10.0, 0.0],
            split_angle_v: [0.0, 10.0, 10.0, 0.0],
            curve_res: [8, 10, 3, 1],
            curve: [0.0, 40.0, 0.0, 0.0],
            curve_back: [0.0, -70.0, 0.0, 0.0],
            curve_v: [90.0, 150.0, -30.0, 0.0],
            down_angle: [0.0, 30.0, 45.0, 45.0],
            down_angle_v: [0.0, -30.0, 10.0, 10.0],
            rotate: [0.0, 80.0, 140.0, 140.0],
            branches: [0, 40, 120, 0],
            ..Params::quaking_aspen()
        }
    }

    /// The paper's sassafras (Sassafras albidum).
    pub fn sassafras() -> Params {
        Params {
            shape: 2,
            base_size: 0.2,
            scale: 23.0,
            scale_v: 7.0,
            levels: 4,
            ratio: 0.02,
            ratio_power: 1.3,
            lobes: 3,
            lobe_depth: 0.05,
            flare: 0.5,
            leaves: 15,
            leaf_shape: 0,
            leaf_scale: 0.25,
            leaf_scale_x: 0.7,
            attraction_up: 0.5,
            length: [1.0, 0.4, 0.7, 0.4],
            split_angle: [20.0, 0.0, 0.0, 0.0],
            split_angle_v: [5.0, 0.0, 0.0, 0.0],
            curve_res: [16, 15, 8, 3],
            curve: [0.0, -60.0, -40.0, 0.0],
            curve_back: [0.0, 30.0, 0.0, 0.0],
            curve_v: [60.0, 100.0, 150.0, 100.0],
            down_angle: [0.0, 90.0, 50.0, 45.0],
            down_angle_v: [0.0, -10.0, 10.0, 10.0],
            rotate: [0.0, 140.0, 140.0, 140.0],
            branches: [0, 20, 20, 30],
            ..Params::quaking_aspen()
        }
    }

    /// A balsam fir (Abies balsamea): conical, whorled, needle sprays.
    pub fn balsam_fir() -> Params {
        Params {
            shape: 0,
            base_size: 0.05,
            scale: 12.0,
            scale_v: 2.0,
            levels: 3,
            ratio: 0.015,
            ratio_power: 1.7,
            lobes: 0,
            lobe_depth: 0.0,
            flare: 0.2,
            leaves: 40,
            leaf_shape: 3,
            leaf_scale: 0.13,
            leaf_scale_x: 0.5,
            attraction_up: 0.0,
            length: [1.0, 0.5, 0.25, 0.0],
            length_v: [0.2, 0.0, 0.1, 0.0],
            curve_res: [5, 5, 2, 1],
            curve: [0.0, -40.0, 0.0, 0.0],
            curve_v: [20.0, 10.0, 40.0, 0.0],
            down_angle: [0.0, 50.0, 60.0, 45.0],
            down_angle_v: [0.0, -45.0, 20.0, 30.0],
            rotate: [0.0, 140.0, -125.0, -90.0],
            rotate_v: [0.0, 0.0, 20.0, 20.0],
            branches: [0, 100, 75, 10],
            ..Params::quaking_aspen()
        }
    }

    /// A preset by name (see [`PRESETS`]).
    pub fn preset(name: &str) -> Option<Params> {
        Some(match name {
            "quaking_aspen" => Params::quaking_aspen(),
            "black_tupelo" => Params::black_tupelo(),
            "weeping_willow" => Params::weeping_willow(),
            "california_black_oak" => Params::california_black_oak(),
            "sassafras" => Params::sassafras(),
            "balsam_fir" => Params::balsam_fir(),
            _ => return None,
        })
    }

    /// The crown's shape (`shape`).
    pub fn shape(&self) -> Shape {
        SHAPES[self.shape.min(8) as usize]
    }

    pub fn envelope(&self) -> Envelope {
        Envelope {
            peak: self.prune_width_peak,
            power_low: self.prune_power_low,
            power_high: self.prune_power_high,
        }
    }

    /// The cards' atlas rectangle.
    pub fn leaf_uv(&self) -> [f32; 4] {
        self.leaf_uv
            .unwrap_or(LEAF_ATLAS_CELLS[self.leaf_shape.min(3) as usize])
    }

    /// Refuses values the model has no meaning for, naming the parameter.
    pub fn validate(&self) -> Result<(), ParamError> {
        let bad = |f: &str, m: String| Err(ParamError::new(f, m));
        let scalars = [
            ("base_size", self.base_size, 0.0, 0.999),
            ("scale", self.scale, 1e-3, 1e4),
            ("scale_v", self.scale_v, 0.0, 1e4),
            ("scale0", self.scale0, 1e-3, 1e3),
            ("scale0_v", self.scale0_v, 0.0, 1e3),
            ("ratio", self.ratio, 1e-5, 1.0),
            ("ratio_power", self.ratio_power, 0.0, 10.0),
            ("lobe_depth", self.lobe_depth, 0.0, 0.9),
            ("flare", self.flare, 0.0, 10.0),
            ("leaf_scale", self.leaf_scale, 1e-4, 100.0),
            ("leaf_scale_x", self.leaf_scale_x, 1e-3, 100.0),
            ("attraction_up", self.attraction_up, -20.0, 20.0),
            ("prune_ratio", self.prune_ratio, 0.0, 1.0),
            ("prune_width", self.prune_width, 1e-3, 10.0),
            ("prune_width_peak", self.prune_width_peak, 1e-3, 1.0),
            ("prune_power_low", self.prune_power_low, 0.0, 10.0),
            ("prune_power_high", self.prune_power_high, 0.0, 10.0),
        ];
        for (f, v, lo, hi) in scalars {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return bad(f, format!("{v} is outside [{lo}, {hi}]"));
            }
        }
        let counts = [
            ("shape", self.shape, 0, 8),
            ("levels", self.levels, 1, 4),
            ("lobes", self.lobes, 0, 64),
            ("base_splits", self.base_splits, 0, MAX_BASE_SPLITS),
            ("leaves", self.leaves, 0, MAX_LEAVES),
            ("leaf_shape", self.leaf_shape, 0, 3),
        ];
        for (f, v, lo, hi) in counts {
            if !(lo..=hi).contains(&v) {
                return bad(f, format!("{v} is outside {lo}..={hi}"));
            }
        }
        if let Some(uv) = self.leaf_uv
            && !uv.iter().all(|x| x.is_finite() && (0.0..=1.0).contains(x))
        {
            return bad(
                "leaf_uv",
                format!("{uv:?}: give [u0, v0, u1, v1] within [0, 1]"),
            );
        }
        self.validate_levels()
    }

    fn validate_levels(&self) -> Result<(), ParamError> {
        let lists: [(&str, &[f32; 4], f32, f32); 13] = [
            ("length", &self.length, 0.0, 100.0),
            ("length_v", &self.length_v, 0.0, 100.0),
            ("taper", &self.taper, 0.0, 3.0),
            ("seg_splits", &self.seg_splits, 0.0, MAX_SEG_SPLITS),
            ("split_angle", &self.split_angle, -360.0, 360.0),
            ("split_angle_v", &self.split_angle_v, -360.0, 360.0),
            ("curve", &self.curve, -3600.0, 3600.0),
            ("curve_back", &self.curve_back, -3600.0, 3600.0),
            ("curve_v", &self.curve_v, -3600.0, 3600.0),
            ("down_angle", &self.down_angle, -360.0, 360.0),
            ("down_angle_v", &self.down_angle_v, -360.0, 360.0),
            ("rotate", &self.rotate, -360.0, 360.0),
            ("rotate_v", &self.rotate_v, -360.0, 360.0),
        ];
        for (f, v, lo, hi) in lists {
            if let Some((i, x)) = v
                .iter()
                .enumerate()
                .find(|(_, x)| !(x.is_finite() && (lo..=hi).contains(*x)))
            {
                return Err(ParamError::new(
                    format!("{f}[{i}]"),
                    format!("{x} is outside [{lo}, {hi}]"),
                ));
            }
        }
        if let Some(i) = self
            .curve_res
            .iter()
            .position(|&c| !(1..=MAX_CURVE_RES).contains(&c))
        {
            return Err(ParamError::new(
                format!("curve_res[{i}]"),
                format!("{} is outside 1..={MAX_CURVE_RES}", self.curve_res[i]),
            ));
        }
        if let Some(i) = self.branches.iter().position(|&b| b > MAX_BRANCHES) {
            return Err(ParamError::new(
                format!("branches[{i}]"),
                format!("{} is more than {MAX_BRANCHES}", self.branches[i]),
            ));
        }
        Ok(())
    }
}
