//! The wide BVH layout both levels are traversed in.
//!
//! A binary BVH (obvhs, or `sah.rs` for a large TLAS) is collapsed into
//! 8-wide nodes: for a BLAS by an SAH-optimal dynamic program
//! ([`widen_sah`]), for the TLAS by repeatedly opening the child with the
//! largest surface area ([`widen`]). BLAS nodes keep full-precision boxes
//! ([`FloatNode`]); TLAS nodes ([`QuantizedNode`]) quantise each child box to 8 bits per
//! plane against the node's own box, with a power-of-two step per axis.
//! One node is 104 bytes, 8-byte aligned; the 72 bytes the box test reads
//! come first and span at most two cache lines:
//!
//! | bytes | field |
//! |---|---|
//! | 0..12 | `origin`: the node box's minimum corner (f32 x3) |
//! | 12..24 | `scale`: per-axis step, a power of two (f32 x3) |
//! | 24..72 | `q[plane][child]`: planes lo_x hi_x lo_y hi_y lo_z hi_z (u8 x8 each) |
//! | 72..104 | `child[k]`: a [`ChildRef`], `u32::MAX` for an unused slot |
//!
//! The step is stored as a float, not as an exponent byte: the test then
//! broadcasts it straight from memory, where decoding an exponent put four
//! more instructions on the path from the node's load to its child mask
//! (1.01-1.05x on the bench forest for 0.8 more bytes per instance).
//!
//! Quantised boxes are conservative: `origin + q_lo*scale <= min` and
//! `origin + q_hi*scale >= max` hold in f32.
//!
//! A child reference is a `u32`: bit 31 clear is an inner node index; bit
//! 31 set is a leaf with bits 28..31 = count-1 (1..=8) and bits 0..28 = the
//! first item (a triangle block in a BLAS, a slot of the instance-index array
//! in the TLAS).

use obvhs::{aabb::Aabb, bvh2::Bvh2};

pub(crate) const WIDTH: usize = 8;
pub(crate) const LEAF_BIT: u32 = 1 << 31;
pub(crate) const MAX_LEAF_ITEMS: u32 = 8;
pub(crate) const MAX_FIRST: u32 = (1 << 28) - 1;
/// Traversal stack entries kept on the machine stack; deeper trees use a
/// heap stack sized from their depth.
pub(crate) const INLINE_STACK: usize = 256;

#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(8))]
pub(crate) struct QuantizedNode {
    pub origin: [f32; 3],
    /// Per-axis step, a power of two.
    pub scale: [f32; 3],
    pub q: [[u8; WIDTH]; 6],
    /// `u32::MAX` for an unused slot.
    pub child: [u32; WIDTH],
}

const _: () = assert!(std::mem::size_of::<QuantizedNode>() == 104);

impl QuantizedNode {
    /// Bit k set when child slot k is used.
    #[inline(always)]
    pub fn valid(&self) -> u8 {
        used_slots(&self.child)
    }
}

/// Bit k set when child reference k is not `u32::MAX`, the unused-slot
/// mark of both node layouts.
#[inline(always)]
pub(crate) fn used_slots(child: &[u32; WIDTH]) -> u8 {
    let mut v = 0;
    for (k, &c) in child.iter().enumerate() {
        v |= ((c != u32::MAX) as u8) << k;
    }
    v
}

#[inline(always)]
pub(crate) fn is_leaf(r: u32) -> bool {
    r & LEAF_BIT != 0
}

#[inline(always)]
pub(crate) fn leaf_range(r: u32) -> (u32, u32) {
    (r & MAX_FIRST, ((r >> 28) & 7) + 1)
}

#[inline(always)]
pub(crate) fn leaf_ref(first: u32, count: u32) -> u32 {
    debug_assert!((1..=MAX_LEAF_ITEMS).contains(&count) && first <= MAX_FIRST);
    LEAF_BIT | ((count - 1) << 28) | first
}

#[inline(always)]
pub(crate) fn exp2i(e: i8) -> f32 {
    f32::from_bits(((e as i32 + 127) as u32) << 23)
}

/// A wide tree: its nodes (root at 0, none when empty) and the stack depth
/// traversal needs. `N` is the node layout: quantised [`QuantizedNode`] (the TLAS,
/// where bytes per instance count) or full-precision [`FloatNode`] (BLAS, where
/// a few hundred kilobytes buy tighter boxes and a shorter test).
#[derive(Clone, Debug)]
pub(crate) struct Wide<N = QuantizedNode> {
    pub nodes: Vec<N>,
    /// Traversal stack entries needed: at most 7 pending per inner level.
    pub stack_needed: usize,
}

