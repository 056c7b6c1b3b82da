//! Materials whose fields read textures: the bindings of one material
//! (which field reads which texture, its cut-out and its normal map) and
//! their resolution at a hit into a plain [`Material`] with the looked-up
//! values, so the BSDF code never sees a texture.

use super::{Conductor, ConductorFresnel, Material, Phong};
use crate::render::texture::{Footprint, TextureId, TextureSet};
use glam::{Vec2, Vec3};

/// A material field a texture may drive.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TexturedField {
    /// Diffuse reflectance, leaf front reflectance, dielectric tint,
    /// conductor F0 (Schlick).
    Color,
    Transmittance,
    BackColor,
    BackTransmittance,
    Ka,
    Kd,
    Ks,
    Kr,
    Kt,
    /// Conductor GGX alpha along u (and along v unless `RoughnessV` is set).
    Roughness,
    RoughnessV,
}

/// An alpha cut-out: a hit where the texture's coverage is below
/// `threshold` is no hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cutout {
    pub texture: TextureId,
    pub threshold: f32,
}

/// The textures one material reads (empty for a constant material).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MaterialTextures {
    pub fields: Vec<(TexturedField, TextureId)>,
    pub alpha: Option<Cutout>,
    /// Tangent-space normal map (RGB = (x, y, z) / 2 + 1/2, MikkTSpace).
    pub normal_map: Option<TextureId>,
}

impl MaterialTextures {
    /// Nothing to look up: the material is used as built.
    pub fn is_empty(&self) -> bool {
        self.fields.is_empty() && self.alpha.is_none() && self.normal_map.is_none()
    }

    /// `base` with every bound field replaced by its texture's value at
    /// `uv` (colours clamped to [0, 1]; a leaf side whose reflectance and
    /// transmittance then sum above 1 is scaled down to 1).
    pub fn resolve(&self, base: &Material, set: &TextureSet, uv: Vec2, fp: Footprint) -> Material {
        let mut m = base.clone();
        if self.fields.is_empty() {
            return m;
        }
        let value = |id: TextureId| {
            set.get(id)
                .eval(uv, fp)
                .truncate()
                .clamp(Vec3::ZERO, Vec3::ONE)
        };
        match &mut m {
            Material::Diffuse(d) => {
                for &(f, id) in &self.fields {
                    if f == TexturedField::Color {
                        d.reflectance = value(id);
                    }
                }
            }
            Material::Phong(p) => {
                let mut c = *p.coeffs();
                for &(f, id) in &self.fields {
                    let slot = match f {
                        TexturedField::Ka => &mut c.ka,
                        TexturedField::Kd => &mut c.kd,
                        TexturedField::Ks => &mut c.ks,
                        TexturedField::Kr => &mut c.kr,
                        TexturedField::Kt => &mut c.kt,
                        _ => continue,
                    };
                    *slot = value(id);
                }
                *p = Phong::new(c);
            }
            Material::Conductor(c) => *c = self.resolve_conductor(c, &value),
            Material::Dielectric(d) => {
                for &(f, id) in &self.fields {
                    if f == TexturedField::Color {
                        d.tint = value(id);
                    }
                }
            }
            Material::Leaf(l) => {
                for &(f, id) in &self.fields {
                    let slot = match f {
                        TexturedField::Color => &mut l.reflectance[0],
                        TexturedField::BackColor => &mut l.reflectance[1],
                        TexturedField::Transmittance => &mut l.transmittance[0],
                        TexturedField::BackTransmittance => &mut l.transmittance[1],
                        _ => continue,
                    };
                    *slot = value(id);
                }
                for s in 0..2 {
                    let sum = (l.reflectance[s] + l.transmittance[s]).max_element();
                    if sum > 1.0 {
                        l.reflectance[s] /= sum;
                        l.transmittance[s] /= sum;
                    }
                }
            }
            Material::Emissive(_) => {}
        }
        m
    }

    fn resolve_conductor(&self, c: &Conductor, value: &impl Fn(TextureId) -> Vec3) -> Conductor {
        let (mut ax, mut ay) = c.ggx.map_or((0.0, 0.0), |g| (g.alpha_x, g.alpha_y));
        let mut fresnel = c.fresnel;
        for &(f, id) in &self.fields {
            match f {
                TexturedField::Color => fresnel = ConductorFresnel::Schlick { f0: value(id) },
                TexturedField::Roughness => ax = value(id).x,
                TexturedField::RoughnessV => ay = value(id).x,
                _ => {}
            }
        }
        Conductor::new(fresnel, ax, ay)
    }
}
