//! Flower heads by Vogel's model of phyllotaxis (Vogel 1979; ABOP chapter
//! 4): floret `n` of a head sits at angle `n * divergence` (137.5 degrees,
//! the golden angle) and radius `c sqrt(n)`, so the florets fill the disc
//! evenly and show the parastichies of a sunflower. Ray petals ring the
//! disc; a stem carries the head and its leaves.
//!
//! Presets `sunflower` and `daisy`; every field below is an override:
//!
//! ```toml
//! [[species]]
//! name = "sunflower"
//! generator = "phyllotaxis"
//! preset = "sunflower"
//! materials = { bark = "stem", leaf = "leaf", flower = "flower" }
//! [species.overrides]
//! florets = 800
//! ```
//!
//! Florets and petals are cards in the `flower` slot with their own cells
//! of the flower atlas (`floret_uv`, `petal_uv`, drawn by
//! tools/make_leaf_atlas.py); leaves are `leaf` cards (`leaf_uv`).

use super::rng::Rng;
use super::skeleton::{Card, Skeleton, StemInfo};
use super::{GrowError, ParamError};
use crate::lsystem::tessellate::{SLOT_FLOWER, SLOT_LEAF};
use glam::{Quat, Vec2, Vec3};
use serde::Deserialize;

/// The golden angle in degrees, 360 (1 - 1/phi).
pub const GOLDEN_ANGLE: f32 = 137.507_76;

/// Most florets a head may have.
pub const MAX_FLORETS: u32 = 100_000;

/// The preset names.
pub const PRESETS: [&str; 2] = ["sunflower", "daisy"];

