//! Levels of detail: a chain of ever coarser meshes per prototype, each
//! with a measured geometric error, and the choice of a level per instance
//! from that error projected to pixels.
//!
//! ```no_run
//! use sylva::lod::{LodChain, select_level};
//! use sylva::lsystem::LSystem;
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let lsys = LSystem::parse_file("ecosystems/plants/abop_fig_2_6_monopodial.lsys")?;
//! let string = lsys.derive(None, 1)?;
//! let chain = LodChain::from_lsystem(&lsys, &string, 5)?;
//! println!("{:?} triangles, errors {:?}", chain.triangle_counts(), chain.errors());
//! # let camera: sylva::render::camera::Camera = todo!();
//! let level = select_level(&chain.errors(), 1.0, 120.0, camera.pixel_footprint(1.0), 1.0);
//! # Ok(()) }
//! ```
//!
//! # Building a chain
//! Level 0 is the full mesh; each next level has about half the triangles
//! of the previous one (accepted between 0.35x and 0.65x, aimed at 0.5x),
//! down to [`MIN_TRIANGLES`] or until no further halving is possible.
//!
//! * **Generated plants** ([`LodChain::from_lsystem`]): the same derived
//!   string is meshed again with a coarser [`Detail`](crate::lsystem::Detail)
//!   (Cook, Halstead, Planck & Ryu 2007, *Stochastic simplification of
//!   aggregate detail*). Per level the leaves kept are halved (the turtle
//!   keeps a leaf by a hash of its index, so each level's leaves are a subset
//!   of the previous level's, enlarged by `1/sqrt(keep)`), and the bark is
//!   coarsened along a one-parameter family `t` in [0, 1] (sides 12 to 3,
//!   longer spans, straighter joints merged, tip caps dropped, branches
//!   thinner than a geometrically growing width pruned), `t` and, when the
//!   bark alone cannot reach the target, `leaf_keep` found by bisection on
//!   the triangle count. The leaves' total area per material slot is then
//!   made equal to the full level's by rescaling each kept leaf about its
//!   base (the expected compensation made exact).
//! * **Imported meshes** ([`LodChain::from_mesh`], [`simplify`]): quadric
//!   error edge collapse (Garland & Heckbert 1997), see [`simplify`](mod@simplify).
//!   One progressive run, with a snapshot at each half.
//!
//! # Geometric error
//! Errors are measured, in the mesh's own units, never guessed:
//! * simplified meshes: the one-sided Hausdorff distance from the original
//!   mesh (its vertices and face centroids) to the level, found with
//!   closest-point queries in a BVH over the level's triangles;
//! * generated plants: the same distance from the full level's bark to the
//!   level's bark (so pruned branches and coarser rings count), and, once
//!   any leaf has been pruned, at least the size (bounding-box diagonal) of
//!   the largest leaf, full or enlarged: a conservative bound on how far a
//!   removed leaf's surface is from geometry of its kind, which is what
//!   stochastic pruning changes.
//!
//! Errors are made non-decreasing along the chain (a running maximum), so
//! [`select_level`] can take the last level within its budget.
//!
//! # Baked normal maps
//! [`LodChain::bake_normal_maps`] gives each coarse level a tangent-space
//! map of the full level's normals over its simplified part
//! ([`BakePart`]: the bark, the connected surfaces, or the whole mesh),
//! where it lowers the shading error: see [`bake`](mod@bake).

pub mod aggregate;
pub mod bake;
mod chain;
pub mod coverage;
pub mod measure;
mod select;
pub mod simplify;

pub use bake::NormalAtlas;
pub use select::select_level;
pub use simplify::simplify;

use crate::geometry::Mesh;

/// Chains stop before a level would fall below this many triangles.
pub const MIN_TRIANGLES: usize = 64;

/// A level whose coverage ([`coverage`](mod@coverage)) differs from the
/// finest level's by more than this fraction from any elevation is not
/// offered to selection (the chain ends before it).
pub const MAX_COVERAGE_ERROR: f32 = 0.02;

/// An error building a LOD chain.
#[derive(Debug, thiserror::Error)]
pub enum LodError {
    #[error(transparent)]
    LSystem(#[from] crate::lsystem::Error),
}

/// One level of a chain.
#[derive(Clone, Debug)]
pub struct LodLevel {
    pub mesh: Mesh,
    /// Object-space geometric error in the mesh's units (0 for the finest).
    pub error: f32,
}

/// The levels of detail of one prototype, `levels[0]` the finest.
#[derive(Clone, Debug)]
pub struct LodChain {
    pub levels: Vec<LodLevel>,
    /// Per level, the largest relative difference of its coverage from the
    /// finest level's over the elevations (0 where nothing was pruned: connected meshes, grammar
    /// levels that keep every leaf).
    pub coverage_errors: Vec<f32>,
    /// The triangles of each level a normal map is baked for.
    pub bake_part: BakePart,
}

/// Which triangles of a chain's levels get a baked normal map
/// ([`LodChain::bake_normal_maps`]), and what they are baked from.
#[derive(Clone, Debug, PartialEq)]
pub enum BakePart {
    /// Every triangle, from the full mesh (a mesh simplified whole).
    Whole,
    /// The triangles of one material slot, from the full level's (the
    /// turtle's bark: leaves are thinned, not simplified).
    Slot(u16),
    /// The connected surfaces of an aggregate mesh, from `full` (its
    /// surfaces at full detail): each level's first `counts[level]`
    /// triangles (its elements follow them).
    Surfaces { full: Mesh, counts: Vec<usize> },
}

impl LodChain {
    pub fn triangle_counts(&self) -> Vec<usize> {
        self.levels.iter().map(|l| l.mesh.triangles.len()).collect()
    }

    pub fn errors(&self) -> Vec<f32> {
        self.levels.iter().map(|l| l.error).collect()
    }
}
