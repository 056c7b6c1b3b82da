//! Bottom-level BVH over one mesh's triangles: obvhs PLOC build, then the
//! 8-wide layout of `wide.rs` with full-precision child boxes (`FloatNode`:
//! measured faster than the quantised TLAS layout here, for a few hundred
//! kilobytes per prototype) and leaves of up to two blocks of four
//! triangles (`Tri4`, precomputed edges in SoA), tested together in one
//! 8-lane pass (`Isa::tri8`; a zero padding block follows the last). The
//! 8-wide nodes come from the SAH-optimal collapse (`wide::widen_sah`):
//! 7% fewer BLAS nodes per ray than the greedy one on the bench forest and
//! 1.08x faster rays (pinned side-by-side runs).
use std::time::Duration;

use glam::Vec3;
use obvhs::bvh2::builder::{build_bvh2, build_bvh2_from_tris};
use obvhs::{BvhBuildParams, aabb::Aabb, triangle::Triangle};

use super::traverse::Tri4;
use super::wide::{self, Wide, WideNode};

/// Bottom-level BVH over one mesh. Triangles with an index out of range or a
/// non-finite corner are left out (they can never be hit); zero-area
/// triangles are stored and never hit.
#[derive(Clone)]
pub struct Blas {
    pub(crate) wide: Wide<wide::FloatNode>,
    pub(crate) tris: Vec<Tri4>,
    bounds: Aabb,
    triangle_count: usize,
}

/// Most triangles that may share one bit-identical box before a mesh is
/// built top-down instead of by obvhs's PLOC ([`degenerate_for_ploc`]).
const MAX_EQUAL_BOXES: u32 = 256;

/// Largest sum of the triangles' box areas, in multiples of the mesh's
/// box area, that obvhs's reinsertion is given ([`degenerate_for_ploc`]);
/// the plant and scanned meshes measured are at 3-5.
const MAX_BOX_OVERLAP: f32 = 4096.0;

/// Whether obvhs's PLOC and reinsertion would take quadratic time on
/// these triangle boxes. PLOC breaks equal merge costs toward the
/// farthest neighbour, so a run of k bit-identical boxes merges one pair
/// a pass (k^2 work, a k-deep chain); boxes that nearly all overlap (one
/// triangle turned about its centre) let no reinsertion search prune.
/// Such meshes take the top-down binned SAH (`accel::sah`), which splits
/// coincident centroids at the median.
fn degenerate_for_ploc(boxes: &[Aabb], bounds: &Aabb) -> bool {
    if boxes.len() <= MAX_EQUAL_BOXES as usize {
        return false;
    }
    let overlap: f64 = boxes.iter().map(|b| b.half_area() as f64).sum();
    if overlap > MAX_BOX_OVERLAP as f64 * bounds.half_area() as f64 {
        return true;
    }
    let mut seen = std::collections::HashMap::with_capacity(boxes.len());
    boxes.iter().any(|b| {
        let key = [b.min, b.max].map(|v| v.to_array().map(f32::to_bits));
        let n = seen.entry(key).or_insert(0u32);
        *n += 1;
        *n > MAX_EQUAL_BOXES
    })
}

/// Triangles per leaf at most (two `Tri4` blocks).
const MAX_LEAF_TRIS: u32 = 8;

/// Most triangles of a BLAS whose wide nodes come from the SAH-optimal
/// collapse (`wide::widen_sah`); larger meshes take the greedy one. The
/// collapse keeps about 54 bytes per binary node while it runs: about
/// 100 MB at this size, against a few MB for the plant prototypes.
pub const SAH_COLLAPSE_MAX_TRIANGLES: usize = 1 << 22;

/// Most triangles over a scene's BLAS for which [`Blas::params_for`] picks
/// the very slow preset.
pub const HIGH_QUALITY_TRIANGLES: usize = 1 << 20;

impl Blas {
    pub fn build(positions: &[Vec3], triangles: &[[u32; 3]]) -> Blas {
        Self::build_with(positions, triangles, Self::default_params())
    }

    /// The build preset [`Blas::build`] uses.
    ///
    /// obvhs's very slow preset (PLOC search distance 14, reinsertion over
    /// the whole tree, spatial pre-splits): on the bench forest it builds
    /// the three trees of 6k-18k triangles in 0.06 s instead of 0.02 s and
    /// traces 1.2x faster than the slow preset, random and coherent rays
    /// alike (three same-process runs of examples/traversal_probe `avx2
    /// blasvslow`: 1.68-1.77 against 1.40-1.41 Mrays/s random); the slow
    /// preset traced about 5% faster than the medium one.
    pub fn default_params() -> BvhBuildParams {
        BvhBuildParams {
            max_prims_per_leaf: MAX_LEAF_TRIS,
            ..BvhBuildParams::very_slow_build()
        }
    }

