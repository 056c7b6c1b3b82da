//! The whole world: a TLAS over instance world bounds, the BLAS list and the
//! analytic primitives.
//!
//! The TLAS has the same 8-wide quantised layout as a BLAS; a leaf is one
//! instance ([`TLAS_LEAF_INSTANCES`]), its index in the leaf reference (a
//! re-braided TLAS's leaves index `tlas_ids`, the instance of each
//! reference). It is built top-down with the binned SAH straight into
//! 8-wide nodes (`accel::sah_wide`); [`TlasQuality::High`] takes obvhs's
//! PLOC and reinsertion up to [`SAH_MIN_INSTANCES`], collapsed by
//! `wide::widen`, as are groups' TLASes. Entering an instance costs a ray
//! transform; its BLAS root node then tests the instance's own box in
//! instance space (tighter than its world AABB).
//!
//! Instances are stored as two arrays: the 48-byte instance-from-world
//! matrix by columns (16-byte aligned, what traversal reads) and a `u16`
//! BLAS index each, so a record is 50 bytes. Records are in the order the
//! TLAS reaches them, with two 4-byte maps to and from the instance ids
//! (`records.rs`); with the TLAS nodes a forest takes about 77 bytes per
//! instance all in.

use std::mem::MaybeUninit;

use glam::Vec3A;
use obvhs::bvh2::reinsertion::ReinsertionOptimizer;
use obvhs::bvh2::{Bvh2, node::Bvh2Node};
use obvhs::ploc::PlocBuilder;
use obvhs::{BvhBuildParams, aabb::Aabb, ray::Ray};
use rayon::prelude::*;

use super::sah::Leaf;
use super::traverse::{
    Counting, Entry, Isa, PUSH_SLACK, RayK, Scalar, Start, TraversalCounts, walk,
};
use super::wide::{self, INLINE_STACK, Wide, leaf_range};
use super::{Blas, Hit, Instance};
use crate::geometry::primitives::Analytic;

mod group;
#[cfg(target_arch = "x86_64")]
mod packet;
mod rebraid;
mod records;
pub use group::{GroupMemory, MAX_GROUP_DEPTH};
#[cfg(target_arch = "x86_64")]
pub use packet::PACKET;
/// Rays per [`TwoLevelBvh::intersect_packet`] call.
#[cfg(not(target_arch = "x86_64"))]
pub const PACKET: usize = 8;

#[cfg(not(target_arch = "x86_64"))]
impl TwoLevelBvh {
    /// Packets need AVX2: never here.
    pub fn packets(&self) -> bool {
        false
    }

    /// One ray at a time (see the x86-64 version).
    pub fn intersect_packet(&self, rays: &[Ray], hits: &mut [Hit]) {
        assert!(rays.len() == hits.len() && rays.len() <= PACKET);
        for (r, h) in rays.iter().zip(hits.iter_mut()) {
            *h = self.intersect(r);
        }
    }

    /// One ray at a time (see the x86-64 version).
    pub fn intersect_packet_filtered<F: HitFilter>(
        &self,
        rays: &[Ray],
        hits: &mut [Hit],
        filter: &F,
    ) {
        assert!(rays.len() == hits.len() && rays.len() <= PACKET);
        for (r, h) in rays.iter().zip(hits.iter_mut()) {
            *h = self.intersect_filtered(r, filter);
        }
    }
}

/// Instances per TLAS leaf at most: one, so that the 8-wide node that
/// holds an instance tests its world box beside its siblings' before the
/// ray is transformed, and the leaf reference names the instance itself
/// (no slot array). Leaves of up to three instances, entered together
/// once their union box is hit, took 6.5 bytes less per instance but
/// entered 2.0-2.2x as many instances per ray on the peers' forests
/// (8.94 against 4.50 at 10^3, 9.99 against 4.65 at 10^5) and traced
/// 1.03-1.37x slower (docs/PERFORMANCE.md, "TLAS leaves").
pub const TLAS_LEAF_INSTANCES: u32 = 1;

/// Most BLAS a scene can hold (the per-instance index is a `u16`).
pub const MAX_BLAS: usize = u16::MAX as usize;

/// Most instances a scene can hold: TLAS leaf references address
/// 2^28 - 1 slots of the instance-index array (about 17 GB of records and
/// TLAS at that count).
pub const MAX_INSTANCES: usize = wide::MAX_FIRST as usize;

/// Above this many instances [`TlasQuality::High`] builds the TLAS
/// top-down with binned SAH (`accel::sah`) instead of obvhs's PLOC (the
/// other qualities use SAH at every size). On the bench forest the SAH tree traced 1.2x faster than PLOC's at 3 x 10^5, 1.5x
/// at 10^6 and 1.9x at 10^7, where it also built in the same time with a
/// 25% lower peak.
pub const SAH_MIN_INSTANCES: usize = 1 << 17;

/// The SAH sample of [`TlasQuality::Balanced`] and [`TlasQuality::High`]:
/// on the 10^6 bench forest the same per-ray work as binning every
/// instance (within 4%), 0.4-0.5 s less at 10^7 instances.
pub const SAH_SAMPLE: usize = 1 << 15;

/// The SAH sample of [`TlasQuality::Fast`]: on the 10^6 bench forest 13-25%
/// more TLAS nodes per ray than [`SAH_SAMPLE`] (the same instances and
/// BLAS work), for about 0.25 s less at 10^7 instances.
pub const FAST_SAMPLE: usize = 1 << 11;

