//! Closest hits for packets of up to 8 rays at once (AVX2 + FMA), for the
//! camera rays of one pixel: they leave one point in nearly one direction,
//! so they walk nearly the same nodes, and one walk with the rays in the
//! 8 lanes of every test replaces 8 walks and their mispredicted
//! branches. (Embree's `rtcIntersect16` made the path tracer's own camera
//! rays 1.6-1.9x faster and its bounce and shadow rays no faster:
//! `tools/embree/README.md`.)
//!
//! The walk is the single-ray one with lanes: a node's children are tested
//! against every ray still active in it, with the single-ray test's
//! arithmetic lane for lane (so the same boxes let the same rays in);
//! children any ray enters are visited nearest first by the least entry
//! distance among their rays (keyed as the single-ray walk keys them), the
//! others pushed with the entry distance of every lane that enters them,
//! and a popped entry goes on with those of its rays whose current hit is
//! not nearer. Triangles are tested one at a time against all rays with the
//! single-ray Möller-Trumbore arithmetic. The hits are the single-ray ones
//! but for exact ties between triangles (tests compare them).

use std::arch::x86_64::*;
use std::mem::MaybeUninit;

use super::{Cols, HitFilter, Opaque, TwoLevelBvh, stack};
use crate::accel::traverse::{Start, TestNode, Tri4, moller_trumbore, slabs};
use crate::accel::wide::{FloatNode, QuantizedNode, is_leaf, leaf_range};
use crate::accel::{Hit, Ray};

/// Rays per packet.
pub const PACKET: usize = 8;

/// A pending node and the entry distance of every lane (NaN for lanes that
/// do not enter it).
#[derive(Clone, Copy)]
#[repr(C, align(32))]
struct PEntry {
    t: __m256,
    node: u32,
}

/// Entries on the inline stacks; deeper trees take a heap stack per packet.
const INLINE: usize = 192;

/// A packet's rays in SoA, as `RayK` prepares one ray.
#[derive(Clone, Copy)]
struct Lanes {
    o: [__m256; 3],
    d: [__m256; 3],
    inv: [__m256; 3],
    oinv: [__m256; 3],
    tmin: __m256,
    tmax: __m256,
}

/// Closest hits of the packet, lane by lane.
struct Best {
    u: __m256,
    v: __m256,
    prim: __m256i,
    instance: __m256i,
}

impl Lanes {
    /// `RayK::new` per lane: the same safe inverse and `o * inv`.
    #[inline(always)]
    unsafe fn new(o: [__m256; 3], d: [__m256; 3], tmin: __m256, tmax: __m256) -> Lanes {
        unsafe {
            let eps = _mm256_set1_ps(f32::EPSILON);
            let big = _mm256_set1_ps(1.0 / f32::EPSILON);
            let sign = _mm256_set1_ps(-0.0);
            let one = _mm256_set1_ps(1.0);
            let inv = d.map(|d| {
                let small = _mm256_cmp_ps::<_CMP_LE_OQ>(_mm256_andnot_ps(sign, d), eps);
                let signed_big = _mm256_or_ps(_mm256_and_ps(d, sign), big);
                _mm256_blendv_ps(_mm256_div_ps(one, d), signed_big, small)
            });
            let oinv = [
                _mm256_mul_ps(o[0], inv[0]),
                _mm256_mul_ps(o[1], inv[1]),
                _mm256_mul_ps(o[2], inv[2]),
            ];
            Lanes {
                o,
                d,
                inv,
                oinv,
                tmin,
                tmax,
            }
        }
    }
}

/// Entry distances and the lanes of `active` that enter a box, from the
/// slab distances to its low and high planes ([`slabs`]).
#[inline(always)]
unsafe fn finish(r: &Lanes, lo: [__m256; 3], hi: [__m256; 3], active: u8) -> (u8, __m256) {
    unsafe {
        let (inside, tn) = slabs(lo, hi, r.tmin, r.tmax);
        (_mm256_movemask_ps(inside) as u8 & active, tn)
    }
}

/// All-ones in the lanes whose bit is set.
#[inline(always)]
unsafe fn lanes_of(bits: u8) -> __m256 {
    unsafe {
        let lane = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
        let set = _mm256_and_si256(_mm256_set1_epi32(bits as i32), lane);
        _mm256_castsi256_ps(_mm256_cmpeq_epi32(set, lane))
    }
}

