//! Area-light surface: emits, scatters nothing (paths end on it).

use glam::Vec3;

/// Area light surface with no BSDF (paths end on it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Emissive {
    /// Emitted radiance, W/(m^2 sr), linear sRGB.
    pub radiance: Vec3,
    pub two_sided: bool,
}

impl Emissive {
    /// Radiance emitted toward `wo` (local frame).
    pub(super) fn emitted(&self, wo: Vec3) -> Vec3 {
        if self.two_sided || wo.z > 0.0 {
            self.radiance
        } else {
            Vec3::ZERO
        }
    }

    /// The radiance's colour scaled to a maximum of 1.
    pub(super) fn albedo(&self) -> Vec3 {
        let m = self.radiance.max_element();
        if m > 0.0 {
            self.radiance / m
        } else {
            Vec3::ZERO
        }
    }
}
