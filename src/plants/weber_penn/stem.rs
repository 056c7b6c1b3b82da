//! Growing the stems (Weber and Penn 1995, section 4): the trunk, its
//! clones and children to `levels` levels, leaves on the last.
//!
//! Each stem is `curve_res` segments. Segment `i` turns about the stem's
//! x axis by `curve / curve_res` (with `curve_back`: `curve / (curve_res /
//! 2)` on the first half and `curve_back / (curve_res / 2)` on the second)
//! plus `rand(-1, 1) curve_v / curve_res`; stems of level 2 and up then
//! turn toward the vertical by `attraction_up * declination / curve_res`.
//! After each segment but the last the stem may split into clones
//! (`seg_splits`, error-diffused, `base_splits` on the trunk's first): the
//! stem and its clones spread evenly about the heading and tilt by
//! `split_angle ± split_angle_v - declination`, each with radius
//! `r / sqrt(clones + 1)` so the cross-section area is kept, and the same
//! share of the children per segment (so the stem and its clones together
//! carry what the unsplit stem would: splits reshape a crown without
//! multiplying it).
//!
//! Children are spaced evenly along each segment (on the trunk above
//! `base_size`), rotated by `rotate` from the previous child about the
//! parent and by `down_angle` from it. Their counts and lengths are the
//! paper's:
//!
//! * children of the trunk: `branches[1]`, length
//!   `L_trunk * (length[1] ± length_v[1]) * ShapeRatio(shape, (L_trunk -
//!   offset) / (L_trunk - base_size L_trunk))`;
//! * children of a first-level branch: `branches[2] * (0.2 + 0.8 (L / L_parent)
//!   / length_max)`, deeper: `branches[n] * (1 - 0.5 offset / L_parent)`,
//!   length `(length[n] ± length_v[n]) (L_parent - 0.6 offset)`;
//! * radius `r_parent (L / L_parent)^ratio_power`, at most the parent's
//!   radius where the child starts;
//! * leaves on stems of the last level: `leaves * ShapeRatio(tapered
//!   cylindrical, offset / L_parent)` per stem.
//!
//! With `prune_ratio > 0` a child's main line (its first clone, without
//! splits) is shortened by a fifth until every point of it lies inside the
//! envelope, `r / scale < prune_width * ShapeRatio(envelope, (scale - y) /
//! (scale (1 - base_size)))`, and its length is blended between the grown
//! and the pruned one by `prune_ratio`. Negative `curve_v` (the paper's
//! helices) bends as much as its absolute value, at random.

use super::params::Params;
use super::shape::Shape;
use crate::plants::rng::Rng;
use crate::plants::{Card, GrowError, Skeleton, StemInfo};
use glam::{Quat, Vec3};

/// Most stem points and cards one plant may have (a mesh of 13 vertices
/// per point at 12 sides).
pub const MAX_POINTS: usize = 1 << 20;
pub const MAX_CARDS: usize = 1 << 21;

/// A stem to grow: where it starts and how long and thick it is.
#[derive(Clone, Copy, Debug)]
pub struct StemSpec {
    pub level: u8,
    /// Local +y is the heading, local x the axis it curves about.
    pub orientation: Quat,
    pub origin: Vec3,
    pub length: f32,
    pub radius: f32,
    pub parent: u32,
    pub offset: f32,
    pub parent_length: f32,
    /// This stem's `length ± length_v` draw (the first-level count rule).
    pub length_max: f32,
    pub seed: u64,
}

/// A run of a stem's segments from `seg` on: the stem itself or a clone.
#[derive(Clone, Copy, Debug)]
struct Walk {
    spec: StemSpec,
    seg: u32,
    pos: Vec3,
    orientation: Quat,
    radius_scale: f32,
    split_error: f32,
    child_error: f32,
    rotation: f32,
    seed: u64,
}

enum Task {
    Stem(StemSpec),
    Walk(Walk),
}

