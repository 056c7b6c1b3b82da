//! A top-down binned SAH build of a binary BVH over prebuilt leaf boxes
//! (Wald 2007, "On fast construction of SAH-based bounding volume
//! hierarchies"), in obvhs's `Bvh2` form so that obvhs's reinsertion and our
//! wide conversion take it as they take a PLOC tree.
//!
//! Each split tries 32 bins on all three centroid axes and keeps the plane
//! with the least `area(L) * n(L) + area(R) * n(R)`; sets of at most 64
//! items are sorted along their longest centroid axis and split at the best
//! plane between neighbours. Leaves hold one item. Sets of at least twice
//! `sample` items are binned on an evenly strided sample of `sample` to
//! `2 * sample` of them (the partition still places every item): on the
//! bench forest at 10^6 instances a sample of 2^15 gives the same per-ray
//! work as binning every item (TLAS nodes, instances, BLAS nodes and
//! triangles per ray within 4%), and takes 0.4-0.5 s off the 10^7 build.
//! Subtrees are built in parallel (rayon) into disjoint node ranges, and
//! sets of 2^20 items or more are partitioned in parallel in chunks of a
//! fixed size, so the tree is the same whatever the thread count. The same
//! splits ([`split`]) build the top-level TLAS straight into 8-wide nodes
//! (`sah_wide`); this binary form serves groups' TLASes.

use std::mem::MaybeUninit;

use glam::{Vec3A, Vec4};
use obvhs::aabb::Aabb;
use obvhs::bvh2::{Bvh2, node::Bvh2Node};

const BINS: usize = 32;
/// Subtrees at least this large are split off to another rayon task.
const PARALLEL: usize = 4096;
/// Sets of at most this many items are split along their longest centroid
/// axis by a sweep over the sorted items: binning's fixed cost (three sets
/// of 32 bins to clear and sweep) was most of the 10^7 build, spent on the
/// millions of nodes near the leaves (6.2 s with bins all the way down,
/// 5.0-5.3 s from 16 items, 4.7 s from 64; the same per-ray work).
const SMALL: usize = 64;
/// Sets at least this large are binned in parallel chunks (when not
/// sampled).
const PARALLEL_BINNING: usize = 1 << 16;
/// Sets at least this large are partitioned in parallel, in chunks of
/// [`PARTITION_CHUNK`] (a fixed size, so the order the partition leaves
/// does not depend on the thread count).
const PARALLEL_PARTITION: usize = 1 << 20;
const PARTITION_CHUNK: usize = 1 << 18;

/// A leaf's box and id, the item the SAH builds partition: 32 bytes, where
/// obvhs's `Bvh2Node` takes 48, and each level of the build streams every
/// item through binning and partition. The id rides in the corners' fourth
/// lanes, which `Vec3A` ignores, so each corner is one aligned load: 28
/// bits in the minimum's, 4 in the maximum's, each under a fixed exponent
/// so that the lanes hold normal floats (ids as raw bits would be
/// denormals, which made every min, max and add on them take the slow
/// path: the 10^7 build ran as slowly as with 48-byte items).
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(16))]
pub(crate) struct Leaf {
    lo: [f32; 4],
    hi: [f32; 4],
}

/// The exponent under which an id's bits ride (floats in [2, 2^33)).
const ID_EXPONENT: u32 = 0x4000_0000;
const ID_LOW: u32 = (1 << 28) - 1;

impl Leaf {
    pub fn new(b: Aabb, id: u32) -> Leaf {
        let low = f32::from_bits(ID_EXPONENT | (id & ID_LOW));
        let high = f32::from_bits(ID_EXPONENT | (id >> 28));
        Leaf {
            lo: [b.min.x, b.min.y, b.min.z, low],
            hi: [b.max.x, b.max.y, b.max.z, high],
        }
    }

    #[inline(always)]
    pub fn id(&self) -> u32 {
        (self.lo[3].to_bits() & ID_LOW) | ((self.hi[3].to_bits() & 0xf) << 28)
    }

