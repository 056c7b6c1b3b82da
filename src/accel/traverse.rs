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
//! the tree depth (see `Wide::stack_needed`, plus [`PUSH_SLACK`]): no
//! allocation, no overflow.

use std::mem::MaybeUninit;

use glam::Vec3A;

use super::wide::{FloatNode, QuantizedNode, is_leaf};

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
    pub o: Vec3A,
    pub d: Vec3A,
    pub inv: Vec3A,
    /// `o * inv`, for the one-FMA slab test of full-precision nodes.
    pub oinv: Vec3A,
    pub tmin: f32,
    pub tmax: f32,
}

impl RayK {
    #[inline(always)]
    pub fn new(o: Vec3A, d: Vec3A, tmin: f32, tmax: f32) -> RayK {
        // Same rule as obvhs's safe_inverse: finite and signed, so 0 * inv
        // never makes NaN. glam does it in one SIMD register.
        let small = d.abs().cmple(Vec3A::splat(f32::EPSILON));
        let big = Vec3A::splat(1.0 / f32::EPSILON).copysign(d);
        let inv = Vec3A::select(small, big, d.recip());
        RayK {
            o,
            d,
            inv,
            oinv: o * inv,
            tmin,
            tmax,
        }
    }
}

/// A pending subtree and its entry distance.
#[derive(Clone, Copy, Debug)]
#[repr(C)]
pub(crate) struct Entry {
    pub r: u32,
    pub t: f32,
}

/// Barycentric slack, relative to |det|: edges shared by two triangles are
/// covered by both (plain Möller–Trumbore can miss a ray that runs exactly
/// through a shared edge; a ground quad seen along its diagonal showed it).
const EDGE_SLACK: f32 = 1.0 / (1 << 20) as f32;

/// Slack on box exit distances so that rounding never culls a box the ray
/// touches (Ize 2013: a few ulps): 8 ulps added to the exit distance's bits,
/// at least the factor 1 + 4 eps for any positive distance. An integer add
/// (1 cycle) where a multiply took 4 on the node test's critical path.
const ROBUST_ULPS: u32 = 8;

/// `t` raised by [`ROBUST_ULPS`] (for `t >= 0`; a negative exit distance
/// moves further from zero, as a factor above 1 would move it).
#[inline(always)]
fn robust(t: f32) -> f32 {
    f32::from_bits(t.to_bits().wrapping_add(ROBUST_ULPS))
}

/// How 8 quantised child boxes and 4 triangles are tested.
pub(crate) trait Isa {
    /// Bit k set when the ray enters child k within [tmin, tmax], and a
    /// sort key per child: the entry distance (clamped to >= 0) as bits with
    /// the low 3 bits replaced by k. Keys order as distances do.
    ///
    /// # Safety
    /// The instruction set must be available.
    unsafe fn node(n: &QuantizedNode, r: &RayK) -> (u32, [u32; 8]);
    /// The same for a full-precision node.
    ///
    /// # Safety
    /// The instruction set must be available.
    unsafe fn node_f(n: &FloatNode, r: &RayK) -> (u32, [u32; 8]);
    /// Lane k set when triangle k is hit within [tmin, tmax]; t, u, v per lane.
    ///
    /// # Safety
    /// The instruction set must be available.
    unsafe fn tri4(b: &Tri4, r: &RayK) -> (u32, [f32; 4], [f32; 4], [f32; 4]);
    /// Two blocks at once, lanes 0..4 from `b[0]` and 4..8 from `b[1]`;
    /// without `both`, `b[1]` is not a block of the leaf and its lanes are
    /// never set (a BLAS leaf holds one or two blocks, and a padding block
    /// follows the last, so `b[1]` always exists). One test instead of a
    /// loop whose exit the branch predictor missed about 3 times per ray.
    ///
    /// # Safety
    /// The instruction set must be available.
    #[inline(always)]
    unsafe fn tri8(b: &[Tri4; 2], both: bool, r: &RayK) -> (u32, [f32; 8], [f32; 8], [f32; 8]) {
        let (m0, t0, u0, v0) = unsafe { Self::tri4(&b[0], r) };
        let (m1, t1, u1, v1) = if both {
            unsafe { Self::tri4(&b[1], r) }
        } else {
            (0, [0.0; 4], [0.0; 4], [0.0; 4])
        };
        let cat =
            |a: [f32; 4], b: [f32; 4]| std::array::from_fn(|k| if k < 4 { a[k] } else { b[k - 4] });
        (m0 | (m1 << 4), cat(t0, t1), cat(u0, u1), cat(v0, v1))
    }
    /// Called once per instance a ray enters (a no-op but for [`Counting`]).
    #[inline(always)]
    fn entered() {}

    /// For a node test that entered three or more children (`mask`, with
    /// the sort `keys` of [`Isa::node`]): writes all of them but the
    /// nearest to `stack[sp..]`, farthest first, and returns the nearest's
    /// reference and the new stack size. This portable version is an
    /// insertion sort.
    ///
    /// # Safety
    /// The instruction set must be available; `stack` must have room for
    /// `sp + PUSH_SLACK` entries.
    #[inline(always)]
    unsafe fn push_sorted(
        mask: u32,
        keys: &[u32; 8],
        child: &[u32; 8],
        stack: *mut Entry,
        mut sp: usize,
    ) -> (u32, usize) {
        let mut sorted = [0u32; 8];
        let mut n = 0;
        let mut m = mask;
        while m != 0 {
            let key = keys[m.trailing_zeros() as usize];
            m &= m - 1;
            let mut j = n;
            while j > 0 && sorted[j - 1] > key {
                sorted[j] = sorted[j - 1];
                j -= 1;
            }
            sorted[j] = key;
            n += 1;
        }
        for &key in sorted[1..n].iter().rev() {
            // SAFETY: sp stays below the room the caller guarantees.
            unsafe {
                stack.add(sp).write(Entry {
                    r: child[(key & 7) as usize],
                    t: f32::from_bits(key & !7),
                })
            };
            sp += 1;
        }
        (child[(sorted[0] & 7) as usize], sp)
    }
}