macro_rules! phyllotaxis_params {
    ($($f:ident : $t:ty = $doc:literal),* $(,)?) => {
        /// A flower head and its stem.
        #[derive(Clone, Debug, PartialEq)]
        pub struct Params { $(#[doc = $doc] pub $f: $t,)* }

        /// `[species.overrides]` of a phyllotaxis species.
        #[derive(Clone, Debug, Default, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct Overrides { $(#[serde(default)] pub $f: Option<$t>,)* }

        impl Params {
            pub fn apply(&mut self, o: &Overrides) {
                $(if let Some(v) = o.$f { self.$f = v; })*
            }
        }
    };
}

phyllotaxis_params! {
    florets: u32 = "Florets in the disc.",
    divergence: f32 = "Angle between successive florets, degrees.",
    head_radius: f32 = "Radius of the disc, metres: c = head_radius / sqrt(florets).",
    floret_size: f32 = "Side of a floret card.",
    dome: f32 = "Height of the disc's dome at its centre.",
    petals: u32 = "Ray petals around the disc.",
    petal_length: f32 = "Length of a petal.",
    petal_width: f32 = "Width of a petal.",
    petal_droop: f32 = "Degrees a petal bends below the disc's plane.",
    stem_height: f32 = "Height of the head's centre.",
    stem_radius: f32 = "Radius of the stem at the ground.",
    head_tilt: f32 = "Degrees the head turns from facing up.",
    leaves: u32 = "Leaves along the stem.",
    leaf_length: f32 = "Leaf length.",
    leaf_width: f32 = "Leaf width.",
    floret_uv: [f32; 4] = "Atlas cell of a floret, [u0, v0, u1, v1].",
    petal_uv: [f32; 4] = "Atlas cell of a petal.",
    leaf_uv: [f32; 4] = "Atlas cell of a leaf.",
}

impl Params {
    /// A sunflower (Helianthus annuus): a wide disc of dark florets, 34
    /// yellow rays, large leaves up a tall stem, the head turned aside.
    pub fn sunflower() -> Params {
        Params {
            florets: 1000,
            divergence: GOLDEN_ANGLE,
            head_radius: 0.12,
            floret_size: 0.012,
            dome: 0.015,
            petals: 34,
            petal_length: 0.09,
            petal_width: 0.03,
            petal_droop: 10.0,
            stem_height: 1.8,
            stem_radius: 0.018,
            head_tilt: 50.0,
            leaves: 10,
            leaf_length: 0.25,
            leaf_width: 0.18,
            floret_uv: [0.0, 0.0, 0.5, 0.5],
            petal_uv: [0.5, 0.0, 1.0, 0.5],
            leaf_uv: [0.0, 0.0, 0.5, 0.5],
        }
    }

    /// An oxeye daisy (Leucanthemum vulgare): a small yellow disc, 21
    /// white rays, a slender stem with narrow leaves.
    pub fn daisy() -> Params {
        Params {
            florets: 250,
            divergence: GOLDEN_ANGLE,
            head_radius: 0.01,
            floret_size: 0.0018,
            dome: 0.003,
            petals: 21,
            petal_length: 0.022,
            petal_width: 0.005,
            petal_droop: 5.0,
            stem_height: 0.5,
            stem_radius: 0.0025,
            head_tilt: 15.0,
            leaves: 6,
            leaf_length: 0.05,
            leaf_width: 0.012,
            floret_uv: [0.5, 0.5, 1.0, 1.0],
            petal_uv: [0.0, 0.5, 0.5, 1.0],
            leaf_uv: [0.5, 0.0, 1.0, 0.5],
        }
    }

    pub fn preset(name: &str) -> Option<Params> {
        match name {
            "sunflower" => Some(Params::sunflower()),
            "daisy" => Some(Params::daisy()),
            _ => None,
        }
    }

    /// Preset `name` with `overrides` applied and validated.
    pub fn preset_with(name: &str, overrides: Option<&toml::Table>) -> Result<Params, GrowError> {
        let mut p = Params::preset(name).ok_or_else(|| GrowError::UnknownPreset {
            generator: "phyllotaxis",
            name: name.to_string(),
            known: PRESETS.join(", "),
        })?;
        let o: Overrides = super::parse_overrides(overrides)?;
        p.apply(&o);
        p.validate()?;
        Ok(p)
    }

    /// Vogel's `c`: the disc's radius over the square root of its count.
    pub fn c(&self) -> f32 {
        self.head_radius / (self.florets.max(1) as f32).sqrt()
    }

    pub fn validate(&self) -> Result<(), ParamError> {
        let sizes = [
            ("divergence", self.divergence, -360.0, 360.0),
            ("head_radius", self.head_radius, 1e-5, 100.0),
            ("floret_size", self.floret_size, 1e-6, 100.0),
            ("dome", self.dome, 0.0, 100.0),
            ("petal_length", self.petal_length, 0.0, 100.0),
            ("petal_width", self.petal_width, 0.0, 100.0),
            ("petal_droop", self.petal_droop, -90.0, 90.0),
            ("stem_height", self.stem_height, 1e-4, 1000.0),
            ("stem_radius", self.stem_radius, 1e-6, 100.0),
            ("head_tilt", self.head_tilt, 0.0, 180.0),
            ("leaf_length", self.leaf_length, 0.0, 100.0),
            ("leaf_width", self.leaf_width, 0.0, 100.0),
        ];
        for (f, v, lo, hi) in sizes {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(ParamError::new(f, format!("{v} is outside [{lo}, {hi}]")));
            }
        }
        for (f, v, hi) in [
            ("florets", self.florets, MAX_FLORETS),
            ("petals", self.petals, 1000),
            ("leaves", self.leaves, 1000),
        ] {
            if v > hi {
                return Err(ParamError::new(f, format!("{v} is more than {hi}")));
            }
        }
        for (f, uv) in [
            ("floret_uv", self.floret_uv),
            ("petal_uv", self.petal_uv),
            ("leaf_uv", self.leaf_uv),
        ] {
            if !uv.iter().all(|x| x.is_finite() && (0.0..=1.0).contains(x)) {
                return Err(ParamError::new(
                    f,
                    format!("{uv:?}: give [u0, v0, u1, v1] within [0, 1]"),
                ));
            }
        }
        Ok(())
    }
}

/// Floret `n`'s place in the disc: (angle in degrees, radius).
pub fn floret_polar(n: u32, c: f32, divergence: f32) -> (f32, f32) {
    (n as f32 * divergence, c * (n as f32).sqrt())
}

/// Grows the plant: stem, leaves, disc and rays.
pub fn grow(p: &Params, seed: u64) -> Skeleton {
    let mut rng = Rng::new(seed);
    let mut sk = Skeleton::default();
    // -- The stem: a gentle curve to the head, its top turned by the tilt --
    let res = 12u32;
    let lean = rng.signed() * 4.0;
    let azimuth = rng.unit() * std::f32::consts::TAU;
    let turn = Quat::from_rotation_y(azimuth);
    let mut pos = Vec3::ZERO;
    let seg = p.stem_height / res as f32;
    for i in 0..=res {
        let z = i as f32 / res as f32;
        sk.points.push(pos);
        sk.radii.push(p.stem_radius * (1.0 - 0.5 * z));
        let bend = (lean + p.head_tilt * z * z * 0.3).to_radians();
        pos += turn * (Quat::from_rotation_x(bend) * Vec3::Y) * seg;
    }
    let top = sk.points[res as usize];
    sk.stems.push(StemInfo {
        level: 0,
        start: 0,
        end: res + 1,
        parent: u32::MAX,
        offset: 0.0,
        length: p.stem_height,
        radius: p.stem_radius,
        lobes: 0,
        lobe_depth: 0.0,
    });
    // -- Leaves, alternate up the lower two thirds ---------------------
    for k in 0..p.leaves {
        let z = 0.08 + 0.6 * k as f32 / p.leaves.max(1) as f32;
        let i = ((z * res as f32) as usize).min(res as usize - 1);
        let at = sk.points[i].lerp(sk.points[i + 1], z * res as f32 - i as f32);
        let around = Quat::from_rotation_y(azimuth + k as f32 * GOLDEN_ANGLE.to_radians());
        let axis = around * Quat::from_rotation_x(55f32.to_radians()) * Vec3::Y;
        let side = axis.cross(Vec3::Y).normalize_or(Vec3::X);
        let scale = 1.0 - 0.4 * z;
        sk.cards.push(Card {
            base: at,
            axis,
            side,
            length: p.leaf_length * scale,
            width: p.leaf_width * scale,
            uv: p.leaf_uv,
            slot: SLOT_LEAF,
        });
    }
    // -- The head's frame: facing up, turned by the tilt -----------------
    let head = turn * Quat::from_rotation_x(p.head_tilt.to_radians());
    head_cards(p, top, head, &mut sk);
    sk
}

/// The disc's florets and the rays, in the head's frame (normal +y).
fn head_cards(p: &Params, centre: Vec3, head: Quat, sk: &mut Skeleton) {
    let normal = head * Vec3::Y;
    let c = p.c();
    let at = |v: Vec2, lift: f32| centre + head * Vec3::new(v.x, lift, v.y);
    for n in 1..=p.florets {
        let (angle, r) = floret_polar(n, c, p.divergence);
        let dir = Vec2::from_angle(angle.to_radians());
        let lift = p.dome * (1.0 - (r / p.head_radius).powi(2)).max(0.0);
        let axis = head * Vec3::new(dir.x, 0.0, dir.y);
        let mid = at(dir * r, lift);
        sk.cards.push(Card {
            base: mid - axis * (0.5 * p.floret_size),
            axis,
            side: axis.cross(normal),
            length: p.floret_size,
            width: p.floret_size,
            uv: p.floret_uv,
            slot: SLOT_FLOWER,
        });
    }
    for k in 0..p.petals {
        let angle = 360.0 * k as f32 / p.petals as f32 + 0.5 * (k % 2) as f32;
        let dir = Vec2::from_angle(angle.to_radians());
        let out = head * Vec3::new(dir.x, 0.0, dir.y);
        let droop =
            Quat::from_axis_angle(out.cross(normal).normalize(), -p.petal_droop.to_radians());
        let axis = droop * out;
        sk.cards.push(Card {
            base: at(dir * (p.head_radius * 0.92), 0.0),
            axis,
            side: axis.cross(normal).normalize_or(Vec3::X),
            length: p.petal_length,
            width: p.petal_width,
            uv: p.petal_uv,
            slot: SLOT_FLOWER,
        });
    }
}