impl<N> Default for Wide<N> {
    fn default() -> Self {
        Wide {
            nodes: Vec::new(),
            stack_needed: 0,
        }
    }
}

/// What `widen` needs of a node layout.
pub(crate) trait WideNode: Copy + Send {
    fn empty() -> Self;
    /// A node over (child box, child reference) pairs, at most 8.
    fn from_children(children: &[(Aabb, u32)]) -> Self;
    fn valid(&self) -> u8;
    fn child_mut(&mut self, k: usize) -> &mut u32;
    /// Child `k`'s box (conservative).
    fn child_box(&self, k: usize) -> Aabb;
}

impl WideNode for QuantizedNode {
    fn empty() -> Self {
        QuantizedNode::empty()
    }
    fn from_children(children: &[(Aabb, u32)]) -> Self {
        QuantizedNode::quantise(children)
    }
    fn valid(&self) -> u8 {
        QuantizedNode::valid(self)
    }
    fn child_mut(&mut self, k: usize) -> &mut u32 {
        &mut self.child[k]
    }
    fn child_box(&self, k: usize) -> Aabb {
        QuantizedNode::child_box(self, k)
    }
}

/// A full-precision 8-wide node, 224 bytes (32-byte aligned): child boxes
/// as planes `b[plane][child]` (lo_x hi_x lo_y hi_y lo_z hi_z, f32), then
/// the child references. An unused slot has an empty box (lo = +inf,
/// hi = -inf), which no ray enters, and reference `u32::MAX`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(32))]
pub(crate) struct FloatNode {
    pub b: [[f32; WIDTH]; 6],
    pub child: [u32; WIDTH],
}

const _: () = assert!(std::mem::size_of::<FloatNode>() == 224);

impl WideNode for FloatNode {
    fn empty() -> Self {
        let mut b = [[0.0f32; WIDTH]; 6];
        for (p, plane) in b.iter_mut().enumerate() {
            *plane = [if p % 2 == 0 {
                f32::INFINITY
            } else {
                f32::NEG_INFINITY
            }; WIDTH];
        }
        FloatNode {
            b,
            child: [u32::MAX; WIDTH],
        }
    }
    fn from_children(children: &[(Aabb, u32)]) -> Self {
        let mut n = FloatNode::empty();
        for (k, (bx, r)) in children.iter().enumerate() {
            for axis in 0..3 {
                n.b[2 * axis][k] = bx.min[axis];
                n.b[2 * axis + 1][k] = bx.max[axis];
            }
            n.child[k] = *r;
        }
        n
    }
    fn valid(&self) -> u8 {
        used_slots(&self.child)
    }
    fn child_mut(&mut self, k: usize) -> &mut u32 {
        &mut self.child[k]
    }
    fn child_box(&self, k: usize) -> Aabb {
        let mut b = Aabb::INVALID;
        for axis in 0..3 {
            b.min[axis] = self.b[2 * axis][k];
            b.max[axis] = self.b[2 * axis + 1][k];
        }
        b
    }
}

impl QuantizedNode {
    fn empty() -> QuantizedNode {
        let mut q = [[0u8; WIDTH]; 6];
        for (p, plane) in q.iter_mut().enumerate() {
            // inverted box: lo = 255, hi = 0
            *plane = [if p % 2 == 0 { 255 } else { 0 }; WIDTH];
        }
        QuantizedNode {
            origin: [0.0; 3],
            scale: [0.0; 3],
            q,
            child: [u32::MAX; WIDTH],
        }
    }

