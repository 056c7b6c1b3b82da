//! Temporary constant sky until the sky models land.
use glam::{Vec2, Vec3};
pub enum Sky {
    Constant(Vec3),
}
impl Sky {
    pub fn radiance(&self, _d: Vec3) -> Vec3 {
        match self {
            Sky::Constant(c) => *c,
        }
    }
    pub fn sample(&self, u: Vec2) -> (Vec3, Vec3, f32) {
        let d = super::sampling::uniform_sphere(u);
        (d, self.radiance(d), super::sampling::UNIFORM_SPHERE_PDF)
    }
    pub fn pdf(&self, _d: Vec3) -> f32 {
        super::sampling::UNIFORM_SPHERE_PDF
    }
    pub fn average(&self) -> Vec3 {
        match self {
            Sky::Constant(c) => *c,
        }
    }
}
#[derive(Debug, serde::Deserialize)]
pub struct SkyDesc {
    pub color: [f32; 3],
}
impl SkyDesc {
    pub fn build(&self, _sun: Vec3, _base: &std::path::Path) -> Result<Sky, String> {
        Ok(Sky::Constant(Vec3::from(self.color)))
    }
}