/// Grows the whole plant from its trunk(s).
pub(super) struct Grower<'a> {
    pub p: &'a Params,
    pub sk: Skeleton,
    /// The tree's drawn `scale ± scale_v`.
    pub scale: f32,
    pub trunk_length: f32,
    tasks: Vec<Task>,
}

impl<'a> Grower<'a> {
    pub fn new(p: &'a Params, seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let scale = rng.vary(p.scale, p.scale_v).max(0.01 * p.scale);
        let length = (rng.vary(p.length[0], p.length_v[0]) * scale).max(1e-3);
        let radius = length * p.ratio * rng.vary(p.scale0, p.scale0_v).max(1e-3);
        let trunk = StemSpec {
            level: 0,
            orientation: Quat::IDENTITY,
            origin: Vec3::ZERO,
            length,
            radius,
            parent: u32::MAX,
            offset: 0.0,
            parent_length: length,
            length_max: p.length[0],
            seed: rng.next_u64(),
        };
        Grower {
            p,
            sk: Skeleton::default(),
            scale,
            trunk_length: length,
            tasks: vec![Task::Stem(trunk)],
        }
    }

    /// Runs every stem; the order is fixed, so a seed gives one plant.
    pub fn run(mut self) -> Result<Skeleton, GrowError> {
        while let Some(t) = self.tasks.pop() {
            let w = match t {
                Task::Stem(spec) => Walk {
                    spec,
                    seg: 0,
                    pos: spec.origin,
                    orientation: spec.orientation,
                    radius_scale: 1.0,
                    split_error: 0.0,
                    child_error: 0.0,
                    rotation: 0.0,
                    seed: spec.seed,
                },
                Task::Walk(w) => w,
            };
            self.walk(w)?;
        }
        Ok(self.sk)
    }

    /// Emits one stem (or clone) from `w.seg` to its tip, queueing its
    /// children and clones.
    fn walk(&mut self, mut w: Walk) -> Result<(), GrowError> {
        let p = self.p;
        let s = w.spec;
        let level = s.level as usize;
        let res = p.curve_res[level];
        let seg_len = s.length / res as f32;
        let mut rng = Rng::new(w.seed);
        let stem = self.sk.stems.len() as u32;
        let start = self.sk.points.len() as u32;
        let z0 = w.seg as f32 / res as f32;
        self.push_point(w.pos, self.radius_at(&s, z0) * w.radius_scale)?;
        let density = self.child_density(&s);
        for seg in w.seg..res {
            // -- Bend, then the tendency toward the light ---------------
            w.orientation *= Quat::from_rotation_x(bend(p, level, seg, &mut rng));
            if level >= 2 && p.attraction_up != 0.0 {
                w.orientation = attract(w.orientation, p.attraction_up / res as f32);
            }
            let dir = w.orientation * Vec3::Y;
            let from = w.pos;
            let (lo, hi) = (seg as f32 / res as f32, (seg + 1) as f32 / res as f32);
            // -- Extra rings where the trunk flares ---------------------
            if level == 0 && p.flare > 0.0 {
                for z in [1.0 / 64.0, 1.0 / 32.0, 1.0 / 16.0, 1.0 / 8.0] {
                    if z > lo && z < hi {
                        let q = from + dir * ((z - lo) * s.length);
                        self.push_point(q, self.radius_at(&s, z) * w.radius_scale)?;
                    }
                }
            }
            w.pos = from + dir * seg_len;
            self.push_point(w.pos, self.radius_at(&s, hi) * w.radius_scale)?;
            self.children(&mut w, stem, seg, from, density, &mut rng)?;
            if seg + 1 < res {
                self.split(&mut w, seg, &mut rng);
            }
        }
        self.sk.stems.push(StemInfo {
            level: s.level,
            start,
            end: self.sk.points.len() as u32,
            parent: s.parent,
            offset: s.offset,
            length: s.length,
            radius: self.radius_at(&s, z0) * w.radius_scale,
            lobes: if level == 0 { p.lobes } else { 0 },
            lobe_depth: if level == 0 { p.lobe_depth } else { 0.0 },
        });
        Ok(())
    }