/// Stack entries beyond the tree's `stack_needed` that traversal may write
/// (the AVX2 [`Isa::push_sorted`] stores 8 entries at once, of which only
/// the first `n - 1` count).
pub(crate) const PUSH_SLACK: usize = 8;

/// Work done by traversal, summed over the rays of
/// [`TwoLevelBvh::intersect_counted`](super::TwoLevelBvh::intersect_counted).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TraversalCounts {
    pub rays: u64,
    /// TLAS nodes tested.
    pub tlas_nodes: u64,
    /// BLAS nodes tested (each entered instance tests its root).
    pub blas_nodes: u64,
    /// Blocks of 4 triangles tested.
    pub tri4: u64,
    /// Instances entered (ray transformed into instance space).
    pub instances: u64,
    /// TLAS nodes whose test let the ray into exactly one child.
    pub tlas_one_child: u64,
    /// BLAS nodes whose test let the ray into no child.
    pub blas_no_child: u64,
}

impl TraversalCounts {
    /// Per-ray averages: TLAS nodes, BLAS nodes, triangle blocks, instances.
    pub fn per_ray(&self) -> [f64; 4] {
        let n = self.rays.max(1) as f64;
        [
            self.tlas_nodes as f64 / n,
            self.blas_nodes as f64 / n,
            self.tri4 as f64 / n,
            self.instances as f64 / n,
        ]
    }

    pub fn add(&mut self, o: &TraversalCounts) {
        self.rays += o.rays;
        self.tlas_nodes += o.tlas_nodes;
        self.blas_nodes += o.blas_nodes;
        self.tri4 += o.tri4;
        self.instances += o.instances;
        self.tlas_one_child += o.tlas_one_child;
        self.blas_no_child += o.blas_no_child;
    }
}

thread_local! {
    static COUNTS: std::cell::Cell<TraversalCounts> = const {
        std::cell::Cell::new(TraversalCounts {
            rays: 0,
            tlas_nodes: 0,
            blas_nodes: 0,
            tri4: 0,
            instances: 0,
            tlas_one_child: 0,
            blas_no_child: 0,
        })
    };
}

/// `I` with every test counted in this thread's [`TraversalCounts`] (a
/// separate instantiation: the plain entry points never count).
pub(crate) struct Counting<I>(std::marker::PhantomData<I>);

impl<I> Counting<I> {
    fn bump(f: impl FnOnce(&mut TraversalCounts)) {
        COUNTS.with(|c| {
            let mut v = c.get();
            f(&mut v);
            c.set(v);
        });
    }

    /// This thread's counts so far, reset to zero.
    pub fn take() -> TraversalCounts {
        COUNTS.with(|c| c.take())
    }
}

impl<I: Isa> Isa for Counting<I> {
    #[inline(always)]
    unsafe fn node(n: &QuantizedNode, r: &RayK) -> (u32, [u32; 8]) {
        let out = unsafe { I::node(n, r) };
        Self::bump(|c| {
            c.tlas_nodes += 1;
            c.tlas_one_child += (out.0.count_ones() == 1) as u64;
        });
        out
    }
    #[inline(always)]
    unsafe fn node_f(n: &FloatNode, r: &RayK) -> (u32, [u32; 8]) {
        let out = unsafe { I::node_f(n, r) };
        Self::bump(|c| {
            c.blas_nodes += 1;
            c.blas_no_child += (out.0 == 0) as u64;
        });
        out
    }
    #[inline(always)]
    unsafe fn tri4(b: &Tri4, r: &RayK) -> (u32, [f32; 4], [f32; 4], [f32; 4]) {
        Self::bump(|c| c.tri4 += 1);
        unsafe { I::tri4(b, r) }
    }
    #[inline(always)]
    unsafe fn tri8(b: &[Tri4; 2], both: bool, r: &RayK) -> (u32, [f32; 8], [f32; 8], [f32; 8]) {
        Self::bump(|c| c.tri4 += 1 + both as u64);
        unsafe { I::tri8(b, both, r) }
    }
    fn entered() {
        Self::bump(|c| c.instances += 1);
    }
    #[inline(always)]
    unsafe fn push_sorted(
        mask: u32,
        keys: &[u32; 8],
        child: &[u32; 8],
        stack: *mut Entry,
        sp: usize,
    ) -> (u32, usize) {
        unsafe { I::push_sorted(mask, keys, child, stack, sp) }
    }
}

/// Portable tests, lane by lane (the compiler vectorises some of it).
pub(crate) struct Scalar;

#[allow(clippy::needless_range_loop)] // lanes indexed in step across arrays
impl Isa for Scalar {
    #[inline(always)]
    unsafe fn node(n: &QuantizedNode, r: &RayK) -> (u32, [u32; 8]) {
        let mut a = [0.0f32; 3];
        let mut b = [0.0f32; 3];
        for axis in 0..3 {
            a[axis] = n.scale[axis] * r.inv[axis];
            b[axis] = (n.origin[axis] - r.o[axis]) * r.inv[axis];
        }
        let mut keys = [0u32; 8];
        let mut mask = 0u32;
        for k in 0..8 {
            let mut tn = r.tmin;
            let mut tf = f32::INFINITY;
            for axis in 0..3 {
                let t0 = n.q[2 * axis][k] as f32 * a[axis] + b[axis];
                let t1 = n.q[2 * axis + 1][k] as f32 * a[axis] + b[axis];
                tn = tn.max(t0.min(t1));
                tf = tf.min(t0.max(t1));
            }
            keys[k] = (tn.max(0.0).to_bits() & !7) | k as u32;
            mask |= ((tn <= robust(tf) && tn <= r.tmax) as u32) << k;
        }
        (mask & n.valid() as u32, keys)
    }