    /// Fills the node from its children's boxes and references.
    fn quantise(children: &[(Aabb, u32)]) -> QuantizedNode {
        let mut n = QuantizedNode::empty();
        let bounds = children.iter().fold(Aabb::INVALID, |a, (b, _)| a.union(b));
        for axis in 0..3 {
            let lo = bounds.min[axis];
            let hi = bounds.max[axis];
            let x = (hi - lo).max(0.0) / 255.0;
            // ceil(log2(x)) from the float's bits (x normal or zero)
            let bits = x.to_bits();
            let mut e: i32 = if x >= f32::MIN_POSITIVE {
                ((bits >> 23) as i32 - 127 + (bits & 0x7f_ffff != 0) as i32).clamp(-126, 127)
            } else {
                -126
            };
            // Make sure the top of the range covers the box in f32.
            while e < 127 && lo + 255.0 * exp2i(e as i8) < hi {
                e += 1;
            }
            n.origin[axis] = lo;
            let s = exp2i(e as i8);
            n.scale[axis] = s;
            let inv_s = 1.0 / s; // exact: a power of two
            for (k, (b, _)) in children.iter().enumerate() {
                let mut ql = ((b.min[axis] - lo) * inv_s).floor().clamp(0.0, 255.0) as u32;
                let mut qh = ((b.max[axis] - lo) * inv_s).ceil().clamp(0.0, 255.0) as u32;
                // Conservative in f32 as traversal evaluates it.
                while ql > 0 && lo + ql as f32 * s > b.min[axis] {
                    ql -= 1;
                }
                while qh < 255 && lo + qh as f32 * s < b.max[axis] {
                    qh += 1;
                }
                n.q[2 * axis][k] = ql as u8;
                n.q[2 * axis + 1][k] = qh as u8;
            }
        }
        for (k, (_, r)) in children.iter().enumerate() {
            n.child[k] = *r;
        }
        n
    }

    /// Dequantised box of child `k` (tests and bounds).
    pub fn child_box(&self, k: usize) -> Aabb {
        let mut b = Aabb::INVALID;
        for axis in 0..3 {
            let s = self.scale[axis];
            b.min[axis] = self.origin[axis] + self.q[2 * axis][k] as f32 * s;
            b.max[axis] = self.origin[axis] + self.q[2 * axis + 1][k] as f32 * s;
        }
        b
    }
}

/// Collapses a binary obvhs tree into the wide layout. `emit_leaf` gets a
/// Bvh2 leaf's primitive indices, appends the leaf's items (triangle blocks,
/// instance indices) to the vector it is given and returns the leaf's child
/// reference relative to that vector. Returns the tree and the items.
///
/// Each wide node opens its largest inner child until it has 8 children
/// (top-down, by surface area).
///
/// The top two levels' subtrees are converted in parallel and concatenated
/// (indices shifted), so a 10^7-instance TLAS converts on all threads.
///
/// With `group > 0`, every binary subtree of at most `group` primitives
/// becomes one leaf (its primitives in tree order): the TLAS is built with
/// one instance per obvhs leaf and grouped here, which is much cheaper at
/// 10^7 instances than obvhs's SAH collapse and, for instances, as good
/// (entering an instance costs far more than a box test, so leaves stay
/// as small as the byte budget allows).
pub(crate) fn widen<N: WideNode, T: Send>(
    bvh: &Bvh2,
    group: u32,
    emit_leaf: impl Fn(&[u32], &mut Vec<T>) -> u32 + Sync,
) -> (Wide<N>, Vec<T>) {
    widen_with(bvh, group, None, emit_leaf)
}

/// [`widen`] with the wide nodes' children and the leaves chosen by the
/// SAH-optimal collapse of [`SahCollapse`] (subtrees of at most
/// `max_leaf` primitives may become leaves).
pub(crate) fn widen_sah<N: WideNode, T: Send>(
    bvh: &Bvh2,
    max_leaf: u32,
    emit_leaf: impl Fn(&[u32], &mut Vec<T>) -> u32 + Sync,
) -> (Wide<N>, Vec<T>) {
    let dp = (!bvh.nodes.is_empty()).then(|| SahCollapse::new(bvh, max_leaf));
    widen_with(bvh, 0, dp.as_ref(), emit_leaf)
}

fn widen_with<N: WideNode, T: Send>(
    bvh: &Bvh2,
    group: u32,
    dp: Option<&SahCollapse>,
    emit_leaf: impl Fn(&[u32], &mut Vec<T>) -> u32 + Sync,
) -> (Wide<N>, Vec<T>) {
    if bvh.nodes.is_empty() {
        return (Wide::default(), Vec::new());
    }
    // The SAH collapse decides the children itself: no greedy counts.
    let (counts, below) = match dp {
        Some(_) => Default::default(),
        None => bottom_up(bvh, group),
    };
    let cx = Cx {
        bvh,
        counts: &counts,
        below: &below,
        group,
        dp,
        emit: &emit_leaf,
    };
    let part = cx.part_par(0, 0);
    (
        Wide {
            nodes: part.nodes,
            stack_needed: (WIDTH - 1) * (part.depth + 1),
        },
        part.items,
    )
}

