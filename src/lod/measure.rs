//! Geometric error measurement: closest-point queries against a triangle
//! mesh through a small binary BVH, and the one-sided Hausdorff distance
//! from sample points (vertices and face centroids of the finer mesh) to a
//! coarser one.

use crate::geometry::Mesh;
use glam::Vec3;
use rayon::prelude::*;

/// Triangles per BVH leaf.
const LEAF_SIZE: usize = 4;

#[derive(Clone, Copy, Debug)]
struct Node {
    lo: Vec3,
    hi: Vec3,
    /// Leaf: first triangle in `order`; inner: index of the left child (the
    /// right child is `left + 1`).
    first: u32,
    /// Triangles in a leaf, 0 for an inner node.
    count: u32,
}

/// A BVH over a mesh's triangles answering closest-point queries.
pub struct ClosestPoint {
    nodes: Vec<Node>,
    tris: Vec<[Vec3; 3]>,
}

impl ClosestPoint {
    /// Builds over the triangles of `mesh` whose slot passes `keep`.
    pub fn new(mesh: &Mesh, keep: impl Fn(u16) -> bool) -> ClosestPoint {
        let mut tris: Vec<[Vec3; 3]> = (0..mesh.triangles.len())
            .filter(|&t| keep(mesh.slot(t)))
            .map(|t| mesh.corners(t))
            .collect();
        let mut nodes = Vec::with_capacity(2 * tris.len() / LEAF_SIZE + 1);
        if !tris.is_empty() {
            let mut centroids: Vec<Vec3> =
                tris.iter().map(|t| (t[0] + t[1] + t[2]) / 3.0).collect();
            nodes.push(Node {
                lo: Vec3::ZERO,
                hi: Vec3::ZERO,
                first: 0,
                count: 0,
            });
            build(&mut nodes, 0, &mut tris, &mut centroids, 0);
        }
        ClosestPoint { nodes, tris }
    }

    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// Squared distance from `p` to the closest triangle (infinite when
    /// there are none).
    pub fn distance_squared(&self, p: Vec3) -> f32 {
        let mut best = f32::INFINITY;
        if self.nodes.is_empty() {
            return best;
        }
        // Depth is bounded by the median split: 64 levels is far beyond
        // any mesh that fits in memory.
        let mut stack = [0u32; 64];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let n = self.nodes[stack[sp] as usize];
            if box_distance_squared(p, n.lo, n.hi) >= best {
                continue;
            }
            if n.count > 0 {
                let s = n.first as usize;
                for t in &self.tris[s..s + n.count as usize] {
                    best = best.min(point_triangle_distance_squared(p, t));
                }
                continue;
            }
            let (l, r) = (n.first, n.first + 1);
            let dl = {
                let c = self.nodes[l as usize];
                box_distance_squared(p, c.lo, c.hi)
            };
            let dr = {
                let c = self.nodes[r as usize];
                box_distance_squared(p, c.lo, c.hi)
            };
            // Push the farther child first so the nearer is visited next.
            let (near, far) = if dl <= dr { (l, r) } else { (r, l) };
            if sp + 2 <= stack.len() {
                stack[sp] = far;
                stack[sp + 1] = near;
                sp += 2;
            }
        }
        best
    }
}

