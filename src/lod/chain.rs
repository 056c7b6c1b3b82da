//! Building LOD chains: re-tessellating an L-system string coarser, or
//! simplifying an imported mesh.

use super::aggregate::{Aggregate, COVERAGE_TOLERANCE, calibrate, find};
use super::coverage::coverage;
use super::measure::{ClosestPoint, max_distance, sample_points};
use super::simplify::{Simplifier, finite_error};
use super::{BakePart, LodChain, LodError, LodLevel, MAX_COVERAGE_ERROR, MIN_TRIANGLES};
use crate::geometry::Mesh;
use crate::lsystem::tessellate::SLOT_BARK;
use crate::lsystem::{Detail, LSystem, ModuleString};
use glam::Vec3;

/// A level is accepted when it has between these fractions of the previous
/// level's triangles; the search aims at one half.
const ACCEPT: (f64, f64) = (0.35, 0.65);
/// The search stops early inside this band.
const GOOD: (f64, f64) = (0.45, 0.55);
/// Meshings tried per level.
const MAX_TRIES: usize = 10;
/// Aggregate chains stop before fewer elements than this would be left.
const MIN_KEPT_ELEMENTS: usize = 8;
/// Leaves are never thinned below this fraction.
const MIN_LEAF_KEEP: f32 = 1.0 / 4096.0;

impl LodChain {
    /// Levels of an imported mesh, at most `max_levels` including the
    /// original. Aggregate detail (many small disconnected pieces: leaves,
    /// needles) is thinned and enlarged to keep its coverage while the rest
    /// is simplified ([`Aggregate`]); a mesh without it is simplified whole.
    pub fn from_mesh(mesh: &Mesh, max_levels: usize) -> LodChain {
        match Aggregate::split(mesh) {
            Some(agg) => Self::from_aggregate(mesh, &agg, max_levels),
            None => Self::from_connected(mesh, max_levels),
        }
    }

    /// Simplifies `mesh` progressively (one quadric run, a snapshot at each
    /// half).
    fn from_connected(mesh: &Mesh, max_levels: usize) -> LodChain {
        let mut levels = vec![LodLevel {
            mesh: mesh.clone(),
            error: 0.0,
        }];
        let mut s = Simplifier::new(mesh);
        let samples = sample_points(mesh, |_| true);
        let mut prev = mesh.triangles.len();
        let mut err = 0.0f32;
        while levels.len() < max_levels.max(1) && prev / 2 >= MIN_TRIANGLES {
            let got = s.run(prev / 2);
            if got as f64 > ACCEPT.1 * prev as f64 || got == 0 {
                break;
            }
            let m = s.mesh();
            let d = max_distance(&samples, &ClosestPoint::new(&m, |_| true));
            err = err.max(finite_error(d, mesh));
            levels.push(LodLevel {
                mesh: m,
                error: err,
            });
            prev = got;
        }
        let coverage_errors = vec![0.0; levels.len()];
        LodChain {
            levels,
            coverage_errors,
            bake_part: BakePart::Whole,
        }
    }

