//! Cameras: a pinhole, or a thin lens for depth of field.
//!
//! ```toml
//! [camera]
//! position = [0.0, 1.6, 6.0]
//! look_at = [0.0, 0.8, 0.0]
//! up = [0.0, 1.0, 0.0]       # optional, default +y
//! fov = 40.0                 # vertical field of view, degrees
//! aperture = 0.02            # optional lens radius in metres (0 = pinhole)
//! focus_distance = 6.0       # optional, default |look_at - position|
//! ```

use super::warp::concentric_disk;
use glam::{Vec2, Vec3};

/// A perspective camera with an optional thin lens.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    pub position: Vec3,
    right: Vec3,
    up: Vec3,
    forward: Vec3,
    tan_half_fov: f32,
    width: f32,
    height: f32,
    lens_radius: f32,
    focus_distance: f32,
}

impl Camera {
    /// `fov_deg` is the vertical field of view.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        position: Vec3,
        look_at: Vec3,
        up: Vec3,
        fov_deg: f32,
        width: u32,
        height: u32,
        lens_radius: f32,
        focus_distance: f32,
    ) -> Camera {
        let forward = (look_at - position).normalize();
        let right = forward.cross(up).normalize();
        let up = right.cross(forward);
        Camera {
            position,
            right,
            up,
            forward,
            tan_half_fov: (fov_deg.to_radians() * 0.5).tan(),
            width: width as f32,
            height: height as f32,
            lens_radius,
            focus_distance,
        }
    }

    pub fn forward(&self) -> Vec3 {
        self.forward
    }

    /// World units per pixel at distance `d` along the view axis: what a
    /// geometric error of one pixel is at that distance (for LOD selection).
    pub fn pixel_footprint(&self, distance: f32) -> f32 {
        2.0 * self.tan_half_fov * distance / self.height
    }

    /// A primary ray through the film point `film` (in pixels, origin at
    /// the top-left corner, +y down), with lens sample `u_lens`. Returns the
    /// origin and the unit direction.
    pub fn generate_ray(&self, film: Vec2, u_lens: Vec2) -> (Vec3, Vec3) {
        let aspect = self.width / self.height;
        let x = (2.0 * film.x / self.width - 1.0) * aspect * self.tan_half_fov;
        let y = (1.0 - 2.0 * film.y / self.height) * self.tan_half_fov;
        let dir = (self.forward + x * self.right + y * self.up).normalize();
        if self.lens_radius <= 0.0 {
            return (self.position, dir);
        }
        // Thin lens: every ray through the pixel meets at the plane of focus.
        let focus_t = self.focus_distance / dir.dot(self.forward);
        let focus = self.position + dir * focus_t;
        let lens = self.lens_radius * concentric_disk(u_lens);
        let origin = self.position + lens.x * self.right + lens.y * self.up;
        (origin, (focus - origin).normalize())
    }

    /// The film position (pixels) a world point projects to, if in front.
    pub fn project(&self, p: Vec3) -> Option<Vec2> {
        let d = p - self.position;
        let z = d.dot(self.forward);
        if z <= 0.0 {
            return None;
        }
        let aspect = self.width / self.height;
        let x = d.dot(self.right) / (z * self.tan_half_fov * aspect);
        let y = d.dot(self.up) / (z * self.tan_half_fov);
        Some(Vec2::new(
            (x + 1.0) * 0.5 * self.width,
            (1.0 - y) * 0.5 * self.height,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_ray_looks_at_target_and_projects_back() {
        let c = Camera::new(
            Vec3::new(0.0, 1.0, 5.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::Y,
            60.0,
            200,
            100,
            0.0,
            5.0,
        );
        let (o, d) = c.generate_ray(Vec2::new(100.0, 50.0), Vec2::ZERO);
        assert_eq!(o, c.position);
        assert!((d - Vec3::NEG_Z).length() < 1e-6);
        // Top edge of the film is fov/2 above the axis.
        let (_, d) = c.generate_ray(Vec2::new(100.0, 0.0), Vec2::ZERO);
        assert!((d.y.atan2(-d.z).to_degrees() - 30.0).abs() < 1e-3);
        let p = Vec3::new(0.7, 1.3, -2.0);
        let f = c.project(p).unwrap();
        let (_, d) = c.generate_ray(f, Vec2::ZERO);
        assert!((d - (p - c.position).normalize()).length() < 1e-5);
    }

    #[test]
    fn thin_lens_rays_meet_on_the_focus_plane() {
        let c = Camera::new(Vec3::ZERO, Vec3::NEG_Z, Vec3::Y, 40.0, 64, 64, 0.1, 3.0);
        let film = Vec2::new(10.0, 20.0);
        let (o0, d0) = c.generate_ray(film, Vec2::new(0.5, 0.5));
        let (o1, d1) = c.generate_ray(film, Vec2::new(0.9, 0.1));
        let p0 = o0 + d0 * (3.0 / -d0.z);
        let p1 = o1 + d1 * ((3.0 + o1.z) / -d1.z);
        assert!((p0 - p1).length() < 1e-4, "{p0} {p1}");
        assert!((o1 - o0).length() > 0.01);
    }
}
