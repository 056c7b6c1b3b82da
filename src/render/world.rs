//! The render-time world: the acceleration structure, the shading data of
//! every prototype (mesh attributes and slot-to-material tables), the
//! materials, the lights and the camera. Built by `scene::build` and
//! read-only while rendering.

use super::atmosphere::Atmosphere;
use super::camera::Camera;
use super::light::Light;
use super::material::{Material, MaterialTextures};
use super::sky::Sky;
use super::spawn::{gamma, instanced_point};
use super::terrain_rules::{GroundPoint, TerrainRules, hit_random};
use super::texture::{Footprint, TextureSet};
use super::warp::Distribution1D;
use crate::accel::{self, Hit, Ray};
use crate::geometry::{Analytic, Mesh};
use crate::lod::NormalAtlas;
use glam::{DVec3, Vec2, Vec3, Vec4};
use std::collections::HashMap;
use std::sync::Arc;

/// Shading data for one BLAS: the mesh it was built from (normals, UVs,
/// material slots) and the material index of each slot.
#[derive(Clone, Debug, Default)]
pub struct ShadingMesh {
    pub mesh: Mesh,
    pub slot_materials: Vec<u32>,
}

impl ShadingMesh {
    pub fn material_of(&self, prim: usize) -> u32 {
        let slot = self.mesh.slot(prim) as usize;
        self.slot_materials[slot.min(self.slot_materials.len() - 1)]
    }
}

/// What the textured materials of a world read: the textures (each file
/// once), each material's bindings, and the tangents of the meshes that
/// a normal-mapped material covers. All empty in a world without
/// textures, which then renders exactly as before textures existed.
#[derive(Clone, Debug, Default)]
pub struct SurfaceTextures {
    pub set: TextureSet,
    /// Per material (empty: no material reads a texture).
    pub materials: Vec<MaterialTextures>,
    /// Per BLAS: per-vertex tangents (`xyz`, handedness sign in `w`) when
    /// one of its materials has a normal map; empty otherwise.
    pub tangents: Vec<Vec<Vec4>>,
    /// Per BLAS: the normal map baked for its level of detail
    /// (`lod::bake`), shared by every instance of the level; empty when
    /// no level has one.
    pub baked_normals: Vec<Option<Arc<NormalAtlas>>>,
}

/// The integrator's view of a surface point, built once per hit. Texture
/// coordinates are not in it: fetching three UVs is three more cache
/// misses per hit on a large forest, so only a material that reads a
/// texture asks for them ([`World::textured_material`]).
#[derive(Clone, Copy, Debug)]
pub struct Surface {
    pub p: Vec3,
    /// Unit geometric normal (winding order / outward for analytic shapes).
    pub ng: Vec3,
    /// Unit shading normal; `ng` is flipped to its side when a mesh has
    /// vertex normals.
    pub ns: Vec3,
    /// Conservative bound on the absolute error of `p` per axis (world
    /// units), including the error of mapping a point near `p` back into
    /// its instance for traversal: see [`spawn_ray`].
    pub err: Vec3,
    pub material: u32,
}

/// Everything the integrators read.
pub struct World {
    pub accel: accel::TwoLevelBvh,
    pub shading: Vec<ShadingMesh>,
    pub analytic_materials: Vec<u32>,
    pub materials: Vec<Material>,
    pub lights: Vec<Light>,
    pub light_distribution: Distribution1D,
    /// (instance or `Hit::ANALYTIC`, primitive) of an emitter to its light.
    pub emitters: HashMap<(u32, u32), u32>,
    pub sky: Option<Sky>,
    /// Index of the sun in `lights`.
    pub sun: Option<usize>,
    /// Index of the sky in `lights`.
    pub sky_light: Option<usize>,
    pub camera: Camera,
    /// Where the render's origin (the camera) lies in the scene file's
    /// coordinates: everything above is stored relative to it, so that
    /// floating-point error, and with it the image, does not depend on
    /// where the file puts its world's origin.
    pub origin: DVec3,
    /// Multiplies every hit point's error bound (1 in renders; the tests
    /// raise it to show that images do not depend on the offsets).
    pub ray_offset_scale: f32,
    pub textures: SurfaceTextures,
    /// The air between surfaces (`[atmosphere]`), if any.
    pub atmosphere: Option<Atmosphere>,
    /// The terrain's material rules (`[[terrain.rule]]`), if any.
    pub terrain_rules: Option<TerrainRules>,
}

