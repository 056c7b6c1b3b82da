//! Multi-level instancing: a group is a set of member placements of BLAS
//! or of other groups, with its own 8-wide TLAS over its members, built
//! once and shared by every instance of it (a clump of grass blades, a
//! patch of clumps, a field of patches).
//!
//! A group instance is an ordinary instance entry whose "BLAS" is the
//! group's TLAS: the walk transforms the ray into the group's space with
//! the same 48-byte column record and FMA chains as a BLAS instance, walks
//! the group's TLAS with the same `walk`, and at each member does the same
//! again, one level down, until a BLAS. Member records are the TLAS's own
//! layout (48-byte map + `u16` child), so a member costs what a top-level
//! instance costs (about 62 bytes with its share of the group's nodes).
//!
//! Each level's walk keeps its stack in its own frame (a fixed inline
//! array; the recursion is bounded by [`MAX_GROUP_DEPTH`], which the build
//! enforces), the BLAS stack is shared (BLAS walks never nest), and
//! nothing is allocated per ray. The hit records the member index at each
//! level ([`crate::accel::Hit::path`]); [`TwoLevelBvh::hit_instance`]
//! composes the maps once, for shading.
//!
//! Packets: a scene with groups traces its camera packets one ray at a
//! time (the same hits as [`TwoLevelBvh::intersect`]); a packet walk of
//! the top level with single rays below it is not built.

use std::mem::MaybeUninit;

use glam::{DMat3, DVec3};
use obvhs::aabb::Aabb;
use obvhs::ray::Ray;

use super::{
    Cols, HitFilter, TlasOptions, TwoLevelBvh, instance_leaves, slot_item, stack, tlas_from_leaves,
};
use crate::accel::sah::Leaf;
use crate::accel::traverse::{Entry, Isa, RayK, Start, walk};
use crate::accel::wide::{self, INLINE_STACK, Wide, leaf_range};
use crate::accel::{AccelError, Blas, Hit, Instance};

/// Most group levels an instance may nest (an instance of a group of
/// groups of groups of groups of BLAS is 4): the length of
/// [`Hit::path`] and the recursion's bound.
pub const MAX_GROUP_DEPTH: usize = 4;

/// Members per leaf of a group's TLAS at most. Groups exist for memory
/// (a billion blades from a few hundred records), so they keep leaves of
/// up to three members: 62.8 bytes per leaf-level member on the test's
/// three-level meadow, against 69.8 with one member per leaf as in the
/// top level ([`super::TLAS_LEAF_INSTANCES`]).
pub const GROUP_LEAF_MEMBERS: u32 = 3;

/// One group: its members and the TLAS over them.
pub(crate) struct Group {
    /// Member-from-group maps, by columns (what traversal reads).
    cols: Vec<Cols>,
    /// Per member: a BLAS index, or `blas.len() + h` for group `h`.
    child: Vec<u16>,
    tlas: Wide,
    /// Member index per TLAS leaf slot.
    tlas_ids: Vec<u32>,
    /// Group levels one instance of it spans (1: its members are BLAS).
    depth: usize,
    /// Its TLAS root's child boxes, in group space (the parent's TLAS
    /// boxes, as a BLAS's root child boxes are).
    pub hull: Vec<Aabb>,
    /// Per level below: placements one instance of it expands to
    /// (`[0]` its members, `[1]` their members, ...).
    per_level: [u64; MAX_GROUP_DEPTH],
    /// BLAS placements one instance of it expands to.
    leaves: u64,
    /// Triangles one instance of it expands to (BLAS triangles summed).
    triangles: u64,
}

