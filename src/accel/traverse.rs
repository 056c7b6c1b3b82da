//! Single-ray traversal of the wide layout, written once and compiled per
//! instruction set.
//!
//! [`walk`] is generic over an [`Isa`] (how 8 child boxes and 4 triangles
//! are tested) and over the leaf handler, and is `#[inline(always)]`: the
//! entry points in `scene.rs` instantiate it inside a
//! `#[target_feature(enable = "avx2,fma")]` function (chosen once per call
//! from a flag detected at build) or with the portable [`Scalar`] tests.
//!
//! Traversal is ordered: the children a ray hits are sorted by entry
//! distance, the nearest is visited next and the rest are pushed farthest
//! first with their distance, so closest-hit traversal drops stack entries
//! beyond the current hit. The stack is a caller-provided slice sized from
//! the tree depth (see `Wide::stack_needed`): no allocation, no overflow.

use std::mem::MaybeUninit;

use glam::Vec3A;

use super::wide::{Node, is_leaf};

/// Four triangles in SoA: corner 0 and the edges to corners 1 and 2, in the
/// mesh's corner order (so barycentrics refer to the original corners), and
/// the original triangle indices. Unused lanes are all zero (det = 0, never hit).
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(16))]
pub(crate) struct Tri4 {
    pub v0: [[f32; 4]; 3],
    pub e1: [[f32; 4]; 3],
    pub e2: [[f32; 4]; 3],
    pub id: [u32; 4],
}

const _: () = assert!(std::mem::size_of::<Tri4>() == 160);

/// A ray prepared for box tests.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RayK {
    pub o: [f32; 3],
    pub d: [f32; 3],
    pub inv: [f32; 3],
    /// Plane index (2*axis + 0 for lo, +1 for hi) of the near plane per axis.
    pub near: [usize; 3],
    pub tmin: f32,
    pub tmax: f32,
}

#[inline(always)]
fn safe_inverse(x: f32) -> f32 {
    // Same rule as obvhs: finite, signed, so 0 * inv never makes NaN.
    if x.abs() <= f32::EPSILON {
        if x.is_sign_negative() {
            -1.0 / f32::EPSILON
        } else {
            1.0 / f32::EPSILON
        }
    } else {
        1.0 / x
    }
}

impl RayK {
    #[inline(always)]
    pub fn new(o: Vec3A, d: Vec3A, tmin: f32, tmax: f32) -> RayK {
        let inv = [safe_inverse(d.x), safe_inverse(d.y), safe_inverse(d.z)];
        RayK {
            o: o.to_array(),
            d: d.to_array(),
            inv,
            near: [
                (inv[0] < 0.0) as usize,
                2 + (inv[1] < 0.0) as usize,
                4 + (inv[2] < 0.0) as usize,
            ],
            tmin,
            tmax,
        }
    }
}

/// A pending subtree and its entry distance.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Entry {
    pub r: u32,
    pub t: f32,
}

/// Slack on box exit distances so that rounding never culls a box the ray
/// touches (Ize 2013: a few ulps).
const ROBUST: f32 = 1.0 + 4.0 * f32::EPSILON;

/// How 8 quantised child boxes and 4 triangles are tested.
#[allow(clippy::needless_range_loop)]
pub(crate) trait Isa {
    /// Bit k set when the ray enters child k within [tmin, tmax]; its entry distance.
    ///
    /// # Safety
    /// The instruction set must be available.
    unsafe fn node(n: &Node, r: &RayK) -> (u32, [f32; 8]);
    /// Lane k set when triangle k is hit within [tmin, tmax]; t, u, v per lane.
    ///
    /// # Safety
    /// The instruction set must be available.
    unsafe fn tri4(b: &Tri4, r: &RayK) -> (u32, [f32; 4], [f32; 4], [f32; 4]);
}

/// Portable tests, lane by lane (the compiler vectorises some of it).
pub(crate) struct Scalar;