const PAR_LEVELS: usize = 2;

/// A converted subtree: its nodes (root first) and items, with indices local to it.
struct Part<N, T> {
    nodes: Vec<N>,
    items: Vec<T>,
    /// Depth of its deepest node below its root.
    depth: usize,
}

struct Cx<'a, F> {
    bvh: &'a Bvh2,
    /// Primitives below each binary node, saturated at `group + 1` (empty
    /// when not grouping).
    counts: &'a [u8],
    /// Wide leaves below each binary node, saturated at `WIDTH + 1`.
    below: &'a [u8],
    group: u32,
    dp: Option<&'a SahCollapse>,
    emit: &'a F,
}

impl<F> Cx<'_, F> {
    /// Whether binary node `c` becomes a wide leaf.
    #[inline]
    fn is_wide_leaf(&self, c: u32) -> bool {
        self.bvh.nodes[c as usize].is_leaf()
            || (self.group > 0 && (self.counts[c as usize] as u32) <= self.group)
            || self.dp.is_some_and(|d| d.leaf[c as usize])
    }

    /// Emits binary node `c` (a wide leaf) into `items`.
    fn emit_leaf<T>(
        &self,
        c: u32,
        items: &mut Vec<T>,
        prims: &mut Vec<u32>,
        todo: &mut Vec<u32>,
    ) -> u32
    where
        F: Fn(&[u32], &mut Vec<T>) -> u32,
    {
        let bvh = self.bvh;
        let n = &bvh.nodes[c as usize];
        if n.is_leaf() {
            let first = n.first_index as usize;
            return (self.emit)(
                &bvh.primitive_indices[first..first + n.prim_count as usize],
                items,
            );
        }
        prims.clear();
        todo.clear();
        todo.push(c);
        while let Some(v) = todo.pop() {
            let vn = &bvh.nodes[v as usize];
            if vn.is_leaf() {
                let first = vn.first_index as usize;
                prims.extend_from_slice(
                    &bvh.primitive_indices[first..first + vn.prim_count as usize],
                );
            } else {
                todo.push(vn.first_index + 1);
                todo.push(vn.first_index);
            }
        }
        (self.emit)(prims, items)
    }

    /// The binary nodes that become the wide children of binary node `b`.
    fn kids(&self, b: u32, kids: &mut Vec<u32>, todo: &mut Vec<u32>) {
        let bvh = self.bvh;
        kids.clear();
        let root = &bvh.nodes[b as usize];
        if self.is_wide_leaf(b) {
            kids.push(b);
        } else if let Some(dp) = self.dp {
            let k = dp.choice[b as usize][WIDTH] as usize;
            dp.expand(bvh, root.first_index, k, kids);
            dp.expand(bvh, root.first_index + 1, WIDTH - k, kids);
        } else {
            // Top-down: a child whose whole subtree fits in the free slots
            // is flattened into this node (so small subtrees do not become
            // nodes of two or three children); otherwise the largest child
            // of more than WIDTH wide leaves is opened.
            kids.push(root.first_index);
            kids.push(root.first_index + 1);
            // Per kid: its surface area, or -1 for a wide leaf (never opened).
            let mut area = [0.0f32; WIDTH];
            let area_of = |k: u32| {
                if self.is_wide_leaf(k) {
                    -1.0
                } else {
                    bvh.nodes[k as usize].aabb().half_area()
                }
            };
            area[0] = area_of(kids[0]);
            area[1] = area_of(kids[1]);
            loop {
                let free = WIDTH - kids.len();
                let (mut small, mut big) = (usize::MAX, usize::MAX);
                let (mut small_area, mut big_area) = (f32::NEG_INFINITY, f32::NEG_INFINITY);
                for (i, &k) in kids.iter().enumerate() {
                    if area[i] < 0.0 {
                        continue;
                    }
                    let w = self.below[k as usize] as usize;
                    if w <= free + 1 {
                        if area[i] > small_area {
                            (small, small_area) = (i, area[i]);
                        }
                    } else if w > WIDTH && free > 0 && area[i] > big_area {
                        (big, big_area) = (i, area[i]);
                    }
                }
                if small != usize::MAX {
                    let last = kids.len() - 1;
                    let k = kids.swap_remove(small);
                    area[small] = area[last];
                    todo.clear();
                    todo.push(k);
                    while let Some(c) = todo.pop() {
                        if self.is_wide_leaf(c) {
                            area[kids.len()] = -1.0;
                            kids.push(c);
                        } else {
                            let cn = &bvh.nodes[c as usize];
                            todo.push(cn.first_index + 1);
                            todo.push(cn.first_index);
                        }
                    }
                } else if big != usize::MAX {
                    let c = bvh.nodes[kids[big] as usize].first_index;
                    kids[big] = c;
                    area[big] = area_of(c);
                    area[kids.len()] = area_of(c + 1);
                    kids.push(c + 1);
                } else {
                    break;
                }
            }
        }
        debug_assert!(kids.len() <= WIDTH);
    }

    fn part_par<N: WideNode, T: Send>(&self, b: u32, level: usize) -> Part<N, T>
    where
        F: Fn(&[u32], &mut Vec<T>) -> u32 + Sync,
    {
        if level >= PAR_LEVELS {
            return self.part_seq(b);
        }
        use rayon::prelude::*;
        let (mut kids, mut todo) = (Vec::new(), Vec::new());
        self.kids(b, &mut kids, &mut todo);
        let parts: Vec<Option<Part<N, T>>> = kids
            .par_iter()
            .map(|&c| (!self.is_wide_leaf(c)).then(|| self.part_par(c, level + 1)))
            .collect();
        let (mut prims, mut todo) = (Vec::new(), Vec::new());
        // Sized once: growing by doubling copied the TLAS up to twice more
        // at 10^7 instances and touched fresh pages each time.
        let (node_total, item_total) = parts.iter().flatten().fold((1, WIDTH), |(n, i), p| {
            (n + p.nodes.len(), i + p.items.len())
        });
        let mut out = Part {
            nodes: Vec::with_capacity(node_total),
            items: Vec::with_capacity(item_total),
            depth: 0,
        };
        out.nodes.push(N::empty());
        let mut refs: Vec<(Aabb, u32)> = Vec::with_capacity(WIDTH);
        for (&c, part) in kids.iter().zip(parts) {
            let n = &self.bvh.nodes[c as usize];
            let r = match part {
                None => self.emit_leaf(c, &mut out.items, &mut prims, &mut todo),
                Some(p) => {
                    let (node_off, item_off) = (out.nodes.len() as u32, out.items.len() as u32);
                    out.nodes.extend(p.nodes.into_iter().map(|mut node| {
                        let valid = node.valid();
                        for k in 0..WIDTH {
                            if valid & (1 << k) != 0 {
                                let c = node.child_mut(k);
                                *c = shift(*c, node_off, item_off);
                            }
                        }
                        node
                    }));
                    out.items.extend(p.items);
                    out.depth = out.depth.max(p.depth + 1);
                    node_off
                }
            };
            refs.push((*n.aabb(), r));
        }
        out.nodes[0] = N::from_children(&refs);
        out
    }

    /// Breadth-first conversion of the subtree at `b`; children of one wide
    /// node end up next to each other.
    fn part_seq<N: WideNode, T>(&self, b: u32) -> Part<N, T>
    where
        F: Fn(&[u32], &mut Vec<T>) -> u32,
    {
        let bvh = self.bvh;
        let mut out = Part {
            nodes: vec![N::empty()],
            items: Vec::new(),
            depth: 0,
        };
        let mut queue = std::collections::VecDeque::new();
        queue.push_back((b, 0usize, 0usize));
        let (mut kids, mut todo) = (Vec::with_capacity(WIDTH), Vec::with_capacity(2 * WIDTH));
        let mut prims = Vec::new();
        let mut refs: Vec<(Aabb, u32)> = Vec::with_capacity(WIDTH);
        while let Some((b, slot, depth)) = queue.pop_front() {
            out.depth = out.depth.max(depth);
            self.kids(b, &mut kids, &mut todo);
            refs.clear();
            for &c in &kids {
                let n = &bvh.nodes[c as usize];
                let r = if self.is_wide_leaf(c) {
                    self.emit_leaf(c, &mut out.items, &mut prims, &mut todo)
                } else {
                    let idx = out.nodes.len();
                    out.nodes.push(N::empty());
                    queue.push_back((c, idx, depth + 1));
                    idx as u32
                };
                refs.push((*n.aabb(), r));
            }
            out.nodes[slot] = N::from_children(&refs);
        }
        out
    }
}