/// Bytes and counts of a scene's groups ([`super::MemoryReport::groups`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GroupMemory {
    pub groups: usize,
    /// Stored member records over all groups.
    pub members: usize,
    /// Member records (50 bytes each) plus the groups' TLAS nodes and leaf
    /// index arrays.
    pub bytes: usize,
    /// Stored members that place a BLAS (the leaf level).
    pub leaf_members: usize,
    /// The leaf members' records plus their share (by member count) of
    /// their groups' TLAS bytes.
    pub leaf_bytes: usize,
    /// Placements the scene expands to at each level: `[0]` the top-level
    /// instances, `[k]` the members at group level `k` summed over every
    /// instance of their group (never expanded in memory).
    pub per_level: [u64; MAX_GROUP_DEPTH + 1],
    /// BLAS placements the scene expands to, at any level.
    pub leaf_instances: u64,
}

impl GroupMemory {
    /// Bytes per stored leaf-level member, all in (record plus its share of
    /// its group's TLAS); 0 without groups.
    pub fn bytes_per_leaf_member(&self) -> f64 {
        self.leaf_bytes as f64 / self.leaf_members.max(1) as f64
    }
}

impl Group {
    /// Group `index` over `members` (member-from-group placements, each
    /// member's BLAS index a BLAS or an earlier group of `groups`); `hulls`
    /// holds the root child boxes of every BLAS and earlier group.
    pub(super) fn build(
        index: usize,
        members: Vec<Instance>,
        blas: &[Blas],
        hulls: &[Vec<Aabb>],
        groups: &[Group],
        options: &TlasOptions,
    ) -> Result<Group, AccelError> {
        let nblas = blas.len();
        let mut per_level = [0u64; MAX_GROUP_DEPTH];
        per_level[0] = members.len() as u64;
        let (mut depth, mut leaves, mut triangles) = (1usize, 0u64, 0u64);
        for (k, m) in members.iter().enumerate() {
            let c = m.blas() as usize;
            if c < nblas {
                leaves += 1;
                triangles += blas[c].triangle_count() as u64;
                continue;
            }
            let Some(child) = groups.get(c - nblas) else {
                return Err(AccelError::GroupOrder {
                    group: index,
                    member: k,
                    child: m.blas(),
                });
            };
            depth = depth.max(child.depth + 1);
            if depth > MAX_GROUP_DEPTH {
                return Err(AccelError::GroupDepth {
                    group: index,
                    depth,
                });
            }
            for (mine, theirs) in per_level[1..].iter_mut().zip(&child.per_level) {
                *mine += theirs;
            }
            leaves += child.leaves;
            triangles += child.triangles;
        }
        let mut leaf_nodes = instance_leaves(hulls, &members);
        leaf_nodes.retain(Leaf::hittable);
        let options = TlasOptions {
            build: obvhs::BvhBuildParams {
                max_prims_per_leaf: GROUP_LEAF_MEMBERS,
                ..options.build
            },
            ..*options
        };
        let (tlas, tlas_ids) = tlas_from_leaves(leaf_nodes, &options);
        let hull = match tlas.nodes.first() {
            Some(root) => (0..wide::WIDTH)
                .filter(|&k| root.valid() & (1 << k) != 0)
                .map(|k| root.child_box(k))
                .collect(),
            None => Vec::new(),
        };
        Ok(Group {
            cols: members.iter().map(|i| Cols::from_rows(i.rows())).collect(),
            child: members.iter().map(|i| i.blas() as u16).collect(),
            tlas,
            tlas_ids,
            depth,
            hull,
            per_level,
            leaves,
            triangles,
        })
    }

    fn bytes(&self) -> usize {
        self.cols.len() * (std::mem::size_of::<Cols>() + 2)
            + self.tlas.nodes.len() * std::mem::size_of::<wide::QuantizedNode>()
            + self.tlas_ids.len() * 4
    }
}

impl TwoLevelBvh {
    /// Whether the scene has groups (multi-level instancing).
    pub fn has_groups(&self) -> bool {
        !self.groups.is_empty()
    }

    /// Groups in the scene.
    pub fn group_count(&self) -> usize {
        self.groups.len()
    }