    #[inline(always)]
    unsafe fn node_f(n: &FloatNode, r: &RayK) -> (u32, [u32; 8]) {
        let mut keys = [0u32; 8];
        let mut mask = 0u32;
        for k in 0..8 {
            let mut tn = r.tmin;
            let mut tf = f32::INFINITY;
            for axis in 0..3 {
                let t0 = n.b[2 * axis][k].mul_add(r.inv[axis], -r.oinv[axis]);
                let t1 = n.b[2 * axis + 1][k].mul_add(r.inv[axis], -r.oinv[axis]);
                tn = tn.max(t0.min(t1));
                tf = tf.min(t0.max(t1));
            }
            keys[k] = (tn.max(0.0).to_bits() & !7) | k as u32;
            mask |= ((tn <= robust(tf) && tn <= r.tmax) as u32) << k;
        }
        (mask & super::wide::used_slots(&n.child) as u32, keys)
    }

    #[inline(always)]
    unsafe fn tri4(b: &Tri4, r: &RayK) -> (u32, [f32; 4], [f32; 4], [f32; 4]) {
        let (mut t, mut u, mut v) = ([0.0f32; 4], [0.0f32; 4], [0.0f32; 4]);
        let mut mask = 0;
        let [dx, dy, dz] = r.d.to_array();
        for k in 0..4 {
            let (e1x, e1y, e1z) = (b.e1[0][k], b.e1[1][k], b.e1[2][k]);
            let (e2x, e2y, e2z) = (b.e2[0][k], b.e2[1][k], b.e2[2][k]);
            let px = dy * e2z - dz * e2y;
            let py = dz * e2x - dx * e2z;
            let pz = dx * e2y - dy * e2x;
            let det = e1x * px + e1y * py + e1z * pz;
            let sx = r.o.x - b.v0[0][k];
            let sy = r.o.y - b.v0[1][k];
            let sz = r.o.z - b.v0[2][k];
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
            let slack = ad * EDGE_SLACK;
            let ok = ad > 0.0
                && uu >= -slack
                && vv >= -slack
                && uu + vv <= ad + slack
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
pub(crate) use avx2::{Avx2, moller_trumbore, slabs};

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    use super::{EDGE_SLACK, Entry, Isa, ROBUST_ULPS, RayK, Tri4};
    use crate::accel::wide::{FloatNode, QuantizedNode};

    /// AVX2 + FMA: 8 child boxes in one 256-bit register per plane, 4
    /// triangles in 128-bit lanes.
    pub(crate) struct Avx2;

    /// Slab distances to (the lanes whose box is entered within [tmin,
    /// tmax] as a compare mask, entry distances). `lo` and `hi` are the
    /// distances to each axis's low and high planes; the nearer of each
    /// pair is the entry, so no per-ray plane choice. The exit distance
    /// gets [`ROBUST_ULPS`] by an integer add; tmax has a compare of its
    /// own beside it, off the exit chain. Shared by the single-ray node
    /// tests (8 boxes, one ray) and the packet walk (one box, 8 rays).
    #[inline(always)]
    pub(crate) unsafe fn slabs(
        lo: [__m256; 3],
        hi: [__m256; 3],
        tmin: __m256,
        tmax: __m256,
    ) -> (__m256, __m256) {
        unsafe {
            let nx = _mm256_min_ps(lo[0], hi[0]);
            let ny = _mm256_min_ps(lo[1], hi[1]);
            let nz = _mm256_min_ps(lo[2], hi[2]);
            let fx = _mm256_max_ps(lo[0], hi[0]);
            let fy = _mm256_max_ps(lo[1], hi[1]);
            let fz = _mm256_max_ps(lo[2], hi[2]);
            let tn = _mm256_max_ps(_mm256_max_ps(nx, ny), _mm256_max_ps(nz, tmin));
            let tf = _mm256_castsi256_ps(_mm256_add_epi32(
                _mm256_castps_si256(_mm256_min_ps(_mm256_min_ps(fx, fy), fz)),
                _mm256_set1_epi32(ROBUST_ULPS as i32),
            ));
            let inside = _mm256_and_ps(
                _mm256_cmp_ps::<_CMP_LE_OQ>(tn, tf),
                _mm256_cmp_ps::<_CMP_LE_OQ>(tn, tmax),
            );
            (inside, tn)
        }
    }

    /// Slab distances to (entered mask, sort keys): see [`Isa::node`] and
    /// [`slabs`].
    #[inline(always)]
    unsafe fn finish(r: &RayK, lo: [__m256; 3], hi: [__m256; 3]) -> (u32, [u32; 8]) {
        unsafe {
            let (inside, tn) = slabs(lo, hi, _mm256_set1_ps(r.tmin), _mm256_set1_ps(r.tmax));
            let mask = _mm256_movemask_ps(inside) as u32;
            let key = _mm256_or_si256(
                _mm256_and_si256(
                    _mm256_castps_si256(_mm256_max_ps(tn, _mm256_setzero_ps())),
                    _mm256_set1_epi32(!7),
                ),
                _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
            );
            let mut keys = [0u32; 8];
            _mm256_storeu_si256(keys.as_mut_ptr() as *mut __m256i, key);
            (mask, keys)
        }
    }

    /// The ray's inverse direction and `o * inv`, each axis on all 8 lanes.
    #[inline(always)]
    unsafe fn lanes(r: &RayK) -> ([__m256; 3], [__m256; 3]) {
        unsafe {
            let inv: __m128 = r.inv.into();
            let oinv: __m128 = r.oinv.into();
            let axes = |v: __m128| {
                [
                    _mm256_broadcastss_ps(v),
                    _mm256_broadcastss_ps(_mm_movehdup_ps(v)),
                    _mm256_broadcastss_ps(_mm_movehl_ps(v, v)),
                ]
            };
            (axes(inv), axes(oinv))
        }
    }

    /// Möller-Trumbore on 8 lanes, from the direction `d`, the origin minus
    /// corner 0 `s` and the edges: (hit lanes within [tmin, tmax] as a
    /// compare mask, |det|, and t, u, v scaled by |det|). Hits are compared
    /// in det-scaled space, with a slack of [`EDGE_SLACK`] on the edges.
    /// Shared by [`Isa::tri8`] (8 triangles, one ray) and the packet walk
    /// (one triangle, 8 rays), so both answer alike.
    #[inline(always)]
    pub(crate) unsafe fn moller_trumbore(
        d: [__m256; 3],
        s: [__m256; 3],
        e1: [__m256; 3],
        e2: [__m256; 3],
        tmin: __m256,
        tmax: __m256,
    ) -> (__m256, __m256, __m256, __m256, __m256) {
        unsafe {
            let ([dx, dy, dz], [sx, sy, sz]) = (d, s);
            let ([e1x, e1y, e1z], [e2x, e2y, e2z]) = (e1, e2);
            let px = _mm256_fmsub_ps(dy, e2z, _mm256_mul_ps(dz, e2y));
            let py = _mm256_fmsub_ps(dz, e2x, _mm256_mul_ps(dx, e2z));
            let pz = _mm256_fmsub_ps(dx, e2y, _mm256_mul_ps(dy, e2x));
            let det = _mm256_fmadd_ps(e1x, px, _mm256_fmadd_ps(e1y, py, _mm256_mul_ps(e1z, pz)));
            let uu = _mm256_fmadd_ps(sx, px, _mm256_fmadd_ps(sy, py, _mm256_mul_ps(sz, pz)));
            let qx = _mm256_fmsub_ps(sy, e1z, _mm256_mul_ps(sz, e1y));
            let qy = _mm256_fmsub_ps(sz, e1x, _mm256_mul_ps(sx, e1z));
            let qz = _mm256_fmsub_ps(sx, e1y, _mm256_mul_ps(sy, e1x));
            let vv = _mm256_fmadd_ps(dx, qx, _mm256_fmadd_ps(dy, qy, _mm256_mul_ps(dz, qz)));
            let tt = _mm256_fmadd_ps(e2x, qx, _mm256_fmadd_ps(e2y, qy, _mm256_mul_ps(e2z, qz)));
            let sign = _mm256_and_ps(det, _mm256_set1_ps(-0.0));
            let ad = _mm256_xor_ps(det, sign);
            let uu = _mm256_xor_ps(uu, sign);
            let vv = _mm256_xor_ps(vv, sign);
            let tt = _mm256_xor_ps(tt, sign);
            let zero = _mm256_setzero_ps();
            let slack = _mm256_mul_ps(ad, _mm256_set1_ps(EDGE_SLACK));
            let neg_slack = _mm256_sub_ps(zero, slack);
            let mut ok = _mm256_cmp_ps::<_CMP_GT_OQ>(ad, zero);
            ok = _mm256_and_ps(ok, _mm256_cmp_ps::<_CMP_GE_OQ>(uu, neg_slack));
            ok = _mm256_and_ps(ok, _mm256_cmp_ps::<_CMP_GE_OQ>(vv, neg_slack));
            ok = _mm256_and_ps(
                ok,
                _mm256_cmp_ps::<_CMP_LE_OQ>(_mm256_add_ps(uu, vv), _mm256_add_ps(ad, slack)),
            );
            ok = _mm256_and_ps(ok, _mm256_cmp_ps::<_CMP_GE_OQ>(tt, _mm256_mul_ps(ad, tmin)));
            ok = _mm256_and_ps(ok, _mm256_cmp_ps::<_CMP_LE_OQ>(tt, _mm256_mul_ps(ad, tmax)));
            (ok, ad, tt, uu, vv)
        }
    }

    /// Bit k set when child slot k is unused (reference `u32::MAX`).
    #[inline(always)]
    unsafe fn unused(child: &[u32; 8]) -> u32 {
        unsafe {
            let c = _mm256_loadu_si256(child.as_ptr() as *const __m256i);
            let eq = _mm256_cmpeq_epi32(c, _mm256_set1_epi32(-1));
            _mm256_movemask_ps(_mm256_castsi256_ps(eq)) as u32
        }
    }

    impl Isa for Avx2 {
        #[inline(always)]
        unsafe fn node(n: &QuantizedNode, r: &RayK) -> (u32, [u32; 8]) {
            unsafe {
                let ([ix, iy, iz], [ox, oy, oz]) = lanes(r);
                // origin + q*s - o, times inv  ==  q*(s*inv) + origin*inv - o*inv:
                // the node's floats broadcast straight from memory. The
                // offset now rounds relative to |o * inv| rather than to the
                // distance (an ulp or two of the ray origin's coordinates);
                // the instance boxes under these nodes are padded by at least
                // 4 ulps of their coordinates (`scene::transform_box`), so
                // that rounding never culls a box the ray touches.
                let ax = _mm256_mul_ps(_mm256_broadcast_ss(&n.scale[0]), ix);
                let ay = _mm256_mul_ps(_mm256_broadcast_ss(&n.scale[1]), iy);
                let az = _mm256_mul_ps(_mm256_broadcast_ss(&n.scale[2]), iz);
                let bx = _mm256_fmsub_ps(_mm256_broadcast_ss(&n.origin[0]), ix, ox);
                let by = _mm256_fmsub_ps(_mm256_broadcast_ss(&n.origin[1]), iy, oy);
                let bz = _mm256_fmsub_ps(_mm256_broadcast_ss(&n.origin[2]), iz, oz);
                let base = n.q.as_ptr() as *const u8;
                let plane = |p: usize| {
                    _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(_mm_loadl_epi64(
                        base.add(p * 8) as *const __m128i
                    )))
                };
                let x0 = _mm256_fmadd_ps(plane(0), ax, bx);
                let x1 = _mm256_fmadd_ps(plane(1), ax, bx);
                let y0 = _mm256_fmadd_ps(plane(2), ay, by);
                let y1 = _mm256_fmadd_ps(plane(3), ay, by);
                let z0 = _mm256_fmadd_ps(plane(4), az, bz);
                let z1 = _mm256_fmadd_ps(plane(5), az, bz);
                let (mask, keys) = finish(r, [x0, y0, z0], [x1, y1, z1]);
                (mask & !unused(&n.child), keys)
            }
        }

        #[inline(always)]
        unsafe fn node_f(n: &FloatNode, r: &RayK) -> (u32, [u32; 8]) {
            unsafe {
                let ([ix, iy, iz], [ox, oy, oz]) = lanes(r);
                let plane = |p: usize| _mm256_load_ps(n.b[p].as_ptr());
                let x0 = _mm256_fmsub_ps(plane(0), ix, ox);
                let x1 = _mm256_fmsub_ps(plane(1), ix, ox);
                let y0 = _mm256_fmsub_ps(plane(2), iy, oy);
                let y1 = _mm256_fmsub_ps(plane(3), iy, oy);
                let z0 = _mm256_fmsub_ps(plane(4), iz, oz);
                let z1 = _mm256_fmsub_ps(plane(5), iz, oz);
                let (mask, keys) = finish(r, [x0, y0, z0], [x1, y1, z1]);
                // Unused slots have inverted boxes, which the min/max slab
                // form would not reject by itself.
                (mask & !unused(&n.child), keys)
            }
        }

        /// Through [`Isa::tri8`] with a zero second block (traversal
        /// always tests leaves with `tri8`; this is for the trait and tests).
        #[inline(always)]
        unsafe fn tri4(b: &Tri4, r: &RayK) -> (u32, [f32; 4], [f32; 4], [f32; 4]) {
            let (mask, t, u, v) = unsafe { Self::tri8(&[*b, Tri4::default()], false, r) };
            let lo = |a: [f32; 8]| std::array::from_fn(|k| a[k]);
            (mask, lo(t), lo(u), lo(v))
        }

        /// [`Isa::tri8`]: Möller-Trumbore on 256-bit lanes, each of the nine
        /// rows loaded from both blocks at once; hits compared in det-scaled
        /// space, as in [`Scalar`], with one division.
        #[inline(always)]
        unsafe fn tri8(b: &[Tri4; 2], both: bool, r: &RayK) -> (u32, [f32; 8], [f32; 8], [f32; 8]) {
            unsafe {
                let ld =
                    |lo: &[f32; 4], hi: &[f32; 4]| _mm256_loadu2_m128(hi.as_ptr(), lo.as_ptr());
                let [b0, b1] = b;
                let dx = _mm256_set1_ps(r.d.x);
                let dy = _mm256_set1_ps(r.d.y);
                let dz = _mm256_set1_ps(r.d.z);
                let e1x = ld(&b0.e1[0], &b1.e1[0]);
                let e1y = ld(&b0.e1[1], &b1.e1[1]);
                let e1z = ld(&b0.e1[2], &b1.e1[2]);
                let e2x = ld(&b0.e2[0], &b1.e2[0]);
                let e2y = ld(&b0.e2[1], &b1.e2[1]);
                let e2z = ld(&b0.e2[2], &b1.e2[2]);
                let sub = |c: f32, lo: &[f32; 4], hi: &[f32; 4]| {
                    _mm256_sub_ps(_mm256_set1_ps(c), ld(lo, hi))
                };
                let s = [
                    sub(r.o.x, &b0.v0[0], &b1.v0[0]),
                    sub(r.o.y, &b0.v0[1], &b1.v0[1]),
                    sub(r.o.z, &b0.v0[2], &b1.v0[2]),
                ];
                let (ok, ad, tt, uu, vv) = moller_trumbore(
                    [dx, dy, dz],
                    s,
                    [e1x, e1y, e1z],
                    [e2x, e2y, e2z],
                    _mm256_set1_ps(r.tmin),
                    _mm256_set1_ps(r.tmax),
                );
                let lanes = if both { 0xff } else { 0x0f };
                let mask = _mm256_movemask_ps(ok) as u32 & lanes;
                // No branch on the mask: the division is cheap beside a
                // mispredict, and the caller branches on the mask anyway.
                let inv = _mm256_div_ps(_mm256_set1_ps(1.0), ad);
                let (mut t, mut u, mut v) = ([0.0f32; 8], [0.0f32; 8], [0.0f32; 8]);
                _mm256_storeu_ps(t.as_mut_ptr(), _mm256_mul_ps(tt, inv));
                _mm256_storeu_ps(u.as_mut_ptr(), _mm256_mul_ps(uu, inv));
                _mm256_storeu_ps(v.as_mut_ptr(), _mm256_mul_ps(vv, inv));
                (mask, t, u, v)
            }
        }

        /// Batcher's odd-even merge network for 8 keys (19 compare-exchanges
        /// in 6 layers, missed lanes keyed u32::MAX so they sort last), then
        /// the pushes as two 32-byte stores: no data-dependent branch. The
        /// insertion sort it replaces mispredicted about 20 times per ray
        /// on the bench forest (valgrind's branch simulation).
        #[inline(always)]
        unsafe fn push_sorted(
            mask: u32,
            keys: &[u32; 8],
            child: &[u32; 8],
            stack: *mut Entry,
            sp: usize,
        ) -> (u32, usize) {
            unsafe {
                let k = _mm256_loadu_si256(keys.as_ptr() as *const __m256i);
                let bits = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
                let hit = _mm256_cmpeq_epi32(
                    _mm256_and_si256(_mm256_set1_epi32(mask as i32), bits),
                    bits,
                );
                let mut v = _mm256_or_si256(k, _mm256_andnot_si256(hit, _mm256_set1_epi32(-1)));
                // The nearest child, the next node to visit, by a 3-step
                // minimum beside the network (keys are distinct: their low
                // bits are the slot), so the walk does not wait on the sort.
                let m = _mm256_min_epu32(v, _mm256_shuffle_epi32::<0b10_11_00_01>(v));
                let m = _mm256_min_epu32(m, _mm256_shuffle_epi32::<0b01_00_11_10>(m));
                let m = _mm256_min_epu32(m, _mm256_permute2x128_si256::<0x01>(m, m));
                let first = _mm256_cvtsi256_si32(m) as u32;
                // Compare-exchange with the partner lanes in `p`: the lanes
                // of `HI` take the larger key.
                macro_rules! cx {
                    ($p:expr, $hi:literal) => {{
                        let p = $p;
                        let lo = _mm256_min_epu32(v, p);
                        let hi = _mm256_max_epu32(v, p);
                        v = _mm256_blend_epi32::<$hi>(lo, hi);
                    }};
                }
                cx!(_mm256_shuffle_epi32::<0b10_11_00_01>(v), 0b1010_1010); // (0,1)(2,3)(4,5)(6,7)
                cx!(_mm256_shuffle_epi32::<0b01_00_11_10>(v), 0b1100_1100); // (0,2)(1,3)(4,6)(5,7)
                cx!(_mm256_shuffle_epi32::<0b11_01_10_00>(v), 0b0100_0100); // (1,2)(5,6)
                cx!(_mm256_permute2x128_si256::<0x01>(v, v), 0b1111_0000); // (0,4)(1,5)(2,6)(3,7)
                cx!(
                    _mm256_permutevar8x32_epi32(v, _mm256_setr_epi32(0, 1, 4, 5, 2, 3, 6, 7)),
                    0b0011_0000
                ); // (2,4)(3,5)
                cx!(
                    _mm256_permutevar8x32_epi32(v, _mm256_setr_epi32(0, 2, 1, 4, 3, 6, 5, 7)),
                    0b0101_0100
                ); // (1,2)(3,4)(5,6)
                let n = mask.count_ones() as i32;
                // Lane j gets sorted key n-1-j: the farthest first.
                let rev = _mm256_and_si256(
                    _mm256_sub_epi32(
                        _mm256_set1_epi32(n - 1),
                        _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
                    ),
                    _mm256_set1_epi32(7),
                );
                let rk = _mm256_permutevar8x32_epi32(v, rev);
                let refs = _mm256_permutevar8x32_epi32(
                    _mm256_loadu_si256(child.as_ptr() as *const __m256i),
                    _mm256_and_si256(rk, _mm256_set1_epi32(7)),
                );
                let t = _mm256_and_si256(rk, _mm256_set1_epi32(!7));
                let lo = _mm256_unpacklo_epi32(refs, t);
                let hi = _mm256_unpackhi_epi32(refs, t);
                let out = stack.add(sp) as *mut __m256i;
                _mm256_storeu_si256(out, _mm256_permute2x128_si256::<0x20>(lo, hi));
                _mm256_storeu_si256(out.add(1), _mm256_permute2x128_si256::<0x31>(lo, hi));
                (child[(first & 7) as usize], sp + n as usize - 1)
            }
        }
    }
}

/// A node layout traversal can test.
pub(crate) trait TestNode {
    /// # Safety
    /// `I` must be available.
    unsafe fn test<I: Isa>(&self, r: &RayK) -> (u32, [u32; 8]);
    fn child(&self, k: usize) -> u32;
    fn children(&self) -> &[u32; 8];
}

impl TestNode for QuantizedNode {
    #[inline(always)]
    unsafe fn test<I: Isa>(&self, r: &RayK) -> (u32, [u32; 8]) {
        unsafe { I::node(self, r) }
    }
    #[inline(always)]
    fn child(&self, k: usize) -> u32 {
        self.child[k]
    }
    #[inline(always)]
    fn children(&self) -> &[u32; 8] {
        &self.child
    }
}

impl TestNode for FloatNode {
    #[inline(always)]
    unsafe fn test<I: Isa>(&self, r: &RayK) -> (u32, [u32; 8]) {
        unsafe { I::node_f(self, r) }
    }
    #[inline(always)]
    fn child(&self, k: usize) -> u32 {
        self.child[k]
    }
    #[inline(always)]
    fn children(&self) -> &[u32; 8] {
        &self.child
    }
}

/// Where a walk begins: a node (or a leaf reference) and the children of
/// that first node it may enter. A re-braided TLAS leaf enters an
/// instance's BLAS at a group of its root's children
/// ([`crate::accel::TlasOptions::rebraid`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Start {
    pub node: u32,
    pub mask: u32,
}

