//! The TLAS with one instance per leaf, built top-down straight into
//! 8-wide nodes from `accel::sah`'s binned SAH splits.
//!
//! [`wide::widen`] over [`sah::build`]'s binary tree opens, in each wide
//! node, the child of largest area until 8 children are there, and
//! flattens a child whose instances fit in the free slots. Here the same
//! choices are made on sets of instances as they are split: a set is split
//! only when it is opened, and a flattened set is never split. Since a
//! split depends only on its set (and the order its parent's partition left
//! it in), the tree is the one the binary build and the collapse give, node
//! for node, up to the order of a node's flattened leaves; without the
//! binary tree's 2n - 1 nodes (640 MB at 10^7 instances), the bottom-up
//! counts, and the splits of the sets below 8 instances (7 in 8 of all
//! binary splits).
//!
//! The top two wide levels' subtrees are built in parallel, each
//! breadth-first (a node's inner children next to each other), and joined
//! in order, so the tree is the same whatever the thread count.

use std::collections::VecDeque;

use obvhs::aabb::Aabb;
use rayon::prelude::*;

use super::sah::{self, Leaf, Split};
use super::wide::{self, QuantizedNode, WIDTH, Wide, WideNode};

/// Wide levels whose subtrees are built in parallel.
const PAR_LEVELS: usize = 2;

/// A wide child before conversion: its instances (one is a leaf), their
/// centroid bounds and box.
struct Set<'a> {
    items: &'a mut [Leaf],
    cb: Aabb,
    bb: Aabb,
}

impl<'a> Set<'a> {
    fn is_leaf(&self) -> bool {
        self.items.len() == 1
    }

    /// The child reference of a one-instance set: the instance id itself.
    fn leaf_ref(&self) -> u32 {
        wide::leaf_ref(self.items[0].id(), 1)
    }

    /// Splits by [`sah::split`] (at least two items).
    fn split(self, sample: usize) -> (Set<'a>, Set<'a>) {
        let Split {
            left,
            cl,
            cr,
            bl,
            br,
        } = sah::split(self.items, self.cb, sample);
        let (l, r) = self.items.split_at_mut(left);
        (
            Set {
                items: l,
                cb: cl,
                bb: bl,
            },
            Set {
                items: r,
                cb: cr,
                bb: br,
            },
        )
    }

    fn empty() -> Set<'a> {
        Set {
            items: &mut [],
            cb: Aabb::INVALID,
            bb: Aabb::INVALID,
        }
    }
}

/// The TLAS over `leaves` (one instance each), each
/// leaf reference the instance id; sets of at least `2 * sample` items are
/// binned on a sample, as in [`sah::build`].
pub(crate) fn build(mut leaves: Vec<Leaf>, sample: usize) -> Wide<QuantizedNode> {
    let sample = sample.max(1);
    if leaves.is_empty() {
        return Wide::default();
    }
    let cb = sah::centre_bounds(&leaves);
    let bb = sah::box_bounds(&leaves);
    let root = Set {
        items: &mut leaves,
        cb,
        bb,
    };
    let part = if root.is_leaf() {
        let only = [(root.bb, root.leaf_ref())];
        Part {
            nodes: vec![QuantizedNode::from_children(&only)],
            depth: 0,
        }
    } else {
        part_par(root, 0, sample)
    };
    Wide {
        nodes: part.nodes,
        stack_needed: (WIDTH - 1) * (part.depth + 1),
    }
}

/// A built subtree: its nodes (root first, indices local to it) and the
/// depth of its deepest node below the root.
struct Part {
    nodes: Vec<QuantizedNode>,
    depth: usize,
}