impl World {
    /// Assembles the light list's sampling distribution.
    pub fn finish_lights(&mut self) {
        let b = self.accel.bounds();
        let radius = if b.valid() {
            (0.5 * (b.max - b.min).length()).max(1e-3)
        } else {
            1.0
        };
        let sky_avg = self.sky.as_ref().map(|s| s.average()).unwrap_or(Vec3::ZERO);
        let powers: Vec<f32> = self
            .lights
            .iter()
            .map(|l| l.power(radius, sky_avg).max(0.0))
            .collect();
        self.light_distribution = Distribution1D::new(&powers);
        self.sun = self
            .lights
            .iter()
            .position(|l| matches!(l, Light::Sun { .. }));
        self.sky_light = self.lights.iter().position(|l| matches!(l, Light::Sky));
    }

    /// A ray given in the scene file's coordinates (origin `o`, direction
    /// `d`), moved into the render's frame (see [`World::origin`]).
    pub fn scene_ray(&self, o: DVec3, d: Vec3, tmin: f32, tmax: f32) -> Ray {
        Ray::new((o - self.origin).as_vec3a(), d.into(), tmin, tmax)
    }

    #[inline]
    pub fn intersect(&self, ray: &Ray) -> Hit {
        #[cfg(feature = "ray-log")]
        ray_log::record(false, ray);
        if self.accel.has_cutouts() {
            return self.accel.intersect_filtered(ray, &self.cutout_filter());
        }
        self.accel.intersect(ray)
    }