/// A child reference moved into a larger array.
pub(crate) fn shift(r: u32, node_off: u32, item_off: u32) -> u32 {
    if is_leaf(r) {
        let (first, count) = leaf_range(r);
        let first = first + item_off;
        assert!(first <= MAX_FIRST, "more than 2^28 leaf items");
        leaf_ref(first, count)
    } else {
        r + node_off
    }
}

/// One bottom-up pass over the binary tree (post-order; the top levels
/// in parallel): per node the primitives below it, saturated at
/// `group + 1` (when grouping; else empty) and the wide leaves below it
/// saturated at `WIDTH + 1`.
fn bottom_up(bvh: &Bvh2, group: u32) -> (Vec<u8>, Vec<u8>) {
    use std::sync::atomic::{AtomicU8, Ordering::Relaxed};
    // Saturated counts fit a byte: group is at most MAX_LEAF_ITEMS.
    let cap = (group + 1).min(u8::MAX as u32) as u8;
    let n = bvh.nodes.len();
    let counts: Vec<AtomicU8> = (0..if group > 0 { n } else { 0 })
        .map(|_| AtomicU8::new(0))
        .collect();
    let below: Vec<AtomicU8> = (0..n).map(|_| AtomicU8::new(1)).collect();
    let wide_leaf = |c: usize| {
        bvh.nodes[c].is_leaf() || (group > 0 && (counts[c].load(Relaxed) as u32) <= group)
    };
    let visit = |v: u32| {
        let node = &bvh.nodes[v as usize];
        if group > 0 {
            let c = if node.is_leaf() {
                node.prim_count.min(cap as u32) as u8
            } else {
                let (a, b) = (node.first_index as usize, node.first_index as usize + 1);
                counts[a]
                    .load(Relaxed)
                    .saturating_add(counts[b].load(Relaxed))
                    .min(cap)
            };
            counts[v as usize].store(c, Relaxed);
        }
        if wide_leaf(v as usize) {
            return;
        }
        let (a, b) = (node.first_index as usize, node.first_index as usize + 1);
        let w = (below[a].load(Relaxed) + below[b].load(Relaxed)).min(WIDTH as u8 + 1);
        below[v as usize].store(w, Relaxed);
    };
    post_order_par(bvh, 0, 0, &visit);
    (
        counts.into_iter().map(AtomicU8::into_inner).collect(),
        below.into_iter().map(AtomicU8::into_inner).collect(),
    )
}