/// The least of the lanes of `v` whose bit is set (+inf for none).
#[inline(always)]
unsafe fn min_of(bits: u8, v: __m256) -> f32 {
    unsafe {
        let v = _mm256_blendv_ps(_mm256_set1_ps(f32::INFINITY), v, lanes_of(bits));
        let v = _mm256_min_ps(v, _mm256_permute2f128_ps::<1>(v, v));
        let v = _mm256_min_ps(v, _mm256_shuffle_ps::<0b01_00_11_10>(v, v));
        let v = _mm256_min_ps(v, _mm256_shuffle_ps::<0b10_11_00_01>(v, v));
        _mm256_cvtss_f32(v)
    }
}

/// A node's children for the packet: per child, the lanes that enter it
/// and their entry distances.
trait PacketNode: TestNode {
    /// # Safety
    /// AVX2 and FMA must be available.
    unsafe fn test_lanes(&self, r: &Lanes, active: u8) -> ([u8; 8], [__m256; 8]);
}

impl PacketNode for QuantizedNode {
    #[inline(always)]
    unsafe fn test_lanes(&self, r: &Lanes, active: u8) -> ([u8; 8], [__m256; 8]) {
        unsafe {
            // As `Avx2::node`: q * (scale * inv) + (origin * inv - o * inv).
            let a = [0, 1, 2].map(|k| _mm256_mul_ps(_mm256_set1_ps(self.scale[k]), r.inv[k]));
            let b = [0, 1, 2]
                .map(|k| _mm256_fmsub_ps(_mm256_set1_ps(self.origin[k]), r.inv[k], r.oinv[k]));
            let mut masks = [0u8; 8];
            let mut tn = [_mm256_setzero_ps(); 8];
            for c in 0..8 {
                if self.child[c] == u32::MAX {
                    continue;
                }
                let q = |p: usize| _mm256_set1_ps(self.q[p][c] as f32);
                let lo = [0, 1, 2].map(|k| _mm256_fmadd_ps(q(2 * k), a[k], b[k]));
                let hi = [0, 1, 2].map(|k| _mm256_fmadd_ps(q(2 * k + 1), a[k], b[k]));
                (masks[c], tn[c]) = finish(r, lo, hi, active);
            }
            (masks, tn)
        }
    }
}

impl PacketNode for FloatNode {
    #[inline(always)]
    unsafe fn test_lanes(&self, r: &Lanes, active: u8) -> ([u8; 8], [__m256; 8]) {
        unsafe {
            let mut masks = [0u8; 8];
            let mut tn = [_mm256_setzero_ps(); 8];
            for c in 0..8 {
                if self.child[c] == u32::MAX {
                    continue;
                }
                let plane = |p: usize, k: usize| {
                    _mm256_fmsub_ps(_mm256_set1_ps(self.b[p][c]), r.inv[k], r.oinv[k])
                };
                let lo = [plane(0, 0), plane(2, 1), plane(4, 2)];
                let hi = [plane(1, 0), plane(3, 1), plane(5, 2)];
                (masks[c], tn[c]) = finish(r, lo, hi, active);
            }
            (masks, tn)
        }
    }
}