    /// The alpha test of cut-out materials, as traversal asks it.
    #[inline(always)]
    fn cutout_filter(&self) -> accel::FilterFn<impl Fn(u32, u32, f32, f32) -> bool + '_> {
        accel::FilterFn(|blas, prim, u, v| self.alpha_passes(blas, prim, u, v))
    }

    /// Whether a hit on triangle `prim` of BLAS `blas` at barycentrics
    /// `(b1, b2)` counts: false where its material's cut-out coverage
    /// (read at the finest level) is below the threshold. A pure function
    /// of the hit, so images do not depend on the thread count.
    #[inline]
    pub fn alpha_passes(&self, blas: u32, prim: u32, b1: f32, b2: f32) -> bool {
        let sm = &self.shading[blas as usize];
        let mat = sm.material_of(prim as usize) as usize;
        let Some(cut) = self.textures.materials.get(mat).and_then(|t| t.alpha) else {
            return true;
        };
        let uv = mesh_uv(&sm.mesh, prim as usize, b1, b2);
        self.textures.set.get(cut.texture).coverage(uv) >= cut.threshold
    }

    /// The material at a hit with its textures looked up for a ray cone
    /// `cone_width` wide there (world units), and `s.ns` bent by its normal
    /// map; `None` when the material reads no texture (then use
    /// `materials[s.material]` as it is).
    pub fn textured_material(
        &self,
        ray: &Ray,
        hit: &Hit,
        s: &mut Surface,
        cone_width: f32,
    ) -> Option<Material> {
        let tex = self.textures.materials.get(s.material as usize)?;
        if tex.fields.is_empty() && tex.normal_map.is_none() {
            return None;
        }
        let base = &self.materials[s.material as usize];
        if hit.instance == Hit::ANALYTIC {
            let uv = Vec2::new(hit.u, hit.v);
            return Some(tex.resolve(base, &self.textures.set, uv, Footprint::SHARP));
        }
        let inst = self.accel.hit_instance(hit);
        let blas = inst.blas() as usize;
        let m = &self.shading[blas].mesh;
        let tri = m.triangles[hit.prim as usize].map(|i| i as usize);
        let uvs = if m.has_uvs() {
            tri.map(|i| m.uvs[i])
        } else {
            [Vec2::ZERO, Vec2::X, Vec2::Y]
        };
        let b = [1.0 - hit.u - hit.v, hit.u, hit.v];
        let uv = uvs[0] * b[0] + uvs[1] * b[1] + uvs[2] * b[2];
        let world_from = inst.instance_from_world().inverse();
        let corners = tri.map(|i| world_from.transform_vector3(m.positions[i]));
        let dir = Vec3::from(ray.direction).normalize_or_zero();
        let fp = Footprint::of_triangle(corners, uvs, cone_width, dir.dot(s.ng));
        if let Some(map) = tex.normal_map
            && let Some(t) = self.textures.tangents.get(blas).filter(|t| !t.is_empty())
        {
            let tangent = t[tri[0]] * b[0] + t[tri[1]] * b[1] + t[tri[2]] * b[2];
            let texel = self.textures.set.get(map).eval(uv, fp);
            let tangent_world = world_from.transform_vector3(tangent.truncate());
            s.ns = super::texture::normal_map::bend(s.ns, tangent_world, tangent.w, texel);
        }
        Some(tex.resolve(base, &self.textures.set, uv, fp))
    }

    /// Closest hits of up to [`accel::PACKET`] rays at once (a pixel's
    /// camera rays): [`accel::TwoLevelBvh::intersect_packet`].
    #[inline]
    pub fn intersect_packet(&self, rays: &[Ray], hits: &mut [Hit]) {
        #[cfg(feature = "ray-log")]
        for r in rays {
            ray_log::record(false, r);
        }
        if self.accel.has_cutouts() {
            return self
                .accel
                .intersect_packet_filtered(rays, hits, &self.cutout_filter());
        }
        self.accel.intersect_packet(rays, hits)
    }

    #[inline]
    pub fn occluded(&self, ray: &Ray) -> bool {
        #[cfg(feature = "ray-log")]
        ray_log::record(true, ray);
        if self.accel.has_cutouts() {
            return self.accel.occluded_filtered(ray, &self.cutout_filter());
        }
        self.accel.occluded(ray)
    }

    /// Shading geometry of a hit.
    pub fn surface(&self, ray: &Ray, hit: &Hit) -> Surface {
        if hit.instance == Hit::ANALYTIC {
            return self.analytic_surface(ray, hit);
        }
        let inst = &self.accel.hit_instance(hit);
        let blas = inst.blas() as usize;
        let sm = &self.shading[blas];
        let m = &sm.mesh;
        let prim = hit.prim as usize;
        let [i0, i1, i2] = m.triangles[prim].map(|i| i as usize);
        let (b1, b2) = (hit.u, hit.v);
        let b0 = 1.0 - b1 - b2;
        let (p0, p1, p2) = (m.positions[i0], m.positions[i1], m.positions[i2]);
        // An f32 inverse of the stored map: `Instance::world_from_instance`
        // inverts in f64, which is meant for setup, not for every hit. The
        // error bound covers the inverse's own inaccuracy (its round trip).
        let instance_from_world = inst.instance_from_world();
        let world_from_instance = instance_from_world.inverse();
        let (p, err) = instanced_point(
            [p0, p1, p2],
            [b0, b1, b2],
            &instance_from_world,
            &world_from_instance,
        );
        let err = if hit.in_group() {
            err + self.group_levels_error(hit, &world_from_instance, p)
        } else {
            err
        };
        let mut ng = inst.normal_to_world((p1 - p0).cross(p2 - p0));
        let mut ns = ng;
        if m.has_normals() {
            let n = m.normals[i0] * b0 + m.normals[i1] * b1 + m.normals[i2] * b2;
            if n.length_squared() > 1e-12 {
                // Vertex normals say which side is outside (as in pbrt):
                // the geometric normal follows them, not the winding.
                ns = inst.normal_to_world(n);
                if ns.dot(ng) < 0.0 {
                    ng = -ng;
                }
            }
        }
        // The full level's normals, baked for this coarse one.
        if let Some(Some(map)) = self.textures.baked_normals.get(blas)
            && let Some(texel) = map.texel(prim, b1, b2)
        {
            let tangent = world_from_instance.transform_vector3(p1 - p0);
            ns = super::texture::normal_map::bend(ns, tangent, 1.0, texel);
        }
        let mut material = sm.material_of(prim);
        if let Some(rules) = &self.terrain_rules
            && material == rules.marker
        {
            material = terrain_material(rules, m, prim, [b0, b1, b2], ray);
        }
        Surface {
            p,
            ng,
            ns,
            err: err * self.ray_offset_scale,
            material,
        }
    }

    /// What traversal's level-by-level maps into a group member add to the
    /// error of a point `p` on it ([`super::spawn::levels_error`]).
    fn group_levels_error(&self, hit: &Hit, world_from_leaf: &glam::Affine3A, p: Vec3) -> Vec3 {
        let (levels, n) = self.accel.hit_levels(hit);
        let maps: [glam::Affine3A; accel::MAX_GROUP_DEPTH + 1] =
            levels.map(|l| l.instance_from_world());
        super::spawn::levels_error(&maps[..n], world_from_leaf, p)
    }

    /// Shading geometry of a hit on an analytic shape: the point projected
    /// back onto the shape (a sphere's radius, a box face's plane, a quad's
    /// parametric point), which leaves only the projection's rounding.
    fn analytic_surface(&self, ray: &Ray, hit: &Hit) -> Surface {
        let shape = &self.accel.analytic()[hit.prim as usize];
        let mut p = Vec3::from(ray.origin + ray.direction * hit.t);
        let err = match *shape {
            Analytic::Sphere { center, radius } => {
                p = center + (p - center).normalize_or_zero() * radius;
                (p.abs() + center.abs()) * gamma(5)
            }
            Analytic::Box { min, max } => {
                let n = shape.normal(p);
                let face = if n.max_element() > 0.0 { max } else { min };
                let on_face = n.abs().cmpgt(Vec3::ZERO);
                p = Vec3::select(on_face, face, p);
                p.abs() * gamma(1)
            }
            Analytic::Quad {
                origin,
                edge_u,
                edge_v,
            } => {
                let (u, v) = (edge_u * hit.u, edge_v * hit.v);
                p = origin + u + v;
                (origin.abs() + u.abs() + v.abs()) * gamma(3)
            }
        };
        let n = shape.normal(p);
        Surface {
            p,
            ng: n,
            ns: n,
            err: err * self.ray_offset_scale,
            material: self.analytic_materials[hit.prim as usize],
        }
    }

    /// Texture coordinates of a hit: the mesh's interpolated UVs, else the
    /// barycentrics (analytic shapes: their own (u, v)).
    pub fn uv(&self, hit: &Hit) -> Vec2 {
        if hit.instance == Hit::ANALYTIC {
            return Vec2::new(hit.u, hit.v);
        }
        let inst = self.accel.hit_instance(hit);
        let m = &self.shading[inst.blas() as usize].mesh;
        mesh_uv(m, hit.prim as usize, hit.u, hit.v)
    }

    /// Radiance arriving along an escaping ray direction `w` (unit): the
    /// sky plus, if `with_sun`, the sun's disc.
    pub fn environment(&self, w: Vec3, with_sun: bool) -> Vec3 {
        let mut l = self
            .sky
            .as_ref()
            .map(|s| s.radiance(w))
            .unwrap_or(Vec3::ZERO);
        if with_sun && let Some(i) = self.sun {
            l += self.lights[i].sun_radiance(w);
        }
        l
    }
}