/// The children of a wide node over `set` (at least two items), into
/// `kids`: split in two, then, as [`wide::widen`] chooses, repeatedly
/// flatten the largest inner child whose items fit the free slots, else
/// split the largest child of more than 8 items, while a slot is free.
fn kids_of<'a>(set: Set<'a>, sample: usize, kids: &mut Vec<Set<'a>>) {
    kids.clear();
    let (l, r) = set.split(sample);
    kids.push(l);
    kids.push(r);
    loop {
        let free = WIDTH - kids.len();
        let (mut small, mut big) = (usize::MAX, usize::MAX);
        let (mut small_area, mut big_area) = (f32::NEG_INFINITY, f32::NEG_INFINITY);
        for (i, k) in kids.iter().enumerate() {
            if k.is_leaf() {
                continue;
            }
            let (w, area) = (k.items.len(), k.bb.half_area());
            if w <= free + 1 {
                if area > small_area {
                    (small, small_area) = (i, area);
                }
            } else if w > WIDTH && free > 0 && area > big_area {
                (big, big_area) = (i, area);
            }
        }
        if small != usize::MAX {
            let k = kids.swap_remove(small);
            for it in k.items.chunks_mut(1) {
                let bb = it[0].aabb();
                kids.push(Set {
                    items: it,
                    cb: Aabb::INVALID,
                    bb,
                });
            }
        } else if big != usize::MAX {
            let k = std::mem::replace(&mut kids[big], Set::empty());
            let (l, r) = k.split(sample);
            kids[big] = l;
            kids.push(r);
        } else {
            break;
        }
    }
    debug_assert!(kids.len() <= WIDTH);
}

/// The subtree at `set`; below [`PAR_LEVELS`] its inner children's
/// subtrees are built in parallel and appended in child order.
fn part_par(set: Set, level: usize, sample: usize) -> Part {
    if level >= PAR_LEVELS {
        return part_seq(set, sample);
    }
    let mut kids = Vec::with_capacity(WIDTH);
    kids_of(set, sample, &mut kids);
    let heads: Vec<(Aabb, Option<u32>)> = kids
        .iter()
        .map(|k| (k.bb, k.is_leaf().then(|| k.leaf_ref())))
        .collect();
    let parts: Vec<Option<Part>> = kids
        .into_par_iter()
        .map(|k| (!k.is_leaf()).then(|| part_par(k, level + 1, sample)))
        .collect();
    let total = 1 + parts.iter().flatten().map(|p| p.nodes.len()).sum::<usize>();
    let mut out = Part {
        nodes: Vec::with_capacity(total),
        depth: 0,
    };
    out.nodes.push(<QuantizedNode as WideNode>::empty());
    let mut refs = Vec::with_capacity(WIDTH);
    for ((bb, leaf), part) in heads.into_iter().zip(parts) {
        let r = match (leaf, part) {
            (Some(r), _) => r,
            (None, Some(p)) => {
                let off = out.nodes.len() as u32;
                out.nodes.extend(p.nodes.into_iter().map(|mut n| {
                    let valid = n.valid();
                    for (k, c) in n.child.iter_mut().enumerate() {
                        if valid & (1 << k) != 0 {
                            *c = wide::shift(*c, off, 0);
                        }
                    }
                    n
                }));
                out.depth = out.depth.max(p.depth + 1);
                off
            }
            (None, None) => unreachable!("an inner child has a part"),
        };
        refs.push((bb, r));
    }
    out.nodes[0] = QuantizedNode::from_children(&refs);
    out
}