/// Walks `nodes` from `start` (see the single-ray walk) with the `active` lanes of `r`, calling
/// `leaf(reference, r, lanes)` for every leaf some lane reaches.
#[inline(always)]
unsafe fn walk<N: PacketNode>(
    nodes: &[N],
    r: &mut Lanes,
    active: u8,
    stack: &mut [MaybeUninit<PEntry>],
    start: Start,
    mut leaf: impl FnMut(u32, &mut Lanes, u8),
) {
    unsafe {
        let nan = _mm256_set1_ps(f32::NAN);
        let mut sp = 0usize;
        let (mut cur, mut lanes) = (start.node, active);
        let mut gate = start.mask;
        loop {
            if is_leaf(cur) {
                leaf(cur, r, lanes);
            } else {
                let node = &nodes[cur as usize];
                let (masks, tn) = node.test_lanes(r, lanes);
                // Children any lane enters, keyed as the single-ray walk
                // keys them (the least entry distance among their lanes,
                // clamped to >= 0, whose bits order as the floats do, with
                // the low 3 bits replaced by the slot), visited nearest
                // first. A pushed entry keeps each entering lane's exact
                // entry distance and NaN for the others, which the pop test
                // never lets in. (Pushing the single-ray walk's truncated
                // keys instead replayed the camera packets at 2.10-2.31
                // Mrays/s against 2.45-2.54.)
                let mut keys = [0u32; 8];
                let mut n = 0;
                for c in 0..8 {
                    if masks[c] != 0 && gate & (1 << c) != 0 {
                        let t = min_of(masks[c], tn[c]).max(0.0);
                        keys[n] = (t.to_bits() & !7) | c as u32;
                        n += 1;
                    }
                }
                gate = 0xff;
                if n > 0 {
                    let keys = &mut keys[..n];
                    keys.sort_unstable_by(|a, b| b.cmp(a));
                    for &k in &keys[..n - 1] {
                        let c = (k & 7) as usize;
                        stack[sp].write(PEntry {
                            t: _mm256_blendv_ps(nan, tn[c], lanes_of(masks[c])),
                            node: node.child(c),
                        });
                        sp += 1;
                    }
                    let c = (keys[n - 1] & 7) as usize;
                    cur = node.child(c);
                    lanes = masks[c];
                    continue;
                }
            }
            loop {
                if sp == 0 {
                    return;
                }
                sp -= 1;
                let e = stack[sp].assume_init();
                let m = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(e.t, r.tmax)) as u8;
                if m != 0 {
                    cur = e.node;
                    lanes = m;
                    break;
                }
            }
        }
    }
}

/// One triangle of a block against the `active` lanes: `Avx2::tri8`'s
/// Möller-Trumbore lane for lane; hits nearer than the lane's `tmax` (or
/// as near) become its closest.
#[inline(always)]
unsafe fn triangle(b: &Tri4, k: usize, r: &mut Lanes, active: u8, best: &mut Best, inst: u32) {
    unsafe { triangle_with::<false>(b, k, r, active, best, inst, &|_, _, _| true) }
}

/// [`triangle`] where a lane's hit counts only when `accept(prim, u, v)`
/// (the alpha cut-out of a marked BLAS).
#[inline(always)]
unsafe fn triangle_with<const CUT: bool>(
    b: &Tri4,
    k: usize,
    r: &mut Lanes,
    active: u8,
    best: &mut Best,
    inst: u32,
    accept: &impl Fn(u32, f32, f32) -> bool,
) {
    unsafe {
        let s = |a: &[[f32; 4]; 3], axis: usize| _mm256_set1_ps(a[axis][k]);
        let (e1x, e1y, e1z) = (s(&b.e1, 0), s(&b.e1, 1), s(&b.e1, 2));
        let (e2x, e2y, e2z) = (s(&b.e2, 0), s(&b.e2, 1), s(&b.e2, 2));
        let sub = |o: __m256, c: &[[f32; 4]; 3], axis: usize| _mm256_sub_ps(o, s(c, axis));
        let sv = [
            sub(r.o[0], &b.v0, 0),
            sub(r.o[1], &b.v0, 1),
            sub(r.o[2], &b.v0, 2),
        ];
        let (ok, ad, tt, uu, vv) =
            moller_trumbore(r.d, sv, [e1x, e1y, e1z], [e2x, e2y, e2z], r.tmin, r.tmax);
        let ok = _mm256_and_ps(ok, lanes_of(active));
        if _mm256_movemask_ps(ok) == 0 {
            return;
        }
        let inv = _mm256_div_ps(_mm256_set1_ps(1.0), ad);
        let t = _mm256_mul_ps(tt, inv);
        let (u, v) = (_mm256_mul_ps(uu, inv), _mm256_mul_ps(vv, inv));
        // As the single-ray leaf loop: a hit replaces the closest when its t
        // is not beyond it.
        let mut ok = _mm256_and_ps(ok, _mm256_cmp_ps::<_CMP_LE_OQ>(t, r.tmax));
        let bits = _mm256_movemask_ps(ok) as u8;
        if CUT && bits != 0 {
            let (mut ua, mut va) = ([0.0f32; 8], [0.0f32; 8]);
            _mm256_storeu_ps(ua.as_mut_ptr(), u);
            _mm256_storeu_ps(va.as_mut_ptr(), v);
            let mut kept = 0u8;
            let mut rest = bits;
            while rest != 0 {
                let lane = rest.trailing_zeros() as usize;
                rest &= rest - 1;
                if accept(b.id[k], ua[lane], va[lane]) {
                    kept |= 1 << lane;
                }
            }
            if kept != bits {
                ok = _mm256_and_ps(ok, lanes_of(kept));
            }
        }
        let oki = _mm256_castps_si256(ok);
        r.tmax = _mm256_blendv_ps(r.tmax, t, ok);
        best.u = _mm256_blendv_ps(best.u, u, ok);
        best.v = _mm256_blendv_ps(best.v, v, ok);
        best.prim = _mm256_blendv_epi8(best.prim, _mm256_set1_epi32(b.id[k] as i32), oki);
        best.instance = _mm256_blendv_epi8(best.instance, _mm256_set1_epi32(inst as i32), oki);
    }
}