    fn push_point(&mut self, q: Vec3, r: f32) -> Result<(), GrowError> {
        if self.sk.points.len() >= MAX_POINTS {
            return Err(GrowError::TooLarge {
                what: "stem points",
                limit: MAX_POINTS,
            });
        }
        self.sk.points.push(q);
        self.sk.radii.push(r);
        Ok(())
    }

    /// Radius of stem `s` at `z` (0 base, 1 tip): the paper's taper, and
    /// the trunk's flare.
    pub fn radius_at(&self, s: &StemSpec, z: f32) -> f32 {
        let r = taper_radius(self.p.taper[s.level as usize], s.radius, s.length, z);
        if s.level == 0 {
            let y = (1.0 - 8.0 * z).max(0.0);
            r * (self.p.flare * (100f32.powf(y) - 1.0) / 100.0 + 1.0)
        } else {
            r
        }
    }

    /// Children (or leaves) per segment of `s`, before the trunk's base.
    fn child_density(&self, s: &StemSpec) -> f32 {
        let p = self.p;
        let level = s.level as usize;
        let res = p.curve_res[level] as f32;
        let total = if level + 1 >= p.levels as usize {
            p.leaves as f32
                * Shape::TaperedCylindrical.ratio(s.offset / s.parent_length, &p.envelope())
        } else {
            let max = p.branches[level + 1] as f32;
            match level {
                0 => max,
                1 => max * (0.2 + 0.8 * (s.length / s.parent_length) / s.length_max.max(1e-6)),
                _ => max * (1.0 - 0.5 * s.offset / s.parent_length),
            }
        };
        let base = if level == 0 { p.base_size } else { 0.0 };
        total.max(0.0) / (res * (1.0 - base))
    }

    /// Places this segment's children: evenly over its part above the
    /// trunk's base, error-diffused counts.
    fn children(
        &mut self,
        w: &mut Walk,
        stem: u32,
        seg: u32,
        from: Vec3,
        density: f32,
        rng: &mut Rng,
    ) -> Result<(), GrowError> {
        let p = self.p;
        let s = w.spec;
        let res = p.curve_res[s.level as usize] as f32;
        let (mut lo, hi) = (seg as f32 / res, (seg + 1) as f32 / res);
        if s.level == 0 {
            lo = lo.max(p.base_size);
        }
        if hi <= lo {
            return Ok(());
        }
        // A clone carries its share of the cross-section, and as much of
        // the stem's children: splits do not multiply the crown.
        let share = w.radius_scale * w.radius_scale;
        let want = density * share * (hi - lo) * res + w.child_error;
        let n = (want + 1e-3).floor().max(0.0);
        w.child_error = want - n;
        let leaves = s.level as usize + 1 >= p.levels as usize;
        let next = (s.level as usize + 1).min(3);
        for j in 0..n as u32 {
            let z = lo + (hi - lo) * (j as f32 + 0.5) / n;
            let at = from + (w.pos - from) * ((z - seg as f32 / res) * res);
            let offset = z * s.length;
            // -- Direction: rotate about the parent, then down from it --
            let rot = p.rotate[next];
            w.rotation += if rot >= 0.0 {
                rng.vary(rot, p.rotate_v[next])
            } else {
                180.0 + rng.vary(rot, p.rotate_v[next])
            };
            let down = self.down_angle(&s, next, offset, rng);
            let orientation = w.orientation
                * Quat::from_rotation_y(w.rotation.to_radians())
                * Quat::from_rotation_x(down.to_radians());
            if leaves {
                self.leaf(at, orientation, w.orientation * Vec3::Y)?;
            } else {
                self.child(&s, stem, at, orientation, offset, z, w.radius_scale, rng);
            }
        }
        Ok(())
    }

    fn down_angle(&self, s: &StemSpec, next: usize, offset: f32, rng: &mut Rng) -> f32 {
        let p = self.p;
        let (d, v) = (p.down_angle[next], p.down_angle_v[next]);
        if v >= 0.0 {
            return rng.vary(d, v);
        }
        let base = if s.level == 0 {
            p.base_size * s.length
        } else {
            0.0
        };
        let ratio = (s.length - offset) / (s.length - base).max(1e-6);
        d + v * (1.0 - 2.0 * Shape::Conical.ratio(ratio, &p.envelope()))
    }

