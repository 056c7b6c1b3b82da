//! A top-down binned SAH build of a binary BVH over prebuilt leaf boxes
//! (Wald 2007, "On fast construction of SAH-based bounding volume
//! hierarchies"), in obvhs's `Bvh2` form so that obvhs's reinsertion and our
//! wide conversion take it as they take a PLOC tree.
//!
//! Each split tries 32 bins on all three centroid axes and keeps the plane
//! with the least `area(L) * n(L) + area(R) * n(R)` (sets of at most 64
//! items try every plane between sorted centroids); leaves hold one item.
//! Subtrees are built in parallel (rayon) into disjoint node ranges, so the
//! tree is the same whatever the thread count.

use obvhs::aabb::Aabb;
use obvhs::bvh2::{Bvh2, node::Bvh2Node};

const BINS: usize = 32;
/// Subtrees of at most this many items are split by a full sweep over
/// every plane between sorted centroids instead of by bins.
const SWEEP: usize = 64;
/// Subtrees at least this large are split off to another rayon task.
const PARALLEL: usize = 4096;

/// A BVH whose leaf `k` (in `primitive_indices` order) is one of `leaves`
/// (`first_index` = the item's id, kept in `primitive_indices`).
pub(crate) fn build(mut leaves: Vec<Bvh2Node>) -> Bvh2 {
    let n = leaves.len();
    let mut bvh = Bvh2::default();
    if n == 0 {
        return bvh;
    }
    let mut nodes = vec![Bvh2Node::new(Aabb::INVALID, 0, 0); 2 * n - 1];
    let (root, rest) = nodes.split_at_mut(1);
    let (node, depth) = subtree(&mut leaves, rest, 1, 0);
    root[0] = node;
    bvh.primitive_indices = leaves.iter().map(|l| l.first_index).collect();
    bvh.nodes = nodes;
    bvh.max_depth = depth.max(obvhs::bvh2::DEFAULT_MAX_STACK_DEPTH);
    bvh
}

/// Builds over `items` (global item offset `lo`), writing the subtree's
/// nodes below its root to `out` (global node indices `base..`, length
/// `2 * (items.len() - 1)`). Returns the subtree's root node and depth.
fn subtree(
    items: &mut [Bvh2Node],
    out: &mut [Bvh2Node],
    base: usize,
    lo: usize,
) -> (Bvh2Node, usize) {
    let m = items.len();
    if m == 1 {
        return (Bvh2Node::new(items[0].aabb, 1, lo as u32), 1);
    }
    let left = split(items);
    let (l_items, r_items) = items.split_at_mut(left);
    let (pair, rest) = out.split_at_mut(2);
    let (l_out, r_out) = rest.split_at_mut(2 * (left - 1));
    let (l_base, r_base) = (base + 2, base + 2 + 2 * (left - 1));
    let ((l, dl), (r, dr)) = if m >= PARALLEL {
        rayon::join(
            || subtree(l_items, l_out, l_base, lo),
            || subtree(r_items, r_out, r_base, lo + left),
        )
    } else {
        (
            subtree(l_items, l_out, l_base, lo),
            subtree(r_items, r_out, r_base, lo + left),
        )
    };
    let aabb = l.aabb.union(&r.aabb);
    pair[0] = l;
    pair[1] = r;
    (Bvh2Node::new(aabb, 0, base as u32), 1 + dl.max(dr))
}