    #[inline(always)]
    pub fn aabb(&self) -> Aabb {
        Aabb {
            min: Vec3A::from_vec4(Vec4::from_array(self.lo)),
            max: Vec3A::from_vec4(Vec4::from_array(self.hi)),
        }
    }

    /// As `Aabb::center`.
    #[inline(always)]
    pub fn center(&self) -> Vec3A {
        let b = self.aabb();
        (b.max + b.min) * 0.5
    }

    /// False for the empty box of an instance no ray can hit.
    pub fn hittable(&self) -> bool {
        self.lo[0] <= self.hi[0]
    }
}

/// A BVH whose leaf `k` (in `primitive_indices` order) is one of `leaves`
/// (its id kept in `primitive_indices`); sets of
/// at least `2 * sample` items are binned on a sample (`usize::MAX`:
/// never).
pub(crate) fn build(mut leaves: Vec<Leaf>, sample: usize) -> Bvh2 {
    let sample = sample.max(1);
    let n = leaves.len();
    let mut bvh = Bvh2::default();
    if n == 0 {
        return bvh;
    }
    // Uninitialised: every slot is written exactly once below (the root
    // here, each inner node's two children by `subtree`), so filling it
    // first would only add a serial pass over 2n nodes (640 MB at 10^7
    // instances, each page faulted in by one thread).
    let mut nodes: Vec<MaybeUninit<Bvh2Node>> = Vec::with_capacity(2 * n - 1);
    // SAFETY: MaybeUninit needs no initialisation; the capacity is there.
    unsafe { nodes.set_len(2 * n - 1) };
    let (root, rest) = nodes.split_at_mut(1);
    let cb = centre_bounds(&leaves);
    let (node, depth) = subtree(&mut leaves, cb, rest, 1, 0, sample);
    root[0].write(node);
    bvh.primitive_indices = leaves.iter().map(|l| l.id()).collect();
    let mut nodes = std::mem::ManuallyDrop::new(nodes);
    // SAFETY: all 2n - 1 slots are initialised (see above; `subtree` writes
    // the 2(m - 1) nodes of every m-item subtree), and MaybeUninit<T> has
    // T's layout, so the buffer is a valid Vec<Bvh2Node> of the same
    // length and capacity.
    bvh.nodes = unsafe {
        Vec::from_raw_parts(
            nodes.as_mut_ptr() as *mut Bvh2Node,
            nodes.len(),
            nodes.capacity(),
        )
    };
    bvh.max_depth = depth.max(obvhs::bvh2::DEFAULT_MAX_STACK_DEPTH);
    bvh
}

/// Builds over `items` (centroid bounds `cb`, global item offset `lo`),
/// writing the subtree's nodes below its root to `out` (global node indices
/// `base..`, length `2 * (items.len() - 1)`). Returns the subtree's root
/// node and depth.
fn subtree(
    items: &mut [Leaf],
    cb: Aabb,
    out: &mut [MaybeUninit<Bvh2Node>],
    base: usize,
    lo: usize,
    sample: usize,
) -> (Bvh2Node, usize) {
    let m = items.len();
    if m == 1 {
        return (Bvh2Node::new(items[0].aabb(), 1, lo as u32), 1);
    }
    let Split { left, cl, cr, .. } = split(items, cb, sample);
    let (l_items, r_items) = items.split_at_mut(left);
    let (pair, rest) = out.split_at_mut(2);
    let (l_out, r_out) = rest.split_at_mut(2 * (left - 1));
    let (l_base, r_base) = (base + 2, base + 2 + 2 * (left - 1));
    let ((l, dl), (r, dr)) = if m >= PARALLEL {
        rayon::join(
            || subtree(l_items, cl, l_out, l_base, lo, sample),
            || subtree(r_items, cr, r_out, r_base, lo + left, sample),
        )
    } else {
        (
            subtree(l_items, cl, l_out, l_base, lo, sample),
            subtree(r_items, cr, r_out, r_base, lo + left, sample),
        )
    };
    let aabb = l.aabb.union(&r.aabb);
    pair[0].write(l);
    pair[1].write(r);
    (Bvh2Node::new(aabb, 0, base as u32), 1 + dl.max(dr))
}