impl Start {
    /// The whole tree.
    pub const ROOT: Start = Start {
        node: 0,
        mask: 0xff,
    };
}

/// Writes a pending entry at `stack[sp]`, unchecked.
///
/// # Safety
/// `sp` must be below `stack.len()` (a walk's stack holds the tree's
/// `stack_needed` entries plus the slack).
#[inline(always)]
unsafe fn push(stack: &mut [MaybeUninit<Entry>], sp: usize, r: u32, t: f32) {
    debug_assert!(sp < stack.len());
    // SAFETY: as the caller guarantees.
    unsafe { stack.get_unchecked_mut(sp).write(Entry { r, t }) };
}

/// Ordered depth-first traversal from `start` (node 0, which must exist,
/// for [`Start::ROOT`]); the first node's child mask is cut to
/// `start.mask`.
/// `leaf(child_ref, ray)` handles a leaf and may shorten `ray.tmax`; it
/// returns true to stop. With `ANY`, popped entries are never culled by
/// distance (tmax does not change in any-hit traversal) and the children a
/// ray enters are pushed unsorted (11% faster shadow rays on the bench
/// forest; for closest hits the same shortcut was 13% slower).
///
/// # Safety
/// `I` must be available; `stack` must hold the tree's `stack_needed`
/// entries plus [`PUSH_SLACK`].
#[inline(always)]
pub(crate) unsafe fn walk<I: Isa, N: TestNode, const ANY: bool>(
    nodes: &[N],
    ray: &mut RayK,
    stack: &mut [MaybeUninit<Entry>],
    start: Start,
    mut leaf: impl FnMut(u32, &mut RayK) -> bool,
) {
    let mut sp = 0usize;
    let mut cur = start.node;
    let mut gate = start.mask;
    loop {
        let next = if !is_leaf(cur) {
            // SAFETY: as the caller guarantees.
            unsafe { visit::<I, N, ANY>(nodes, cur, gate, ray, stack, &mut sp) }
        } else if leaf(cur, ray) {
            return;
        } else {
            None
        };
        gate = 0xff;
        cur = match next {
            Some(c) => c,
            // SAFETY: as the caller guarantees.
            None => match unsafe { pop::<ANY>(stack, &mut sp, ray.tmax) } {
                Some(c) => c,
                None => return,
            },
        };
    }
}