/// Calls `f` on every node below `v` after its children; subtrees of the
/// top levels run in parallel (rayon::join), the rest with an explicit stack.
fn post_order_par(bvh: &Bvh2, v: u32, depth: usize, f: &(impl Fn(u32) + Sync)) {
    const PAR_DEPTH: usize = 8;
    let node = &bvh.nodes[v as usize];
    if node.is_leaf() {
        f(v);
        return;
    }
    if depth < PAR_DEPTH {
        rayon::join(
            || post_order_par(bvh, node.first_index, depth + 1, f),
            || post_order_par(bvh, node.first_index + 1, depth + 1, f),
        );
        f(v);
        return;
    }
    // (node, children done)
    let mut stack = vec![(v, false)];
    while let Some((u, done)) = stack.pop() {
        let un = &bvh.nodes[u as usize];
        if done || un.is_leaf() {
            f(u);
        } else {
            stack.push((u, true));
            stack.push((un.first_index + 1, false));
            stack.push((un.first_index, false));
        }
    }
}

/// SAH-optimal collapse of a binary tree into 8-wide nodes (after Ylitie,
/// Karras and Laine 2017, "Efficient incoherent ray traversal on GPUs
/// through compressed wide BVHs"): bottom up, the least SAH cost of each
/// binary subtree as at most j roots (j = 1..8) of its parent's wide node,
/// where a root is a leaf (at most `max_leaf` primitives, cost = area) or a
/// wide node (cost = area plus its best 8 roots). The greedy top-down
/// conversion opens the child of largest area instead.
pub(crate) struct SahCollapse {
    /// Whether the subtree is a leaf when it is a single root.
    leaf: Vec<bool>,
    /// Per subtree and j roots: for 2 <= j < 8, 0 when j-1 roots are as
    /// cheap, else the roots given to the left child (the rest go right).
    /// `choice[n][8]` is always the best 8-way split, the one a wide node
    /// at `n` uses (a parent gives each child at most 7 roots).
    choice: Vec<[u8; WIDTH + 1]>,
}