impl TwoLevelBvh {
    /// Whether [`TwoLevelBvh::intersect_packet`] traces its rays together (the CPU
    /// has AVX2 and FMA) rather than one at a time.
    pub fn packets(&self) -> bool {
        self.avx2
    }

    /// The closest hit of each of up to [`PACKET`] rays, as
    /// [`TwoLevelBvh::intersect`] finds it one ray at a time (but for exact ties
    /// between triangles). Pays for rays that leave one point in nearly one
    /// direction; other rays are better traced one by one.
    ///
    /// # Panics
    /// When `rays` and `hits` differ in length or hold more than [`PACKET`].
    pub fn intersect_packet(&self, rays: &[Ray], hits: &mut [Hit]) {
        self.intersect_packet_filtered(rays, hits, &Opaque)
    }

    /// [`TwoLevelBvh::intersect_packet`] where the hits of BLAS marked by
    /// [`TwoLevelBvh::set_cutout`] count only when `filter` accepts them.
    pub fn intersect_packet_filtered<F: HitFilter>(
        &self,
        rays: &[Ray],
        hits: &mut [Hit],
        filter: &F,
    ) {
        assert!(
            rays.len() == hits.len() && rays.len() <= PACKET,
            "a packet of {} rays",
            rays.len()
        );
        // A scene with groups traces its packets one ray at a time (see
        // `group.rs` for what was measured).
        if !self.avx2 || self.tlas.nodes.is_empty() || !self.groups.is_empty() {
            for (r, h) in rays.iter().zip(hits.iter_mut()) {
                *h = self.intersect_filtered(r, filter);
            }
            return;
        }
        for (r, h) in rays.iter().zip(hits.iter_mut()) {
            *h = self.intersect_analytic(r);
        }
        // SAFETY: AVX2 and FMA were detected at build.
        unsafe { self.intersect_packet_avx2(rays, hits, filter) }
    }