    /// Each level halves the triangles: the connected surfaces by quadric
    /// simplification while they can, the elements by pruning (a nested
    /// subset), the kept elements enlarged until the level's coverage
    /// matches the full mesh's. A level whose coverage cannot be matched
    /// within [`MAX_COVERAGE_ERROR`] ends the chain.
    fn from_aggregate(mesh: &Mesh, agg: &Aggregate, max_levels: usize) -> LodChain {
        let bounds = mesh.bounds().unwrap_or_default();
        let full = coverage(mesh, bounds);
        let mut levels = vec![LodLevel {
            mesh: mesh.clone(),
            error: 0.0,
        }];
        let mut coverage_errors = vec![0.0];
        let mut surface_counts = vec![0];
        let mut simplifier = Simplifier::new(&agg.surface);
        let samples = sample_points(&agg.surface, |_| true);
        let mut surface = agg.surface.clone();
        let elem_tris = agg.element_triangles() as f64;
        let elem_size = |m: &Mesh| m.bounds().map_or(0.0, |(lo, hi)| (hi - lo).length());
        let size0 = agg
            .elements
            .iter()
            .map(|e| elem_size(&e.mesh))
            .fold(0.0, f32::max);
        let (mut prev, mut err) = (mesh.triangles.len(), 0.0f32);
        while levels.len() < max_levels.max(1) && prev / 2 >= MIN_TRIANGLES {
            // -- Triangle budget: surfaces first, elements take the rest ---
            let target = prev / 2;
            if surface.triangles.len() / 2 >= MIN_TRIANGLES {
                simplifier.run(surface.triangles.len() / 2);
                surface = simplifier.mesh();
            }
            let room = target.saturating_sub(surface.triangles.len()) as f64;
            let keep = ((agg.elements.len() as f64 * room / elem_tris.max(1.0)).round() as usize)
                .min(agg.elements.len());
            let (level, cov) = agg.level(&surface, keep, bounds, &full);
            let n = level.triangles.len();
            if n as f64 > ACCEPT.1 * prev as f64 || keep < MIN_KEPT_ELEMENTS {
                break;
            }
            let cov_err = cov.error_against(&full) as f32;
            if cov_err > MAX_COVERAGE_ERROR {
                break;
            }
            // -- Error: the surfaces' distance, or the elements' size ------
            let d = if agg.surface.triangles.is_empty() {
                0.0
            } else {
                max_distance(&samples, &ClosestPoint::new(&surface, |_| true))
            };
            let scale = level_scale(&level, &surface, agg, keep);
            err = err.max(finite_error(d, mesh)).max(size0 * scale.max(1.0));
            levels.push(LodLevel {
                mesh: level,
                error: err,
            });
            coverage_errors.push(cov_err);
            surface_counts.push(surface.triangles.len());
            prev = n;
        }
        LodChain {
            levels,
            coverage_errors,
            bake_part: BakePart::Surfaces {
                full: agg.surface.clone(),
                counts: surface_counts,
            },
        }
    }

    /// Meshes `string` at full detail, then ever coarser: fewer sides,
    /// merged joints, thin branches pruned, leaves thinned with area
    /// compensation. Each level's parameters come from a bisection on the
    /// triangle count.
    pub fn from_lsystem(
        lsys: &LSystem,
        string: &ModuleString,
        max_levels: usize,
    ) -> Result<LodChain, LodError> {
        let remesh = |d: &Detail| -> Result<Mesh, LodError> { Ok(lsys.mesh(string, d)?.0) };
        Self::from_remesher(&remesh, max_segment_width(lsys, string), max_levels)
    }

