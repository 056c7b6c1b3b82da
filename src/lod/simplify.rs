//! Quadric-error mesh simplification (Garland & Heckbert 1997, "Surface
//! simplification using quadric error metrics").
//!
//! * Vertices closer than 1e-6 of the bounding diagonal are welded first,
//!   so UV seams and split normals do not open cracks; the welded mesh is
//!   what is simplified.
//! * Each vertex carries a 4x4 symmetric quadric (10 f64), the sum of the
//!   area-weighted planes of its faces. Edges are collapsed in order of
//!   the quadric error of their optimal position (a 3x3 solve; an
//!   endpoint or the midpoint when the system is singular or the optimum
//!   runs away), taken from a binary heap with lazy invalidation by vertex
//!   version: O(n log n) overall.
//! * Boundary edges, non-manifold edges and edges between faces of
//!   different material slots get penalty planes through the edge and
//!   perpendicular to the face, weighted 1000x, so outlines and material
//!   borders stay in place.
//! * A collapse is refused when it would flip or fold a face (its normal
//!   turning by more than about 78 degrees) or break the link condition
//!   (the two vertices sharing more neighbours than faces), so closed
//!   manifold meshes stay closed and manifold.
//!
//! Normals of the result are recomputed from its faces (area-weighted);
//! UVs are those of the first original vertex of each welded vertex.

use crate::geometry::Mesh;
use glam::{DVec3, Vec3};
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};

/// Weight of boundary and material-border penalty planes.
const BOUNDARY_WEIGHT: f64 = 1000.0;
/// Smallest cosine between a face's normal before and after a collapse.
const MIN_NORMAL_COS: f32 = 0.2;

/// A symmetric 4x4 quadric: `[a2 ab ac ad b2 bc bd c2 cd d2]`.
#[derive(Clone, Copy, Debug, Default)]
struct Quadric([f64; 10]);

impl Quadric {
    fn plane(n: DVec3, d: f64, w: f64) -> Quadric {
        let (a, b, c) = (n.x, n.y, n.z);
        Quadric(
            [
                a * a,
                a * b,
                a * c,
                a * d,
                b * b,
                b * c,
                b * d,
                c * c,
                c * d,
                d * d,
            ]
            .map(|x| x * w),
        )
    }

    fn add(&mut self, o: &Quadric) {
        for (a, b) in self.0.iter_mut().zip(o.0.iter()) {
            *a += b;
        }
    }

    fn eval(&self, p: DVec3) -> f64 {
        let q = &self.0;
        let (x, y, z) = (p.x, p.y, p.z);
        q[0] * x * x
            + 2.0 * q[1] * x * y
            + 2.0 * q[2] * x * z
            + 2.0 * q[3] * x
            + q[4] * y * y
            + 2.0 * q[5] * y * z
            + 2.0 * q[6] * y
            + q[7] * z * z
            + 2.0 * q[8] * z
            + q[9]
    }

    /// The minimiser of the quadric, if the 3x3 system is well conditioned.
    fn optimum(&self) -> Option<DVec3> {
        let q = &self.0;
        let m = glam::DMat3::from_cols(
            DVec3::new(q[0], q[1], q[2]),
            DVec3::new(q[1], q[4], q[5]),
            DVec3::new(q[2], q[5], q[7]),
        );
        let det = m.determinant();
        let scale = (q[0] + q[4] + q[7]).powi(3);
        if det.is_nan() || det.abs() <= 1e-10 * scale {
            return None;
        }
        let x = m.inverse() * DVec3::new(-q[3], -q[6], -q[8]);
        x.is_finite().then_some(x)
    }
}

/// A multiplicative hash for integer cell keys (the default SipHash is
/// several times slower and needs no protection from adversaries here).
#[derive(Clone, Copy, Default)]
struct FastHash;

impl std::hash::BuildHasher for FastHash {
    type Hasher = FastHasher;
    fn build_hasher(&self) -> FastHasher {
        FastHasher(0)
    }
}

struct FastHasher(u64);

impl std::hash::Hasher for FastHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    fn write_i64(&mut self, x: i64) {
        self.write_u64(x as u64);
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(5) ^ x).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

/// Progressive simplification state: run it to a triangle count, take a
/// snapshot, run it further.
pub struct Simplifier {
    pos: Vec<Vec3>,
    quadrics: Vec<Quadric>,
    faces: Vec<[u32; 3]>,
    slots: Vec<u16>,
    face_alive: Vec<bool>,
    vert_alive: Vec<bool>,
    version: Vec<u32>,
    vfaces: Vec<Vec<u32>>,
    heap: BinaryHeap<(Reverse<u32>, u32, u32, u32, u32)>,
    live: usize,
    uvs: Vec<glam::Vec2>,
    had_normals: bool,
    // Scratch for the link condition.
    nu: Vec<u32>,
    nv: Vec<u32>,
}

