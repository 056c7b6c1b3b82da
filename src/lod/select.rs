//! LOD selection: the coarsest level whose geometric error, projected to
//! the screen at the instance's distance, stays under a pixel budget.

/// Index of the coarsest level whose error, scaled by the instance's
/// `scale` and seen at `distance` by a camera whose pixels are
/// `footprint_per_metre` world units wide per unit of distance
/// (`Camera::pixel_footprint(1.0)`), projects to at most `pixel_error`
/// pixels.
///
/// `errors` are the chain's object-space errors, non-decreasing, level 0
/// first. A level projects to `error * scale / camera.pixel_footprint(distance)`
/// pixels. Level 0 is always allowed, so a distance of 0 (or less, or NaN)
/// gives 0.
///
/// ```
/// use glam::Vec3;
/// use sylva::lod::select_level;
/// use sylva::render::camera::Camera;
/// let cam = Camera::new(Vec3::ZERO, Vec3::Z, Vec3::Y, 60.0, 1000, 1000, 0.0, 1.0);
/// // 2 tan(30 deg) 100 / 1000 = 0.11547 m per pixel at 100 m.
/// let per_metre = cam.pixel_footprint(1.0);
/// assert_eq!(select_level(&[0.0, 0.01, 0.02, 0.04], 1.0, 100.0, per_metre, 1.0), 3);
/// assert_eq!(select_level(&[0.0, 0.01, 0.02, 0.04], 1.0, 0.0, per_metre, 1.0), 0);
/// ```
pub fn select_level(
    errors: &[f32],
    scale: f32,
    distance: f32,
    footprint_per_metre: f32,
    pixel_error: f32,
) -> usize {
    let footprint = footprint_per_metre * distance;
    // The error budget in object units: pixels times world units per pixel
    // over the instance's scale. Written as a product so a zero footprint
    // gives a zero budget rather than a division by zero.
    let budget = pixel_error * footprint / scale.abs();
    if budget.is_nan() || budget <= 0.0 {
        return 0;
    }
    // Errors are non-decreasing: the answer is the last level within budget.
    errors.iter().rposition(|&e| e <= budget).unwrap_or(0)
}