#[allow(clippy::needless_range_loop)] // lanes indexed in step across arrays
impl Isa for Scalar {
    #[inline(always)]
    unsafe fn node(n: &Node, r: &RayK) -> (u32, [f32; 8]) {
        let mut a = [0.0f32; 3];
        let mut b = [0.0f32; 3];
        for axis in 0..3 {
            a[axis] = super::wide::exp2i(n.exp[axis]) * r.inv[axis];
            b[axis] = (n.origin[axis] - r.o[axis]) * r.inv[axis];
        }
        let mut dist = [0.0f32; 8];
        let mut mask = 0u32;
        for k in 0..8 {
            let mut tn = r.tmin;
            let mut tf = f32::INFINITY;
            for axis in 0..3 {
                let near = n.q[r.near[axis]][k] as f32 * a[axis] + b[axis];
                let far = n.q[r.near[axis] ^ 1][k] as f32 * a[axis] + b[axis];
                tn = tn.max(near);
                tf = tf.min(far);
            }
            tf = (tf * ROBUST).min(r.tmax);
            dist[k] = tn;
            mask |= ((tn <= tf) as u32) << k;
        }
        (mask & n.valid as u32, dist)
    }

    #[inline(always)]
    unsafe fn tri4(b: &Tri4, r: &RayK) -> (u32, [f32; 4], [f32; 4], [f32; 4]) {
        let (mut t, mut u, mut v) = ([0.0f32; 4], [0.0f32; 4], [0.0f32; 4]);
        let mut mask = 0;
        let [dx, dy, dz] = r.d;
        for k in 0..4 {
            let (e1x, e1y, e1z) = (b.e1[0][k], b.e1[1][k], b.e1[2][k]);
            let (e2x, e2y, e2z) = (b.e2[0][k], b.e2[1][k], b.e2[2][k]);
            let px = dy * e2z - dz * e2y;
            let py = dz * e2x - dx * e2z;
            let pz = dx * e2y - dy * e2x;
            let det = e1x * px + e1y * py + e1z * pz;
            let sx = r.o[0] - b.v0[0][k];
            let sy = r.o[1] - b.v0[1][k];
            let sz = r.o[2] - b.v0[2][k];
            let uu = sx * px + sy * py + sz * pz;
            let qx = sy * e1z - sz * e1y;
            let qy = sz * e1x - sx * e1z;
            let qz = sx * e1y - sy * e1x;
            let vv = dx * qx + dy * qy + dz * qz;
            let tt = e2x * qx + e2y * qy + e2z * qz;
            // Compare in det-scaled space; one division for the lanes that pass.
            let ad = det.abs();
            let (uu, vv, tt) = if det < 0.0 {
                (-uu, -vv, -tt)
            } else {
                (uu, vv, tt)
            };
            let ok = ad > 0.0
                && uu >= 0.0
                && vv >= 0.0
                && uu + vv <= ad
                && tt >= ad * r.tmin
                && tt <= ad * r.tmax;
            if ok {
                let inv = 1.0 / ad;
                t[k] = tt * inv;
                u[k] = uu * inv;
                v[k] = vv * inv;
                mask |= 1 << k;
            }
        }
        (mask, t, u, v)
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use avx2::Avx2;

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    use super::{Isa, ROBUST, RayK, Tri4};
    use crate::accel::wide::{Node, exp2i};

    /// AVX2 + FMA: 8 child boxes in one 256-bit register per plane, 4
    /// triangles in 128-bit lanes.
    pub(crate) struct Avx2;

    impl Isa for Avx2 {
        #[inline(always)]
        unsafe fn node(n: &Node, r: &RayK) -> (u32, [f32; 8]) {
            unsafe {
                let base = n.q.as_ptr() as *const u8;
                let plane = |p: usize| {
                    _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(_mm_loadl_epi64(
                        base.add(p * 8) as *const __m128i
                    )))
                };
                let mut tn = _mm256_set1_ps(r.tmin);
                let mut tf = _mm256_set1_ps(f32::INFINITY);
                for axis in 0..3 {
                    // origin + q*s - o, times inv  ==  q*(s*inv) + (origin-o)*inv
                    let a = _mm256_set1_ps(exp2i(n.exp[axis]) * r.inv[axis]);
                    let b = _mm256_set1_ps((n.origin[axis] - r.o[axis]) * r.inv[axis]);
                    let near = _mm256_fmadd_ps(plane(r.near[axis]), a, b);
                    let far = _mm256_fmadd_ps(plane(r.near[axis] ^ 1), a, b);
                    tn = _mm256_max_ps(tn, near);
                    tf = _mm256_min_ps(tf, far);
                }
                tf = _mm256_min_ps(
                    _mm256_mul_ps(tf, _mm256_set1_ps(ROBUST)),
                    _mm256_set1_ps(r.tmax),
                );
                let hit = _mm256_cmp_ps::<_CMP_LE_OQ>(tn, tf);
                let mask = _mm256_movemask_ps(hit) as u32 & n.valid as u32;
                let mut dist = [0.0f32; 8];
                _mm256_storeu_ps(dist.as_mut_ptr(), tn);
                (mask, dist)
            }
        }

        #[inline(always)]
        unsafe fn tri4(b: &Tri4, r: &RayK) -> (u32, [f32; 4], [f32; 4], [f32; 4]) {
            unsafe {
                let ld = |a: &[f32; 4]| _mm_load_ps(a.as_ptr());
                let dx = _mm_set1_ps(r.d[0]);
                let dy = _mm_set1_ps(r.d[1]);
                let dz = _mm_set1_ps(r.d[2]);
                let (e1x, e1y, e1z) = (ld(&b.e1[0]), ld(&b.e1[1]), ld(&b.e1[2]));
                let (e2x, e2y, e2z) = (ld(&b.e2[0]), ld(&b.e2[1]), ld(&b.e2[2]));
                let px = _mm_fmsub_ps(dy, e2z, _mm_mul_ps(dz, e2y));
                let py = _mm_fmsub_ps(dz, e2x, _mm_mul_ps(dx, e2z));
                let pz = _mm_fmsub_ps(dx, e2y, _mm_mul_ps(dy, e2x));
                let det = _mm_fmadd_ps(e1x, px, _mm_fmadd_ps(e1y, py, _mm_mul_ps(e1z, pz)));
                let sx = _mm_sub_ps(_mm_set1_ps(r.o[0]), ld(&b.v0[0]));
                let sy = _mm_sub_ps(_mm_set1_ps(r.o[1]), ld(&b.v0[1]));
                let sz = _mm_sub_ps(_mm_set1_ps(r.o[2]), ld(&b.v0[2]));
                let uu = _mm_fmadd_ps(sx, px, _mm_fmadd_ps(sy, py, _mm_mul_ps(sz, pz)));
                let qx = _mm_fmsub_ps(sy, e1z, _mm_mul_ps(sz, e1y));
                let qy = _mm_fmsub_ps(sz, e1x, _mm_mul_ps(sx, e1z));
                let qz = _mm_fmsub_ps(sx, e1y, _mm_mul_ps(sy, e1x));
                let vv = _mm_fmadd_ps(dx, qx, _mm_fmadd_ps(dy, qy, _mm_mul_ps(dz, qz)));
                let tt = _mm_fmadd_ps(e2x, qx, _mm_fmadd_ps(e2y, qy, _mm_mul_ps(e2z, qz)));
                let sign = _mm_and_ps(det, _mm_set1_ps(-0.0));
                let ad = _mm_xor_ps(det, sign);
                let uu = _mm_xor_ps(uu, sign);
                let vv = _mm_xor_ps(vv, sign);
                let tt = _mm_xor_ps(tt, sign);
                let zero = _mm_setzero_ps();
                let mut ok = _mm_cmp_ps::<_CMP_GT_OQ>(ad, zero);
                ok = _mm_and_ps(ok, _mm_cmp_ps::<_CMP_GE_OQ>(uu, zero));
                ok = _mm_and_ps(ok, _mm_cmp_ps::<_CMP_GE_OQ>(vv, zero));
                ok = _mm_and_ps(ok, _mm_cmp_ps::<_CMP_LE_OQ>(_mm_add_ps(uu, vv), ad));
                ok = _mm_and_ps(
                    ok,
                    _mm_cmp_ps::<_CMP_GE_OQ>(tt, _mm_mul_ps(ad, _mm_set1_ps(r.tmin))),
                );
                ok = _mm_and_ps(
                    ok,
                    _mm_cmp_ps::<_CMP_LE_OQ>(tt, _mm_mul_ps(ad, _mm_set1_ps(r.tmax))),
                );
                let mask = _mm_movemask_ps(ok) as u32;
                let (mut t, mut u, mut v) = ([0.0f32; 4], [0.0f32; 4], [0.0f32; 4]);
                if mask != 0 {
                    let inv = _mm_div_ps(_mm_set1_ps(1.0), ad);
                    _mm_storeu_ps(t.as_mut_ptr(), _mm_mul_ps(tt, inv));
                    _mm_storeu_ps(u.as_mut_ptr(), _mm_mul_ps(uu, inv));
                    _mm_storeu_ps(v.as_mut_ptr(), _mm_mul_ps(vv, inv));
                }
                (mask, t, u, v)
            }
        }
    }
}