/// SAH weights: a wide node test and a leaf test (one or two blocks of four
/// triangles in one pass) cost about the same.
const SAH_NODE: f32 = 1.0;
const SAH_LEAF: f32 = 1.0;

impl SahCollapse {
    fn new(bvh: &Bvh2, max_leaf: u32) -> SahCollapse {
        let n = bvh.nodes.len();
        let mut cost = vec![[f32::INFINITY; WIDTH + 1]; n];
        let mut prims = vec![0u32; n];
        let mut leaf = vec![false; n];
        let mut choice = vec![[0u8; WIDTH + 1]; n];
        // Post-order without recursion: children before parents.
        let mut order = Vec::with_capacity(n);
        let mut todo = vec![0u32];
        while let Some(v) = todo.pop() {
            order.push(v);
            let node = &bvh.nodes[v as usize];
            if !node.is_leaf() {
                todo.push(node.first_index);
                todo.push(node.first_index + 1);
            }
        }
        for &v in order.iter().rev() {
            let v = v as usize;
            let node = &bvh.nodes[v];
            let area = node.aabb().half_area().max(0.0);
            if node.is_leaf() {
                prims[v] = node.prim_count;
                leaf[v] = true;
                cost[v] = [area * SAH_LEAF; WIDTH + 1];
                continue;
            }
            let (l, r) = (node.first_index as usize, node.first_index as usize + 1);
            prims[v] = prims[l] + prims[r];
            // Best split of j roots between the children, j = 2..=8.
            let mut dist = [f32::INFINITY; WIDTH + 1];
            for j in 2..=WIDTH {
                for k in 1..j {
                    let c = cost[l][k] + cost[r][j - k];
                    if c < dist[j] {
                        dist[j] = c;
                        choice[v][j] = k as u8;
                    }
                }
            }
            let as_node = area * SAH_NODE + dist[WIDTH];
            let as_leaf = if prims[v] <= max_leaf {
                area * SAH_LEAF
            } else {
                f32::INFINITY
            };
            leaf[v] = as_leaf <= as_node;
            cost[v][1] = as_leaf.min(as_node);
            for j in 2..=WIDTH {
                if cost[v][j - 1] <= dist[j] {
                    cost[v][j] = cost[v][j - 1];
                    if j < WIDTH {
                        choice[v][j] = 0;
                    }
                } else {
                    cost[v][j] = dist[j];
                }
            }
        }
        // The root is a wide node whatever its cost as a leaf.
        leaf[0] = bvh.nodes[0].is_leaf();
        SahCollapse { leaf, choice }
    }