/// How much build time the TLAS may spend for traversal speed. Measured on
/// the bench forest (examples/traversal_probe, build time and Mrays/s on 2
/// threads, random / coherent order, the first 300,000 rays from the eye
/// at the centre and at (0.37, 0.41) of the square, `SYLVA_BENCH_EYE`;
/// single runs on a shared 2-core AMD EPYC, so about +-10%):
///
/// | quality | build | 10^5: build; centre; (0.37, 0.41) | 10^6: build; centre; (0.37, 0.41) |
/// |---|---|---|---|
/// | `High` | PLOC (obvhs slow preset) and reinsertion over the whole tree up to [`SAH_MIN_INSTANCES`], SAH above | 0.17-0.20 s; 2.05 / 2.20; 3.13 / 3.41 | 0.39-0.41 s; 1.79 / 1.97; 2.40 / 2.59 |
/// | `Balanced` | SAH, binning samples of [`SAH_SAMPLE`] | 0.04 s; 1.86 / 1.98; 3.00 / 3.86 | 0.45 s; 1.83 / 1.94; 2.58 / 2.79 |
/// | `Fast` | SAH, binning samples of [`FAST_SAMPLE`] | 0.04 s; 1.89 / 2.04; 2.65 / 3.88 | 0.39-0.41 s; 2.03 / 2.26; 2.15 / 2.68 |
/// | (PLOC, reinsertion ratio 0.2, up to [`SAH_MIN_INSTANCES`], for comparison) | | 0.07-0.08 s; 1.83 / 1.85; 2.77 / 3.27 | 1.04-1.29 s (PLOC at 10^6); 1.36 / 1.28; 2.03 / 2.64 |
///
/// Per ray at 10^5, the SAH tree visits 15-26% fewer TLAS nodes than the
/// PLOC one and enters 2-7% fewer instances (19.8 against 23.3 nodes from
/// the centre, 9.8 against 13.2 from (0.37, 0.41)). From the centre the
/// first split planes pass through the eye, which makes any of these trees
/// slower there and the ranking between them partly luck (at 10^6 `Fast`'s
/// coarser planes happened to miss the eye); off the centre `Fast` traces
/// slowest and `High` and `Balanced` about alike. Reinsertion after the SAH build:
/// ratio 0.2 changed nothing at 10^6 for 0.2 s more, ratio 1.0 made rays
/// 10-20% slower.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TlasQuality {
    Fast,
    Balanced,
    High,
}

impl TlasQuality {
    /// Parses `fast`, `balanced` or `high`.
    pub fn from_name(name: &str) -> Option<TlasQuality> {
        match name {
            "fast" => Some(TlasQuality::Fast),
            "balanced" => Some(TlasQuality::Balanced),
            "high" => Some(TlasQuality::High),
            _ => None,
        }
    }
}

/// How the TLAS is built.
#[derive(Clone, Copy, Debug)]
pub struct TlasOptions {
    /// obvhs preset (PLOC search distance, sort precision, reinsertion
    /// ratio; collapse is not used); `max_prims_per_leaf` is the most
    /// instances per leaf, clamped to 1..=8.
    pub build: BvhBuildParams,
    /// With more instances than this, the binary tree is built top-down
    /// with binned SAH (`accel::sah`, no reinsertion after it) instead of
    /// with obvhs's PLOC and reinsertion (`build`); `usize::MAX` never.
    pub sah_above: usize,
    /// The SAH build bins sets of at least twice this many instances on
    /// an evenly strided sample of this many to twice as many
    /// (`usize::MAX`: every instance, at every split).
    pub sah_sample: usize,
    /// Partial re-braiding: the most references (TLAS leaf entries) an
    /// instance may be opened into, each a group of its BLAS root's
    /// children (1: every instance is one reference; at most 8). The
    /// references in all are at most this many times the instances; a
    /// scene where that could pass [`MAX_INSTANCES`] keeps whole instances.
    pub rebraid: usize,
    /// An instance is opened only when its groups' summed half areas are
    /// below this fraction of its whole box's.
    pub rebraid_gain: f32,
}

/// The scenes' default [`TlasOptions::rebraid`] (the library's own
/// default, [`TlasOptions::default`], is 1: whole instances).
pub const DEFAULT_REBRAID: usize = 1;

/// The default [`TlasOptions::rebraid_gain`].
pub const REBRAID_GAIN: f32 = 0.9;

impl Default for TlasOptions {
    /// [`TlasQuality::Balanced`].
    fn default() -> Self {
        TlasOptions::with_quality(TlasQuality::Balanced)
    }
}

impl TlasOptions {
    /// The build for a [`TlasQuality`].
    pub fn with_quality(q: TlasQuality) -> TlasOptions {
        let slow = BvhBuildParams {
            max_prims_per_leaf: TLAS_LEAF_INSTANCES,
            pre_split: false,
            ..BvhBuildParams::slow_build()
        };
        let (build, sah_above, sah_sample) = match q {
            TlasQuality::High => (
                BvhBuildParams {
                    reinsertion_batch_ratio: 1.0,
                    ..slow
                },
                SAH_MIN_INSTANCES,
                SAH_SAMPLE,
            ),
            TlasQuality::Balanced => (slow, 0, SAH_SAMPLE),
            TlasQuality::Fast => (slow, 0, FAST_SAMPLE),
        };
        TlasOptions {
            build,
            sah_above,
            sah_sample,
            rebraid: 1,
            rebraid_gain: REBRAID_GAIN,
        }
    }
}

/// Bytes and counts of a built [`TwoLevelBvh`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MemoryReport {
    /// Instance records (a 48-byte matrix plus a 2-byte BLAS index each).
    pub instance_bytes: usize,
    /// TLAS nodes and its instance-index array.
    pub tlas_bytes: usize,
    /// BLAS nodes, summed over BLAS.
    pub blas_node_bytes: usize,
    /// BLAS triangle data (corner, edges and triangle ids in blocks of 4).
    pub blas_triangle_bytes: usize,
    /// Analytic primitives and their boxes.
    pub analytic_bytes: usize,
    pub instances: usize,
    /// Triangles over all BLAS, each counted once.
    pub unique_triangles: u64,
    /// Triangles summed over instances (group instances count every
    /// triangle they expand to).
    pub effective_triangles: u64,
    /// Groups (multi-level instancing): their member records and TLAS.
    pub groups: GroupMemory,
}

impl MemoryReport {
    pub fn total_bytes(&self) -> usize {
        self.instance_bytes
            + self.tlas_bytes
            + self.blas_node_bytes
            + self.blas_triangle_bytes
            + self.analytic_bytes
            + self.groups.bytes
    }

    /// Instance record plus TLAS share, per instance.
    pub fn bytes_per_instance(&self) -> f64 {
        (self.instance_bytes + self.tlas_bytes) as f64 / self.instances.max(1) as f64
    }
}

