//! Aggregate detail in imported meshes: the many small disconnected pieces
//! (leaves, needles, blades, petals) that quadric simplification cannot
//! coarsen without eating their coverage. They are found as connected
//! components, thinned stochastically and enlarged so their area, and then
//! their measured coverage, is kept (Cook, Halstead, Planck and Ryu 2007,
//! *Stochastic simplification of aggregate detail*); the rest of the mesh
//! (trunks, branches: connected surfaces) goes to quadric simplification.

use super::coverage::{Coverage, coverage};
use crate::geometry::Mesh;
use glam::Vec3;
use std::collections::HashMap;

/// A component is an element of aggregate detail when it has at most this
/// many triangles ...
const MAX_ELEMENT_TRIANGLES: usize = 64;
/// ... and its bounding diagonal is at most this fraction of the mesh's.
const MAX_ELEMENT_SIZE: f32 = 0.08;
/// A mesh is treated as aggregate only with at least this many elements.
const MIN_ELEMENTS: usize = 32;
/// Coverage is matched to this relative tolerance ...
pub const COVERAGE_TOLERANCE: f64 = 0.003;
/// ... in at most this many bisection steps on the elements' scale.
const CALIBRATION_STEPS: usize = 12;

/// One element: its own small mesh and the point it is scaled about.
#[derive(Clone, Debug)]
pub struct Element {
    pub mesh: Mesh,
    pub pivot: Vec3,
    pub area: f64,
}

/// A mesh split into its connected surfaces and its aggregate elements, the
/// elements in the order they are pruned (a hash of their index, so each
/// coarser level keeps a subset of the finer one's).
#[derive(Clone, Debug)]
pub struct Aggregate {
    pub surface: Mesh,
    pub elements: Vec<Element>,
}

impl Aggregate {
    /// Splits `mesh` by connected components (shared indices or identical
    /// positions); `None` when it holds too few small components to be
    /// aggregate detail.
    pub fn split(mesh: &Mesh) -> Option<Aggregate> {
        let (lo, hi) = mesh.bounds()?;
        let limit = (hi - lo).length() * MAX_ELEMENT_SIZE;
        let comps = components(mesh);
        let is_element: Vec<bool> = comps
            .iter()
            .map(|tris| tris.len() <= MAX_ELEMENT_TRIANGLES && diagonal(mesh, tris) <= limit)
            .collect();
        if is_element.iter().filter(|&&e| e).count() < MIN_ELEMENTS {
            return None;
        }
        let mut surface_tris = Vec::new();
        let mut elements = Vec::new();
        for (tris, element) in comps.iter().zip(&is_element) {
            if *element {
                let m = sub_mesh(mesh, tris);
                let pivot = m.positions.iter().copied().sum::<Vec3>() / m.positions.len() as f32;
                let area = m.area();
                elements.push((
                    element_rank(elements.len()),
                    Element {
                        mesh: m,
                        pivot,
                        area,
                    },
                ));
            } else {
                surface_tris.extend_from_slice(tris);
            }
        }
        elements.sort_by_key(|(rank, _)| *rank);
        surface_tris.sort_unstable();
        Some(Aggregate {
            surface: sub_mesh(mesh, &surface_tris),
            elements: elements.into_iter().map(|(_, e)| e).collect(),
        })
    }

    pub fn element_triangles(&self) -> usize {
        self.elements.iter().map(|e| e.mesh.triangles.len()).sum()
    }

    /// `surface` plus the first `keep` elements, each scaled by `scale`
    /// about its pivot.
    pub fn assemble(&self, surface: &Mesh, keep: usize, scale: f32) -> Mesh {
        let mut out = surface.clone();
        for e in &self.elements[..keep.min(self.elements.len())] {
            let mut m = e.mesh.clone();
            for p in &mut m.positions {
                *p = e.pivot + (*p - e.pivot) * scale;
            }
            out.append(&m);
        }
        out
    }

    /// The level keeping `keep` elements over `surface`, their scale found
    /// so the level's coverage matches `full` (from the area-preserving
    /// scale). Returns the mesh and its coverage.
    pub fn level(
        &self,
        surface: &Mesh,
        keep: usize,
        bounds: (Vec3, Vec3),
        full: &Coverage,
    ) -> (Mesh, Coverage) {
        let all: f64 = self.elements.iter().map(|e| e.area).sum();
        let kept: f64 = self.elements[..keep].iter().map(|e| e.area).sum();
        let area_scale = if kept > 0.0 {
            (all / kept).sqrt() as f32
        } else {
            1.0
        };
        calibrate(
            |s| self.assemble(surface, keep, s),
            area_scale,
            bounds,
            full,
        )
    }
}