    /// The chain of any plant that can be meshed at a [`Detail`] (an
    /// L-system string, a generator's skeleton): `remesh` meshes it,
    /// `w_max` is the width of its thickest stem (the scale of the stem
    /// pruning). Levels are searched as for an L-system string.
    pub fn from_remesher(
        remesh: &dyn Fn(&Detail) -> Result<Mesh, LodError>,
        w_max: f32,
        max_levels: usize,
    ) -> Result<LodChain, LodError> {
        let m0 = remesh(&Detail::full())?;
        let n0 = m0.triangles.len();
        let leaf_area0 = leaf_areas(&m0);
        let leaf_size0 = leaf_components(&m0).max_size;
        let bark_samples = sample_points(&m0, |s| s == SLOT_BARK);
        let diag = m0.bounds().map_or(0.0, |(lo, hi)| (hi - lo).length());
        let bounds0 = m0.bounds().unwrap_or_default();
        let full = coverage(&m0, bounds0);
        let mut levels = vec![LodLevel {
            mesh: m0,
            error: 0.0,
        }];
        let mut coverage_errors = vec![0.0];
        let mut prev = n0;
        let (mut t_prev, mut keep_prev) = (0.0f32, 1.0f32);
        let mut err = 0.0f32;
        while levels.len() < max_levels.max(1) && prev / 2 >= MIN_TRIANGLES {
            let target = prev as f64 * 0.5;
            let search = LevelSearch {
                remesh,
                w_max,
                prev: prev as f64,
                target,
            };
            let mut best: Option<Candidate> = None;
            search.run(t_prev, keep_prev, &mut best)?;
            let Some(Candidate {
                n,
                mut mesh,
                t,
                keep,
                ..
            }) = best
            else {
                break;
            };
            if n > ACCEPT.1 * prev as f64 || n < ACCEPT.0 * prev as f64 || n == 0.0 {
                break;
            }
            // -- Exact area compensation -----------------------------------
            // The turtle enlarges kept leaves by 1/sqrt(keep), right in
            // expectation; rescale each slot's leaves about their bases so
            // the level's leaf area equals the full level's exactly.
            let leaves = leaf_components(&mesh);
            if keep < 1.0 {
                compensate_area(&mut mesh, &leaves, &leaf_area0);
            }
            // -- Coverage -------------------------------------------------
            // Equal area is not equal coverage (fewer, larger leaves overlap
            // differently), and pruned twigs or blades take coverage away:
            // measure every level; where leaves were thinned and the
            // coverage is off, rescale them to match; a level still off
            // ends the chain.
            let measured = coverage(&mesh, bounds0);
            let mut cov_err = measured.error_against(&full) as f32;
            if keep < 1.0 && (measured.midrange_ratio(&full) - 1.0).abs() > COVERAGE_TOLERANCE {
                let (m, c) = calibrate(|f| scale_leaves(&mesh, &leaves, f), 1.0, bounds0, &full);
                (mesh, cov_err) = (m, c.error_against(&full) as f32);
            }
            if cov_err > MAX_COVERAGE_ERROR {
                break;
            }
            // -- Error ------------------------------------------------------
            let bark = ClosestPoint::new(&mesh, |s| s == SLOT_BARK);
            let bark = if bark.is_empty() {
                ClosestPoint::new(&mesh, |_| true)
            } else {
                bark
            };
            let mut e = max_distance(&bark_samples, &bark);
            if !e.is_finite() {
                e = diag;
            }
            if keep < 1.0 {
                let size = leaf_components(&mesh).max_size.max(leaf_size0);
                e = e.max(size);
            }
            err = err.max(e);
            levels.push(LodLevel { mesh, error: err });
            coverage_errors.push(cov_err);
            prev = n as usize;
            t_prev = t;
            keep_prev = keep;
        }
        Ok(LodChain {
            levels,
            coverage_errors,
            bake_part: BakePart::Slot(SLOT_BARK),
        })
    }
}

/// One meshing tried for a level.
struct Candidate {
    n: f64,
    mesh: Mesh,
    t: f32,
    keep: f32,
}

/// The search for one level's Detail: bark coarseness `t` by bisection
/// with the leaves halved, then `leaf_keep` by secant steps where the
/// triangle count of the bark jumps (a whole generation of equally thin
/// twigs or petioles pruned at once).
struct LevelSearch<'a> {
    remesh: &'a dyn Fn(&Detail) -> Result<Mesh, LodError>,
    w_max: f32,
    prev: f64,
    target: f64,
}