    /// The preset for a scene whose BLAS hold `total_triangles` in all:
    /// [`Blas::default_params`] up to [`HIGH_QUALITY_TRIANGLES`], then
    /// obvhs's slow preset. The very slow preset costs about 1.1 µs more
    /// per triangle: 2 s more build for the conifer forest's 1.7 M unique
    /// triangles, which its 9 s render did not win back (13.3 s in all
    /// against 11.5 s).
    pub fn params_for(total_triangles: usize) -> BvhBuildParams {
        if total_triangles <= HIGH_QUALITY_TRIANGLES {
            Self::default_params()
        } else {
            BvhBuildParams {
                max_prims_per_leaf: MAX_LEAF_TRIS,
                ..BvhBuildParams::slow_build()
            }
        }
    }

    /// Builds with an explicit obvhs preset (`max_prims_per_leaf` is clamped
    /// to 8). With `pre_split`, obvhs splits the boxes of large triangles
    /// first; a triangle may then sit in several leaves (each stores a copy,
    /// so the hit is the same whichever leaf finds it).
    pub fn build_with(positions: &[Vec3], triangles: &[[u32; 3]], params: BvhBuildParams) -> Blas {
        let mut corners = Vec::with_capacity(triangles.len());
        let mut ids = Vec::with_capacity(triangles.len());
        let mut boxes = Vec::with_capacity(triangles.len());
        for (i, t) in triangles.iter().enumerate() {
            let Some(c) = triangle_corners(positions, t) else {
                continue;
            };
            let mut b = Aabb::from_point(c[0].into());
            b.extend(c[1].into());
            b.extend(c[2].into());
            corners.push(c);
            ids.push(i as u32);
            boxes.push(b);
        }
        let bounds = boxes.iter().fold(Aabb::INVALID, |a, b| a.union(b));
        let (wide, mut tris) = if boxes.is_empty() {
            (Wide::default(), Vec::new())
        } else {
            let params = BvhBuildParams {
                max_prims_per_leaf: params.max_prims_per_leaf.clamp(1, MAX_LEAF_TRIS),
                ..params
            };
            let bvh = if degenerate_for_ploc(&boxes, &bounds) {
                let leaves = boxes
                    .iter()
                    .enumerate()
                    .map(|(i, b)| super::sah::Leaf::new(*b, i as u32))
                    .collect();
                super::sah::build(leaves, usize::MAX)
            } else if params.pre_split {
                let tris: Vec<Triangle> = corners
                    .iter()
                    .map(|c| Triangle {
                        v0: c[0].into(),
                        v1: c[1].into(),
                        v2: c[2].into(),
                    })
                    .collect();
                build_bvh2_from_tris(&tris, params, &mut Duration::default())
            } else {
                build_bvh2(&boxes, params, &mut Duration::default())
            };
            let emit = |prims: &[u32], tris: &mut Vec<Tri4>| {
                let first = tris.len() as u32;
                for chunk in prims.chunks(4) {
                    let mut b = Tri4::default();
                    for (lane, &p) in chunk.iter().enumerate() {
                        let [p0, p1, p2] = corners[p as usize];
                        let (e1, e2) = (p1 - p0, p2 - p0);
                        for a in 0..3 {
                            b.v0[a][lane] = p0[a];
                            b.e1[a][lane] = e1[a];
                            b.e2[a][lane] = e2[a];
                        }
                        b.id[lane] = ids[p as usize];
                    }
                    tris.push(b);
                }
                wide::leaf_ref(first, tris.len() as u32 - first)
            };
            if boxes.len() <= SAH_COLLAPSE_MAX_TRIANGLES {
                wide::widen_sah(&bvh, MAX_LEAF_TRIS, emit)
            } else {
                wide::widen(&bvh, 0, emit)
            }
        };
        // A block after the last, never hit (all zero): `pair` of a leaf's
        // last block reads it.
        if !tris.is_empty() {
            tris.push(Tri4::default());
        }
        Blas {
            wide,
            tris,
            bounds,
            triangle_count: triangles.len(),
        }
    }

    /// A leaf's blocks as `Isa::tri8` takes them: (blocks j and j + 1,
    /// whether j + 1 is the leaf's too), for j = first, first + 2, ... (one
    /// pair for the one or two blocks of a leaf; j + 1 may be the padding).
    #[inline(always)]
    pub(crate) fn leaf_pairs(&self, leaf: u32) -> impl Iterator<Item = (&[Tri4; 2], bool)> {
        let (first, count) = wide::leaf_range(leaf);
        let end = first + count;
        debug_assert!((end as usize) < self.tris.len());
        (first..end).step_by(2).map(move |j| {
            // SAFETY: a leaf's blocks are in `tris`, and a padding block
            // follows the last, so `j + 1` is in range too.
            let pair = unsafe { &*(self.tris.as_ptr().add(j as usize) as *const [Tri4; 2]) };
            (pair, j + 1 < end)
        })
    }

