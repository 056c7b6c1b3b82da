//! Instance records in the order the TLAS reaches them.
//!
//! A ray that enters an instance reads its record (the 48-byte map and
//! the BLAS index) right after the TLAS leaf that names it. Stored in the
//! order the instances were given, a node's 8 children are 8 records
//! scattered over the whole array (an ecosystem or the peers' forest lists
//! its plants in no spatial order), and each first read is a cache miss:
//! the costliest load of the walk on the peers' forest. So the build
//! renumbers the records: depth first over the TLAS, a node's leaves get
//! consecutive records before its inner children are visited, and each
//! leaf reference names its record. Siblings then share cache lines, and
//! neighbouring subtrees neighbouring lines.
//!
//! Hits still report the instance as given: the walk carries the record
//! and the entry points map it back once per ray ([`Order::id`]);
//! [`super::TwoLevelBvh::instance`] maps the other way ([`Order::record`]).
//! The two maps take 8 bytes per instance. Re-braided scenes, whose
//! leaves name parts of instances, keep the given order.

use std::sync::atomic::{AtomicU32, Ordering};

use rayon::prelude::*;

use super::{Cols, slot_item};
use crate::accel::Instance;
use crate::accel::wide::{self, Wide, is_leaf, leaf_range};

/// Record `r` holds instance `ids[r]`, and instance `i` is record
/// `records[i]`; both empty when records are in the given order.
#[derive(Clone, Debug, Default)]
pub(super) struct Order {
    ids: Vec<u32>,
    records: Vec<u32>,
}

impl Order {
    /// The instance held by record `r`.
    #[inline(always)]
    pub fn id(&self, r: u32) -> u32 {
        slot_item(&self.ids, r as usize)
    }

    /// The record of instance `i`.
    #[inline(always)]
    pub fn record(&self, i: u32) -> u32 {
        slot_item(&self.records, i as usize)
    }

    pub fn bytes(&self) -> usize {
        (self.ids.len() + self.records.len()) * std::mem::size_of::<u32>()
    }
}

/// Renumbers the records of the `instances` of a TLAS whose leaf slots
/// name instances through `slots` (empty: leaves name them directly): the
/// leaves are rewritten to name records, and `slots` is emptied. Instances
/// the TLAS leaves out (never hit) take the last records, in order.
pub(super) fn tlas_order(tlas: &mut Wide, slots: &mut Vec<u32>, instances: usize) -> Order {
    if tlas.nodes.is_empty() {
        return Order::default();
    }
    let mut ids = Vec::with_capacity(instances);
    let mut pending = vec![0u32];
    while let Some(n) = pending.pop() {
        let node = &mut tlas.nodes[n as usize];
        for c in node
            .child
            .iter_mut()
            .filter(|c| **c != u32::MAX && is_leaf(**c))
        {
            let (first, count) = leaf_range(*c);
            let record = ids.len() as u32;
            ids.extend((first..first + count).map(|s| slot_item(slots, s as usize)));
            *c = wide::leaf_ref(record, count);
        }
        // The first inner child is visited next: pushed last.
        let inner = node.child.iter().filter(|&&c| c != u32::MAX && !is_leaf(c));
        let at = pending.len();
        pending.extend(inner);
        pending[at..].reverse();
    }
    slots.clear();
    // In parallel: at 10^7 instances the scattered writes took most of the
    // renumbering's time. Each instance is in one leaf at most, so each
    // slot is written once.
    let records: Vec<AtomicU32> = (0..instances).map(|_| AtomicU32::new(u32::MAX)).collect();
    ids.par_iter().enumerate().for_each(|(r, &i)| {
        records[i as usize].store(r as u32, Ordering::Relaxed);
    });
    let mut records: Vec<u32> = records.into_iter().map(AtomicU32::into_inner).collect();
    for (i, r) in records.iter_mut().enumerate() {
        if *r == u32::MAX {
            *r = ids.len() as u32;
            ids.push(i as u32);
        }
    }
    Order { ids, records }
}

/// The stored records of `instances` in record order: the columns and the
/// BLAS index of each.
pub(super) fn stored(instances: &[Instance], order: &Order) -> (Vec<Cols>, Vec<u16>) {
    let at = |r: usize| &instances[order.id(r as u32) as usize];
    let cols = (0..instances.len())
        .into_par_iter()
        .map(|r| Cols::from_rows(at(r).rows()))
        .collect();
    let blas_ids = (0..instances.len())
        .into_par_iter()
        .map(|r| at(r).blas().min(u16::MAX as u32) as u16)
        .collect();
    (cols, blas_ids)
}

#[cfg(test)]
mod tests {
    use obvhs::aabb::Aabb;

    use super::*;
    use crate::accel::wide::{QuantizedNode, WideNode};

    fn node(children: &[u32]) -> QuantizedNode {
        let b = Aabb::new(glam::Vec3A::ZERO, glam::Vec3A::ONE);
        let refs: Vec<(Aabb, u32)> = children.iter().map(|&c| (b, c)).collect();
        QuantizedNode::from_children(&refs)
    }

    #[test]
    fn leaves_first_then_inner_children_depth_first() {
        // Root: leaf 5, inner 1, leaf 2, inner 2. Node 1: leaves 0 and 4.
        // Node 2: leaf 1. Instance 3 is not in the tree.
        let l = |i| wide::leaf_ref(i, 1);
        let mut tlas = Wide {
            nodes: vec![
                node(&[l(5), 1, l(2), 2]),
                node(&[l(0), l(4)]),
                node(&[l(1)]),
            ],
            stack_needed: 8,
        };
        let mut slots = Vec::new();
        let order = tlas_order(&mut tlas, &mut slots, 6);
        assert_eq!(order.ids, [5, 2, 0, 4, 1, 3]);
        for r in 0..6 {
            assert_eq!(order.record(order.id(r)), r);
        }
        assert_eq!(tlas.nodes[0].child[0], l(0));
        assert_eq!(tlas.nodes[0].child[2], l(1));
        assert_eq!(tlas.nodes[1].child[..2], [l(2), l(3)]);
        assert_eq!(tlas.nodes[2].child[0], l(4));
    }

    #[test]
    fn records_are_stored_in_record_order() {
        let inst: Vec<Instance> = (0..3)
            .map(|i| {
                let m = glam::Affine3A::from_translation(glam::Vec3::X * i as f32);
                Instance::new(&m, 7 + i).unwrap()
            })
            .collect();
        let order = Order {
            ids: vec![2, 0, 1],
            records: vec![1, 2, 0],
        };
        let (cols, blas) = stored(&inst, &order);
        assert_eq!(blas, [9, 7, 8]);
        for (r, &i) in order.ids.iter().enumerate() {
            assert_eq!(cols[r].rows(), *inst[i as usize].rows());
        }
    }

    #[test]
    fn slot_arrays_become_records() {
        // Leaves of several slots: slot 0..2 holds instances 2 and 0,
        // slot 2..3 instance 1.
        let mut tlas = Wide {
            nodes: vec![node(&[wide::leaf_ref(2, 1), wide::leaf_ref(0, 2)])],
            stack_needed: 8,
        };
        let mut slots = vec![2, 0, 1];
        let order = tlas_order(&mut tlas, &mut slots, 3);
        assert!(slots.is_empty());
        assert_eq!(order.ids, [1, 2, 0]);
        assert_eq!(
            tlas.nodes[0].child[..2],
            [wide::leaf_ref(0, 1), wide::leaf_ref(1, 2)]
        );
    }
}