/// The material the terrain's rules draw at a hit on the terrain mesh
/// `m` (triangle `prim`, barycentrics `b`), from its fields in the file's
/// coordinates.
fn terrain_material(rules: &TerrainRules, m: &Mesh, prim: usize, b: [f32; 3], ray: &Ray) -> u32 {
    let tri = m.triangles[prim].map(|i| i as usize);
    let lerp3 = |v: [Vec3; 3]| v[0] * b[0] + v[1] * b[1] + v[2] * b[2];
    let p = lerp3(tri.map(|i| m.positions[i]));
    let n = if m.has_normals() {
        lerp3(tri.map(|i| m.normals[i]))
    } else {
        let [a, b2, c] = tri.map(|i| m.positions[i]);
        (b2 - a).cross(c - a)
    };
    let cos = (n.y.abs() / n.length().max(1e-20)).min(1.0);
    let field = |k: usize| {
        tri.iter()
            .zip(b)
            .map(|(&i, w)| rules.fields.get(i).map_or(0.0, |f| f[k]) * w)
            .sum::<f32>()
    };
    let pt = GroundPoint {
        x: p.x,
        z: p.z,
        altitude: p.y,
        slope: cos.acos().to_degrees(),
        moisture: field(0),
        density: field(1),
    };
    let d = ray.direction;
    rules.select(&pt, hit_random(prim as u32, b[1], b[2], [d.x, d.y, d.z]))
}

/// A triangle's interpolated UVs at barycentrics `(b1, b2)`; the
/// barycentrics themselves when the mesh has no UVs.
#[inline]
fn mesh_uv(m: &Mesh, prim: usize, b1: f32, b2: f32) -> Vec2 {
    if !m.has_uvs() {
        return Vec2::new(b1, b2);
    }
    let [i0, i1, i2] = m.triangles[prim].map(|i| i as usize);
    m.uvs[i0] * (1.0 - b1 - b2) + m.uvs[i1] * b1 + m.uvs[i2] * b2
}