    /// Bounds of the triangles that can be hit (`Aabb::INVALID` when none).
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// Triangles given to [`Blas::build`].
    pub fn triangle_count(&self) -> usize {
        self.triangle_count
    }

    /// Bytes held: nodes plus triangle blocks.
    pub fn memory_bytes(&self) -> usize {
        self.node_bytes() + self.triangle_bytes()
    }

    pub fn node_bytes(&self) -> usize {
        self.wide.nodes.len() * std::mem::size_of::<wide::FloatNode>()
    }

    pub fn triangle_bytes(&self) -> usize {
        self.tris.len() * std::mem::size_of::<Tri4>()
    }

    /// The root node's child boxes (at most 8, conservative): their world
    /// boxes under a rotation are much tighter than the rotated whole box.
    pub fn root_child_boxes(&self) -> Vec<Aabb> {
        let Some(root) = self.wide.nodes.first() else {
            return Vec::new();
        };
        (0..wide::WIDTH)
            .filter(|&k| root.valid() & (1 << k) != 0)
            .map(|k| root.child_box(k))
            .collect()
    }
}

/// The three corners of a triangle, or None if an index is out of range or a
/// corner is not finite.
pub fn triangle_corners(positions: &[Vec3], t: &[u32; 3]) -> Option<[Vec3; 3]> {
    let c = [
        *positions.get(t[0] as usize)?,
        *positions.get(t[1] as usize)?,
        *positions.get(t[2] as usize)?,
    ];
    c.iter().all(|p| p.is_finite()).then_some(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Triangles of a `n x n` grid of unit squares in the z = 0 plane.
    fn grid(n: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let mut p = Vec::new();
        let mut t = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let b = p.len() as u32;
                let (x, y) = (i as f32, j as f32);
                p.extend([
                    Vec3::new(x, y, 0.0),
                    Vec3::new(x + 1.0, y, 0.0),
                    Vec3::new(x, y + 1.0, 0.0),
                ]);
                t.push([b, b + 1, b + 2]);
            }
        }
        (p, t)
    }

    fn boxes_of(p: &[Vec3], t: &[[u32; 3]]) -> (Vec<Aabb>, Aabb) {
        let boxes: Vec<Aabb> = t
            .iter()
            .map(|t| {
                let mut b = Aabb::from_point(p[t[0] as usize].into());
                b.extend(p[t[1] as usize].into());
                b.extend(p[t[2] as usize].into());
                b
            })
            .collect();
        let bounds = boxes.iter().fold(Aabb::INVALID, |a, b| a.union(b));
        (boxes, bounds)
    }

    /// 5,000 copies of one triangle beside a grid: obvhs's PLOC would
    /// chain them 5,000 deep in quadratic time; the top-down build keeps
    /// the tree shallow and every copy in it.
    #[test]
    fn coincident_triangles_build_a_shallow_tree() {
        let (mut p, mut t) = grid(10);
        let b = p.len() as u32;
        p.extend([Vec3::ZERO, Vec3::X, Vec3::Y]);
        t.extend(std::iter::repeat_n([b, b + 1, b + 2], 5000));
        let (boxes, bounds) = boxes_of(&p, &t);
        assert!(degenerate_for_ploc(&boxes, &bounds));
        let blas = Blas::build(&p, &t);
        assert!(
            blas.wide.stack_needed < 100,
            "stack {}",
            blas.wide.stack_needed
        );
        let mut ids: Vec<u32> = blas.tris.iter().flat_map(|b| b.id).collect();
        ids.sort_unstable();
        ids.dedup();
        // Every triangle is in a leaf (ids 0..5100; padding lanes hold 0).
        assert_eq!(ids, (0..t.len() as u32).collect::<Vec<_>>());
    }

    /// Ordinary meshes keep obvhs's build: neither guard fires on a grid,
    /// nor on 256 copies of one triangle.
    #[test]
    fn ordinary_meshes_are_not_degenerate() {
        let (p, t) = grid(40);
        let (boxes, bounds) = boxes_of(&p, &t);
        assert!(!degenerate_for_ploc(&boxes, &bounds));
        let (mut p, mut t) = grid(20);
        let b = p.len() as u32;
        p.extend([Vec3::ZERO, Vec3::X, Vec3::Y]);
        t.extend(std::iter::repeat_n(
            [b, b + 1, b + 2],
            MAX_EQUAL_BOXES as usize - 1,
        ));
        let (boxes, bounds) = boxes_of(&p, &t);
        assert!(!degenerate_for_ploc(&boxes, &bounds));
    }
}