/// Finds a scale `s` near `start` whose mesh `make(s)` covers what `full`
/// covers, to within [`COVERAGE_TOLERANCE`] of a midrange ratio of 1 over
/// the elevations ([`Coverage::midrange_ratio`]; coverage grows with `s`):
/// secant steps kept inside the bracket found so far (bisection when a
/// step leaves it), within `[start / 2, 2 start]`. Returns the closest
/// mesh found and its coverage.
pub fn calibrate(
    make: impl Fn(f32) -> Mesh,
    start: f32,
    bounds: (Vec3, Vec3),
    full: &Coverage,
) -> (Mesh, Coverage) {
    let mut best: Option<(Mesh, Coverage, f64)> = None;
    let (mut lo, mut hi) = (start * 0.5, start * 2.0);
    let mut prev: Option<(f32, f64)> = None;
    let mut s = start;
    for _ in 0..CALIBRATION_STEPS {
        let m = make(s);
        let cov = coverage(&m, bounds);
        let g = cov.midrange_ratio(full);
        let miss = (g - 1.0).abs();
        if best.as_ref().is_none_or(|b| miss < (b.2 - 1.0).abs()) {
            best = Some((m, cov, g));
        }
        if miss <= COVERAGE_TOLERANCE {
            break;
        }
        if g < 1.0 {
            lo = s;
        } else {
            hi = s;
        }
        // Secant through the last two points; the first step assumes
        // coverage grows as area, with the square of the scale.
        let next = match prev {
            Some((s0, g0)) if g != g0 => s as f64 + (1.0 - g) * (s - s0) as f64 / (g - g0),
            _ => s as f64 / g.max(1e-9).sqrt(),
        } as f32;
        prev = Some((s, g));
        s = if next > lo && next < hi {
            next
        } else {
            0.5 * (lo + hi)
        };
    }
    let (m, cov, _) = best.expect("at least one step");
    (m, cov)
}

/// Rank of element `i` in the pruning order: a 64-bit mix of its index
/// (SplitMix64's finaliser), ties broken by the index.
fn element_rank(i: usize) -> (u64, usize) {
    let mut z = (i as u64).wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    (z ^ (z >> 31), i)
}

/// The root of `x` in the union-find forest `p`, halving paths on the way.
pub(crate) fn find(p: &mut [u32], mut x: u32) -> u32 {
    while p[x as usize] != x {
        p[x as usize] = p[p[x as usize] as usize];
        x = p[x as usize];
    }
    x
}

/// Triangles of each connected component, components in order of their
/// first triangle. Vertices are joined by index and by identical position.
fn components(mesh: &Mesh) -> Vec<Vec<usize>> {
    let n = mesh.positions.len();
    let mut parent: Vec<u32> = (0..n as u32).collect();
    let union = |p: &mut Vec<u32>, a: u32, b: u32| {
        let (a, b) = (find(p, a), find(p, b));
        if a != b {
            p[a.max(b) as usize] = a.min(b);
        }
    };
    let mut same_place: HashMap<[u32; 3], u32> = HashMap::with_capacity(n);
    for (i, p) in mesh.positions.iter().enumerate() {
        let key = p.to_array().map(f32::to_bits);
        let first = *same_place.entry(key).or_insert(i as u32);
        union(&mut parent, first, i as u32);
    }
    for tri in &mesh.triangles {
        union(&mut parent, tri[0], tri[1]);
        union(&mut parent, tri[0], tri[2]);
    }
    let mut index: HashMap<u32, usize> = HashMap::new();
    let mut comps: Vec<Vec<usize>> = Vec::new();
    for (t, tri) in mesh.triangles.iter().enumerate() {
        let root = find(&mut parent, tri[0]);
        let c = *index.entry(root).or_insert_with(|| {
            comps.push(Vec::new());
            comps.len() - 1
        });
        comps[c].push(t);
    }
    comps
}

fn diagonal(mesh: &Mesh, tris: &[usize]) -> f32 {
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for &t in tris {
        for p in mesh.corners(t) {
            (lo, hi) = (lo.min(p), hi.max(p));
        }
    }
    (hi - lo).length()
}

/// The triangles `tris` of `mesh` as a mesh of their own, with the
/// attributes `mesh` has.
fn sub_mesh(mesh: &Mesh, tris: &[usize]) -> Mesh {
    let mut map: HashMap<u32, u32> = HashMap::new();
    let mut out = Mesh::default();
    for &t in tris {
        let tri = mesh.triangles[t].map(|i| {
            *map.entry(i).or_insert_with(|| {
                out.positions.push(mesh.positions[i as usize]);
                if mesh.has_normals() {
                    out.normals.push(mesh.normals[i as usize]);
                }
                if mesh.has_uvs() {
                    out.uvs.push(mesh.uvs[i as usize]);
                }
                (out.positions.len() - 1) as u32
            })
        });
        out.triangles.push(tri);
        if !mesh.material_slots.is_empty() {
            out.material_slots.push(mesh.slot(t));
        }
    }
    out
}