/// The rays an integrator traces, recorded in order on the calling thread
/// (cargo feature `ray-log`, off by default): the render bench writes them
/// out so another tracer can replay the path tracer's exact ray mix
/// (`tools/embree/pt_pinned.sh`). Each ray is origin, direction, tmin, tmax.
#[cfg(feature = "ray-log")]
pub mod ray_log {
    use super::Ray;
    use std::cell::RefCell;

    /// Closest-hit rays and shadow rays, each in the order traced.
    #[derive(Default)]
    pub struct Log {
        pub closest: Vec<[f32; 8]>,
        pub shadow: Vec<[f32; 8]>,
    }

    thread_local! {
        static LOG: RefCell<Option<Log>> = const { RefCell::new(None) };
    }

    /// Starts recording on this thread (dropping what was recorded).
    pub fn start() {
        LOG.with(|l| *l.borrow_mut() = Some(Log::default()));
    }

    /// Stops recording on this thread and returns the rays.
    pub fn take() -> Log {
        LOG.with(|l| l.borrow_mut().take()).unwrap_or_default()
    }

    #[inline]
    pub(super) fn record(shadow: bool, r: &Ray) {
        LOG.with(|l| {
            if let Some(log) = l.borrow_mut().as_mut() {
                let (o, d) = (r.origin, r.direction);
                let rec = [o.x, o.y, o.z, d.x, d.y, d.z, r.tmin, r.tmax];
                if shadow {
                    log.shadow.push(rec);
                } else {
                    log.closest.push(rec);
                }
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3A;

    /// One UV-mapped triangle placed by a rotation, non-uniform scale and
    /// translation: the hit point, normal and UVs of a ray aimed at known
    /// barycentrics come back in world space.
    #[test]
    fn surface_and_uv_of_a_placed_triangle() {
        use glam::{Affine3A, Quat};
        let mesh = Mesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
            uvs: vec![
                Vec2::new(0.0, 0.0),
                Vec2::new(1.0, 0.0),
                Vec2::new(0.5, 1.0),
            ],
            triangles: vec![[0, 1, 2]],
            ..Mesh::default()
        };
        let world_from = Affine3A::from_scale_rotation_translation(
            Vec3::new(2.0, 3.0, 1.0),
            Quat::from_rotation_y(0.7),
            Vec3::new(100.0, 5.0, -40.0),
        );
        let blas = accel::Blas::build(&mesh.positions, &mesh.triangles);
        let inst = accel::Instance::new(&world_from, 0).unwrap();
        let world = World {
            accel: accel::TwoLevelBvh::build(vec![blas], vec![inst], vec![]),
            shading: vec![ShadingMesh {
                mesh,
                slot_materials: vec![0],
            }],
            analytic_materials: vec![],
            materials: vec![Material::diffuse(Vec3::splat(0.5))],
            lights: vec![],
            light_distribution: Distribution1D::new(&[]),
            emitters: HashMap::new(),
            sky: None,
            sun: None,
            sky_light: None,
            camera: Camera::new(Vec3::Z, Vec3::ZERO, Vec3::Y, 45.0, 4, 4, 0.0, 1.0),
            origin: DVec3::ZERO,
            ray_offset_scale: 1.0,
            textures: SurfaceTextures::default(),
            atmosphere: None,
            terrain_rules: None,
        };
        let (b1, b2) = (0.25f32, 0.5f32);
        let target = world_from.transform_point3(Vec3::X * b1 + Vec3::Y * b2);
        let normal = world_from.matrix3.inverse().transpose() * Vec3A::Z;
        let normal = Vec3::from(normal).normalize();
        let origin = target + normal * 3.0;
        let ray = Ray::new(
            Vec3A::from(origin),
            Vec3A::from(-normal),
            0.0,
            f32::INFINITY,
        );
        let hit = world.intersect(&ray);
        assert!(hit.is_hit());
        let s = world.surface(&ray, &hit);
        assert!((s.p - target).length() < 1e-4, "{} vs {target}", s.p);
        assert!((s.ng - normal).length() < 1e-5, "{} vs {normal}", s.ng);
        let uv = world.uv(&hit);
        let expected = Vec2::new(b1 + 0.5 * b2, b2);
        assert!((uv - expected).length() < 1e-5, "{uv} vs {expected}");
    }
}