impl Simplifier {
    pub fn new(mesh: &Mesh) -> Simplifier {
        let (pos, remap, rep) = weld(mesh);
        let mut faces = Vec::with_capacity(mesh.triangles.len());
        let mut slots = Vec::with_capacity(mesh.triangles.len());
        for (t, tri) in mesh.triangles.iter().enumerate() {
            let f = tri.map(|i| remap[i as usize]);
            if f[0] != f[1] && f[1] != f[2] && f[0] != f[2] {
                faces.push(f);
                slots.push(mesh.slot(t));
            }
        }
        let n = pos.len();
        let (mut quadrics, vfaces) = face_quadrics(&pos, &faces);
        let unique = edges_with_penalties(&pos, &faces, &slots, &mut quadrics);
        let uvs = if mesh.has_uvs() {
            rep.iter().map(|&r| mesh.uvs[r as usize]).collect()
        } else {
            Vec::new()
        };
        let live = faces.len();
        let mut s = Simplifier {
            pos,
            quadrics,
            face_alive: vec![true; faces.len()],
            faces,
            slots,
            vert_alive: vec![true; n],
            version: vec![0; n],
            vfaces,
            heap: BinaryHeap::with_capacity(unique.len()),
            live,
            uvs,
            had_normals: mesh.has_normals(),
            nu: Vec::new(),
            nv: Vec::new(),
        };
        for (a, b) in unique {
            s.push_edge(a, b);
        }
        s
    }

    /// Live triangles.
    pub fn triangles(&self) -> usize {
        self.live
    }

    /// The collapse target of edge (u, v) and its cost.
    fn target(&self, u: u32, v: u32) -> (Vec3, f64) {
        let mut q = self.quadrics[u as usize];
        q.add(&self.quadrics[v as usize]);
        let (pu, pv) = (
            self.pos[u as usize].as_dvec3(),
            self.pos[v as usize].as_dvec3(),
        );
        let mid = (pu + pv) * 0.5;
        let mut best = (mid, q.eval(mid));
        for c in [pu, pv] {
            let e = q.eval(c);
            if e < best.1 {
                best = (c, e);
            }
        }
        if let Some(x) = q.optimum() {
            // A far optimum means a nearly singular system: distrust it.
            if x.distance(mid) <= 2.0 * pu.distance(pv) {
                let e = q.eval(x);
                if e <= best.1 {
                    best = (x, e);
                }
            }
        }
        (best.0.as_vec3(), best.1.max(0.0))
    }

    fn push_edge(&mut self, u: u32, v: u32) {
        let (_, cost) = self.target(u, v);
        let bits = (cost as f32).to_bits();
        self.heap.push((
            Reverse(bits),
            u,
            v,
            self.version[u as usize],
            self.version[v as usize],
        ));
    }

    /// Collapses edges until at most `target` triangles are live or no
    /// collapse is allowed; returns the live count.
    pub fn run(&mut self, target: usize) -> usize {
        while self.live > target {
            let Some((_, u, v, vu, vv)) = self.heap.pop() else {
                break;
            };
            if !self.vert_alive[u as usize]
                || !self.vert_alive[v as usize]
                || self.version[u as usize] != vu
                || self.version[v as usize] != vv
            {
                continue;
            }
            let (p, _) = self.target(u, v);
            if self.allowed(u, v, p) {
                self.collapse(u, v, p);
            }
        }
        self.live
    }

    fn neighbours(&self, x: u32, out: &mut Vec<u32>) {
        out.clear();
        for &f in &self.vfaces[x as usize] {
            if self.face_alive[f as usize] {
                out.extend(self.faces[f as usize].iter().copied().filter(|&w| w != x));
            }
        }
        out.sort_unstable();
        out.dedup();
    }