fn build(
    nodes: &mut Vec<Node>,
    at: usize,
    tris: &mut [[Vec3; 3]],
    centroids: &mut [Vec3],
    offset: usize,
) {
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for t in tris.iter() {
        for &v in t {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if tris.len() <= LEAF_SIZE {
        nodes[at] = Node {
            lo,
            hi,
            first: offset as u32,
            count: tris.len() as u32,
        };
        return;
    }
    // Median split on the widest axis of the centroids.
    let (mut clo, mut chi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for &c in centroids.iter() {
        clo = clo.min(c);
        chi = chi.max(c);
    }
    let ext = chi - clo;
    let axis = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    let mid = tris.len() / 2;
    // Sort an index permutation, then apply it to both arrays.
    let mut idx: Vec<u32> = (0..tris.len() as u32).collect();
    idx.select_nth_unstable_by(mid, |&a, &b| {
        centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis])
    });
    let t2: Vec<[Vec3; 3]> = idx.iter().map(|&i| tris[i as usize]).collect();
    let c2: Vec<Vec3> = idx.iter().map(|&i| centroids[i as usize]).collect();
    tris.copy_from_slice(&t2);
    centroids.copy_from_slice(&c2);
    let left = nodes.len();
    let blank = Node {
        lo: Vec3::ZERO,
        hi: Vec3::ZERO,
        first: 0,
        count: 0,
    };
    nodes.push(blank);
    nodes.push(blank);
    nodes[at] = Node {
        lo,
        hi,
        first: left as u32,
        count: 0,
    };
    let (tl, tr) = tris.split_at_mut(mid);
    let (cl, cr) = centroids.split_at_mut(mid);
    build(nodes, left, tl, cl, offset);
    build(nodes, left + 1, tr, cr, offset + mid);
}

fn box_distance_squared(p: Vec3, lo: Vec3, hi: Vec3) -> f32 {
    let d = (lo - p).max(p - hi).max(Vec3::ZERO);
    d.length_squared()
}

/// Squared distance from `p` to triangle `t` (Ericson, *Real-Time Collision
/// Detection*, 5.1.5: Voronoi regions of the vertices, edges and face).
pub fn point_triangle_distance_squared(p: Vec3, t: &[Vec3; 3]) -> f32 {
    let [a, b, c] = *t;
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.length_squared();
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return bp.length_squared();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (p - (a + ab * v)).length_squared();
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return cp.length_squared();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (p - (a + ac * w)).length_squared();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p - (b + (c - b) * w)).length_squared();
    }
    let denom = va + vb + vc;
    if denom.abs() < f32::MIN_POSITIVE {
        // Degenerate (zero-area) triangle: its edges are the whole of it.
        let e = |x: Vec3, y: Vec3| {
            let d = y - x;
            let l = d.length_squared();
            let s = if l > 0.0 {
                ((p - x).dot(d) / l).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (p - (x + d * s)).length_squared()
        };
        return e(a, b).min(e(b, c)).min(e(c, a));
    }
    let v = vb / denom;
    let w = vc / denom;
    (p - (a + ab * v + ac * w)).length_squared()
}

/// Sample points of the triangles of `mesh` whose slot passes `keep`: their
/// vertices and face centroids.
pub fn sample_points(mesh: &Mesh, keep: impl Fn(u16) -> bool) -> Vec<Vec3> {
    let mut used = vec![false; mesh.positions.len()];
    let mut pts = Vec::with_capacity(mesh.triangles.len() * 3 / 2);
    for (t, tri) in mesh.triangles.iter().enumerate() {
        if !keep(mesh.slot(t)) {
            continue;
        }
        let c = mesh.corners(t);
        pts.push((c[0] + c[1] + c[2]) / 3.0);
        for &i in tri {
            if !used[i as usize] {
                used[i as usize] = true;
                pts.push(mesh.positions[i as usize]);
            }
        }
    }
    pts
}

/// Largest distance from `points` to the mesh behind `target` (0 when there
/// are no points, infinite when the target is empty).
pub fn max_distance(points: &[Vec3], target: &ClosestPoint) -> f32 {
    if points.is_empty() {
        return 0.0;
    }
    points
        .par_chunks(4096)
        .map(|c| {
            c.iter()
                .map(|&p| target.distance_squared(p))
                .fold(0.0f32, f32::max)
        })
        .reduce(|| 0.0, f32::max)
        .sqrt()
}

/// One-sided Hausdorff distance from `fine` (its vertices and centroids) to
/// `coarse`.
pub fn hausdorff_one_sided(fine: &Mesh, coarse: &Mesh) -> f32 {
    let target = ClosestPoint::new(coarse, |_| true);
    max_distance(&sample_points(fine, |_| true), &target)
}