/// Item counts and boxes per bin, for the three axes at once.
#[derive(Clone, Copy)]
struct Bins {
    counts: [[u32; BINS]; 3],
    boxes: [[Aabb; BINS]; 3],
}

impl Bins {
    fn new() -> Bins {
        Bins {
            counts: [[0; BINS]; 3],
            boxes: [[Aabb::INVALID; BINS]; 3],
        }
    }

    /// Bins every `step`-th item of `items` from the first by centroid (one
    /// pass: each centroid once, all axes).
    fn filled(items: &[Leaf], step: usize, min: Vec3A, scale: Vec3A) -> Bins {
        let mut bins = Bins::new();
        for it in items.iter().step_by(step) {
            let b = bin3(it, min, scale);
            for (axis, &k) in b.iter().enumerate() {
                bins.counts[axis][k] += 1;
                bins.boxes[axis][k] = bins.boxes[axis][k].union(&it.aabb());
            }
        }
        bins
    }

    fn merge(mut self, o: &Bins) -> Bins {
        for axis in 0..3 {
            for k in 0..BINS {
                self.counts[axis][k] += o.counts[axis][k];
                self.boxes[axis][k] = self.boxes[axis][k].union(&o.boxes[axis][k]);
            }
        }
        self
    }
}

/// An item's bin on each axis.
#[inline(always)]
fn bin3(it: &Leaf, min: Vec3A, scale: Vec3A) -> [usize; 3] {
    let f = (it.center() - min) * scale;
    [
        (f.x as usize).min(BINS - 1),
        (f.y as usize).min(BINS - 1),
        (f.z as usize).min(BINS - 1),
    ]
}

/// The bounds of the items' centroids.
pub(super) fn centre_bounds(items: &[Leaf]) -> Aabb {
    let f = |c: &[Leaf]| {
        c.iter().fold(Aabb::INVALID, |mut a, it| {
            a.extend(it.center());
            a
        })
    };
    if items.len() >= PARALLEL_BINNING {
        use rayon::prelude::*;
        items
            .par_chunks(PARALLEL_BINNING / 2)
            .map(f)
            .reduce(|| Aabb::INVALID, |a, b| a.union(&b))
    } else {
        f(items)
    }
}

/// A set split in two: the left part is `items[..left]`.
pub(super) struct Split {
    /// 1..len.
    pub left: usize,
    /// The parts' centroid bounds.
    pub cl: Aabb,
    pub cr: Aabb,
    /// The parts' boxes.
    pub bl: Aabb,
    pub br: Aabb,
}