impl LevelSearch<'_> {
    fn good(&self, n: f64) -> bool {
        n >= GOOD.0 * self.prev && n <= GOOD.1 * self.prev
    }

    /// Meshes at (t, keep), keeps the result if closest to the target so
    /// far; returns (triangles, leaf triangles).
    fn eval(
        &self,
        t: f32,
        keep: f32,
        best: &mut Option<Candidate>,
    ) -> Result<(f64, f64), LodError> {
        let d = family(t, keep, self.w_max);
        let m = (self.remesh)(&d)?;
        let n = m.triangles.len() as f64;
        let leaf = (0..m.triangles.len())
            .filter(|&i| m.slot(i) != SLOT_BARK)
            .count() as f64;
        if best
            .as_ref()
            .is_none_or(|b| (n - self.target).abs() < (b.n - self.target).abs())
        {
            *best = Some(Candidate {
                n,
                mesh: m,
                t,
                keep: d.leaf_keep,
            });
        }
        Ok((n, leaf))
    }

    fn run(
        &self,
        t_prev: f32,
        keep_prev: f32,
        best: &mut Option<Candidate>,
    ) -> Result<(), LodError> {
        let keep = (keep_prev * 0.5).max(MIN_LEAF_KEEP);
        let (n, l) = self.eval(t_prev, keep, best)?;
        if self.good(n) {
            return Ok(());
        }
        if n < self.target {
            // Halving the leaves alone overshoots: keep more of them.
            return self.keep_search(t_prev, keep, n, l, best);
        }
        let (n1, l1) = self.eval(1.0, keep, best)?;
        if self.good(n1) {
            return Ok(());
        }
        if n1 > self.target {
            // The coarsest bark is not enough: thin the leaves more.
            return self.keep_search(1.0, keep, n1, l1, best);
        }
        // Bracket: `a` above the target, `b` below.
        let (mut a, mut b) = ((t_prev, n, l), (1.0f32, n1, l1));
        for _ in 0..MAX_TRIES {
            if b.0 - a.0 < 0.01 {
                break;
            }
            let t = 0.5 * (a.0 + b.0);
            let (n, l) = self.eval(t, keep, best)?;
            if self.good(n) {
                return Ok(());
            }
            if n > self.target {
                a = (t, n, l);
            } else {
                b = (t, n, l);
            }
        }
        // A jump: finer bark with fewer leaves, or coarser with more.
        self.keep_search(a.0, keep, a.1, a.2, best)?;
        if best.as_ref().is_some_and(|c| self.good(c.n)) {
            return Ok(());
        }
        self.keep_search(b.0, keep, b.1, b.2, best)
    }

    /// Secant steps on `leaf_keep` at bark coarseness `t`, assuming leaf
    /// triangles proportional to it.
    fn keep_search(
        &self,
        t: f32,
        mut keep: f32,
        mut n: f64,
        mut leaf: f64,
        best: &mut Option<Candidate>,
    ) -> Result<(), LodError> {
        for _ in 0..4 {
            let bark = n - leaf;
            if leaf <= 0.0 || bark >= self.target * 1.2 {
                return Ok(());
            }
            let k = (keep as f64 * (self.target - bark) / leaf) as f32;
            let k = k.clamp(MIN_LEAF_KEEP, 1.0);
            if (k - keep).abs() <= keep * 1e-3 {
                return Ok(());
            }
            (n, leaf) = self.eval(t, k, best)?;
            keep = k;
            if self.good(n) {
                return Ok(());
            }
        }
        Ok(())
    }
}

/// The one-parameter coarsening of the bark, `t` in [0, 1]: 12 sides down
/// to 3, spans of 1 up to 16 segments, joints up to 40 degrees merged, tip
/// caps dropped past 0.25, and branches thinner than a width growing
/// geometrically from 1/1000 to 7/10 of the thickest segment pruned.
fn family(t: f32, leaf_keep: f32, w_max: f32) -> Detail {
    let t = t.clamp(0.0, 1.0);
    let min_branch_width = if t <= 0.0 || w_max <= 0.0 {
        0.0
    } else {
        let (lo, hi) = (w_max * 1e-3, w_max * 0.7);
        lo * (hi / lo).powf(t)
    };
    Detail {
        sides: (12.0 - 9.0 * t).round() as u32,
        max_merge: 1 + (15.0 * t).round() as u32,
        merge_angle: 40.0 * t,
        min_branch_width,
        leaf_keep: leaf_keep.clamp(MIN_LEAF_KEEP, 1.0),
        tip_caps: t < 0.25,
    }
}

/// The widest drawn segment of the derived string, following `!` and the
/// branch stack as the turtle does (segments the interpretation rules add
/// are not seen; they are usually petioles, thinner than the stem).
fn max_segment_width(lsys: &LSystem, s: &ModuleString) -> f32 {
    let tp = &lsys.turtle;
    let mut w = tp.width;
    let mut stack = Vec::new();
    let mut max = 0.0f32;
    for (name, p) in s.iter() {
        match name {
            "!" => {
                w = match p.first() {
                    Some(&x) => x * tp.width_scale,
                    None => w * tp.width_decrement,
                }
            }
            "[" => stack.push(w),
            "]" => w = stack.pop().unwrap_or(w),
            "F" | "G" => max = max.max(w),
            _ => {}
        }
    }
    if max.is_finite() { max } else { 0.0 }
}

/// Connected groups of non-bark triangles (each a leaf or a petal).
pub(crate) struct Leaves {
    /// Per leaf: its base (lowest-index) vertex, its slot and its vertices.
    pub leaves: Vec<(u32, u16, Vec<u32>)>,
    /// Largest bounding-box diagonal of a leaf.
    pub max_size: f32,
}