    /// Member `k` of group `g` (its member-from-group map and its BLAS
    /// index: a BLAS, or `blas_count() + h` for group `h`).
    pub fn group_member(&self, g: usize, k: u32) -> Instance {
        let grp = &self.groups[g];
        Instance::from_parts(grp.cols[k as usize].rows(), grp.child[k as usize] as u32)
    }

    /// Members of group `g`.
    pub fn group_len(&self, g: usize) -> usize {
        self.groups[g].cols.len()
    }

    /// The maps a hit went through, top first: the instance's
    /// instance-from-world, then each member's member-from-group, the last
    /// one's BLAS index the hit's BLAS. Returns the levels and their count.
    pub fn hit_levels(&self, hit: &Hit) -> ([Instance; MAX_GROUP_DEPTH + 1], usize) {
        let mut out = [self.instance(hit.instance); MAX_GROUP_DEPTH + 1];
        let mut n = 1;
        for &k in hit.path.iter().take_while(|&&k| k != Hit::NO_MEMBER) {
            let g = out[n - 1].blas() as usize - self.blas.len();
            out[n] = self.group_member(g, k);
            n += 1;
        }
        (out, n)
    }

    /// The hit's placement as one instance: for an instance of a BLAS the
    /// instance itself, else the composed maps of [`TwoLevelBvh::hit_levels`]
    /// (in f64, rounded once) with the hit's BLAS.
    pub fn hit_instance(&self, hit: &Hit) -> Instance {
        if !hit.in_group() {
            return self.instance(hit.instance);
        }
        let (levels, n) = self.hit_levels(hit);
        let to64 = |i: &Instance| {
            let r = i.rows().map(|x| x as f64);
            (
                DMat3::from_cols_array(&[r[0], r[4], r[8], r[1], r[5], r[9], r[2], r[6], r[10]]),
                DVec3::new(r[3], r[7], r[11]),
            )
        };
        let (mut m, mut t) = to64(&levels[0]);
        for l in &levels[1..n] {
            let (a, b) = to64(l);
            t = a * t + b;
            m = a * m;
        }
        let mut rows = [0.0f32; 12];
        for r in 0..3 {
            let row = m.row(r);
            rows[r * 4..r * 4 + 4].copy_from_slice(&[
                row.x as f32,
                row.y as f32,
                row.z as f32,
                t[r] as f32,
            ]);
        }
        Instance::from_parts(rows, levels[n - 1].blas())
    }

    /// Triangles that the top-level instances of groups expand to.
    pub(super) fn group_instance_triangles(&self) -> u64 {
        let nblas = self.blas.len();
        self.blas_ids
            .iter()
            .filter_map(|&b| self.groups.get((b as usize).wrapping_sub(nblas)))
            .map(|g| g.triangles)
            .sum()
    }

    pub(super) fn group_memory(&self) -> GroupMemory {
        let nblas = self.blas.len();
        let mut mem = GroupMemory {
            groups: self.groups.len(),
            ..GroupMemory::default()
        };
        for g in &self.groups {
            let bytes = g.bytes();
            let leaf = g.child.iter().filter(|&&c| (c as usize) < nblas).count();
            mem.members += g.cols.len();
            mem.bytes += bytes;
            mem.leaf_members += leaf;
            mem.leaf_bytes += (bytes as f64 * leaf as f64 / g.cols.len().max(1) as f64) as usize;
        }
        mem.per_level[0] = self.cols.len() as u64;
        for &b in &self.blas_ids {
            match self.groups.get((b as usize).wrapping_sub(nblas)) {
                Some(g) => {
                    for (mine, theirs) in mem.per_level[1..].iter_mut().zip(&g.per_level) {
                        *mine += theirs;
                    }
                    mem.leaf_instances += g.leaves;
                }
                None => mem.leaf_instances += 1,
            }
        }
        mem
    }