/// Breadth-first build of the subtree at `set` (at least two items): a
/// node's inner children end up next to each other.
fn part_seq(set: Set, sample: usize) -> Part {
    let mut out = Part {
        nodes: vec![<QuantizedNode as WideNode>::empty()],
        depth: 0,
    };
    let mut queue = VecDeque::new();
    queue.push_back((set, 0usize, 0usize));
    let mut kids = Vec::with_capacity(WIDTH);
    let mut refs = Vec::with_capacity(WIDTH);
    while let Some((set, slot, depth)) = queue.pop_front() {
        out.depth = out.depth.max(depth);
        kids_of(set, sample, &mut kids);
        refs.clear();
        for k in kids.drain(..) {
            let bb = k.bb;
            let r = if k.is_leaf() {
                k.leaf_ref()
            } else {
                let idx = out.nodes.len();
                out.nodes.push(<QuantizedNode as WideNode>::empty());
                queue.push_back((k, idx, depth + 1));
                idx as u32
            };
            refs.push((bb, r));
        }
        out.nodes[slot] = QuantizedNode::from_children(&refs);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3A;
    use rand::{RngExt, SeedableRng};

    /// A node's children as (planes, reference), sorted: the order of a
    /// node's flattened leaves is the one thing the two builds may differ in.
    fn children(n: &QuantizedNode) -> (Vec<u32>, Vec<([u8; 6], u32)>) {
        let head = [n.origin, n.scale]
            .concat()
            .iter()
            .map(|f| f.to_bits())
            .collect();
        let mut kids: Vec<([u8; 6], u32)> = (0..WIDTH)
            .filter(|&k| n.child[k] != u32::MAX)
            .map(|k| (std::array::from_fn(|p| n.q[p][k]), n.child[k]))
            .collect();
        kids.sort_unstable();
        (head, kids)
    }

    /// Random boxes, some with coincident centroids on one axis.
    fn leaves(n: usize, seed: u64) -> Vec<Leaf> {
        let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
        (0..n)
            .map(|i| {
                let z = if i % 7 == 0 {
                    1.0
                } else {
                    r.random_range(0.0..100.0)
                };
                let c = Vec3A::new(r.random_range(0.0..100.0), r.random_range(0.0..5.0), z);
                let e = Vec3A::splat(r.random_range(0.01..2.0));
                Leaf::new(Aabb::new(c - e, c + e), (n - 1 - i) as u32)
            })
            .collect()
    }

    /// The direct build gives the binary SAH build's tree collapsed by
    /// `wide::widen` (one instance per leaf), node for node, and the same
    /// nodes from 1 and 4 threads.
    #[test]
    fn direct_tree_is_the_collapsed_binary_tree() {
        // 1.1 M also takes the parallel partition (from 2^20).
        for n in [1usize, 2, 3, 9, 17, 100, 5000, 70_000, 1_100_000] {
            for sample in [usize::MAX, 1000] {
                let items = leaves(n, n as u64);
                let on = |threads: usize, f: &(dyn Fn() -> Wide<QuantizedNode> + Sync)| {
                    rayon::ThreadPoolBuilder::new()
                        .num_threads(threads)
                        .build()
                        .unwrap()
                        .install(f)
                };
                let direct = on(4, &|| build(items.clone(), sample));
                let one = on(1, &|| build(items.clone(), sample));
                assert_eq!(direct.nodes, one.nodes, "n = {n}: thread count");
                let binary = sah::build(items.clone(), sample);
                let (collapsed, ids) =
                    wide::widen::<QuantizedNode, u32>(&binary, 1, |p, _| wide::leaf_ref(p[0], 1));
                assert!(ids.is_empty());
                assert_eq!(direct.nodes.len(), collapsed.nodes.len(), "n = {n}");
                assert_eq!(direct.stack_needed, collapsed.stack_needed, "n = {n}");
                for (a, b) in direct.nodes.iter().zip(&collapsed.nodes) {
                    assert_eq!(children(a), children(b), "n = {n}, sample {sample}");
                }
                // Every instance in exactly one leaf.
                let mut seen = vec![0u32; n];
                for node in &direct.nodes {
                    for &c in node.child.iter().filter(|&&c| c != u32::MAX) {
                        if wide::is_leaf(c) {
                            let (id, count) = wide::leaf_range(c);
                            assert_eq!(count, 1);
                            seen[id as usize] += 1;
                        }
                    }
                }
                assert!(seen.iter().all(|&k| k == 1), "n = {n}");
            }
        }
    }
}
