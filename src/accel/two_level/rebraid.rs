//! Partial re-braiding (Benthin, Woop, Wald and Afra 2017, *Improved
//! two-level BVHs using partial re-braiding*): a TLAS leaf may reference
//! part of an instance, a group of its BLAS root's children, so that the
//! top level can separate instances whose whole boxes overlap (the crowns
//! of a dense forest) into their big branches.
//!
//! Each instance is opened on its own, in parallel: its root's children
//! (at most eight) are transformed to world space and merged greedily,
//! the pair whose union is smallest first, until at most the budget's
//! number of groups is left. The instance is opened only where the groups'
//! boxes are smaller in all than its one box by the gain factor, so an
//! instance whose box is already tight (unrotated, compact) stays one
//! reference. A group of one child enters the BLAS at that child; a group
//! of several enters at the root with the other children masked off.

use obvhs::aabb::Aabb;

use super::{Start, transform_box};
use crate::accel::traverse::TestNode;
use crate::accel::wide::{self, WideNode};
use crate::accel::{Blas, Instance};

/// Most references one instance may be opened into: the children of an
/// 8-wide root.
pub const MAX_GROUPS: usize = wide::WIDTH;

/// An instance's references: world box and where its BLAS walk begins.
pub(super) struct Groups {
    pub items: [(Aabb, Start); MAX_GROUPS],
    pub len: usize,
}

impl Groups {
    fn one(aabb: Aabb, start: Start) -> Groups {
        let mut items = [(Aabb::INVALID, Start::ROOT); MAX_GROUPS];
        items[0] = (aabb, start);
        Groups { items, len: 1 }
    }

    pub fn into_items(self) -> impl Iterator<Item = (Aabb, Start)> {
        self.items.into_iter().take(self.len)
    }
}

/// The references of instance `inst` of `blas` under a budget of `budget`
/// references per instance and the gain factor `gain` (open when the
/// groups' summed half areas are below `gain` times the whole box's).
/// `None` when the instance can never be hit (no BLAS, no triangle).
pub(super) fn open(
    inst: &Instance,
    blas: Option<&Blas>,
    budget: usize,
    gain: f32,
) -> Option<Groups> {
    let blas = blas?;
    let root = blas.wide.nodes.first()?;
    let valid = WideNode::valid(root);
    let (m, pad) = super::fast_world_from_instance(inst);
    let mut groups = [(Aabb::INVALID, 0u32); MAX_GROUPS];
    let mut len = 0;
    for k in 0..wide::WIDTH {
        if valid & (1 << k) != 0 {
            groups[len] = (
                transform_box(&m, &WideNode::child_box(root, k), pad),
                1 << k,
            );
            len += 1;
        }
    }
    if len == 0 {
        return None;
    }
    let whole = groups[..len]
        .iter()
        .fold(Aabb::INVALID, |a, g| a.union(&g.0));
    let budget = budget.clamp(1, MAX_GROUPS);
    if budget == 1 || len == 1 {
        return Some(Groups::one(whole, Start::ROOT));
    }
    while len > budget {
        let (i, j) = cheapest_pair(&groups[..len]);
        groups[i] = (groups[i].0.union(&groups[j].0), groups[i].1 | groups[j].1);
        groups.copy_within(j + 1..len, j);
        len -= 1;
    }
    let parts: f32 = groups[..len].iter().map(|g| g.0.half_area()).sum();
    if parts >= gain * whole.half_area() {
        return Some(Groups::one(whole, Start::ROOT));
    }
    let mut out = Groups::one(Aabb::INVALID, Start::ROOT);
    for (slot, &(aabb, mask)) in out.items.iter_mut().zip(&groups[..len]) {
        let start = if mask.count_ones() == 1 {
            Start {
                node: TestNode::child(root, mask.trailing_zeros() as usize),
                mask: 0xff,
            }
        } else {
            Start { node: 0, mask }
        };
        *slot = (aabb, start);
    }
    out.len = len;
    Some(out)
}

/// The two groups whose union has the least half area (the first such
/// pair in order, so the result does not depend on anything but the
/// boxes).
fn cheapest_pair(groups: &[(Aabb, u32)]) -> (usize, usize) {
    let mut best = (f32::INFINITY, 0, 1);
    for i in 0..groups.len() {
        for j in i + 1..groups.len() {
            let a = groups[i].0.union(&groups[j].0).half_area();
            if a < best.0 {
                best = (a, i, j);
            }
        }
    }
    (best.1, best.2)
}