/// Instanced meshes plus analytic primitives.
///
/// Instances whose BLAS index is out of range or whose BLAS holds no
/// triangle are kept (see [`TwoLevelBvh::instance`]) but are not in the TLAS (they
/// can never be hit); [`TwoLevelBvh::skipped_instances`] counts them.
pub struct TwoLevelBvh {
    blas: Vec<Blas>,
    /// instance_from_world per instance, by columns (what traversal reads).
    cols: Vec<Cols>,
    /// BLAS index per instance.
    blas_ids: Vec<u16>,
    analytic: Vec<Analytic>,
    analytic_boxes: Vec<Aabb>,
    tlas: Wide,
    /// Instance record per TLAS leaf slot (re-braided TLAS only: other
    /// leaves name their record).
    tlas_ids: Vec<u32>,
    /// Which instance each record holds (`cols` and `blas_ids` are in
    /// the order the TLAS reaches them: `records.rs`).
    order: records::Order,
    /// Per TLAS leaf slot, where the instance's BLAS walk begins (a
    /// re-braided reference); empty when every slot is a whole instance.
    tlas_starts: Vec<Start>,
    /// Largest stack any BLAS needs.
    blas_stack: usize,
    bounds: Aabb,
    skipped: usize,
    avx2: bool,
    /// Per BLAS: whether its triangles' hits go through a [`HitFilter`]
    /// (alpha cut-outs); empty when none does.
    cutout: Vec<bool>,
    /// Groups: instance entries whose BLAS index is `blas.len() + g` place
    /// group `g`; empty in a two-level scene, which then never takes the
    /// grouped walk.
    groups: Vec<group::Group>,
}

/// Decides whether a triangle hit counts: the alpha cut-out test, called
/// only for the triangles of BLAS marked by [`TwoLevelBvh::set_cutout`].
/// Chosen at compile time: [`Opaque`] compiles to the plain leaf test.
pub trait HitFilter {
    const ACTIVE: bool;
    /// Whether the hit of triangle `prim` of BLAS `blas` at barycentrics
    /// `(u, v)` counts. Must be a pure function of its arguments.
    fn accept(&self, blas: u32, prim: u32, u: f32, v: f32) -> bool;
}

/// Every hit counts.
pub struct Opaque;

impl HitFilter for Opaque {
    const ACTIVE: bool = false;
    #[inline(always)]
    fn accept(&self, _: u32, _: u32, _: f32, _: f32) -> bool {
        true
    }
}

/// A closure `(blas, prim, u, v) -> bool` as a [`HitFilter`].
pub struct FilterFn<F>(pub F);

impl<F: Fn(u32, u32, f32, f32) -> bool> HitFilter for FilterFn<F> {
    const ACTIVE: bool = true;
    #[inline(always)]
    fn accept(&self, blas: u32, prim: u32, u: f32, v: f32) -> bool {
        (self.0)(blas, prim, u, v)
    }
}

impl TwoLevelBvh {
    pub fn build(
        blas: Vec<Blas>,
        instances: Vec<Instance>,
        analytic: Vec<Analytic>,
    ) -> TwoLevelBvh {
        Self::build_with(blas, instances, analytic, TlasOptions::default())
    }

    /// The balanced TLAS options ([`TlasOptions::default`]).
    pub fn default_tlas_params() -> TlasOptions {
        TlasOptions::default()
    }

    /// Builds with explicit TLAS options.
    ///
    /// # Panics
    /// With more than [`MAX_BLAS`] BLAS or [`MAX_INSTANCES`] instances (the
    /// scene builder reports both as errors first).
    pub fn build_with(
        blas: Vec<Blas>,
        instances: Vec<Instance>,
        analytic: Vec<Analytic>,
        options: TlasOptions,
    ) -> TwoLevelBvh {
        Self::build_grouped(blas, Vec::new(), instances, analytic, options)
            .expect("no groups, nothing to misorder")
    }

    /// Builds with groups (multi-level instancing): `groups[g]` is a list of
    /// member placements (group space from the parent's space), each
    /// member's BLAS index either a BLAS (`< blas.len()`) or an earlier
    /// group (`blas.len() + h`, `h < g`); an instance (or member) whose
    /// index is `blas.len() + g` places group `g`. Each group's TLAS is
    /// built once and shared by all its instances. Re-braiding is not
    /// applied to a scene with groups.
    ///
    /// # Errors
    /// A member referring to a later group or out of range, or groups
    /// nested deeper than [`MAX_GROUP_DEPTH`].
    ///
    /// # Panics
    /// With more than [`MAX_BLAS`] BLAS and groups or [`MAX_INSTANCES`]
    /// instances (the scene builder reports both as errors first).
    pub fn build_grouped(
        blas: Vec<Blas>,
        groups: Vec<Vec<Instance>>,
        instances: Vec<Instance>,
        analytic: Vec<Analytic>,
        mut options: TlasOptions,
    ) -> Result<TwoLevelBvh, super::AccelError> {
        assert!(
            blas.len() + groups.len() <= MAX_BLAS,
            "more than {MAX_BLAS} BLAS"
        );
        if !groups.is_empty() {
            options.rebraid = 1;
        }
        let mut hulls: Vec<Vec<Aabb>> = blas.iter().map(|b| b.root_child_boxes()).collect();
        let mut built = Vec::with_capacity(groups.len());
        for (g, members) in groups.into_iter().enumerate() {
            let grp = group::Group::build(g, members, &blas, &hulls, &built, &options)?;
            hulls.push(grp.hull.clone());
            built.push(grp);
        }
        assert!(
            instances.len() <= MAX_INSTANCES,
            "more than {MAX_INSTANCES} instances"
        );
        // PLOC's leaf nodes straight from the instances, in parallel: world
        // boxes from the BLAS root's child boxes (tight under rotation), the
        // instance id as the node's index. No separate box array: at 10^6
        // instances that copy was 31 MiB of the peak.
        // References are named in a leaf's 28 bits: a budget that could
        // exceed them keeps whole instances.
        let rebraid =
            options.rebraid > 1 && instances.len().saturating_mul(options.rebraid) <= MAX_INSTANCES;
        let (mut leaves, refs) = if rebraid {
            rebraided_leaves(&blas, &instances, options.rebraid, options.rebraid_gain)
        } else {
            (instance_leaves(&hulls, &instances), Vec::new())
        };
        drop(hulls);
        // Instances that can never be hit are left out.
        let count = leaves.len();
        if !leaves.par_iter().all(Leaf::hittable) {
            leaves.retain(Leaf::hittable);
        }
        let skipped = if refs.is_empty() {
            count - leaves.len()
        } else {
            // References come in instance order, an instance's together.
            let entered = (0..refs.len())
                .filter(|&k| k == 0 || refs[k - 1].0 != refs[k].0)
                .count();
            instances.len() - entered
        };
        // Min and max only: the same box for any split of the work.
        let bounds = leaves
            .par_iter()
            .map(|n| n.aabb())
            .reduce(|| Aabb::INVALID, |a, b| a.union(&b));
        let (mut tlas, mut tlas_ids) = tlas_from_leaves(leaves, &options);
        let order = if refs.is_empty() {
            records::tlas_order(&mut tlas, &mut tlas_ids, instances.len())
        } else {
            records::Order::default()
        };
        // The stored form, written once in record order after the build's
        // temporaries are gone (a reordered copy of it was 48 bytes per
        // instance more at the peak).
        let (cols, blas_ids) = records::stored(&instances, &order);
        drop(instances);
        let direct = tlas_ids.is_empty();
        if direct && !refs.is_empty() {
            // Leaves name their reference directly: slot k is reference k.
            tlas_ids = refs.par_iter().map(|r| r.0).collect();
        }
        // Re-braided: the leaves index `refs`; slots get the instance and
        // where its walk begins.
        let tlas_starts: Vec<Start> = tlas_ids
            .par_iter_mut()
            .enumerate()
            .map(|(k, slot)| {
                let r = if direct { k } else { *slot as usize };
                match refs.get(r) {
                    Some(&(inst, start)) => {
                        *slot = inst;
                        start
                    }
                    None => Start::ROOT,
                }
            })
            .collect();
        let tlas_starts = if refs.is_empty() || tlas_starts.iter().all(|&s| s == Start::ROOT) {
            Vec::new()
        } else {
            tlas_starts
        };
        drop(refs);
        let analytic_boxes: Vec<Aabb> = analytic.iter().map(|a| a.aabb()).collect();
        let bounds = analytic_boxes.iter().fold(bounds, |a, b| a.union(b));
        let blas_stack = blas.iter().map(|b| b.wide.stack_needed).max().unwrap_or(0);
        Ok(TwoLevelBvh {
            blas,
            cols,
            blas_ids,
            analytic,
            analytic_boxes,
            tlas,
            tlas_ids,
            order,
            tlas_starts,
            blas_stack,
            bounds,
            skipped,
            avx2: detect_avx2(),
            cutout: Vec::new(),
            groups: built,
        })
    }