/// Tests inner node `cur` (its child mask cut to `gate`): the child to
/// visit next, the others the ray enters pushed (farthest first, with
/// their entry distance, unsorted with `ANY`); None when it enters none.
/// One step of [`walk`].
///
/// # Safety
/// As [`walk`]; `cur` must be an inner reference of `nodes`.
#[inline(always)]
unsafe fn visit<I: Isa, N: TestNode, const ANY: bool>(
    nodes: &[N],
    cur: u32,
    gate: u32,
    ray: &RayK,
    stack: &mut [MaybeUninit<Entry>],
    sp: &mut usize,
) -> Option<u32> {
    debug_assert!((cur as usize) < nodes.len());
    // SAFETY: inner references of a built tree (and `start`) name its nodes.
    let node = unsafe { nodes.get_unchecked(cur as usize) };
    let (mask, keys) = unsafe { node.test::<I>(ray) };
    let mask = mask & gate;
    if mask == 0 {
        return None;
    }
    // Slots are 0..8 (`& 7` tells the compiler so: no bounds checks on
    // `keys` and the children).
    let first = (mask.trailing_zeros() & 7) as usize;
    let mut rest = mask & (mask - 1);
    if rest == 0 {
        return Some(node.child(first));
    }
    if ANY {
        // Any hit ends the walk, so order does not matter: push the
        // others as they come, no sort.
        while rest != 0 {
            let k = (rest.trailing_zeros() & 7) as usize;
            rest &= rest - 1;
            // SAFETY: the stack holds the tree's stack_needed.
            unsafe { push(stack, *sp, node.child(k), 0.0) };
            *sp += 1;
        }
        return Some(node.child(first));
    }
    let second = (rest.trailing_zeros() & 7) as usize;
    if rest & (rest - 1) == 0 {
        // Two children, the common case: visit the nearer.
        let (near, far) = if keys[second] < keys[first] {
            (second, first)
        } else {
            (first, second)
        };
        // SAFETY: as above.
        unsafe { push(stack, *sp, node.child(far), f32::from_bits(keys[far] & !7)) };
        *sp += 1;
        return Some(node.child(near));
    }
    // More: sorted by the instruction set, pushed farthest first.
    debug_assert!(*sp + PUSH_SLACK <= stack.len());
    let (c, nsp) = unsafe {
        I::push_sorted(
            mask,
            &keys,
            node.children(),
            stack.as_mut_ptr() as *mut Entry,
            *sp,
        )
    };
    *sp = nsp;
    Some(c)
}