    /// Queues the child stem of `s` starting at `at`.
    #[allow(clippy::too_many_arguments)]
    fn child(
        &mut self,
        s: &StemSpec,
        stem: u32,
        at: Vec3,
        orientation: Quat,
        offset: f32,
        z: f32,
        radius_scale: f32,
        rng: &mut Rng,
    ) {
        let p = self.p;
        let level = s.level as usize + 1;
        let length_max = rng.vary(p.length[level], p.length_v[level]);
        let mut length = child_length(p, s, length_max, offset);
        let seed = rng.next_u64();
        if length <= 1e-4 * self.trunk_length {
            return;
        }
        let mut spec = StemSpec {
            level: level as u8,
            orientation,
            origin: at,
            length,
            radius: 0.0,
            parent: stem,
            offset,
            parent_length: s.length,
            length_max,
            seed,
        };
        if p.prune_ratio > 0.0 {
            length = self.pruned_length(&spec);
            if length <= 1e-4 * self.trunk_length {
                return;
            }
            spec.length = length;
        }
        let cap = self.radius_at(s, z) * radius_scale;
        spec.radius = (s.radius * (length / s.length).powf(p.ratio_power)).min(cap);
        if spec.radius > 0.0 {
            self.tasks.push(Task::Stem(spec));
        }
    }

    /// The child's length after pruning to the envelope.
    fn pruned_length(&self, spec: &StemSpec) -> f32 {
        let full = spec.length;
        let mut l = full;
        for _ in 0..16 {
            if self.main_line_inside(spec, l) {
                break;
            }
            l *= 0.8;
        }
        full + self.p.prune_ratio * (l - full)
    }

    /// Whether the stem's main line at length `l` stays in the envelope.
    fn main_line_inside(&self, spec: &StemSpec, l: f32) -> bool {
        let p = self.p;
        let level = spec.level as usize;
        let res = p.curve_res[level];
        let mut rng = Rng::new(spec.seed);
        let (mut pos, mut q) = (spec.origin, spec.orientation);
        for seg in 0..res {
            q *= Quat::from_rotation_x(bend(p, level, seg, &mut rng));
            if level >= 2 && p.attraction_up != 0.0 {
                q = attract(q, p.attraction_up / res as f32);
            }
            pos += (q * Vec3::Y) * (l / res as f32);
            if !self.inside_envelope(pos) {
                return false;
            }
        }
        true
    }

    fn inside_envelope(&self, q: Vec3) -> bool {
        let p = self.p;
        let r = (q.x * q.x + q.z * q.z).sqrt();
        let ratio = (self.scale - q.y) / (self.scale * (1.0 - p.base_size));
        r / self.scale < p.prune_width * Shape::Envelope.ratio(ratio, &p.envelope())
    }

    /// Splits the walk into clones after segment `seg`.
    fn split(&mut self, w: &mut Walk, seg: u32, rng: &mut Rng) {
        let p = self.p;
        let level = w.spec.level as usize;
        let n = if level == 0 && seg == 0 && p.base_splits > 0 {
            p.base_splits
        } else {
            let want = p.seg_splits[level] + w.split_error;
            let n = want.round().max(0.0);
            w.split_error = want - n;
            n as u32
        };
        if n == 0 {
            return;
        }
        let heading = w.orientation * Vec3::Y;
        let declination = heading.dot(Vec3::Y).clamp(-1.0, 1.0).acos().to_degrees();
        let angle = (rng.vary(p.split_angle[level], p.split_angle_v[level]) - declination).max(0.0);
        let scale = w.radius_scale / ((n + 1) as f32).sqrt();
        let turn = rng.unit() * 360.0;
        for i in 0..=n {
            let azimuth = turn + 360.0 * i as f32 / (n + 1) as f32;
            let q = w.orientation
                * Quat::from_rotation_y(azimuth.to_radians())
                * Quat::from_rotation_x(angle.to_radians());
            if i == 0 {
                w.orientation = q;
                w.radius_scale = scale;
            } else {
                self.tasks.push(Task::Walk(Walk {
                    seg: seg + 1,
                    orientation: q,
                    radius_scale: scale,
                    seed: rng.next_u64(),
                    ..*w
                }));
            }
        }
    }

