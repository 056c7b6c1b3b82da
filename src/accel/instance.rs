//! The instance record: 52 bytes, no heap data (a built [`super::TwoLevelBvh`]
//! stores it as 48-byte rows plus a `u16` BLAS index: 50 bytes).
//!
//! An instance stores only what traversal needs: the instance-from-world
//! affine map as 12 `f32` (a 3x4 row-major matrix) and the index of the BLAS
//! it places. Its id is its position in the instance list. Normals use the
//! transpose of the stored 3x3 block, so no forward matrix is stored;
//! [`Instance::world_from_instance`] inverts on demand (setup code only).
//!
//! ```
//! use glam::{Affine3A, Vec3};
//! use sylva::accel::Instance;
//! let m = Affine3A::from_scale_rotation_translation(
//!     Vec3::new(2.0, 1.0, 1.0), glam::Quat::IDENTITY, Vec3::new(5.0, 0.0, 0.0));
//! let inst = Instance::new(&m, 0).unwrap();
//! assert!((inst.instance_from_world().transform_point3(Vec3::new(7.0, 0.0, 0.0)) - Vec3::X).length() < 1e-6);
//! ```

use glam::{Affine3A, DMat3, DVec3, Mat3, Vec3, Vec3A};

use super::AccelError;

/// One placed copy of a BLAS. `repr(C)`, 52 bytes:
///
/// | bytes | field |
/// |---|---|
/// | 0..48 | instance_from_world, rows r0 r1 r2 of `[m00 m01 m02 m03]` |
/// | 48..52 | BLAS index |
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct Instance {
    rows: [f32; 12],
    blas: u32,
}

const _: () = assert!(std::mem::size_of::<Instance>() == 52);

impl Instance {
    /// Places BLAS `blas` with the object-to-world map `world_from_instance`.
    ///
    /// The inverse is computed in f64 and rounded once. Entries that are NaN
    /// or infinite, and maps whose 3x3 block is singular (or so close to it
    /// that the inverse is meaningless in f32) are rejected.
    pub fn new(world_from_instance: &Affine3A, blas: u32) -> Result<Instance, AccelError> {
        let cols = world_from_instance.to_cols_array();
        if cols.iter().any(|x| !x.is_finite()) {
            return Err(AccelError::NonFinite);
        }
        let m = DMat3::from_cols(
            Vec3::from(world_from_instance.matrix3.x_axis).as_dvec3(),
            Vec3::from(world_from_instance.matrix3.y_axis).as_dvec3(),
            Vec3::from(world_from_instance.matrix3.z_axis).as_dvec3(),
        );
        let det = m.determinant();
        // Hadamard: |det| <= product of column lengths, with equality for
        // orthogonal columns. A tiny ratio means the columns are (nearly)
        // dependent, whatever the overall scale.
        let hadamard = m.x_axis.length() * m.y_axis.length() * m.z_axis.length();
        if det == 0.0 || hadamard == 0.0 || (det.abs() / hadamard) < 1e-6 {
            return Err(AccelError::Singular { det });
        }
        let inv = m.inverse();
        let t = Vec3::from(world_from_instance.translation).as_dvec3();
        let it: DVec3 = -(inv * t);
        let mut rows = [0.0f32; 12];
        for r in 0..3 {
            let row = inv.row(r);
            rows[r * 4] = row.x as f32;
            rows[r * 4 + 1] = row.y as f32;
            rows[r * 4 + 2] = row.z as f32;
            rows[r * 4 + 3] = it[r] as f32;
        }
        if rows.iter().any(|x| !x.is_finite()) {
            return Err(AccelError::Singular { det });
        }
        Ok(Instance { rows, blas })
    }

    /// An instance from stored rows (as [`Instance::rows`] returns them).
    pub(crate) fn from_parts(rows: [f32; 12], blas: u32) -> Instance {
        Instance { rows, blas }
    }

    /// The BLAS this instance places.
    /// The same placement seen from a world whose origin is moved to
    /// `origin` (in this instance's world coordinates): `x' = x - origin`,
    /// so `instance_from_world' (x') = A (x' + origin) + b`, computed in f64
    /// and rounded once.
    pub fn relative_to(&self, origin: DVec3) -> Instance {
        let mut rows = self.rows;
        for r in 0..3 {
            let a = DVec3::new(
                rows[r * 4] as f64,
                rows[r * 4 + 1] as f64,
                rows[r * 4 + 2] as f64,
            );
            rows[r * 4 + 3] = (rows[r * 4 + 3] as f64 + a.dot(origin)) as f32;
        }
        Instance {
            rows,
            blas: self.blas,
        }
    }