    /// Marks BLAS `blas` as holding alpha-tested triangles: the
    /// `*_filtered` queries ask their filter about its hits.
    pub fn set_cutout(&mut self, blas: usize, on: bool) {
        if self.cutout.len() < self.blas.len() {
            self.cutout.resize(self.blas.len(), false);
        }
        if let Some(c) = self.cutout.get_mut(blas) {
            *c = on;
        }
        if !self.cutout.iter().any(|&c| c) {
            self.cutout.clear();
        }
    }

    /// Record `id`'s columns and BLAS index, unchecked.
    ///
    /// # Safety
    /// `id` must be a record of the TLAS (every one has a BLAS).
    #[inline(always)]
    unsafe fn entry(&self, id: u32) -> (&Cols, usize) {
        let id = id as usize;
        debug_assert!(id < self.cols.len() && (self.blas_ids[id] as usize) < self.blas.len());
        // SAFETY: as the caller guarantees.
        unsafe {
            (
                self.cols.get_unchecked(id),
                *self.blas_ids.get_unchecked(id) as usize,
            )
        }
    }

    /// TLAS leaf slot `slot`'s record and where its BLAS walk begins.
    #[inline(always)]
    fn slot(&self, slot: usize) -> (u32, Start) {
        let id = slot_item(&self.tlas_ids, slot);
        match self.tlas_starts.get(slot) {
            Some(&s) => (id, s),
            None => (id, Start::ROOT),
        }
    }

    /// TLAS leaf references: instances, or parts of instances where the
    /// TLAS is re-braided ([`TlasOptions::rebraid`]).
    pub fn reference_count(&self) -> usize {
        match (self.tlas.nodes.is_empty(), self.tlas_ids.is_empty()) {
            (true, _) => 0,
            (false, true) => self.cols.len() - self.skipped,
            (false, false) => self.tlas_ids.len(),
        }
    }

    /// Whether any BLAS is marked by [`TwoLevelBvh::set_cutout`].
    pub fn has_cutouts(&self) -> bool {
        !self.cutout.is_empty()
    }

    /// Whether BLAS `blas` is marked by [`TwoLevelBvh::set_cutout`].
    #[inline(always)]
    pub fn is_cutout(&self, blas: usize) -> bool {
        self.cutout.get(blas).copied().unwrap_or(false)
    }

