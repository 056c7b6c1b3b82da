//! Prototypes: the unique geometry instances refer to, each with its chain
//! of detail levels, and the placement of instances with per-instance
//! level-of-detail selection.
//!
//! A prototype comes from a `[[mesh]]` entry (named by `name`, or
//! `mesh#N`), from a species variant (`species:variant`, grown from its
//! grammar, scaled so that its height is the species' `max_height`), or
//! from the terrain (`terrain`).

pub use crate::lod::LodLevel as Level;
use crate::lod::{LodChain, NormalAtlas};
use crate::render::camera::Camera;
use glam::{Affine3A, Vec3};
use std::sync::Arc;

/// Per level, its baked normal map (`lod::bake`), shared by the level's
/// BLAS and every instance of it; empty when no level has one.
pub type NormalMaps = Vec<Option<Arc<NormalAtlas>>>;

/// Unique geometry, shared by every instance of it.
#[derive(Clone, Debug)]
pub struct Prototype {
    pub name: String,
    /// Finest first; errors non-decreasing.
    pub levels: Vec<Level>,
    /// The levels' errors, for selection without touching the meshes.
    pub errors: Vec<f32>,
    /// Material index of each mesh slot.
    pub slot_materials: Vec<u32>,
    /// Object-space bounding sphere of the finest level.
    pub center: Vec3,
    pub radius: f32,
    pub normal_maps: NormalMaps,
}

impl Prototype {
    pub fn new(name: String, levels: Vec<Level>, slot_materials: Vec<u32>) -> Prototype {
        let (lo, hi) = levels
            .first()
            .and_then(|l| l.mesh.bounds())
            .unwrap_or((Vec3::ZERO, Vec3::ZERO));
        let center = 0.5 * (lo + hi);
        Prototype {
            name,
            errors: levels.iter().map(|l| l.error).collect(),
            levels,
            slot_materials,
            center,
            radius: 0.5 * (hi - lo).length(),
            normal_maps: Vec::new(),
        }
    }

    /// The prototype with its levels' baked normal maps.
    pub fn with_normal_maps(mut self, maps: NormalMaps) -> Prototype {
        self.normal_maps = if maps.iter().any(Option::is_some) {
            maps
        } else {
            Vec::new()
        };
        self
    }

    /// The normal map baked for level `level`, if any.
    pub fn normal_map(&self, level: usize) -> Option<&Arc<NormalAtlas>> {
        self.normal_maps.get(level).and_then(Option::as_ref)
    }
}

/// A chain's levels and, when `bake`, their baked normal maps.
pub fn chain_levels(chain: LodChain, bake: bool) -> (Vec<Level>, NormalMaps) {
    let maps = if bake {
        chain
            .bake_normal_maps()
            .into_iter()
            .map(|m| m.map(Arc::new))
            .collect()
    } else {
        Vec::new()
    };
    (chain.levels, maps)
}

/// How levels are chosen.
#[derive(Clone, Copy, Debug)]
pub struct LodPolicy {
    /// `false`: every instance at full detail (`--lod off`).
    pub enabled: bool,
    /// Largest projected geometric error allowed, in pixels.
    pub pixel_error: f32,
    /// Bake the full level's normals into a map for each coarse level
    /// (`[lod] bake_normals`).
    pub bake_normals: bool,
}

impl Default for LodPolicy {
    fn default() -> Self {
        LodPolicy {
            enabled: true,
            pixel_error: 1.0,
            bake_normals: true,
        }
    }
}

/// The level an instance of `proto` placed by `world_from_object` should
/// use, seen from `camera`: the coarsest whose error, scaled by the
/// instance's largest axis scale, projects to at most `pixel_error` pixels
/// at the distance from the camera to the instance's bounding sphere.
pub fn choose_level(
    proto: &Prototype,
    world_from_object: &Affine3A,
    camera: &Camera,
    policy: &LodPolicy,
) -> usize {
    choose_level_for(
        &proto.errors,
        proto.center,
        proto.radius,
        world_from_object,
        camera,
        policy,
    )
}

/// [`choose_level`] for anything with per-level `errors` and an
/// object-space bounding sphere (`center`, `radius`): a prototype or a
/// group.
pub fn choose_level_for(
    errors: &[f32],
    center: Vec3,
    radius: f32,
    world_from_object: &Affine3A,
    camera: &Camera,
    policy: &LodPolicy,
) -> usize {
    if !policy.enabled || errors.len() <= 1 {
        return 0;
    }
    let m = world_from_object.matrix3;
    let scale = m
        .x_axis
        .length()
        .max(m.y_axis.length())
        .max(m.z_axis.length());
    let center = world_from_object.transform_point3(center);
    let distance = ((center - camera.position).length() - radius * scale).max(0.0);
    let per_metre = camera.pixel_footprint(1.0);
    crate::lod::select_level(errors, scale, distance, per_metre, policy.pixel_error)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A known distance, fov and resolution: camera at the origin looking
    /// down +z, 60 degrees vertical over 1000 rows, so a pixel is
    /// 2 tan(30 deg) d / 1000 = 0.0011547 d m wide; errors 0, 0.01, 0.02,
    /// 0.04 m on a unit bounding sphere at the origin.
    #[test]
    fn choose_level_scales_distance_and_error_per_instance() {
        let proto = Prototype {
            name: "p".into(),
            levels: [0.0, 0.01, 0.02, 0.04]
                .iter()
                .map(|&error| Level {
                    mesh: crate::geometry::Mesh::default(),
                    error,
                })
                .collect(),
            errors: vec![0.0, 0.01, 0.02, 0.04],
            slot_materials: vec![0],
            center: Vec3::ZERO,
            radius: 1.0,
            normal_maps: Vec::new(),
        };
        let cam = Camera::new(Vec3::ZERO, Vec3::Z, Vec3::Y, 60.0, 1500, 1000, 0.0, 1.0);
        let on = LodPolicy::default();
        let at = |scale: Vec3, z: f32, policy: &LodPolicy| {
            let m = Affine3A::from_scale_rotation_translation(
                scale,
                glam::Quat::IDENTITY,
                Vec3::new(0.0, 0.0, z),
            );
            choose_level(&proto, &m, &cam, policy)
        };
        // 100 m to the sphere: 0.1155 m a pixel, every level fits.
        assert_eq!(at(Vec3::ONE, 101.0, &on), 3);
        // Scale 10 along y: the sphere reaches 10 m closer (91 m, 0.1051
        // m a pixel) and errors grow 10 times (budget 0.0105): level 1.
        assert_eq!(at(Vec3::new(1.0, 10.0, 1.0), 101.0, &on), 1);
        // A fifth of a pixel at 100 m: budget 0.0231, level 2.
        let fine = LodPolicy {
            pixel_error: 0.2,
            ..on
        };
        assert_eq!(at(Vec3::ONE, 101.0, &fine), 2);
        // Inside the sphere, or with LOD off: full detail.
        assert_eq!(at(Vec3::ONE, 0.5, &on), 0);
        let off = LodPolicy {
            enabled: false,
            ..on
        };
        assert_eq!(at(Vec3::ONE, 101.0, &off), 0);
    }
}
