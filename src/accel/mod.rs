//! Acceleration structures: a two-level BVH over instanced meshes plus a
//! flat list of analytic primitives.
//!
//! * [`Blas`]: one per mesh (per prototype and LOD), built once and shared.
//! * [`Instance`]: 52 bytes, the instance-from-world 3x4 map and a BLAS
//!   index (stored in a [`TwoLevelBvh`] as 48 + 2 bytes).
//! * [`TwoLevelBvh`]: the TLAS over instance world bounds, the BLAS list and the
//!   analytic primitives; [`TwoLevelBvh::intersect`] (closest hit) and
//!   [`TwoLevelBvh::occluded`] (any hit, for shadow rays).
//!
//! Rays are transformed into instance space per candidate instance and never
//! normalised, so a hit distance in instance space is the world distance in
//! units of the world direction.
//!
//! Binary trees come from obvhs for a BLAS (its very slow preset: PLOC,
//! reinsertion, spatial pre-splits) and from our binned SAH builder
//! (`sah.rs`) for a group's TLAS (obvhs's PLOC up to 2^17 instances under
//! `TlasQuality::High`). Both are
//! then converted to our own 8-wide layout (`wide.rs`); the top-level TLAS,
//! one instance per leaf, is built from the same SAH splits straight into
//! that layout (`sah_wide.rs`). The layout: 224-byte
//! full-precision BLAS nodes chosen by an SAH-optimal collapse, 104-byte
//! TLAS nodes with child boxes quantised to 8 bits per plane, each node's
//! eight boxes tested at once with AVX2 + FMA (`traverse.rs`, detected once
//! at build, portable fallback otherwise), BLAS leaves of up to two blocks
//! of 4 triangles in SoA tested in one 8-lane pass (precomputed-edge
//! Möller–Trumbore), TLAS leaves of one instance (a group's of up to 3
//! member indices). Traversal is ordered (children sorted by entry distance) with a
//! stack sized from the tree depth. [`reference`] keeps obvhs's own closure
//! traversal for comparison; [`forest`] makes the synthetic forest the
//! benches use.
//!
//! ```
//! use glam::{Affine3A, Vec3, Vec3A};
//! use sylva::accel::{Blas, Instance, Ray, TwoLevelBvh};
//! let blas = Blas::build(&[Vec3::ZERO, Vec3::X, Vec3::Y], &[[0, 1, 2]]);
//! let inst = Instance::new(&Affine3A::from_translation(Vec3::new(0.0, 0.0, -5.0)), 0).unwrap();
//! let scene = TwoLevelBvh::build(vec![blas], vec![inst], vec![]);
//! let hit = scene.intersect(&Ray::new(Vec3A::new(0.25, 0.25, 0.0), -Vec3A::Z, 0.0, f32::INFINITY));
//! assert!(hit.is_hit() && (hit.t - 5.0).abs() < 1e-5 && hit.prim == 0 && hit.instance == 0);
//! ```

mod blas;
mod instance;
pub mod ray_order;
mod sah;
mod sah_wide;
mod traverse;
mod two_level;
mod wide;

pub use blas::{Blas, HIGH_QUALITY_TRIANGLES, triangle_corners};
pub use instance::Instance;
pub use obvhs::{aabb::Aabb, ray::Ray};
pub use traverse::TraversalCounts;
pub use two_level::{
    DEFAULT_REBRAID, FilterFn, GroupMemory, HitFilter, MAX_BLAS, MAX_GROUP_DEPTH, MAX_INSTANCES,
    MemoryReport, Opaque, PACKET, REBRAID_GAIN, SAH_MIN_INSTANCES, TLAS_LEAF_INSTANCES,
    TlasOptions, TlasQuality, TwoLevelBvh, local_ray, world_box,
};

/// A closest-hit record, lean: shading is computed once, after traversal.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct Hit {
    /// Ray parameter in units of the ray direction (not normalised).
    pub t: f32,
    /// Barycentric of corner 1 (`p = (1-u-v) p0 + u p1 + v p2`), or the
    /// analytic primitive's surface parameter.
    pub u: f32,
    /// Barycentric of corner 2, or the analytic surface parameter.
    pub v: f32,
    /// Instance index, or [`Hit::ANALYTIC`].
    pub instance: u32,
    /// Original triangle index in the mesh given to [`Blas::build`], or the
    /// analytic primitive's index; `u32::MAX` on a miss.
    pub prim: u32,
    /// Where `instance` places a group ([`TwoLevelBvh::build_grouped`]): the
    /// member index at each group level, top first, [`Hit::NO_MEMBER`] after
    /// the last (all of them for an instance of a BLAS).
    pub path: [u32; MAX_GROUP_DEPTH],
}

impl Hit {
    /// `instance` of a hit on an analytic primitive.
    pub const ANALYTIC: u32 = u32::MAX;

    /// A `path` entry below the hit's last group level.
    pub const NO_MEMBER: u32 = u32::MAX;

    /// The path of a hit on an instance of a BLAS.
    pub const NO_PATH: [u32; MAX_GROUP_DEPTH] = [Hit::NO_MEMBER; MAX_GROUP_DEPTH];

    /// Whether the hit lies inside a group instance.
    #[inline]
    pub fn in_group(&self) -> bool {
        self.path[0] != Hit::NO_MEMBER
    }

    /// No hit yet; `t` is the ray's `tmax`.
    #[inline]
    pub fn none(tmax: f32) -> Hit {
        Hit {
            t: tmax,
            u: 0.0,
            v: 0.0,
            instance: u32::MAX,
            prim: u32::MAX,
            path: Hit::NO_PATH,
        }
    }

    #[inline]
    pub fn is_hit(&self) -> bool {
        self.prim != u32::MAX
    }
}

/// Errors building acceleration-structure inputs.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum AccelError {
    #[error("instance transform has NaN or infinite entries")]
    NonFinite,
    #[error("instance transform is singular (determinant {det:e})")]
    Singular { det: f64 },
    #[error(
        "group {group}: member {member} refers to {child}, which is not a BLAS or an earlier group"
    )]
    GroupOrder {
        group: usize,
        member: usize,
        child: u32,
    },
    #[error("group {group} nests {depth} levels deep; at most {MAX_GROUP_DEPTH}")]
    GroupDepth { group: usize, depth: usize },
}