    /// Appends the roots subtree `c` becomes with at most `j` (< 8) slots;
    /// the recursion is at most `j` deep.
    fn expand(&self, bvh: &Bvh2, c: u32, j: usize, out: &mut Vec<u32>) {
        let node = &bvh.nodes[c as usize];
        if j <= 1 || node.is_leaf() {
            out.push(c);
            return;
        }
        // The fewest slots as cheap as j.
        let mut j = j;
        while j >= 2 && self.choice[c as usize][j] == 0 {
            j -= 1;
        }
        if j <= 1 {
            out.push(c);
            return;
        }
        let k = self.choice[c as usize][j] as usize;
        self.expand(bvh, node.first_index, k, out);
        self.expand(bvh, node.first_index + 1, j - k, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3A;

    #[test]
    fn quantised_boxes_are_conservative() {
        // Boxes far from the origin, tiny and flat ones among them.
        let mut kids = Vec::new();
        for k in 0..8 {
            let f = k as f32;
            let min = Vec3A::new(1000.0 + f * 0.37, -5.0 + f * 1e-3, 250.0);
            let max = min + Vec3A::new(0.1 * f, 1e-4, 0.0);
            kids.push((Aabb::new(min, max), k));
        }
        let n = QuantizedNode::quantise(&kids);
        assert_eq!(n.valid(), 0xff);
        let node = kids.iter().fold(Aabb::INVALID, |a, (b, _)| a.union(b));
        for (k, (b, r)) in kids.iter().enumerate() {
            let q = n.child_box(k);
            assert!(
                q.min.cmple(b.min).all() && q.max.cmpge(b.max).all(),
                "{k}: {q:?} vs {b:?}"
            );
            // and not much larger than needed, on every axis: one step of
            // the node's extent / 255 on each side at most (plus a few ulps
            // of the coordinates, for the rounding outward).
            let slack = (q.max - q.min) - (b.max - b.min);
            let step = (node.max - node.min) / 255.0;
            let ulps = node.max.abs().max(node.min.abs()) * (8.0 * f32::EPSILON);
            assert!(
                slack.cmple(2.0 * step + ulps).all(),
                "{k}: slack {slack} against steps {step}"
            );
            assert_eq!(n.child[k], *r);
        }
        let partial = QuantizedNode::quantise(&kids[..3]);
        assert_eq!(partial.valid(), 0b111);
    }

    #[test]
    fn leaf_refs_round_trip() {
        for (f, c) in [(0, 1), (MAX_FIRST, 8), (12345, 3)] {
            let r = leaf_ref(f, c);
            assert!(is_leaf(r));
            assert_eq!(leaf_range(r), (f, c));
        }
        assert!(!is_leaf(7));
    }

    /// SAH cost of a wide tree in the collapse's model: each node's area
    /// times `SAH_NODE`, each leaf's times `SAH_LEAF` (areas from the
    /// parent's child boxes; the root's from the union of its children).
    fn sah(w: &Wide<FloatNode>) -> f64 {
        let root = &w.nodes[0];
        let all = (0..WIDTH).fold(Aabb::INVALID, |a, k| {
            if root.child[k] == u32::MAX {
                a
            } else {
                a.union(&root.child_box(k))
            }
        });
        let mut cost = all.half_area() as f64 * SAH_NODE as f64;
        for n in &w.nodes {
            for k in (0..WIDTH).filter(|&k| n.child[k] != u32::MAX) {
                let a = n.child_box(k).half_area() as f64;
                cost += a * if is_leaf(n.child[k]) {
                    SAH_LEAF
                } else {
                    SAH_NODE
                } as f64;
            }
        }
        cost
    }

    #[test]
    fn sah_collapse_is_no_worse_than_the_greedy_one_and_keeps_every_primitive() {
        use obvhs::{BvhBuildParams, bvh2::builder::build_bvh2};
        use rand::{RngExt, SeedableRng};
        let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        for (n, leaf) in [(2000, 8), (700, 4), (5, 8), (1, 8)] {
            // Clustered boxes of mixed sizes, as foliage and branches are.
            let boxes: Vec<Aabb> = (0..n)
                .map(|i| {
                    let c = Vec3A::new((i % 7) as f32 * 10.0, 0.0, (i % 5) as f32 * 8.0)
                        + Vec3A::new(
                            r.random_range(-3.0..3.0),
                            r.random_range(0.0..9.0),
                            r.random_range(-3.0..3.0),
                        );
                    let e = Vec3A::new(
                        r.random_range(0.01..1.0),
                        r.random_range(0.01..2.0),
                        r.random_range(0.01..0.3),
                    );
                    Aabb::new(c - e, c + e)
                })
                .collect();
            let params = BvhBuildParams {
                max_prims_per_leaf: leaf,
                ..BvhBuildParams::medium_build()
            };
            let bvh = build_bvh2(&boxes, params, &mut Default::default());
            let emit = |p: &[u32], out: &mut Vec<u32>| {
                let first = out.len() as u32;
                out.extend_from_slice(p);
                leaf_ref(first, p.len() as u32)
            };
            let (greedy, gp): (Wide<FloatNode>, _) = widen(&bvh, 0, emit);
            let (dp, dpp): (Wide<FloatNode>, _) = widen_sah(&bvh, leaf, emit);
            let (g, d) = (sah(&greedy), sah(&dp));
            assert!(
                d <= g * (1.0 + 1e-5),
                "{n} boxes: SAH collapse {d} > greedy {g}"
            );
            // The same primitives, each once, in leaves of at most `leaf`.
            let (mut gp, mut dpp) = (gp, dpp);
            gp.sort_unstable();
            dpp.sort_unstable();
            assert_eq!(gp, dpp);
            assert_eq!(dpp, (0..n as u32).collect::<Vec<_>>());
            for node in &dp.nodes {
                for k in (0..WIDTH).filter(|&k| is_leaf(node.child[k]) && node.child[k] != u32::MAX)
                {
                    assert!(leaf_range(node.child[k]).1 <= leaf);
                }
            }
            if n == 2000 {
                assert!(d < g * 0.999, "no gain: {d} vs {g}");
            }
        }
    }
}