/// Partitions `items` by the best binned SAH plane and returns the size of
/// the left part (1..len). Falls back to the median by index when all
/// centroids coincide.
fn split(items: &mut [Bvh2Node]) -> usize {
    let m = items.len();
    if m <= SWEEP {
        return sweep(items);
    }
    let cb = items.iter().fold(Aabb::INVALID, |mut a, it| {
        a.extend(it.aabb.center());
        a
    });
    let ext = cb.max - cb.min;
    let mut best = (f32::INFINITY, 0usize, 0usize); // cost, axis, bins left of the plane
    for axis in 0..3 {
        // Flat (or NaN) extent: nothing to split on this axis.
        if ext[axis].is_nan() || ext[axis] <= 0.0 {
            continue;
        }
        let scale = BINS as f32 / ext[axis];
        let bin = |it: &Bvh2Node| {
            (((it.aabb.center()[axis] - cb.min[axis]) * scale) as usize).min(BINS - 1)
        };
        let mut counts = [0usize; BINS];
        let mut boxes = [Aabb::INVALID; BINS];
        for it in items.iter() {
            let b = bin(it);
            counts[b] += 1;
            boxes[b] = boxes[b].union(&it.aabb);
        }
        // Right-to-left sweep, then left-to-right with the cost per plane.
        let mut right_area = [0.0f32; BINS];
        let (mut acc, mut _n) = (Aabb::INVALID, 0usize);
        for k in (1..BINS).rev() {
            acc = acc.union(&boxes[k]);
            _n += counts[k];
            right_area[k] = acc.half_area();
        }
        let (mut acc, mut nl) = (Aabb::INVALID, 0usize);
        for k in 1..BINS {
            acc = acc.union(&boxes[k - 1]);
            nl += counts[k - 1];
            if nl == 0 || nl == m {
                continue;
            }
            let cost = acc.half_area() * nl as f32 + right_area[k] * (m - nl) as f32;
            if cost < best.0 {
                best = (cost, axis, k);
            }
        }
    }
    if !best.0.is_finite() {
        return m / 2;
    }
    let (_, axis, k) = best;
    let scale = BINS as f32 / ext[axis];
    let goes_left = |it: &Bvh2Node| {
        ((((it.aabb.center()[axis] - cb.min[axis]) * scale) as usize).min(BINS - 1)) < k
    };
    // In-place partition (Hoare style).
    let (mut i, mut j) = (0usize, m);
    while i < j {
        if goes_left(&items[i]) {
            i += 1;
        } else {
            j -= 1;
            items.swap(i, j);
        }
    }
    i.clamp(1, m - 1)
}

/// The exact SAH split of a small set: on each axis, sorted by centroid,
/// every plane between neighbours. Leaves `items` in the chosen order.
fn sweep(items: &mut [Bvh2Node]) -> usize {
    let m = items.len();
    let mut best = (f32::INFINITY, 0usize, m / 2);
    let mut right = [0.0f32; SWEEP];
    for axis in 0..3 {
        items.sort_by(|a, b| a.aabb.center()[axis].total_cmp(&b.aabb.center()[axis]));
        let mut acc = Aabb::INVALID;
        for k in (1..m).rev() {
            acc = acc.union(&items[k].aabb);
            right[k] = acc.half_area();
        }
        let mut acc = Aabb::INVALID;
        for k in 1..m {
            acc = acc.union(&items[k - 1].aabb);
            let cost = acc.half_area() * k as f32 + right[k] * (m - k) as f32;
            if cost < best.0 {
                best = (cost, axis, k);
            }
        }
    }
    let (_, axis, k) = best;
    items.sort_by(|a, b| a.aabb.center()[axis].total_cmp(&b.aabb.center()[axis]));
    k
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3A;
    use rand::{RngExt, SeedableRng};

    /// Every item in exactly one leaf, every box the union of its children's,
    /// siblings adjacent, 2n - 1 nodes; and the same tree from 1 and 2 threads.
    #[test]
    fn sah_tree_is_well_formed_and_deterministic() {
        let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        for n in [1usize, 2, 3, 65, 1000, 20_000] {
            let leaves: Vec<Bvh2Node> = (0..n)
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
                    Bvh2Node::new(Aabb::new(c - e, c + e), 1, (n - 1 - i) as u32)
                })
                .collect();
            let bvh = build(leaves.clone());
            assert_eq!(bvh.nodes.len(), 2 * n - 1);
            let mut seen = vec![0u32; n];
            let mut stack = vec![0usize];
            while let Some(i) = stack.pop() {
                let node = &bvh.nodes[i];
                if node.is_leaf() {
                    assert_eq!(node.prim_count, 1);
                    let id = bvh.primitive_indices[node.first_index as usize] as usize;
                    seen[id] += 1;
                    assert_eq!(node.aabb, leaves[n - 1 - id].aabb);
                } else {
                    let (a, b) = (node.first_index as usize, node.first_index as usize + 1);
                    assert_eq!(node.aabb, bvh.nodes[a].aabb.union(&bvh.nodes[b].aabb));
                    stack.extend([a, b]);
                }
            }
            assert!(seen.iter().all(|&k| k == 1), "n = {n}");
            let one = rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .build()
                .unwrap()
                .install(|| build(leaves.clone()));
            let key = |b: &Bvh2| -> Vec<(Aabb, u32, u32)> {
                b.nodes
                    .iter()
                    .map(|n| (n.aabb, n.prim_count, n.first_index))
                    .collect()
            };
            assert_eq!(key(&one), key(&bvh));
            assert_eq!(one.primitive_indices, bvh.primitive_indices);
        }
    }
}