/// The next pending subtree: the top entry not beyond `tmax` (any entry
/// with `ANY`), or None when the stack is spent.
///
/// # Safety
/// Entries `stack[..*sp]` must be initialised.
#[inline(always)]
unsafe fn pop<const ANY: bool>(
    stack: &[MaybeUninit<Entry>],
    sp: &mut usize,
    tmax: f32,
) -> Option<u32> {
    while *sp != 0 {
        *sp -= 1;
        debug_assert!(*sp < stack.len());
        // SAFETY: entries below the pushed count are initialised.
        let e = unsafe { stack.get_unchecked(*sp).assume_init() };
        if ANY || e.t <= tmax {
            return Some(e.r);
        }
    }
    None
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;
    use crate::accel::wide::{FloatNode, QuantizedNode};
    use rand::{RngExt, SeedableRng};

    fn rnd(r: &mut rand_pcg::Pcg64Mcg) -> f32 {
        r.random_range(-1.0..1.0)
    }

    #[test]
    fn avx2_push_sorted_matches_insertion_sort() {
        if !(is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")) {
            return;
        }
        let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(9);
        let child: [u32; 8] = std::array::from_fn(|k| 100 + k as u32);
        // Every mask of 3+ children, each with random (and some equal)
        // distances; keys as Isa::node makes them.
        for mask in (0u32..256).filter(|m| m.count_ones() >= 3) {
            for _ in 0..50 {
                let keys: [u32; 8] = std::array::from_fn(|k| {
                    let t: f32 = if r.random_range(0..4) == 0 {
                        1.0
                    } else {
                        r.random_range(0.0..100.0)
                    };
                    (t.to_bits() & !7) | k as u32
                });
                let mut a = [MaybeUninit::<Entry>::uninit(); 2 + PUSH_SLACK];
                let mut b = [MaybeUninit::<Entry>::uninit(); 2 + PUSH_SLACK];
                let (fa, sa) = unsafe {
                    Scalar::push_sorted(mask, &keys, &child, a.as_mut_ptr() as *mut Entry, 2)
                };
                let (fb, sb) = unsafe {
                    Avx2::push_sorted(mask, &keys, &child, b.as_mut_ptr() as *mut Entry, 2)
                };
                assert_eq!((fa, sa), (fb, sb), "mask {mask:08b}");
                assert_eq!(sa, 2 + mask.count_ones() as usize - 1);
                let mut last = f32::INFINITY;
                for j in 2..sa {
                    let (x, y) = unsafe { (a[j].assume_init(), b[j].assume_init()) };
                    assert_eq!(
                        (x.r, x.t.to_bits()),
                        (y.r, y.t.to_bits()),
                        "mask {mask:08b}"
                    );
                    assert!(mask & (1 << (x.r - 100)) != 0 && x.t <= last);
                    last = x.t;
                }
            }
        }
    }

    #[test]
    fn avx2_matches_scalar() {
        if !(is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")) {
            return;
        }
        let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(5);
        let (mut node_hits, mut tri_hits) = (0, 0);
        for _ in 0..20000 {
            let mut n = QuantizedNode {
                origin: [rnd(&mut r), rnd(&mut r), rnd(&mut r)],
                scale: [1.0 / 64.0, 1.0 / 128.0, 1.0 / 32.0],
                q: [[0; 8]; 6],
                child: std::array::from_fn(|_| {
                    if r.random_range(0..4) == 0 {
                        u32::MAX
                    } else {
                        0
                    }
                }),
            };
            for k in 0..8 {
                for a in 0..3 {
                    let lo = r.random_range(0..200u32);
                    n.q[2 * a][k] = lo as u8;
                    n.q[2 * a + 1][k] = (lo + r.random_range(0..55u32)) as u8;
                }
            }
            // Aimed at the node's middle, so that many boxes are hit.
            let o = Vec3A::new(rnd(&mut r), rnd(&mut r), rnd(&mut r)) * 6.0;
            let target = Vec3A::from_array(n.origin)
                + Vec3A::splat(1.5)
                + Vec3A::new(rnd(&mut r), rnd(&mut r), rnd(&mut r));
            let ray = RayK::new(o, target - o, 0.0, r.random_range(0.5..2.0));
            let (ms, ks) = unsafe { Scalar::node(&n, &ray) };
            let (ma, ka) = unsafe { Avx2::node(&n, &ray) };
            assert_eq!(ms, ma, "node masks differ");
            for k in 0..8 {
                if ms & (1 << k) != 0 {
                    let (a, b) = (f32::from_bits(ks[k] & !7), f32::from_bits(ka[k] & !7));
                    assert!((a - b).abs() <= 1e-4 * a.abs().max(1.0), "{a} vs {b}");
                }
            }
            node_hits += ms.count_ones();
            // The same boxes at full precision: both paths agree, and with
            // the quantised test (tiny boxes may differ by the rounding of
            // the two slab formulas; these are not tiny).
            let mut nf = <FloatNode as crate::accel::wide::WideNode>::empty();
            for k in (0..8).filter(|k| n.valid() & (1 << k) != 0) {
                let b = n.child_box(k);
                nf.child[k] = k as u32;
                for a in 0..3 {
                    nf.b[2 * a][k] = b.min[a];
                    nf.b[2 * a + 1][k] = b.max[a];
                }
            }
            let (mfs, kfs) = unsafe { Scalar::node_f(&nf, &ray) };
            let (mfa, kfa) = unsafe { Avx2::node_f(&nf, &ray) };
            assert_eq!(mfs, mfa, "full-precision node masks differ");
            assert_eq!(mfs, ms, "full-precision and quantised masks differ");
            for k in 0..8 {
                if mfs & (1 << k) != 0 {
                    let (a, b) = (f32::from_bits(kfs[k] & !7), f32::from_bits(kfa[k] & !7));
                    assert!((a - b).abs() <= 1e-4 * a.abs().max(1.0), "{a} vs {b}");
                }
            }
            let mut b = Tri4::default();
            for lane in 0..4 {
                // well-conditioned: edges at a fair angle, not tiny
                let (e1, e2) = loop {
                    let e1 = Vec3A::new(rnd(&mut r), rnd(&mut r), rnd(&mut r));
                    let e2 = Vec3A::new(rnd(&mut r), rnd(&mut r), rnd(&mut r));
                    if e1.cross(e2).length() > 0.3 * e1.length() * e2.length()
                        && e1.length() > 0.3
                        && e2.length() > 0.3
                    {
                        break (e1, e2);
                    }
                };
                for a in 0..3 {
                    b.v0[a][lane] = rnd(&mut r);
                    b.e1[a][lane] = e1[a];
                    b.e2[a][lane] = e2[a];
                }
            }
            // Aimed inside lane 0's triangle.
            let t0 = Vec3A::new(b.v0[0][0], b.v0[1][0], b.v0[2][0])
                + Vec3A::new(b.e1[0][0], b.e1[1][0], b.e1[2][0]) * 0.3
                + Vec3A::new(b.e2[0][0], b.e2[1][0], b.e2[2][0]) * 0.3;
            let ray = RayK::new(o, t0 - o, 0.0, 2.0);
            let (ms, ts, us, vs) = unsafe { Scalar::tri4(&b, &ray) };
            let (ma, ta, ua, va) = unsafe { Avx2::tri4(&b, &ray) };
            assert_eq!(ms, ma, "triangle masks differ");
            for k in 0..4 {
                let e1 = Vec3A::new(b.e1[0][k], b.e1[1][k], b.e1[2][k]);
                let e2 = Vec3A::new(b.e2[0][k], b.e2[1][k], b.e2[2][k]);
                let n = e1.cross(e2);
                // only where the ray meets the plane at a fair angle (well-conditioned)
                let fair = n.dot(ray.d).abs() > 0.2 * n.length() * ray.d.length();
                if ms & (1 << k) != 0 && fair {
                    assert!((ts[k] - ta[k]).abs() <= 1e-4 * ts[k].abs().max(1.0));
                    assert!(
                        (us[k] - ua[k]).abs() <= 1e-4 && (vs[k] - va[k]).abs() <= 1e-4,
                        "lane {k}: {} {} vs {} {} t {} {}",
                        us[k],
                        vs[k],
                        ua[k],
                        va[k],
                        ts[k],
                        ta[k]
                    );
                }
            }
            tri_hits += ms.count_ones();
            // Two blocks at once: the same lanes as tri4 for each block,
            // none from the second without `both`.
            let mut other = b;
            other.v0[0] = [b.v0[0][1], b.v0[0][0], b.v0[0][3], b.v0[0][2]];
            let pair = [b, other];
            let (m1, ..) = unsafe { Scalar::tri4(&other, &ray) };
            let (_, ta1, ua1, va1) = unsafe { Avx2::tri4(&other, &ray) };
            for both in [false, true] {
                let (m8s, ..) = unsafe { Scalar::tri8(&pair, both, &ray) };
                let (m8a, t8, u8, v8) = unsafe { Avx2::tri8(&pair, both, &ray) };
                assert_eq!(m8s, ms | if both { m1 << 4 } else { 0 });
                assert_eq!(m8s, m8a, "tri8 masks differ");
                // Lanes 4..8 give the bits lanes 0..4 give for the same block.
                for k in (0..8).filter(|k| m8a & (1 << k) != 0) {
                    let (t, u, v) = if k < 4 {
                        (ta[k], ua[k], va[k])
                    } else {
                        (ta1[k - 4], ua1[k - 4], va1[k - 4])
                    };
                    assert_eq!(
                        (t.to_bits(), u.to_bits(), v.to_bits()),
                        (t8[k].to_bits(), u8[k].to_bits(), v8[k].to_bits())
                    );
                }
            }
        }
        assert!(
            node_hits > 1000 && tri_hits > 1000,
            "{node_hits} {tri_hits}"
        );
    }
}