/// Partitions `items` (centroid bounds `cb`) by the best binned SAH plane
/// and returns both parts' sizes, centroid bounds and boxes (one pass
/// over each part after the partition). Falls
/// back to the median by index when all centroids coincide. Sets of at
/// least `2 * sample` items are binned on every `len / sample`-th item;
/// smaller ones of [`PARALLEL_BINNING`] or more in parallel chunks (the
/// sums are exact integer counts and box unions, so neither depends on the
/// thread count).
pub(super) fn split(items: &mut [Leaf], cb: Aabb, sample: usize) -> Split {
    let m = items.len();
    if m <= SMALL {
        return split_small(items, cb);
    }
    let ext = cb.max - cb.min;
    // Flat (or NaN) extent: nothing to split on that axis (scale 0 puts
    // every item in bin 0, and no plane is tried).
    let flat = |e: f32| e.is_nan() || e <= 0.0;
    let scale = Vec3A::new(
        if flat(ext.x) {
            0.0
        } else {
            BINS as f32 / ext.x
        },
        if flat(ext.y) {
            0.0
        } else {
            BINS as f32 / ext.y
        },
        if flat(ext.z) {
            0.0
        } else {
            BINS as f32 / ext.z
        },
    );
    let step = (m / sample).max(1);
    // The items binned: each nonempty bin holds at least one real item, so
    // a plane with binned items on both sides leaves no side empty.
    let binned = m.div_ceil(step);
    let bins = if step == 1 && m >= PARALLEL_BINNING {
        use rayon::prelude::*;
        items
            .par_chunks(PARALLEL_BINNING / 2)
            .map(|c| Bins::filled(c, 1, cb.min, scale))
            .reduce(Bins::new, |a, b| a.merge(&b))
    } else {
        Bins::filled(items, step, cb.min, scale)
    };
    let mut best = (f32::INFINITY, 0usize, 0usize); // cost, axis, bins left of the plane
    for axis in 0..3 {
        if flat(ext[axis]) {
            continue;
        }
        let (counts, boxes) = (&bins.counts[axis], &bins.boxes[axis]);
        // Right-to-left sweep, then left-to-right with the cost per plane.
        let mut right_area = [0.0f32; BINS];
        let mut acc = Aabb::INVALID;
        for k in (1..BINS).rev() {
            acc = acc.union(&boxes[k]);
            right_area[k] = acc.half_area();
        }
        let (mut acc, mut nl) = (Aabb::INVALID, 0usize);
        for k in 1..BINS {
            acc = acc.union(&boxes[k - 1]);
            nl += counts[k - 1] as usize;
            if nl == 0 || nl == binned {
                continue;
            }
            let cost = acc.half_area() * nl as f32 + right_area[k] * (binned - nl) as f32;
            if cost < best.0 {
                best = (cost, axis, k);
            }
        }
    }
    if !best.0.is_finite() {
        return halves(items, m / 2);
    }
    let (_, axis, k) = best;
    if m >= PARALLEL_PARTITION {
        partition_par(items, axis, cb.min[axis], scale[axis], k)
    } else {
        partition(items, axis, cb.min[axis], scale[axis], k)
    }
}

/// [`partition`] in parallel: each chunk on its own, then the right items
/// in front of the final boundary swapped with the left items behind it.
fn partition_par(items: &mut [Leaf], axis: usize, min: f32, scale: f32, k: usize) -> Split {
    use rayon::prelude::*;
    let parts: Vec<Split> = items
        .par_chunks_mut(PARTITION_CHUNK)
        .map(|c| partition(c, axis, min, scale, k))
        .collect();
    let left: usize = parts.iter().map(|p| p.left).sum();
    // Per chunk, its right items before `left` and its left items after.
    let (mut wrong_right, mut wrong_left) = (Vec::new(), Vec::new());
    for (c, p) in parts.iter().enumerate() {
        let start = c * PARTITION_CHUNK;
        let (mid, end) = (start + p.left, (start + PARTITION_CHUNK).min(items.len()));
        if start.max(left) < mid {
            wrong_left.push(start.max(left) - left..mid - left);
        }
        if mid < end.min(left) {
            wrong_right.push(mid..end.min(left));
        }
    }
    let (front, back) = items.split_at_mut(left);
    swap_ranges(front, &wrong_right, back, &wrong_left);
    let join = |f: fn(&Split) -> Aabb| parts.iter().fold(Aabb::INVALID, |a, p| a.union(&f(p)));
    Split {
        left,
        cl: join(|p| p.cl),
        cr: join(|p| p.cr),
        bl: join(|p| p.bl),
        br: join(|p| p.br),
    }
}

/// Swaps the items of `a`'s ranges with those of `b`'s, in order (both
/// lists hold the same number of items).
fn swap_ranges(
    a: &mut [Leaf],
    ra: &[std::ops::Range<usize>],
    b: &mut [Leaf],
    rb: &[std::ops::Range<usize>],
) {
    let (mut ia, mut ib) = (ra.iter().cloned(), rb.iter().cloned());
    let (mut x, mut y) = (ia.next(), ib.next());
    while let (Some(p), Some(q)) = (x.clone(), y.clone()) {
        let n = p.len().min(q.len());
        a[p.start..p.start + n].swap_with_slice(&mut b[q.start..q.start + n]);
        x = if n == p.len() {
            ia.next()
        } else {
            Some(p.start + n..p.end)
        };
        y = if n == q.len() {
            ib.next()
        } else {
            Some(q.start + n..q.end)
        };
    }
    debug_assert!(x.is_none() && y.is_none());
}

