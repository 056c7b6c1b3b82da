//! The shape ratio functions of Weber and Penn (1995), section 4.3: the
//! tree's silhouette as the length of a first-level branch against its
//! position on the trunk, and the pruning envelope.
//!
//! `ratio` runs from 0 at the top of the trunk to 1 at the base of the
//! crown. The envelope (shape 8) is `(ratio / (1 - peak))^power_high`
//! below its widest point `1 - peak` and `((1 - ratio) / peak)^power_low`
//! above, where peak = `prune_width_peak`.

/// The eight shapes, as the paper numbers them (0..=7), and the envelope.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    Conical,
    Spherical,
    Hemispherical,
    Cylindrical,
    TaperedCylindrical,
    Flame,
    InverseConical,
    TendFlame,
    Envelope,
}

/// The shapes in the paper's order: `Shape::ALL[n]` is shape `n`.
pub const SHAPES: [Shape; 9] = [
    Shape::Conical,
    Shape::Spherical,
    Shape::Hemispherical,
    Shape::Cylindrical,
    Shape::TaperedCylindrical,
    Shape::Flame,
    Shape::InverseConical,
    Shape::TendFlame,
    Shape::Envelope,
];

/// The envelope's parameters (`prune_width_peak`, `prune_power_low`,
/// `prune_power_high`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Envelope {
    pub peak: f32,
    pub power_low: f32,
    pub power_high: f32,
}

impl Shape {
    /// The shape ratio at `ratio` (clamped to [0, 1]).
    pub fn ratio(self, ratio: f32, env: &Envelope) -> f32 {
        use std::f32::consts::PI;
        let r = ratio.clamp(0.0, 1.0);
        match self {
            Shape::Conical => 0.2 + 0.8 * r,
            Shape::Spherical => 0.2 + 0.8 * (PI * r).sin(),
            Shape::Hemispherical => 0.2 + 0.8 * (0.5 * PI * r).sin(),
            Shape::Cylindrical => 1.0,
            Shape::TaperedCylindrical => 0.5 + 0.5 * r,
            Shape::Flame if r <= 0.7 => r / 0.7,
            Shape::Flame => (1.0 - r) / 0.3,
            Shape::InverseConical => 1.0 - 0.8 * r,
            Shape::TendFlame if r <= 0.7 => 0.5 + 0.5 * r / 0.7,
            Shape::TendFlame => 0.5 + 0.5 * (1.0 - r) / 0.3,
            Shape::Envelope => envelope(ratio, env),
        }
    }
}

fn envelope(ratio: f32, env: &Envelope) -> f32 {
    if !(0.0..=1.0).contains(&ratio) {
        return 0.0;
    }
    let widest = 1.0 - env.peak;
    if ratio < widest {
        (ratio / widest).powf(env.power_high)
    } else {
        ((1.0 - ratio) / env.peak.max(1e-6)).powf(env.power_low)
    }
}