    #[target_feature(enable = "avx2,fma")]
    unsafe fn intersect_packet_avx2<F: HitFilter>(
        &self,
        rays: &[Ray],
        hits: &mut [Hit],
        filter: &F,
    ) {
        let n = rays.len();
        let lane = |f: fn(&Ray) -> f32| {
            let mut a = [0.0f32; PACKET];
            for (k, r) in rays.iter().enumerate() {
                a[k] = f(r);
            }
            a
        };
        let load = |a: [f32; PACKET]| unsafe { _mm256_loadu_ps(a.as_ptr()) };
        let o = [
            lane(|r| r.origin.x),
            lane(|r| r.origin.y),
            lane(|r| r.origin.z),
        ]
        .map(load);
        let d = [
            lane(|r| r.direction.x),
            lane(|r| r.direction.y),
            lane(|r| r.direction.z),
        ]
        .map(load);
        let mut tmax = [0.0f32; PACKET];
        for (k, h) in hits.iter().enumerate() {
            tmax[k] = h.t;
        }
        let active = ((1u32 << n) - 1) as u8;
        // SAFETY (all below): AVX2 and FMA; stacks hold what the trees need.
        unsafe {
            let mut r = Lanes::new(o, d, load(lane(|r| r.tmin)), _mm256_loadu_ps(tmax.as_ptr()));
            let mut best = Best {
                u: _mm256_setzero_ps(),
                v: _mm256_setzero_ps(),
                prim: _mm256_set1_epi32(-1),
                instance: _mm256_set1_epi32(-1),
            };
            let mut tbuf = [MaybeUninit::<PEntry>::uninit(); INLINE];
            let mut bbuf = [MaybeUninit::<PEntry>::uninit(); INLINE];
            let (mut theap, mut bheap) = (Vec::new(), Vec::new());
            let tstack = stack(&mut tbuf, &mut theap, self.tlas.stack_needed);
            let bstack = stack(&mut bbuf, &mut bheap, self.blas_stack);
            walk(
                &self.tlas.nodes,
                &mut r,
                active,
                tstack,
                Start::ROOT,
                |leaf, r, lanes| {
                    let (first, count) = leaf_range(leaf);
                    for slot in first as usize..(first + count) as usize {
                        let (id, start) = self.slot(slot);
                        let m = &self.cols[id as usize];
                        let blas_id = self.blas_ids[id as usize] as usize;
                        let blas = &self.blas[blas_id];
                        let cut = F::ACTIVE && self.is_cutout(blas_id);
                        let accept =
                            |prim: u32, u: f32, v: f32| filter.accept(blas_id as u32, prim, u, v);
                        let (lo, ld) = m.rays(&r.o, &r.d);
                        let mut lr = Lanes::new(lo, ld, r.tmin, r.tmax);
                        walk(
                            &blas.wide.nodes,
                            &mut lr,
                            lanes,
                            bstack,
                            start,
                            |leaf, lr, lanes| {
                                for (pair, both) in blas.leaf_pairs(leaf) {
                                    for b in &pair[..1 + both as usize] {
                                        for k in 0..4 {
                                            if cut {
                                                triangle_with::<true>(
                                                    b, k, lr, lanes, &mut best, id, &accept,
                                                );
                                            } else {
                                                triangle(b, k, lr, lanes, &mut best, id);
                                            }
                                        }
                                    }
                                }
                            },
                        );
                        r.tmax = lr.tmax;
                    }
                },
            );
            let mut t = [0.0f32; PACKET];
            let (mut u, mut v) = ([0.0f32; PACKET], [0.0f32; PACKET]);
            let (mut prim, mut inst) = ([0u32; PACKET], [0u32; PACKET]);
            _mm256_storeu_ps(t.as_mut_ptr(), r.tmax);
            _mm256_storeu_ps(u.as_mut_ptr(), best.u);
            _mm256_storeu_ps(v.as_mut_ptr(), best.v);
            _mm256_storeu_si256(prim.as_mut_ptr() as *mut __m256i, best.prim);
            _mm256_storeu_si256(inst.as_mut_ptr() as *mut __m256i, best.instance);
            for (k, h) in hits.iter_mut().enumerate() {
                if inst[k] != u32::MAX {
                    *h = Hit {
                        t: t[k],
                        u: u[k],
                        v: v[k],
                        instance: self.order.id(inst[k]),
                        prim: prim[k],
                        path: Hit::NO_PATH,
                    };
                }
            }
        }
    }
}

impl Cols {
    /// [`Cols::ray`] for every lane: the same FMA chains.
    #[inline(always)]
    unsafe fn rays(&self, o: &[__m256; 3], d: &[__m256; 3]) -> ([__m256; 3], [__m256; 3]) {
        unsafe {
            let c = |i: usize| _mm256_set1_ps(self.0[i]);
            let lo = [0, 1, 2].map(|a| {
                _mm256_fmadd_ps(
                    c(a),
                    o[0],
                    _mm256_fmadd_ps(c(3 + a), o[1], _mm256_fmadd_ps(c(6 + a), o[2], c(9 + a))),
                )
            });
            let ld = [0, 1, 2].map(|a| {
                _mm256_fmadd_ps(
                    c(a),
                    d[0],
                    _mm256_fmadd_ps(c(3 + a), d[1], _mm256_mul_ps(c(6 + a), d[2])),
                )
            });
            (lo, ld)
        }
    }
}