    /// [`TwoLevelBvh::intersect`] where the hits of marked BLAS count only
    /// when `filter` accepts them.
    pub fn intersect_filtered<F: HitFilter>(&self, ray: &Ray, filter: &F) -> Hit {
        let hit = self.intersect_analytic(ray);
        if self.tlas.nodes.is_empty() {
            return hit;
        }
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: AVX2 and FMA were detected at build.
            return unsafe { self.intersect_filtered_avx2(ray, hit, filter) };
        }
        self.intersect_with::<Scalar, F>(ray, hit, filter)
    }

    /// [`TwoLevelBvh::occluded`] where the hits of marked BLAS count only
    /// when `filter` accepts them.
    pub fn occluded_filtered<F: HitFilter>(&self, ray: &Ray, filter: &F) -> bool {
        if self.occluded_analytic(ray) {
            return true;
        }
        if self.tlas.nodes.is_empty() {
            return false;
        }
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: AVX2 and FMA were detected at build.
            return unsafe { self.occluded_filtered_avx2(ray, filter) };
        }
        self.occluded_with::<Scalar, F>(ray, filter)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn intersect_filtered_avx2<F: HitFilter>(&self, ray: &Ray, hit: Hit, filter: &F) -> Hit {
        self.intersect_with::<super::traverse::Avx2, F>(ray, hit, filter)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn occluded_filtered_avx2<F: HitFilter>(&self, ray: &Ray, filter: &F) -> bool {
        self.occluded_with::<super::traverse::Avx2, F>(ray, filter)
    }

    /// Closest hit in `[ray.tmin, ray.tmax]`; on a miss `!is_hit()` and
    /// `t == ray.tmax`. `t` is in units of `ray.direction` (not normalised).
    pub fn intersect(&self, ray: &Ray) -> Hit {
        self.intersect_filtered(ray, &Opaque)
    }

    /// [`TwoLevelBvh::intersect`] (same instruction set) that also adds the work
    /// it did to `counts`: for analysis (examples/traversal_probe
    /// `counts`), slower than the plain path.
    pub fn intersect_counted(&self, ray: &Ray, counts: &mut TraversalCounts) -> Hit {
        let hit = self.intersect_counted_inner(ray);
        let mut c = Counting::<Scalar>::take();
        c.rays = 1;
        counts.add(&c);
        hit
    }

    fn intersect_counted_inner(&self, ray: &Ray) -> Hit {
        let hit = self.intersect_analytic(ray);
        if self.tlas.nodes.is_empty() {
            return hit;
        }
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: AVX2 and FMA were detected at build.
            return unsafe { self.intersect_counted_avx2(ray, hit) };
        }
        self.intersect_with::<Counting<Scalar>, Opaque>(ray, hit, &Opaque)
    }

    /// Whether anything is hit in `[ray.tmin, ray.tmax]`; stops at the first hit.
    pub fn occluded(&self, ray: &Ray) -> bool {
        self.occluded_filtered(ray, &Opaque)
    }

    /// The portable path, whatever the CPU (tests compare it with the SIMD one).
    pub fn intersect_scalar(&self, ray: &Ray) -> Hit {
        let hit = self.intersect_analytic(ray);
        if self.tlas.nodes.is_empty() {
            return hit;
        }
        self.intersect_with::<Scalar, Opaque>(ray, hit, &Opaque)
    }

    /// Whether anything is hit, portable path.
    pub fn occluded_scalar(&self, ray: &Ray) -> bool {
        if self.occluded_analytic(ray) {
            return true;
        }
        !self.tlas.nodes.is_empty() && self.occluded_with::<Scalar, Opaque>(ray, &Opaque)
    }

    /// Closest analytic hit (a flat list: scenes hold few of them).
    fn intersect_analytic(&self, ray: &Ray) -> Hit {
        let mut hit = Hit::none(ray.tmax);
        for (i, a) in self.analytic.iter().enumerate() {
            if self.analytic_boxes[i].intersect_ray(ray) > hit.t {
                continue;
            }
            let mut r = *ray;
            r.tmax = hit.t;
            if let Some((t, uv)) = a.intersect(&r)
                && t >= r.tmin
                && t <= r.tmax
            {
                hit = Hit {
                    t,
                    u: uv.x,
                    v: uv.y,
                    instance: Hit::ANALYTIC,
                    prim: i as u32,
                    path: Hit::NO_PATH,
                };
            }
        }
        hit
    }

    fn occluded_analytic(&self, ray: &Ray) -> bool {
        self.analytic
            .iter()
            .zip(&self.analytic_boxes)
            .any(|(a, b)| {
                b.intersect_ray(ray) <= ray.tmax
                    && a.intersect(ray)
                        .is_some_and(|(t, _)| t >= ray.tmin && t <= ray.tmax)
            })
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn intersect_counted_avx2(&self, ray: &Ray, hit: Hit) -> Hit {
        self.intersect_with::<Counting<super::traverse::Avx2>, Opaque>(ray, hit, &Opaque)
    }

    #[inline(always)]
    fn intersect_with<I: Isa, F: HitFilter>(&self, ray: &Ray, mut hit: Hit, filter: &F) -> Hit {
        if !self.groups.is_empty() {
            return self.intersect_grouped::<I, F>(ray, hit, filter);
        }
        let mut tbuf = [MaybeUninit::<Entry>::uninit(); INLINE_STACK];
        let mut bbuf = [MaybeUninit::<Entry>::uninit(); INLINE_STACK];
        let (mut theap, mut bheap) = (Vec::new(), Vec::new());
        let tstack = stack(&mut tbuf, &mut theap, self.tlas.stack_needed);
        let bstack = stack(&mut bbuf, &mut bheap, self.blas_stack);
        let mut r = RayK::new(ray.origin, ray.direction, ray.tmin, hit.t);
        let mut found = false;
        // SAFETY: I is available (caller), stacks hold stack_needed entries.
        unsafe {
            walk::<I, _, false>(&self.tlas.nodes, &mut r, tstack, Start::ROOT, |leaf, r| {
                let (first, count) = leaf_range(leaf);
                for slot in first as usize..(first + count) as usize {
                    let (id, start) = self.slot(slot);
                    // SAFETY: the TLAS holds only instances with a BLAS.
                    let (m, blas_id) = self.entry(id);
                    I::entered();
                    let (lo, ld) = m.ray(r.o, r.d);
                    let mut lr = RayK::new(lo, ld, r.tmin, r.tmax);
                    if let Some((t, u, v, prim)) =
                        self.blas_closest::<I, F>(blas_id, &mut lr, bstack, start, filter)
                    {
                        r.tmax = t;
                        found = true;
                        hit = Hit {
                            t,
                            u,
                            v,
                            instance: id,
                            prim,
                            path: Hit::NO_PATH,
                        };
                    }
                }
                false
            });
        }
        if found {
            hit.instance = self.order.id(hit.instance);
        }
        hit
    }

    /// BLAS `blas_id`, unchecked, and whether its hits go through the
    /// filter `F`.
    ///
    /// # Safety
    /// `blas_id` must be below the BLAS count.
    #[inline(always)]
    unsafe fn blas_for<F: HitFilter>(&self, blas_id: usize) -> (&Blas, bool) {
        debug_assert!(blas_id < self.blas.len());
        // SAFETY: as the caller guarantees.
        let blas = unsafe { self.blas.get_unchecked(blas_id) };
        (blas, F::ACTIVE && self.is_cutout(blas_id))
    }

    /// The closest hit `(t, u, v, triangle)` of a ray (in the BLAS's
    /// space) in BLAS `blas_id`, walked from `start`.
    ///
    /// # Safety
    /// `I` must be available; `blas_id` must be below the BLAS count;
    /// `bstack` must hold [`TwoLevelBvh::blas_stack`] entries plus the slack.
    #[inline(always)]
    unsafe fn blas_closest<I: Isa, F: HitFilter>(
        &self,
        blas_id: usize,
        lr: &mut RayK,
        bstack: &mut [MaybeUninit<Entry>],
        start: Start,
        filter: &F,
    ) -> Option<(f32, f32, f32, u32)> {
        // SAFETY: as the caller's.
        let (blas, cut) = unsafe { self.blas_for::<F>(blas_id) };
        let mut best = None;
        // SAFETY: as the caller's.
        unsafe {
            walk::<I, _, false>(&blas.wide.nodes, lr, bstack, start, |leaf, lr| {
                Self::leaf_closest::<I, F>(blas, blas_id, cut, filter, leaf, lr, &mut best);
                false
            });
        }
        best
    }

    /// Tests the triangles of leaf `leaf` of `blas` (BLAS `blas_id`, its
    /// hits filtered when `cut`): a hit within `lr.tmax` shortens it and
    /// becomes `best`.
    ///
    /// # Safety
    /// `I` must be available; `leaf` must be a leaf reference of `blas`.
    #[inline(always)]
    unsafe fn leaf_closest<I: Isa, F: HitFilter>(
        blas: &Blas,
        blas_id: usize,
        cut: bool,
        filter: &F,
        leaf: u32,
        lr: &mut RayK,
        best: &mut Option<(f32, f32, f32, u32)>,
    ) {
        for (pair, both) in blas.leaf_pairs(leaf) {
            // SAFETY: as the caller guarantees.
            let (mut mask, t, u, v) = unsafe { I::tri8(pair, both, lr) };
            while mask != 0 {
                let k = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                if t[k] <= lr.tmax {
                    let prim = pair[k >> 2].id[k & 3];
                    if cut && !filter.accept(blas_id as u32, prim, u[k], v[k]) {
                        continue;
                    }
                    lr.tmax = t[k];
                    *best = Some((t[k], u[k], v[k], prim));
                }
            }
        }
    }

    /// Whether a triangle of leaf `leaf` of `blas` is hit (and, when
    /// `cut`, accepted by the filter).
    ///
    /// # Safety
    /// As [`TwoLevelBvh::leaf_closest`].
    #[inline(always)]
    unsafe fn leaf_any<I: Isa, F: HitFilter>(
        blas: &Blas,
        blas_id: usize,
        cut: bool,
        filter: &F,
        leaf: u32,
        lr: &RayK,
    ) -> bool {
        for (pair, both) in blas.leaf_pairs(leaf) {
            // SAFETY: as the caller guarantees.
            let (mut mask, _, u, v) = unsafe { I::tri8(pair, both, lr) };
            if !cut {
                if mask != 0 {
                    return true;
                }
                continue;
            }
            while mask != 0 {
                let k = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                if filter.accept(blas_id as u32, pair[k >> 2].id[k & 3], u[k], v[k]) {
                    return true;
                }
            }
        }
        false
    }

    /// Whether a ray (in the BLAS's space) hits BLAS `blas_id`, walked
    /// from `start`.
    ///
    /// # Safety
    /// As [`TwoLevelBvh::blas_closest`].
    #[inline(always)]
    unsafe fn blas_occluded<I: Isa, F: HitFilter>(
        &self,
        blas_id: usize,
        lr: &mut RayK,
        bstack: &mut [MaybeUninit<Entry>],
        start: Start,
        filter: &F,
    ) -> bool {
        // SAFETY: as the caller's.
        let (blas, cut) = unsafe { self.blas_for::<F>(blas_id) };
        let mut found = false;
        // SAFETY: as the caller's.
        unsafe {
            walk::<I, _, true>(&blas.wide.nodes, lr, bstack, start, |leaf, lr| {
                found = Self::leaf_any::<I, F>(blas, blas_id, cut, filter, leaf, lr);
                found
            });
        }
        found
    }

    #[inline(always)]
    fn occluded_with<I: Isa, F: HitFilter>(&self, ray: &Ray, filter: &F) -> bool {
        if !self.groups.is_empty() {
            return self.occluded_grouped::<I, F>(ray, filter);
        }
        let mut tbuf = [MaybeUninit::<Entry>::uninit(); INLINE_STACK];
        let mut bbuf = [MaybeUninit::<Entry>::uninit(); INLINE_STACK];
        let (mut theap, mut bheap) = (Vec::new(), Vec::new());
        let tstack = stack(&mut tbuf, &mut theap, self.tlas.stack_needed);
        let bstack = stack(&mut bbuf, &mut bheap, self.blas_stack);
        let mut r = RayK::new(ray.origin, ray.direction, ray.tmin, ray.tmax);
        let mut found = false;
        // SAFETY: as in intersect_with.
        unsafe {
            walk::<I, _, true>(&self.tlas.nodes, &mut r, tstack, Start::ROOT, |leaf, r| {
                let (first, count) = leaf_range(leaf);
                for slot in first as usize..(first + count) as usize {
                    let (id, start) = self.slot(slot);
                    // SAFETY: as in intersect_with.
                    let (m, blas_id) = self.entry(id);
                    let (lo, ld) = m.ray(r.o, r.d);
                    let mut lr = RayK::new(lo, ld, r.tmin, r.tmax);
                    if self.blas_occluded::<I, F>(blas_id, &mut lr, bstack, start, filter) {
                        found = true;
                        return true;
                    }
                }
                false
            });
        }
        found
    }

    /// Instance `i` (its placement and BLAS), as given to the build.
    ///
    /// # Panics
    /// When `i >= self.instance_count()`.
    #[inline]
    pub fn instance(&self, i: u32) -> Instance {
        assert!(
            (i as usize) < self.cols.len(),
            "instance {i} of {}",
            self.cols.len()
        );
        let r = self.order.record(i) as usize;
        Instance::from_parts(self.cols[r].rows(), self.blas_ids[r] as u32)
    }

    pub fn instance_count(&self) -> usize {
        self.cols.len()
    }

    /// Every instance, in order.
    pub fn instances(&self) -> impl ExactSizeIterator<Item = Instance> + '_ {
        (0..self.cols.len() as u32).map(|i| self.instance(i))
    }

    pub fn blas(&self, i: u32) -> &Blas {
        &self.blas[i as usize]
    }

    pub fn blas_count(&self) -> usize {
        self.blas.len()
    }

    pub fn analytic(&self) -> &[Analytic] {
        &self.analytic
    }

    /// Instances left out of the TLAS (bad BLAS index or empty BLAS).
    pub fn skipped_instances(&self) -> usize {
        self.skipped
    }

    /// World bounds of everything that can be hit.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// Whether traversal uses the AVX2 + FMA path on this CPU.
    pub fn uses_avx2(&self) -> bool {
        self.avx2
    }

    pub fn memory(&self) -> MemoryReport {
        let mut per_blas = vec![0u64; self.blas.len()];
        for &b in &self.blas_ids {
            if let Some(c) = per_blas.get_mut(b as usize) {
                *c += 1;
            }
        }
        let effective = per_blas
            .iter()
            .zip(&self.blas)
            .map(|(&n, b)| n * b.triangle_count() as u64)
            .sum::<u64>()
            + self.group_instance_triangles();
        MemoryReport {
            instance_bytes: self.cols.len() * (std::mem::size_of::<Cols>() + 2)
                + self.order.bytes(),
            tlas_bytes: self.tlas.nodes.len() * std::mem::size_of::<wide::QuantizedNode>()
                + self.tlas_ids.len() * 4
                + self.tlas_starts.len() * std::mem::size_of::<Start>(),
            blas_node_bytes: self.blas.iter().map(|b| b.node_bytes()).sum(),
            blas_triangle_bytes: self.blas.iter().map(|b| b.triangle_bytes()).sum(),
            analytic_bytes: self.analytic.len()
                * (std::mem::size_of::<Analytic>() + std::mem::size_of::<Aabb>()),
            instances: self.cols.len(),
            unique_triangles: self.blas.iter().map(|b| b.triangle_count() as u64).sum(),
            effective_triangles: effective,
            groups: self.group_memory(),
        }
    }
}