    /// [`TwoLevelBvh::intersect_with`] for a scene with groups.
    #[inline(always)]
    pub(super) fn intersect_grouped<I: Isa, F: HitFilter>(
        &self,
        ray: &Ray,
        mut hit: Hit,
        filter: &F,
    ) -> Hit {
        let mut tbuf = [MaybeUninit::<Entry>::uninit(); INLINE_STACK];
        let mut bbuf = [MaybeUninit::<Entry>::uninit(); INLINE_STACK];
        let (mut theap, mut bheap) = (Vec::new(), Vec::new());
        let tstack = stack(&mut tbuf, &mut theap, self.tlas.stack_needed);
        let bstack = stack(&mut bbuf, &mut bheap, self.blas_stack);
        let mut r = RayK::new(ray.origin, ray.direction, ray.tmin, hit.t);
        let nblas = self.blas.len();
        let mut found_any = false;
        // SAFETY: I is available (caller), stacks hold stack_needed entries.
        unsafe {
            walk::<I, _, false>(&self.tlas.nodes, &mut r, tstack, Start::ROOT, |leaf, r| {
                let (first, count) = leaf_range(leaf);
                for slot in first as usize..(first + count) as usize {
                    let (id, start) = self.slot(slot);
                    let m = &self.cols[id as usize];
                    let child = self.blas_ids[id as usize] as usize;
                    I::entered();
                    let (lo, ld) = m.ray(r.o, r.d);
                    let mut lr = RayK::new(lo, ld, r.tmin, r.tmax);
                    let mut path = Hit::NO_PATH;
                    let found = if child < nblas {
                        self.blas_closest::<I, F>(child, &mut lr, bstack, start, filter)
                    } else {
                        self.group_closest::<I, F>(
                            child - nblas,
                            &mut lr,
                            bstack,
                            0,
                            &mut path,
                            filter,
                        )
                    };
                    if let Some((t, u, v, prim)) = found {
                        r.tmax = t;
                        found_any = true;
                        hit = Hit {
                            t,
                            u,
                            v,
                            instance: id,
                            prim,
                            path,
                        };
                    }
                }
                false
            });
        }
        if found_any {
            hit.instance = self.order.id(hit.instance);
        }
        hit
    }

    /// The closest hit of a ray (in group `g`'s space) among the group's
    /// members, recording the member index at `path[level]` and below.
    /// `path` is written only when a hit is found.
    ///
    /// # Safety
    /// `I` must be available; `bstack` as [`TwoLevelBvh::blas_closest`]'s.
    unsafe fn group_closest<I: Isa, F: HitFilter>(
        &self,
        g: usize,
        lr: &mut RayK,
        bstack: &mut [MaybeUninit<Entry>],
        level: usize,
        path: &mut [u32; MAX_GROUP_DEPTH],
        filter: &F,
    ) -> Option<(f32, f32, f32, u32)> {
        let grp = &self.groups[g];
        if grp.tlas.nodes.is_empty() {
            return None;
        }
        let mut gbuf = [MaybeUninit::<Entry>::uninit(); INLINE_STACK];
        let mut gheap = Vec::new();
        let gstack = stack(&mut gbuf, &mut gheap, grp.tlas.stack_needed);
        let nblas = self.blas.len();
        let mut best = None;
        // SAFETY: as the caller's; the group's stack holds its tree's needs.
        unsafe {
            walk::<I, _, false>(&grp.tlas.nodes, lr, gstack, Start::ROOT, |leaf, lr| {
                let (first, count) = leaf_range(leaf);
                for slot in first as usize..(first + count) as usize {
                    let id = slot_item(&grp.tlas_ids, slot);
                    let m = &grp.cols[id as usize];
                    let child = grp.child[id as usize] as usize;
                    I::entered();
                    let (o, d) = m.ray(lr.o, lr.d);
                    let mut cr = RayK::new(o, d, lr.tmin, lr.tmax);
                    let found = if child < nblas {
                        let f =
                            self.blas_closest::<I, F>(child, &mut cr, bstack, Start::ROOT, filter);
                        if f.is_some() && level + 1 < MAX_GROUP_DEPTH {
                            path[level + 1] = Hit::NO_MEMBER;
                        }
                        f
                    } else {
                        let next = level + 1;
                        self.group_closest::<I, F>(
                            child - nblas,
                            &mut cr,
                            bstack,
                            next,
                            path,
                            filter,
                        )
                    };
                    if let Some(h) = found {
                        lr.tmax = h.0;
                        path[level] = id;
                        best = Some(h);
                    }
                }
                false
            });
        }
        best
    }

