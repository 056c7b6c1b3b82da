//! Camera animation: the pose of `[camera.path]` at a frame.
//!
//! Keyframes are joined by a Catmull-Rom spline in frame time (a cubic
//! Hermite curve whose tangent at a key is the slope between its
//! neighbours, one-sided at the ends), applied to the position, the look-at
//! point and the field of view; the curve passes through every key exactly
//! and holds the first and last key before and after them. A turntable
//! orbits `[camera] position` about the vertical through `center`, looking
//! at it. The table is documented in [`super::file::CameraPathDesc`].

use super::file::{CameraDesc, CameraKeyDesc, CameraPathDesc, CameraPathKind};
use super::{CameraPose, LoadedScene, SceneError};
use glam::{DVec3, Vec3};

/// Most frames a path may have.
pub const MAX_FRAMES: u32 = 1 << 20;

/// The frames of the file's animation (`None`: no `[camera.path]`).
pub fn frame_count(scene: &LoadedScene) -> Option<u32> {
    scene
        .file
        .camera
        .as_ref()?
        .get_ref()
        .path
        .as_ref()
        .map(|p| p.get_ref().frames)
}

/// Checks `[camera.path]`, naming the field.
pub fn validate(scene: &LoadedScene) -> Result<(), SceneError> {
    let Some(path) = scene
        .file
        .camera
        .as_ref()
        .and_then(|c| c.get_ref().path.as_ref())
    else {
        return Ok(());
    };
    let p = path.get_ref();
    let at = |m: String| scene.error_at(path.span(), m);
    if !(1..=MAX_FRAMES).contains(&p.frames) {
        return Err(at(format!(
            "camera.path: \"frames\" = {} must be in 1..={MAX_FRAMES}",
            p.frames
        )));
    }
    match p.kind {
        CameraPathKind::Turntable => {
            if !p.degrees.is_finite() || p.center.is_some_and(|c| !Vec3::from(c).is_finite()) {
                return Err(at(
                    "camera.path: \"degrees\" and \"center\" must be finite".into()
                ));
            }
        }
        CameraPathKind::Keyframes => {
            if p.keys.is_empty() {
                return Err(at(
                    "camera.path: a \"keyframes\" path needs at least one [[camera.path.key]]"
                        .into(),
                ));
            }
            for (i, k) in p.keys.iter().enumerate() {
                if i > 0 && k.frame <= p.keys[i - 1].frame {
                    return Err(at(format!(
                        "camera.path: key {i} has \"frame\" = {}, not after key {}'s {}; keys must be in increasing frame order",
                        k.frame,
                        i - 1,
                        p.keys[i - 1].frame
                    )));
                }
                let finite =
                    Vec3::from(k.position).is_finite() && Vec3::from(k.look_at).is_finite();
                if !finite || k.fov.is_some_and(|f| !(f > 0.0 && f < 180.0)) {
                    return Err(at(format!(
                        "camera.path: key {i}: \"position\" and \"look_at\" must be finite and \"fov\" in (0, 180) degrees"
                    )));
                }
            }
        }
    }
    Ok(())
}

/// The camera's pose at `frame` (the file's `[camera]` without a path).
pub fn pose_at(camera: &CameraDesc, frame: u32) -> CameraPose {
    let Some(path) = &camera.path else {
        return CameraPose::of_file(camera);
    };
    let p = path.get_ref();
    match p.kind {
        CameraPathKind::Turntable => turntable(camera, p, frame),
        CameraPathKind::Keyframes => keyframes(camera, &p.keys, frame as f64),
    }
}

fn turntable(camera: &CameraDesc, p: &CameraPathDesc, frame: u32) -> CameraPose {
    let center = Vec3::from(p.center.unwrap_or(camera.look_at)).as_dvec3();
    let start = Vec3::from(camera.position).as_dvec3() - center;
    let angle = (p.degrees as f64).to_radians() * frame as f64 / p.frames.max(1) as f64;
    let (sin, cos) = angle.sin_cos();
    let turned = DVec3::new(
        start.x * cos + start.z * sin,
        start.y,
        -start.x * sin + start.z * cos,
    );
    CameraPose {
        position: (center + turned).as_vec3(),
        look_at: center.as_vec3(),
        fov: camera.fov,
    }
}

/// A key as a point of the spline: position, look-at and fov.
fn key_point(camera: &CameraDesc, k: &CameraKeyDesc) -> [f64; 7] {
    let (p, l) = (k.position, k.look_at);
    let fov = k.fov.unwrap_or(camera.fov) as f64;
    [
        p[0] as f64,
        p[1] as f64,
        p[2] as f64,
        l[0] as f64,
        l[1] as f64,
        l[2] as f64,
        fov,
    ]
}

fn keyframes(camera: &CameraDesc, keys: &[CameraKeyDesc], t: f64) -> CameraPose {
    let n = keys.len();
    let time = |i: usize| keys[i].frame as f64;
    let point = |i: usize| key_point(camera, &keys[i]);
    let v = if n == 1 || t <= time(0) {
        point(0)
    } else if t >= time(n - 1) {
        point(n - 1)
    } else {
        // The segment [i, i + 1] holding t (a key's own frame starts its
        // segment, so s = 0 there and the key comes out exactly).
        let i = (0..n - 1).rfind(|&i| time(i) <= t).unwrap_or(0);
        let (t0, t1) = (time(i), time(i + 1));
        let slope = |a: usize, b: usize| -> [f64; 7] {
            let (pa, pb) = (point(a), point(b));
            std::array::from_fn(|c| (pb[c] - pa[c]) / (time(b) - time(a)))
        };
        let m0 = slope(i.saturating_sub(1), i + 1);
        let m1 = slope(i, (i + 2).min(n - 1));
        let (p0, p1) = (point(i), point(i + 1));
        let h = t1 - t0;
        let s = (t - t0) / h;
        let (s2, s3) = (s * s, s * s * s);
        let (h00, h10, h01, h11) = (
            2.0 * s3 - 3.0 * s2 + 1.0,
            s3 - 2.0 * s2 + s,
            -2.0 * s3 + 3.0 * s2,
            s3 - s2,
        );
        std::array::from_fn(|c| h00 * p0[c] + h10 * h * m0[c] + h01 * p1[c] + h11 * h * m1[c])
    };
    CameraPose {
        position: Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32),
        look_at: Vec3::new(v[3] as f32, v[4] as f32, v[5] as f32),
        fov: v[6] as f32,
    }
}