/// Ordered depth-first traversal from the root (node 0, which must exist).
/// `leaf(child_ref, ray)` handles a leaf and may shorten `ray.tmax`; it
/// returns true to stop. With `ANY`, popped entries are never culled by
/// distance (tmax does not change in any-hit traversal).
///
/// # Safety
/// `I` must be available; `stack` must hold the tree's `stack_needed` entries.
#[inline(always)]
pub(crate) unsafe fn walk<I: Isa, const ANY: bool>(
    nodes: &[Node],
    ray: &mut RayK,
    stack: &mut [MaybeUninit<Entry>],
    mut leaf: impl FnMut(u32, &mut RayK) -> bool,
) {
    let mut sp = 0usize;
    let mut cur = 0u32;
    loop {
        if !is_leaf(cur) {
            let node = &nodes[cur as usize];
            let (mask, dist) = unsafe { I::node(node, ray) };
            if mask != 0 {
                if mask & (mask - 1) == 0 {
                    cur = node.child[mask.trailing_zeros() as usize];
                    continue;
                }
                // Sort hit children by entry distance: positive floats order
                // as their bits; the low 3 bits carry the slot.
                let mut keys = [0u32; 8];
                let mut n = 0;
                let mut m = mask;
                while m != 0 {
                    let k = m.trailing_zeros();
                    m &= m - 1;
                    let key = (dist[k as usize].max(0.0).to_bits() & !7) | k;
                    let mut j = n;
                    while j > 0 && keys[j - 1] > key {
                        keys[j] = keys[j - 1];
                        j -= 1;
                    }
                    keys[j] = key;
                    n += 1;
                }
                for j in (1..n).rev() {
                    let k = (keys[j] & 7) as usize;
                    stack[sp].write(Entry {
                        r: node.child[k],
                        t: dist[k],
                    });
                    sp += 1;
                }
                cur = node.child[(keys[0] & 7) as usize];
                continue;
            }
        } else if leaf(cur, ray) {
            return;
        }
        loop {
            if sp == 0 {
                return;
            }
            sp -= 1;
            // SAFETY: entries below the pushed count are initialised.
            let e = unsafe { stack[sp].assume_init() };
            if ANY || e.t <= ray.tmax {
                cur = e.r;
                break;
            }
        }
    }
}