    fn allowed(&mut self, u: u32, v: u32, p: Vec3) -> bool {
        // -- Link condition ------------------------------------------------
        let mut nu = std::mem::take(&mut self.nu);
        let mut nv = std::mem::take(&mut self.nv);
        self.neighbours(u, &mut nu);
        self.neighbours(v, &mut nv);
        let (mut i, mut j, mut common) = (0, 0, 0);
        while i < nu.len() && j < nv.len() {
            match nu[i].cmp(&nv[j]) {
                std::cmp::Ordering::Less => i += 1,
                std::cmp::Ordering::Greater => j += 1,
                std::cmp::Ordering::Equal => {
                    common += 1;
                    i += 1;
                    j += 1;
                }
            }
        }
        self.nu = nu;
        self.nv = nv;
        let shared = self.vfaces[u as usize]
            .iter()
            .filter(|&&f| self.face_alive[f as usize] && self.faces[f as usize].contains(&v))
            .count();
        if common != shared || shared == 0 {
            return false;
        }
        // -- No flipped or folded faces ------------------------------------
        for (x, y) in [(u, v), (v, u)] {
            for &f in &self.vfaces[x as usize] {
                if !self.face_alive[f as usize] {
                    continue;
                }
                let tri = self.faces[f as usize];
                if tri.contains(&y) {
                    continue;
                }
                let c = tri.map(|i| self.pos[i as usize]);
                let old = (c[1] - c[0]).cross(c[2] - c[0]);
                let m = tri.map(|i| if i == x { p } else { self.pos[i as usize] });
                let new = (m[1] - m[0]).cross(m[2] - m[0]);
                let (lo, ln) = (old.length(), new.length());
                if lo > 0.0 && (ln <= 1e-7 * lo || old.dot(new) < MIN_NORMAL_COS * lo * ln) {
                    return false;
                }
            }
        }
        true
    }

    fn collapse(&mut self, u: u32, v: u32, p: Vec3) {
        let qu = self.quadrics[u as usize];
        self.quadrics[v as usize].add(&qu);
        self.pos[v as usize] = p;
        let fu = std::mem::take(&mut self.vfaces[u as usize]);
        for &f in &fu {
            if !self.face_alive[f as usize] {
                continue;
            }
            let tri = &mut self.faces[f as usize];
            if tri.contains(&v) {
                self.face_alive[f as usize] = false;
                self.live -= 1;
            } else {
                for i in tri.iter_mut() {
                    if *i == u {
                        *i = v;
                    }
                }
                self.vfaces[v as usize].push(f);
            }
        }
        let alive = &self.face_alive;
        self.vfaces[v as usize].retain(|&f| alive[f as usize]);
        self.vert_alive[u as usize] = false;
        self.version[v as usize] += 1;
        let mut nv = std::mem::take(&mut self.nv);
        self.neighbours(v, &mut nv);
        for &w in &nv {
            self.push_edge(v, w);
        }
        self.nv = nv;
    }

    /// The current mesh, compacted.
    pub fn mesh(&self) -> Mesh {
        let mut map = vec![u32::MAX; self.pos.len()];
        let mut out = Mesh::default();
        for (f, tri) in self.faces.iter().enumerate() {
            if !self.face_alive[f] {
                continue;
            }
            let t = tri.map(|i| {
                let m = &mut map[i as usize];
                if *m == u32::MAX {
                    *m = out.positions.len() as u32;
                    out.positions.push(self.pos[i as usize]);
                    if !self.uvs.is_empty() {
                        out.uvs.push(self.uvs[i as usize]);
                    }
                }
                *m
            });
            out.triangles.push(t);
            out.material_slots.push(self.slots[f]);
        }
        if out.material_slots.iter().all(|&s| s == 0) {
            out.material_slots.clear();
        }
        if self.had_normals {
            out.compute_vertex_normals();
            // A vertex whose faces cancel out gets a face normal instead
            // of a zero (which shading would treat as "use the face").
            for tri in &out.triangles {
                let [a, b, c] = tri.map(|i| out.positions[i as usize]);
                let f = (b - a).cross(c - a).normalize_or(Vec3::Y);
                for &i in tri {
                    if out.normals[i as usize] == Vec3::ZERO {
                        out.normals[i as usize] = f;
                    }
                }
            }
        }
        out
    }
}

/// Simplifies `mesh` to at most `target_triangles` (fewer when collapses
/// run out) and measures the result's geometric error: the one-sided
/// Hausdorff distance from the original's vertices and face centroids to
/// the simplified mesh.
pub fn simplify(mesh: &Mesh, target_triangles: usize) -> (Mesh, f32) {
    let mut s = Simplifier::new(mesh);
    s.run(target_triangles);
    let out = s.mesh();
    let err = super::measure::hausdorff_one_sided(mesh, &out);
    (out, finite_error(err, mesh))
}

/// An infinite distance (nothing left to measure against) becomes the
/// mesh's bounding diagonal: every point is within it of anything placed
/// at the mesh.
pub(crate) fn finite_error(err: f32, mesh: &Mesh) -> f32 {
    if err.is_finite() {
        err
    } else {
        mesh.bounds().map_or(0.0, |(lo, hi)| (hi - lo).length())
    }
}