/// The TLAS leaves straight from the instances, in parallel: world boxes
/// from the BLAS root's child boxes (tight under rotation), the instance
/// index as the leaf's id (an invalid box for an instance that can never
/// be hit). No separate box array: at 10^6 instances that copy was 31 MiB
/// of the peak.
fn instance_leaves(hulls: &[Vec<Aabb>], instances: &[Instance]) -> Vec<Leaf> {
    instances
        .par_iter()
        .enumerate()
        .map(|(i, inst)| {
            let aabb = match hulls.get(inst.blas() as usize) {
                Some(h) if !h.is_empty() => {
                    let (m, pad) = fast_world_from_instance(inst);
                    h.iter().fold(Aabb::INVALID, |acc, b| {
                        acc.union(&transform_box(&m, b, pad))
                    })
                }
                _ => Aabb::INVALID,
            };
            Leaf::new(aabb, i as u32)
        })
        .collect()
}

/// The re-braided leaves: each instance's references ([`rebraid::open`]),
/// the node's index pointing into the returned (instance, start) list, in
/// instance order.
fn rebraided_leaves(
    blas: &[Blas],
    instances: &[Instance],
    budget: usize,
    gain: f32,
) -> (Vec<Leaf>, Vec<(u32, Start)>) {
    let refs: Vec<(Aabb, u32, Start)> = instances
        .par_iter()
        .enumerate()
        .flat_map_iter(|(i, inst)| {
            let groups = rebraid::open(inst, blas.get(inst.blas() as usize), budget, gain);
            groups
                .into_iter()
                .flat_map(move |g| g.into_items().map(move |(b, s)| (b, i as u32, s)))
        })
        .collect();
    let leaves = refs
        .par_iter()
        .enumerate()
        .map(|(k, r)| Leaf::new(r.0, k as u32))
        .collect();
    let refs = refs.into_par_iter().map(|(_, i, s)| (i, s)).collect();
    (leaves, refs)
}