    /// [`TwoLevelBvh::occluded_with`] for a scene with groups.
    #[inline(always)]
    pub(super) fn occluded_grouped<I: Isa, F: HitFilter>(&self, ray: &Ray, filter: &F) -> bool {
        let mut tbuf = [MaybeUninit::<Entry>::uninit(); INLINE_STACK];
        let mut bbuf = [MaybeUninit::<Entry>::uninit(); INLINE_STACK];
        let (mut theap, mut bheap) = (Vec::new(), Vec::new());
        let tstack = stack(&mut tbuf, &mut theap, self.tlas.stack_needed);
        let bstack = stack(&mut bbuf, &mut bheap, self.blas_stack);
        let mut r = RayK::new(ray.origin, ray.direction, ray.tmin, ray.tmax);
        let mut found = false;
        let nblas = self.blas.len();
        // SAFETY: as in intersect_grouped.
        unsafe {
            walk::<I, _, true>(&self.tlas.nodes, &mut r, tstack, Start::ROOT, |leaf, r| {
                let (first, count) = leaf_range(leaf);
                for slot in first as usize..(first + count) as usize {
                    let (id, start) = self.slot(slot);
                    let m = &self.cols[id as usize];
                    let child = self.blas_ids[id as usize] as usize;
                    let (lo, ld) = m.ray(r.o, r.d);
                    let mut lr = RayK::new(lo, ld, r.tmin, r.tmax);
                    found = if child < nblas {
                        self.blas_occluded::<I, F>(child, &mut lr, bstack, start, filter)
                    } else {
                        self.group_occluded::<I, F>(child - nblas, &mut lr, bstack, filter)
                    };
                    if found {
                        return true;
                    }
                }
                false
            });
        }
        found
    }

    /// Whether a ray (in group `g`'s space) hits any of its members.
    ///
    /// # Safety
    /// As [`TwoLevelBvh::group_closest`].
    unsafe fn group_occluded<I: Isa, F: HitFilter>(
        &self,
        g: usize,
        lr: &mut RayK,
        bstack: &mut [MaybeUninit<Entry>],
        filter: &F,
    ) -> bool {
        let grp = &self.groups[g];
        if grp.tlas.nodes.is_empty() {
            return false;
        }
        let mut gbuf = [MaybeUninit::<Entry>::uninit(); INLINE_STACK];
        let mut gheap = Vec::new();
        let gstack = stack(&mut gbuf, &mut gheap, grp.tlas.stack_needed);
        let nblas = self.blas.len();
        let mut found = false;
        // SAFETY: as the caller's.
        unsafe {
            walk::<I, _, true>(&grp.tlas.nodes, lr, gstack, Start::ROOT, |leaf, lr| {
                let (first, count) = leaf_range(leaf);
                for slot in first as usize..(first + count) as usize {
                    let id = slot_item(&grp.tlas_ids, slot) as usize;
                    let child = grp.child[id] as usize;
                    let (o, d) = grp.cols[id].ray(lr.o, lr.d);
                    let mut cr = RayK::new(o, d, lr.tmin, lr.tmax);
                    found = if child < nblas {
                        self.blas_occluded::<I, F>(child, &mut cr, bstack, Start::ROOT, filter)
                    } else {
                        self.group_occluded::<I, F>(child - nblas, &mut cr, bstack, filter)
                    };
                    if found {
                        return true;
                    }
                }
                false
            });
        }
        found
    }
}