/// Welds positions within a tolerance: the welded positions, the welded
/// vertex of each input vertex, and the first input vertex of each welded
/// one.
///
/// Seams are rarely bit-identical (cos(2 pi) is not 1 in floats): points
/// closer than 1e-6 of the bounding diagonal are one vertex, found through
/// a hash of grid cells.
fn weld(mesh: &Mesh) -> (Vec<Vec3>, Vec<u32>, Vec<u32>) {
    let eps = mesh
        .bounds()
        .map_or(0.0, |(lo, hi)| (hi - lo).length() * 1e-6)
        .max(f32::MIN_POSITIVE);
    // Cells twice the tolerance: a point's neighbours within `eps` lie
    // in at most 2 cells per axis, so at most 8 lookups.
    let inv = 0.5 / eps;
    let cell = |x: f32| (x * inv).floor() as i64;
    let mut map: HashMap<[i64; 3], Vec<u32>, FastHash> =
        HashMap::with_capacity_and_hasher(mesh.positions.len(), FastHash);
    let mut remap = Vec::with_capacity(mesh.positions.len());
    let mut pos: Vec<Vec3> = Vec::new();
    let mut rep = Vec::new();
    for (i, p) in mesh.positions.iter().enumerate() {
        let lo = (*p - eps).to_array().map(cell);
        let hi = (*p + eps).to_array().map(cell);
        let mut found = None;
        'search: for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    let Some(ids) = map.get(&[x, y, z]) else {
                        continue;
                    };
                    for &id in ids {
                        if pos[id as usize].distance_squared(*p) <= eps * eps {
                            found = Some(id);
                            break 'search;
                        }
                    }
                }
            }
        }
        let id = found.unwrap_or_else(|| {
            pos.push(*p);
            rep.push(i as u32);
            let id = (pos.len() - 1) as u32;
            map.entry(p.to_array().map(cell)).or_default().push(id);
            id
        });
        remap.push(id);
    }
    (pos, remap, rep)
}

/// Each vertex's quadric of its faces' planes (weighted by area) and the
/// faces around it.
fn face_quadrics(pos: &[Vec3], faces: &[[u32; 3]]) -> (Vec<Quadric>, Vec<Vec<u32>>) {
    let n = pos.len();
    let mut quadrics = vec![Quadric::default(); n];
    let mut vfaces = vec![Vec::new(); n];
    for (fi, f) in faces.iter().enumerate() {
        let [a, b, c] = f.map(|i| pos[i as usize].as_dvec3());
        let cr = (b - a).cross(c - a);
        let len = cr.length();
        if len > 0.0 {
            let nrm = cr / len;
            let q = Quadric::plane(nrm, -nrm.dot(a), 0.5 * len);
            for &i in f {
                quadrics[i as usize].add(&q);
            }
        }
        for &i in f {
            vfaces[i as usize].push(fi as u32);
        }
    }
    (quadrics, vfaces)
}

/// The unique edges, sorted; boundary edges (one face) and edges between
/// material slots add a penalty plane through the edge, perpendicular to
/// each face, to both ends' quadrics.
fn edges_with_penalties(
    pos: &[Vec3],
    faces: &[[u32; 3]],
    slots: &[u16],
    quadrics: &mut [Quadric],
) -> Vec<(u32, u32)> {
    let mut edges: Vec<(u32, u32, u32)> = Vec::with_capacity(faces.len() * 3);
    for (fi, f) in faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            edges.push((a.min(b), a.max(b), fi as u32));
        }
    }
    edges.sort_unstable();
    let mut unique = Vec::with_capacity(edges.len() / 2 + 1);
    let mut i = 0;
    while i < edges.len() {
        let (a, b, f0) = edges[i];
        let mut j = i + 1;
        let mut mixed = false;
        while j < edges.len() && edges[j].0 == a && edges[j].1 == b {
            mixed |= slots[edges[j].2 as usize] != slots[f0 as usize];
            j += 1;
        }
        let count = j - i;
        if count != 2 || mixed {
            let (pa, pb) = (pos[a as usize].as_dvec3(), pos[b as usize].as_dvec3());
            let e = pb - pa;
            for &(_, _, f) in &edges[i..j] {
                let [x, y, z] = faces[f as usize].map(|v| pos[v as usize].as_dvec3());
                let fnorm = (y - x).cross(z - x);
                let m = e.cross(fnorm);
                let ml = m.length();
                if ml > 0.0 {
                    let m = m / ml;
                    let q = Quadric::plane(m, -m.dot(pa), BOUNDARY_WEIGHT * e.length_squared());
                    quadrics[a as usize].add(&q);
                    quadrics[b as usize].add(&q);
                }
            }
        }
        unique.push((a, b));
        i = j;
    }
    unique
}