/// Partition of `items` by centroid bin on `axis` (as [`bin3`] computes
/// it: origin `min`, bins per unit `scale`): bins below `k` to the left.
/// Branch-free (Lomuto's, each item swapped with the first right one,
/// which moves one place on when the item goes left): a Hoare partition's
/// loop exits were mispredicted about once every two items. The parts'
/// bounds come after, one pass over each.
fn partition(items: &mut [Leaf], axis: usize, min: f32, scale: f32, k: usize) -> Split {
    let left_of = |c: Vec3A| ((((c[axis] - min) * scale) as usize).min(BINS - 1)) < k;
    let mut left = 0usize;
    for i in 0..items.len() {
        // The side from the item as loaded: `swap` and then reading it
        // back from its new place made the 10^7 build 1.3x slower.
        let item = items[i];
        let goes_left = left_of(item.center());
        items[i] = items[left];
        items[left] = item;
        left += goes_left as usize;
    }
    halves(items, left)
}

/// [`split`] for at most [`SMALL`] items: sorted along the longest centroid
/// axis, the plane between neighbours with the least SAH cost.
fn split_small(items: &mut [Leaf], cb: Aabb) -> Split {
    let m = items.len();
    let axis = cb.largest_axis();
    sort_along(items, axis);
    let mut right = [0.0f32; SMALL];
    let mut acc = Aabb::INVALID;
    for k in (1..m).rev() {
        acc = acc.union(&items[k].aabb());
        right[k] = acc.half_area();
    }
    let (mut best, mut at) = (f32::INFINITY, m / 2);
    let mut acc = Aabb::INVALID;
    for k in 1..m {
        acc = acc.union(&items[k - 1].aabb());
        let cost = acc.half_area() * k as f32 + right[k] * (m - k) as f32;
        if cost < best {
            (best, at) = (cost, k);
        }
    }
    halves(items, at)
}

/// Sorts at most [`SMALL`] items by centroid on `axis` (`f32::total_cmp`
/// order), then by id: on integer keys, each centroid computed once, then
/// the items moved once.
fn sort_along(items: &mut [Leaf], axis: usize) {
    let m = items.len();
    let mut keys = [(0u64, 0u32); SMALL];
    for (k, (key, it)) in keys.iter_mut().zip(items.iter()).enumerate() {
        let c = it.center()[axis].to_bits() as i32;
        // total_cmp's order as an unsigned integer
        let ordered = ((c ^ (((c >> 31) as u32) >> 1) as i32) as u32) ^ (1 << 31);
        *key = (((ordered as u64) << 32) | it.id() as u64, k as u32);
    }
    let keys = &mut keys[..m];
    keys.sort_unstable();
    // Uninitialised: clearing 2 KiB per small split showed in the profile.
    let mut moved = [MaybeUninit::<Leaf>::uninit(); SMALL];
    for (slot, &(_, k)) in moved.iter_mut().zip(keys.iter()) {
        slot.write(items[k as usize]);
    }
    for (item, slot) in items.iter_mut().zip(&moved) {
        // SAFETY: the first m slots were written just above (`keys` has m
        // entries), and `items` has m.
        *item = unsafe { slot.assume_init() };
    }
}

/// `items` split at `left`, with the parts' bounds.
fn halves(items: &[Leaf], left: usize) -> Split {
    let (l, r) = items.split_at(left);
    Split {
        left,
        cl: centre_bounds(l),
        cr: centre_bounds(r),
        bl: box_bounds(l),
        br: box_bounds(r),
    }
}