pub(crate) fn leaf_components(mesh: &Mesh) -> Leaves {
    let n = mesh.positions.len();
    let mut parent: Vec<u32> = (0..n as u32).collect();
    let mut in_leaf = vec![u16::MAX; n];
    for (t, tri) in mesh.triangles.iter().enumerate() {
        let s = mesh.slot(t);
        if s == SLOT_BARK {
            continue;
        }
        for &i in tri {
            in_leaf[i as usize] = s;
        }
        let a = find(&mut parent, tri[0]);
        for &i in &tri[1..] {
            let b = find(&mut parent, i);
            if a != b {
                let (lo, hi) = (a.min(b), a.max(b));
                parent[hi as usize] = lo;
            }
        }
    }
    let mut index = vec![u32::MAX; n];
    let mut leaves: Vec<(u32, u16, Vec<u32>)> = Vec::new();
    for v in 0..n as u32 {
        if in_leaf[v as usize] == u16::MAX {
            continue;
        }
        let r = find(&mut parent, v);
        if index[r as usize] == u32::MAX {
            index[r as usize] = leaves.len() as u32;
            // Roots are the lowest index of their group: the base vertex
            // (the turtle writes a surface's origin first).
            leaves.push((r, in_leaf[v as usize], Vec::new()));
        }
        leaves[index[r as usize] as usize].2.push(v);
    }
    let max_size = leaves
        .iter()
        .map(|(_, _, vs)| {
            let (lo, hi) = vs.iter().fold(
                (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
                |(lo, hi), &v| {
                    let p = mesh.positions[v as usize];
                    (lo.min(p), hi.max(p))
                },
            );
            (hi - lo).length()
        })
        .fold(0.0, f32::max);
    Leaves { leaves, max_size }
}

/// Area of the non-bark triangles per slot (index = slot).
pub(crate) fn leaf_areas(mesh: &Mesh) -> Vec<f64> {
    let mut a = Vec::new();
    for t in 0..mesh.triangles.len() {
        let s = mesh.slot(t) as usize;
        if s as u16 == SLOT_BARK {
            continue;
        }
        if a.len() <= s {
            a.resize(s + 1, 0.0);
        }
        let [p, q, r] = mesh.corners(t);
        a[s] += 0.5 * (q - p).cross(r - p).length() as f64;
    }
    a
}

fn compensate_area(mesh: &mut Mesh, leaves: &Leaves, area0: &[f64]) {
    let area = leaf_areas(mesh);
    for (base, slot, verts) in &leaves.leaves {
        let s = *slot as usize;
        let (Some(&want), Some(&have)) = (area0.get(s), area.get(s)) else {
            continue;
        };
        if !(have > 0.0 && want > 0.0) {
            continue;
        }
        // Bounded so a level that lost nearly all its leaves does not grow
        // the few left into giants.
        let f = (want / have).sqrt().clamp(0.25, 4.0) as f32;
        let o = mesh.positions[*base as usize];
        for &v in verts {
            let p = &mut mesh.positions[v as usize];
            *p = o + (*p - o) * f;
        }
    }
}

/// The scale the kept elements were given in `level` (which holds
/// `surface`, then the elements in order): the first kept element's size
/// over its original's.
fn level_scale(level: &Mesh, surface: &Mesh, agg: &Aggregate, keep: usize) -> f32 {
    let Some(e) = agg.elements.first().filter(|_| keep > 0) else {
        return 1.0;
    };
    let base = surface.positions.len();
    let (a, b) = (e.mesh.positions[0], level.positions[base]);
    let (da, db) = ((a - e.pivot).length(), (b - e.pivot).length());
    if da > 0.0 { db / da } else { 1.0 }
}

/// `mesh` with every leaf of `leaves` scaled by `f` about its base.
fn scale_leaves(mesh: &Mesh, leaves: &Leaves, f: f32) -> Mesh {
    let mut out = mesh.clone();
    for (base, _, verts) in &leaves.leaves {
        let o = mesh.positions[*base as usize];
        for &v in verts {
            out.positions[v as usize] = o + (mesh.positions[v as usize] - o) * f;
        }
    }
    out
}