/// The 8-wide TLAS over prepared leaves (one instance each, the leaf's id
/// the instance index) and its leaf slots' instance ids (empty when each
/// leaf reference names its instance itself).
fn tlas_from_leaves(leaves: Vec<Leaf>, options: &TlasOptions) -> (Wide, Vec<u32>) {
    if leaves.is_empty() {
        return (Wide::default(), Vec::new());
    }
    let params = options.build;
    let group = params.max_prims_per_leaf.clamp(1, wide::MAX_LEAF_ITEMS);
    // One instance per leaf: built straight into wide nodes (the same tree
    // as the binary SAH build collapsed, without the binary tree).
    if group == 1 && leaves.len() > options.sah_above {
        return (
            super::sah_wide::build(leaves, options.sah_sample),
            Vec::new(),
        );
    }
    let bvh = if leaves.len() > options.sah_above {
        super::sah::build(leaves, options.sah_sample)
    } else {
        let mut bvh = ploc_from_leaves(leaves, &params);
        ReinsertionOptimizer::default().run(&mut bvh, params.reinsertion_batch_ratio, None);
        bvh
    };
    // Leaves hold instance ids already (primitive_indices). With one
    // instance per leaf the leaf reference holds the id itself: no slot
    // array, and one dependent load less per instance entered.
    let emit = |prims: &[u32], out: &mut Vec<u32>| {
        if group == 1 {
            return wide::leaf_ref(prims[0], 1);
        }
        let first = out.len() as u32;
        out.extend_from_slice(prims);
        wide::leaf_ref(first, prims.len() as u32)
    };
    wide::widen(&bvh, group, emit)
}

/// The item a TLAS leaf slot names: `ids[slot]`, or the slot itself where
/// leaves name their items directly (`ids` empty, [`tlas_from_leaves`]
/// with one item per leaf).
#[inline(always)]
pub(super) fn slot_item(ids: &[u32], slot: usize) -> u32 {
    if ids.is_empty() {
        slot as u32
    } else {
        ids[slot]
    }
}

fn ploc_from_leaves(leaves: Vec<Leaf>, params: &BvhBuildParams) -> Bvh2 {
    let n = leaves.len();
    let mut bvh = Bvh2::zeroed(n);
    bvh.reset_for_reuse(n, Some(leaves.iter().map(Leaf::id).collect()));
    let leaves: Vec<Bvh2Node> = leaves
        .iter()
        .enumerate()
        .map(|(i, l)| Bvh2Node::new(l.aabb(), 1, i as u32))
        .collect();
    let total = leaves.iter().fold(Aabb::INVALID, |a, l| a.union(&l.aabb));
    let mut builder = PlocBuilder {
        current_nodes: leaves,
        ..PlocBuilder::new()
    };
    let (precision, depth) = (params.sort_precision, params.search_depth_threshold);
    use obvhs::ploc::PlocSearchDistance as D;
    match params.ploc_search_distance {
        D::Minimum => builder.build_ploc_from_leaves::<1, false>(&mut bvh, total, precision, depth),
        D::VeryLow => builder.build_ploc_from_leaves::<2, false>(&mut bvh, total, precision, depth),
        D::Low => builder.build_ploc_from_leaves::<6, false>(&mut bvh, total, precision, depth),
        D::Medium => builder.build_ploc_from_leaves::<14, false>(&mut bvh, total, precision, depth),
        D::High => builder.build_ploc_from_leaves::<24, false>(&mut bvh, total, precision, depth),
        D::VeryHigh => {
            builder.build_ploc_from_leaves::<32, false>(&mut bvh, total, precision, depth)
        }
    }
    bvh
}