/// The union of the items' boxes.
pub(super) fn box_bounds(items: &[Leaf]) -> Aabb {
    if items.len() >= PARALLEL_BINNING {
        use rayon::prelude::*;
        items
            .par_chunks(PARALLEL_BINNING / 2)
            .map(|c| c.iter().fold(Aabb::INVALID, |a, it| a.union(&it.aabb())))
            .reduce(|| Aabb::INVALID, |a, b| a.union(&b))
    } else {
        items
            .iter()
            .fold(Aabb::INVALID, |a, it| a.union(&it.aabb()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// Sum of the inner nodes' surface areas over the root's.
    fn sah_cost(b: &Bvh2) -> f64 {
        let root = b.nodes[0].aabb.half_area() as f64;
        b.nodes
            .iter()
            .filter(|n| !n.is_leaf())
            .map(|n| n.aabb.half_area() as f64 / root)
            .sum()
    }

    /// Every item in exactly one leaf, every box the union of its children's,
    /// siblings adjacent, 2n - 1 nodes; and the same tree from 1 and 2 threads.
    #[test]
    fn sah_tree_is_well_formed_and_deterministic() {
        let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        // 100,000 also takes the parallel binning path (from 65,536) when
        // every item is binned.
        let mut costs = Vec::new();
        // 1.1 M also takes the parallel partition (from 2^20).
        for n in [1usize, 2, 3, 65, 1000, 20_000, 100_000, 1_100_000] {
            let leaves: Vec<Leaf> = (0..n)
                .map(|i| {
                    let c = Vec3A::new(
                        r.random_range(0.0..100.0),
                        r.random_range(0.0..5.0),
                        // some coincident centroids
                        if i % 7 == 0 {
                            1.0
                        } else {
                            r.random_range(0.0..100.0)
                        },
                    );
                    let e = Vec3A::splat(r.random_range(0.01..2.0));
                    Leaf::new(Aabb::new(c - e, c + e), (n - 1 - i) as u32)
                })
                .collect();
            // Every item binned, and a small sample (sampled binning).
            for sample in [usize::MAX, 1000] {
                // Explicit pools: the default one may have a single thread.
                let on = |threads: usize| {
                    rayon::ThreadPoolBuilder::new()
                        .num_threads(threads)
                        .build()
                        .unwrap()
                        .install(|| build(leaves.clone(), sample))
                };
                let bvh = on(4);
                assert_eq!(bvh.nodes.len(), 2 * n - 1);
                let mut seen = vec![0u32; n];
                let mut stack = vec![0usize];
                while let Some(i) = stack.pop() {
                    let node = &bvh.nodes[i];
                    if node.is_leaf() {
                        assert_eq!(node.prim_count, 1);
                        let id = bvh.primitive_indices[node.first_index as usize] as usize;
                        seen[id] += 1;
                        assert_eq!(node.aabb, leaves[n - 1 - id].aabb());
                    } else {
                        let (a, b) = (node.first_index as usize, node.first_index as usize + 1);
                        assert_eq!(node.aabb, bvh.nodes[a].aabb.union(&bvh.nodes[b].aabb));
                        stack.extend([a, b]);
                    }
                }
                assert!(seen.iter().all(|&k| k == 1), "n = {n}");
                let one = on(1);
                let key = |b: &Bvh2| -> Vec<(Aabb, u32, u32)> {
                    b.nodes
                        .iter()
                        .map(|n| (n.aabb, n.prim_count, n.first_index))
                        .collect()
                };
                assert_eq!(key(&one), key(&bvh));
                assert_eq!(one.primitive_indices, bvh.primitive_indices);
                costs.push(sah_cost(&bvh));
            }
            // The sample estimates the planes well: the tree's SAH cost
            // (inner-node areas over the root's) is within 3% of binning
            // every item.
            let (exact, sampled) = (costs[costs.len() - 2], costs[costs.len() - 1]);
            assert!(
                sampled <= 1.03 * exact + 1e-3,
                "n = {n}: SAH cost {sampled} sampled against {exact}"
            );
        }
    }
}