    #[inline]
    pub fn blas(&self) -> u32 {
        self.blas
    }

    /// The same placement of another BLAS (a LOD switch keeps the transform).
    #[inline]
    pub fn with_blas(mut self, blas: u32) -> Instance {
        self.blas = blas;
        self
    }

    /// The stored rows `[m00 m01 m02 m03, m10 .., m20 ..]` of instance_from_world.
    #[inline]
    pub fn rows(&self) -> &[f32; 12] {
        &self.rows
    }

    pub fn instance_from_world(&self) -> Affine3A {
        let r = &self.rows;
        Affine3A::from_cols_array(&[
            r[0], r[4], r[8], r[1], r[5], r[9], r[2], r[6], r[10], r[3], r[7], r[11],
        ])
    }

    /// Inverts the stored map (f64). Setup code only, not per ray.
    pub fn world_from_instance(&self) -> Affine3A {
        let r = &self.rows;
        let m = DMat3::from_cols_array(&[
            r[0] as f64,
            r[4] as f64,
            r[8] as f64,
            r[1] as f64,
            r[5] as f64,
            r[9] as f64,
            r[2] as f64,
            r[6] as f64,
            r[10] as f64,
        ]);
        let inv = m.inverse();
        let t = -(inv * DVec3::new(r[3] as f64, r[7] as f64, r[11] as f64));
        Affine3A::from_mat3_translation(inv.as_mat3(), t.as_vec3())
    }

    /// A normal given in instance space, in world space: multiplied by the
    /// transpose of instance_from_world's 3x3 block (the inverse transpose of
    /// world_from_instance), then normalised.
    #[inline]
    pub fn normal_to_world(&self, n_instance: Vec3) -> Vec3 {
        let r = &self.rows;
        let n = Vec3::new(r[0], r[1], r[2]) * n_instance.x
            + Vec3::new(r[4], r[5], r[6]) * n_instance.y
            + Vec3::new(r[8], r[9], r[10]) * n_instance.z;
        n.normalize_or_zero()
    }

    /// A world point in instance space.
    #[inline(always)]
    pub(crate) fn point_to_instance(&self, p: Vec3A) -> Vec3A {
        rows_point(&self.rows, p)
    }

    /// A world direction in instance space (not normalised: local t == world t).
    #[inline(always)]
    pub(crate) fn vector_to_instance(&self, d: Vec3A) -> Vec3A {
        rows_vector(&self.rows, d)
    }

    /// The 3x3 block of instance_from_world.
    pub fn linear_instance_from_world(&self) -> Mat3 {
        Mat3::from(self.instance_from_world().matrix3)
    }
}

/// A world point through stored rows `[m00 m01 m02 m03, m10 .., m20 ..]`
/// (instance space).
#[inline(always)]
pub(crate) fn rows_point(r: &[f32; 12], p: Vec3A) -> Vec3A {
    let t = Vec3A::new(r[3], r[7], r[11]);
    let [c0, c1, c2] = rows_columns(r);
    c0.mul_add(
        Vec3A::splat(p.x),
        c1.mul_add(Vec3A::splat(p.y), c2.mul_add(Vec3A::splat(p.z), t)),
    )
}

/// The 3x3 block's columns.
#[inline(always)]
fn rows_columns(r: &[f32; 12]) -> [Vec3A; 3] {
    [
        Vec3A::new(r[0], r[4], r[8]),
        Vec3A::new(r[1], r[5], r[9]),
        Vec3A::new(r[2], r[6], r[10]),
    ]
}

/// A world direction through stored rows (not normalised: local t == world t).
#[inline(always)]
pub(crate) fn rows_vector(r: &[f32; 12], d: Vec3A) -> Vec3A {
    let [c0, c1, c2] = rows_columns(r);
    c0.mul_add(Vec3A::splat(d.x), c1.mul_add(Vec3A::splat(d.y), c2 * d.z))
}