/// The inline buffer when it is deep enough, else a heap stack (only for
/// pathologically deep trees; never per ray on ordinary scenes).
#[inline(always)]
fn stack<'a, E: Copy>(
    inline: &'a mut [MaybeUninit<E>],
    heap: &'a mut Vec<MaybeUninit<E>>,
    needed: usize,
) -> &'a mut [MaybeUninit<E>] {
    let needed = needed + PUSH_SLACK;
    if needed <= inline.len() {
        inline
    } else {
        heap.resize(needed, MaybeUninit::uninit());
        heap
    }
}

fn detect_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// instance_from_world by columns, 16-byte aligned:
/// `[c0x c0y c0z c1x | c1y c1z c2x c2y | c2z tx ty tz]` for the 3x3 block's
/// columns c0..c2 and the translation t. A point goes to instance space as
/// `c0*x + c1*y + c2*z + t`: four 16-byte loads (the fourth lane of each is
/// the next column's first entry, ignored), one shuffle and six SIMD
/// operations. Stored as rows it took 12 scalar loads and 8 shuffles; per
/// entered instance that was about 30 instructions of the 170 spent
/// entering it (valgrind, see examples/traversal_probe).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
struct Cols([f32; 12]);

const _: () = assert!(std::mem::size_of::<Cols>() == 48);

impl Cols {
    fn from_rows(r: &[f32; 12]) -> Cols {
        Cols([
            r[0], r[4], r[8], r[1], r[5], r[9], r[2], r[6], r[10], r[3], r[7], r[11],
        ])
    }

    fn rows(&self) -> [f32; 12] {
        let c = &self.0;
        [
            c[0], c[3], c[6], c[9], c[1], c[4], c[7], c[10], c[2], c[5], c[8], c[11],
        ]
    }

    /// The three columns of the 3x3 block (lane 3 unspecified).
    #[inline(always)]
    fn linear(&self) -> [Vec3A; 3] {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: each 16-byte load lies inside the 48-byte record.
        unsafe {
            use std::arch::x86_64::_mm_loadu_ps;
            let p = self.0.as_ptr();
            [
                Vec3A::from(_mm_loadu_ps(p)),
                Vec3A::from(_mm_loadu_ps(p.add(3))),
                Vec3A::from(_mm_loadu_ps(p.add(6))),
            ]
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let c = &self.0;
            [
                Vec3A::new(c[0], c[1], c[2]),
                Vec3A::new(c[3], c[4], c[5]),
                Vec3A::new(c[6], c[7], c[8]),
            ]
        }
    }

    /// The translation column.
    #[inline(always)]
    fn translation(&self) -> Vec3A {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: an aligned load of the record's last 16 bytes.
        unsafe {
            use std::arch::x86_64::{_mm_load_ps, _mm_shuffle_ps};
            let v = _mm_load_ps(self.0.as_ptr().add(8));
            Vec3A::from(_mm_shuffle_ps::<0b11_11_10_01>(v, v))
        }
        #[cfg(not(target_arch = "x86_64"))]
        Vec3A::new(self.0[9], self.0[10], self.0[11])
    }

    /// A world ray's origin and direction in instance space (the direction
    /// not normalised, so t carries across).
    #[inline(always)]
    fn ray(&self, o: Vec3A, d: Vec3A) -> (Vec3A, Vec3A) {
        let [c0, c1, c2] = self.linear();
        let (x, y, z) = (Vec3A::splat(o.x), Vec3A::splat(o.y), Vec3A::splat(o.z));
        let lo = c0.mul_add(x, c1.mul_add(y, c2.mul_add(z, self.translation())));
        let (x, y, z) = (Vec3A::splat(d.x), Vec3A::splat(d.y), Vec3A::splat(d.z));
        let ld = c0.mul_add(x, c1.mul_add(y, c2 * z));
        (lo, ld)
    }
}

/// The ray in instance space; direction not normalised, so t carries across.
#[inline(always)]
pub fn local_ray(inst: &Instance, r: &Ray) -> Ray {
    Ray::new(
        inst.point_to_instance(r.origin),
        inst.vector_to_instance(r.direction),
        r.tmin,
        r.tmax,
    )
}

/// World AABB of an instance-space box: its 8 corners through world_from_instance.
pub fn world_box(inst: &Instance, b: &Aabb) -> Aabb {
    transform_box(&inst.world_from_instance(), b, 4.0 * f32::EPSILON)
}

/// world_from_instance for the TLAS boxes, and the relative padding its
/// boxes need: glam's f32 inverse when it checks out (M * M^-1 within 1e-5
/// of the identity, true of every rotation-and-scale placement), padded by
/// 3e-5; else the f64 inverse, padded by 4 ulps. At 10^7 instances the f64
/// path cost about 0.2 CPU-seconds of the build.
fn fast_world_from_instance(inst: &Instance) -> (glam::Affine3A, f32) {
    let a = inst.instance_from_world();
    let m = a.inverse();
    let p = a.matrix3 * m.matrix3;
    let dev = (p.x_axis - Vec3A::X)
        .abs()
        .max((p.y_axis - Vec3A::Y).abs())
        .max((p.z_axis - Vec3A::Z).abs())
        .max_element();
    if dev <= 1e-5 && m.is_finite() {
        (m, 3e-5)
    } else {
        (inst.world_from_instance(), 4.0 * f32::EPSILON)
    }
}

/// World AABB of a box under `m` (Arvo: centre through `m`, half extent
/// through `|m|`), padded by `pad` relative to its coordinates (a few ulps
/// at least) so rounding never makes it smaller than the exact image.
fn transform_box(m: &glam::Affine3A, b: &Aabb, pad: f32) -> Aabb {
    let c = (b.min + b.max) * 0.5;
    let e = (b.max - b.min) * 0.5;
    let wc = m.transform_point3a(c);
    let abs = glam::Mat3A::from_cols(
        m.matrix3.x_axis.abs(),
        m.matrix3.y_axis.abs(),
        m.matrix3.z_axis.abs(),
    );
    let we = abs * e;
    let pad = (wc.abs() + we) * pad;
    Aabb::new(wc - we - pad, wc + we + pad)
}