    /// A leaf card at `at` along `orientation`'s heading, its face across
    /// the stem it grows from.
    fn leaf(&mut self, at: Vec3, orientation: Quat, stem_dir: Vec3) -> Result<(), GrowError> {
        if self.sk.cards.len() >= MAX_CARDS {
            return Err(GrowError::TooLarge {
                what: "leaves",
                limit: MAX_CARDS,
            });
        }
        let p = self.p;
        let axis = orientation * Vec3::Y;
        let side = axis
            .cross(stem_dir)
            .try_normalize()
            .unwrap_or(orientation * Vec3::X);
        self.sk.cards.push(Card {
            base: at,
            axis,
            side,
            length: p.leaf_scale,
            width: p.leaf_scale * p.leaf_scale_x,
            uv: p.leaf_uv(),
            slot: crate::lsystem::tessellate::SLOT_LEAF,
        });
        Ok(())
    }
}

/// The length of a child of `s` at `offset` whose `length ± length_v`
/// draw is `length_max` (the formulas in the module documentation).
pub fn child_length(p: &Params, s: &StemSpec, length_max: f32, offset: f32) -> f32 {
    if s.level == 0 {
        let base = p.base_size * s.length;
        let ratio = (s.length - offset) / (s.length - base).max(1e-6);
        s.length * length_max * p.shape().ratio(ratio, &p.envelope())
    } else {
        length_max * (s.length - 0.6 * offset)
    }
}

/// The bend of segment `seg` of a stem of `level`, in radians.
fn bend(p: &Params, level: usize, seg: u32, rng: &mut Rng) -> f32 {
    let res = p.curve_res[level] as f32;
    let (c, back) = (p.curve[level], p.curve_back[level]);
    let base = if back == 0.0 {
        c / res
    } else if (seg as f32) < res / 2.0 {
        c / (res / 2.0)
    } else {
        back / (res / 2.0)
    };
    (base + rng.signed() * p.curve_v[level].abs() / res).to_radians()
}

/// Turns the heading of `q` toward the vertical by `strength` times its
/// declination (away from it when negative), never past it.
fn attract(q: Quat, strength: f32) -> Quat {
    let h = q * Vec3::Y;
    let declination = h.dot(Vec3::Y).clamp(-1.0, 1.0).acos();
    let Some(axis) = h.cross(Vec3::Y).try_normalize() else {
        return q;
    };
    let angle = (strength * declination).clamp(-(std::f32::consts::PI - declination), declination);
    Quat::from_axis_angle(axis, angle) * q
}

/// The paper's taper (section 4.6): `r (1 - unit_taper z)` for taper up
/// to 1, a spherical end up to 2, periodic spheres up to 3.
pub fn taper_radius(taper: f32, radius: f32, length: f32, z: f32) -> f32 {
    let unit = if taper <= 1.0 {
        taper
    } else if taper <= 2.0 {
        2.0 - taper
    } else {
        0.0
    };
    let tz = radius * (1.0 - unit * z);
    if taper < 1.0 {
        return tz;
    }
    let z2 = (1.0 - z) * length;
    let depth = if taper < 2.0 || z2 < tz {
        1.0
    } else {
        taper - 2.0
    };
    let z3 = if taper < 2.0 {
        z2
    } else {
        (z2 - 2.0 * tz * (z2 / (2.0 * tz) + 0.5).floor()).abs()
    };
    if taper < 2.0 && z3 >= tz {
        return tz;
    }
    let sphere = (tz * tz - (z3 - tz) * (z3 - tz)).max(0.0).sqrt();
    (1.0 - depth) * tz + depth * sphere
}
