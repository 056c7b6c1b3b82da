//! Export of a built scene to other renderers' formats, instancing kept:
//! Mitsuba 3 XML ([`mitsuba`]), pbrt-v4 ([`pbrt`]), USD text ([`usd`]) and
//! glTF 2.0 ([`gltf`]).
//!
//! What is written is what `sylva render` would trace: the scene after
//! growing, simulation and level-of-detail selection ([`scene::build_parts`],
//! without the acceleration structure). Each prototype level that
//! instances use is written once, split into one mesh per material; each
//! instance is a transform of it, in the file's coordinates (the render's
//! camera-relative frame moved back in f64). Instances are written as they
//! are read from the scene, never copied. Materials, lights, the sky and
//! the camera go to the target's nearest equivalent; what has none is
//! listed ([`Export::unmapped`]), printed by the command and written as a
//! comment in the main file. Every file of an export is written atomically
//! and as one set ([`output::write_together`]).
//!
//! ```text
//! sylva export forest.toml --to mitsuba -o out/   # out/forest.xml, out/meshes/*.ply, out/sky.exr
//! ```

pub mod gltf;
pub mod mitsuba;
pub mod pbrt;
pub mod texture;
pub mod usd;

use crate::accel::Instance;
use crate::geometry::{Analytic, Mesh};
use crate::output;
use crate::render::light::Light;
use crate::render::material::Material;
use crate::render::sky::Sky;
use crate::scene::{self, Assembled, LoadedScene, SceneError};
use glam::{DMat3, DQuat, DVec3, Vec3};
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The formats `sylva export --to` writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Mitsuba,
    Pbrt,
    Usd,
    Gltf,
}

impl Format {
    pub const NAMES: [&'static str; 4] = ["mitsuba", "pbrt", "usd", "gltf"];

    /// Parses `mitsuba`, `pbrt`, `usd` or `gltf`.
    pub fn from_name(name: &str) -> Option<Format> {
        match name {
            "mitsuba" => Some(Format::Mitsuba),
            "pbrt" => Some(Format::Pbrt),
            "usd" => Some(Format::Usd),
            "gltf" => Some(Format::Gltf),
            _ => None,
        }
    }

    /// The main file's extension.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Mitsuba => "xml",
            Format::Pbrt => "pbrt",
            Format::Usd => "usda",
            Format::Gltf => "gltf",
        }
    }
}

/// Errors of an export.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error("cannot write {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Moving the finished set into place failed.
    #[error("cannot move the exported files into place: {0}")]
    Persist(#[from] std::io::Error),
    #[error("{0}")]
    Invalid(String),
}

/// What an export wrote.
#[derive(Clone, Debug, Default)]
pub struct ExportReport {
    /// The main file (scene description) first, then the others.
    pub files: Vec<(PathBuf, u64)>,
    pub instances: u64,
    /// Prototype levels written (each once).
    pub prototypes: usize,
    /// What the target has no equivalent for, one line each.
    pub unmapped: Vec<String>,
}

impl ExportReport {
    pub fn bytes(&self) -> u64 {
        self.files.iter().map(|f| f.1).sum()
    }
}

/// One prototype level as the exporters see it: a name that is a valid
/// identifier in every format, and its triangles split by material.
pub struct Prototype {
    pub name: String,
    /// (material index, the triangles of that material with their vertices).
    pub parts: Vec<(u32, Mesh)>,
}

impl Prototype {
    pub fn triangles(&self) -> usize {
        self.parts.iter().map(|p| p.1.triangles.len()).sum()
    }
}

/// The built scene and what every exporter reads from it.
pub struct Export<'a> {
    pub scene: &'a LoadedScene,
    pub built: &'a Assembled,
    /// The file's `[render]` and `[camera]` (a scene that was built has both).
    pub render: &'a scene::RenderDesc,
    pub camera_desc: &'a scene::CameraDesc,
    /// The output folder.
    pub dir: PathBuf,
    /// The file name stem of the main file (the scene file's stem).
    pub stem: String,
    /// Material names (by index, as in the file), valid identifiers.
    pub material_names: Vec<String>,
    /// Samples per pixel, width and height after the command's overrides.
    pub spp: u32,
    pub width: u32,
    pub height: u32,
    unmapped: std::cell::RefCell<Vec<String>>,
}

/// Progress callback: (instances written, total).
pub type Progress<'a> = &'a (dyn Fn(u64, u64) + Sync);

/// Writes `built` (assembled from `scene`) to `dir` in `format`: every
/// file to its temporary first, all renamed at the end, so that a failure
/// leaves nothing.
pub fn export(
    scene: &LoadedScene,
    built: &Assembled,
    overrides: &scene::Overrides,
    format: Format,
    dir: &Path,
    progress: Progress,
) -> Result<ExportReport, ExportError> {
    let r = scene.render()?.get_ref();
    if !built.groups.is_empty() {
        return Err(ExportError::Invalid(format!(
            "{}: [[group]] (multi-level instancing) is not exported yet; render it with sylva",
            scene.path.display()
        )));
    }
    let stem = scene
        .path
        .file_stem()
        .map(|s| identifier(&s.to_string_lossy()))
        .unwrap_or_else(|| "scene".into());
    let ex = Export {
        scene,
        built,
        render: r,
        camera_desc: scene.camera()?.get_ref(),
        dir: dir.to_path_buf(),
        stem,
        material_names: unique(
            scene
                .file
                .materials
                .iter()
                .map(|m| identifier(&m.get_ref().name)),
        ),
        spp: overrides.spp.unwrap_or(r.spp),
        width: overrides.width.unwrap_or(r.width),
        height: overrides.height.unwrap_or(r.height),
        unmapped: Default::default(),
    };
    let mut report = output::write_together(|| match format {
        Format::Mitsuba => mitsuba::write(&ex, progress),
        Format::Pbrt => pbrt::write(&ex, progress),
        Format::Usd => usd::write(&ex, progress),
        Format::Gltf => gltf::write(&ex, progress),
    })?;
    report.instances = built.instances.len() as u64;
    report.prototypes = built.shading.len();
    report.unmapped = ex.unmapped();
    Ok(report)
}

impl Export<'_> {
    /// Notes something the target has no equivalent for (once).
    pub fn unmapped_note(&self, what: String) {
        let mut u = self.unmapped.borrow_mut();
        if !u.contains(&what) {
            u.push(what);
        }
    }

    pub fn unmapped(&self) -> Vec<String> {
        self.unmapped.borrow().clone()
    }

    /// Each prototype level in use, in BLAS order (the index instances
    /// carry), with a unique identifier `NAME_lodL`.
    pub fn prototype_names(&self) -> Vec<String> {
        unique(
            self.built
                .levels
                .iter()
                .map(|&(p, l)| format!("{}_lod{l}", identifier(&self.built.prototype_names[p]))),
        )
    }

    /// Prototype level `b` split by material.
    pub fn prototype(&self, b: usize, name: &str) -> Prototype {
        let sm = &self.built.shading[b];
        Prototype {
            name: name.to_string(),
            parts: split_by_material(&sm.mesh, |t| sm.material_of(t)),
        }
    }

    /// Writes every prototype level as binary PLY files under `meshes/`,
    /// one per material (`NAME_MATERIAL.ply`); returns for each level its
    /// (material, path relative to the output folder) list.
    pub fn write_plys(
        &self,
        names: &[String],
        report: &mut ExportReport,
    ) -> Result<Vec<Vec<(u32, String)>>, ExportError> {
        let meshes = self.subdir("meshes")?;
        let mut groups = Vec::new();
        for (b, name) in names.iter().enumerate() {
            let proto = self.prototype(b, name);
            let mut shapes = Vec::new();
            for (m, mesh) in &proto.parts {
                let file = format!("{name}_{}.ply", self.material_names[*m as usize]);
                report.files.push(self.write_file(&meshes.join(&file), |w| {
                    crate::geometry::ply::write_ply_to(w, mesh)
                })?);
                shapes.push((*m, format!("meshes/{file}")));
            }
            groups.push(shapes);
        }
        Ok(groups)
    }

    /// Instance `i`'s object-to-world map in the file's coordinates (f64).
    pub fn world_from_instance(&self, inst: &Instance) -> Affine {
        Affine::from_instance(inst, self.built.origin)
    }

    /// The analytic shapes in the file's coordinates with their materials
    /// (spheres, boxes, quads, then the ground, as the file lists them).
    pub fn shapes(&self) -> impl Iterator<Item = (Shape, u32)> + '_ {
        let o = self.built.origin;
        let at = move |p: Vec3| p.as_dvec3() + o;
        self.built
            .analytic
            .iter()
            .zip(&self.built.analytic_materials)
            .map(move |(a, &m)| {
                let shape = match *a {
                    Analytic::Sphere { center, radius } => Shape::Sphere {
                        center: at(center),
                        radius: radius as f64,
                    },
                    Analytic::Box { min, max } => Shape::Box {
                        min: at(min),
                        max: at(max),
                    },
                    Analytic::Quad {
                        origin,
                        edge_u,
                        edge_v,
                    } => Shape::Quad {
                        origin: at(origin),
                        edge_u: edge_u.as_dvec3(),
                        edge_v: edge_v.as_dvec3(),
                    },
                };
                (shape, m)
            })
    }

    /// Point lights in the file's coordinates: (position, intensity W/sr).
    pub fn point_lights(&self) -> Vec<(DVec3, Vec3)> {
        self.built
            .lights
            .iter()
            .filter_map(|l| match *l {
                Light::Point {
                    position,
                    intensity,
                } => Some((position.as_dvec3() + self.built.origin, intensity)),
                _ => None,
            })
            .collect()
    }

    /// The sun: (unit direction toward it, irradiance RGB, angular diameter
    /// in degrees).
    pub fn sun(&self) -> Option<(Vec3, Vec3, f32)> {
        let s = self.scene.file.sun.as_ref()?.get_ref();
        Some((
            Vec3::from(s.direction).normalize(),
            Vec3::from(s.color) * s.irradiance,
            s.angular_diameter,
        ))
    }

    pub fn sky(&self) -> Option<&Sky> {
        self.built.sky.as_ref()
    }

    /// The camera as the file gives it (position, look-at, up; vertical
    /// fov in degrees; lens radius and focus distance).
    pub fn camera(&self) -> CameraView {
        let c = self.camera_desc;
        let position = Vec3::from(c.position).as_dvec3();
        let look_at = Vec3::from(c.look_at).as_dvec3();
        CameraView {
            position,
            look_at,
            up: Vec3::from(c.up).as_dvec3(),
            fov_y: c.fov as f64,
            aperture: c.aperture.max(0.0) as f64,
            focus_distance: match c.focus_distance {
                Some(d) if c.aperture > 0.0 => d as f64,
                _ => (look_at - position).length(),
            },
        }
    }

    pub fn material(&self, m: u32) -> &Material {
        &self.built.materials[m as usize]
    }

    /// The main file's path.
    pub fn main_path(&self, format: Format) -> PathBuf {
        self.dir
            .join(format!("{}.{}", self.stem, format.extension()))
    }

    /// Writes one file of the set, streaming; returns its path and size.
    pub fn write_file(
        &self,
        path: &Path,
        write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
    ) -> Result<(PathBuf, u64), ExportError> {
        let mut size = 0u64;
        output::write_atomic_with(path, |w| {
            write(w)?;
            w.flush()?;
            size = w.get_ref().metadata()?.len();
            Ok(())
        })
        .map_err(|source| ExportError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Ok((path.to_path_buf(), size))
    }

    /// Creates a sub-folder of the output folder when missing.
    pub fn subdir(&self, name: &str) -> Result<PathBuf, ExportError> {
        let d = self.dir.join(name);
        let existed = d.is_dir();
        std::fs::create_dir_all(&d).map_err(|source| ExportError::Io {
            path: d.clone(),
            source,
        })?;
        if !existed {
            crate::output::temp::created_dir(d.clone());
        }
        Ok(d)
    }

    /// The sky baked to a latitude-longitude EXR of `width` x `width / 2`
    /// pixels; `dir_of(u, v)` gives the world direction of a pixel centre
    /// in the target's convention.
    pub fn bake_sky(
        &self,
        path: &Path,
        width: usize,
        height: usize,
        dir_of: impl Fn(f64, f64) -> DVec3 + Sync,
    ) -> Result<(PathBuf, u64), ExportError> {
        use rayon::prelude::*;
        let sky = self
            .sky()
            .ok_or_else(|| ExportError::Invalid("no sky to bake".into()))?;
        let pixels: Vec<Vec3> = (0..width * height)
            .into_par_iter()
            .map(|k| {
                let (i, j) = (k % width, k / width);
                let u = (i as f64 + 0.5) / width as f64;
                let v = (j as f64 + 0.5) / height as f64;
                sky.radiance(dir_of(u, v).normalize().as_vec3())
            })
            .collect();
        let layers = output::exr::ExrLayers {
            width,
            height,
            color: &pixels,
            albedo: None,
            normal: None,
            depth: None,
        };
        output::exr::write_exr(path, &layers).map_err(|e| ExportError::Invalid(e.to_string()))?;
        let size = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        Ok((path.to_path_buf(), size))
    }

    /// The sky, unless constant (or missing), baked to `STEM_SUFFIX.exr`:
    /// a square of 1024 pixels a side when `square`, else lat-long at the
    /// environment map's own resolution or 1024 x 512; `dir_of` as for
    /// [`Export::bake_sky`]. Returns the file's name.
    pub fn baked_sky(
        &self,
        report: &mut ExportReport,
        suffix: &str,
        square: bool,
        dir_of: impl Fn(f64, f64) -> DVec3 + Sync,
    ) -> Result<Option<String>, ExportError> {
        let size = match self.sky() {
            Some(Sky::Constant(_)) | None => return Ok(None),
            _ if square => (1024, 1024),
            Some(Sky::Environment(e)) => (e.width, e.height),
            Some(_) => (1024, 512),
        };
        let file = format!("{}_{suffix}.exr", self.stem);
        report
            .files
            .push(self.bake_sky(&self.dir.join(&file), size.0, size.1, dir_of)?);
        Ok(Some(file))
    }

    /// Calls `f` for every instance, in order, reporting progress.
    pub fn for_each_instance(
        &self,
        progress: Progress,
        mut f: impl FnMut(usize, &Instance) -> std::io::Result<()>,
    ) -> std::io::Result<()> {
        let total = self.built.instances.len() as u64;
        for (i, inst) in self.built.instances.iter().enumerate() {
            f(i, inst)?;
            if i % 65536 == 0 {
                progress(i as u64, total);
            }
        }
        progress(total, total);
        Ok(())
    }
}

/// An analytic shape in the file's coordinates.
#[derive(Clone, Copy, Debug)]
pub enum Shape {
    Sphere {
        center: DVec3,
        radius: f64,
    },
    Box {
        min: DVec3,
        max: DVec3,
    },
    Quad {
        origin: DVec3,
        edge_u: DVec3,
        edge_v: DVec3,
    },
}

impl Shape {
    /// The shape as triangles (spheres excepted: every target has them).
    pub fn triangles(&self) -> Option<(Vec<DVec3>, Vec<[u32; 3]>)> {
        match *self {
            Shape::Sphere { .. } => None,
            Shape::Quad {
                origin,
                edge_u,
                edge_v,
            } => Some((
                vec![
                    origin,
                    origin + edge_u,
                    origin + edge_u + edge_v,
                    origin + edge_v,
                ],
                vec![[0, 1, 2], [0, 2, 3]],
            )),
            Shape::Box { min, max } => {
                let p = |x: bool, y: bool, z: bool| {
                    DVec3::new(
                        if x { max.x } else { min.x },
                        if y { max.y } else { min.y },
                        if z { max.z } else { min.z },
                    )
                };
                let mut v = Vec::new();
                for k in 0..8 {
                    v.push(p(k & 1 != 0, k & 2 != 0, k & 4 != 0));
                }
                // Outward, counter-clockwise seen from outside.
                let quads = [
                    [0, 2, 3, 1], // -z
                    [4, 5, 7, 6], // +z
                    [0, 1, 5, 4], // -y
                    [2, 6, 7, 3], // +y
                    [0, 4, 6, 2], // -x
                    [1, 3, 7, 5], // +x
                ];
                let t = quads
                    .iter()
                    .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
                    .collect();
                Some((v, t))
            }
        }
    }
}

/// The camera in the file's coordinates.
#[derive(Clone, Copy, Debug)]
pub struct CameraView {
    pub position: DVec3,
    pub look_at: DVec3,
    pub up: DVec3,
    /// Vertical, degrees.
    pub fov_y: f64,
    pub aperture: f64,
    pub focus_distance: f64,
}

impl CameraView {
    /// Camera-to-world rotation of a camera looking down its -z with +y up
    /// (USD's and glTF's convention): columns right, up, back.
    pub fn rotation_looking_down_neg_z(&self) -> DMat3 {
        let back = (self.position - self.look_at).normalize();
        let right = self.up.cross(back).normalize();
        let up = back.cross(right);
        DMat3::from_cols(right, up, back)
    }

    /// The horizontal field of view in degrees for an image of `aspect`
    /// (width / height).
    pub fn fov_x(&self, aspect: f64) -> f64 {
        2.0 * ((self.fov_y.to_radians() * 0.5).tan() * aspect)
            .atan()
            .to_degrees()
    }
}

/// An affine map in f64: `x -> linear * x + translation`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Affine {
    pub linear: DMat3,
    pub translation: DVec3,
}

impl Affine {
    /// The object-to-world map of an instance stored relative to `origin`
    /// (its stored instance-from-world rows inverted in f64).
    pub fn from_instance(inst: &Instance, origin: DVec3) -> Affine {
        let r = inst.rows().map(|x| x as f64);
        let a = DMat3::from_cols_array(&[r[0], r[4], r[8], r[1], r[5], r[9], r[2], r[6], r[10]]);
        let inv = a.inverse();
        let t = -(inv * DVec3::new(r[3], r[7], r[11]));
        Affine {
            linear: inv,
            translation: t + origin,
        }
    }

    /// Row-major 3x4 entries.
    pub fn rows(&self) -> [[f64; 4]; 3] {
        let m = self.linear;
        let t = self.translation;
        [0, 1, 2].map(|r| {
            let row = m.row(r);
            [row.x, row.y, row.z, t[r]]
        })
    }

    /// Translation, rotation and scale when the linear part has no shear
    /// (its columns orthogonal to 1e-5 relative): `linear = R * diag(s)`,
    /// a mirror carried by a negative x scale.
    pub fn trs(&self) -> Option<(DVec3, DQuat, DVec3)> {
        let m = self.linear;
        let c = [m.x_axis, m.y_axis, m.z_axis];
        let s = c.map(|v| v.length());
        if s.iter().any(|&x| !(x > 0.0 && x.is_finite())) {
            return None;
        }
        for (a, b) in [(0, 1), (0, 2), (1, 2)] {
            if c[a].dot(c[b]).abs() > 1e-5 * s[a] * s[b] {
                return None;
            }
        }
        let mut scale = DVec3::from(s);
        if m.determinant() < 0.0 {
            scale.x = -scale.x;
        }
        let rot = DMat3::from_cols(c[0] / scale.x, c[1] / scale.y, c[2] / scale.z);
        Some((self.translation, DQuat::from_mat3(&rot).normalize(), scale))
    }

    /// `linear = U * diag(sigma) * V^T` with U, V rotations and sigma's x
    /// negative for a mirror: a sheared map as two nested rotations and a
    /// scale (glTF's nodes cannot hold shear). Jacobi iteration on
    /// `linear^T linear`.
    pub fn rotation_scale_rotation(&self) -> (DQuat, DVec3, DQuat) {
        let m = self.linear;
        let mut a = m.transpose() * m;
        let mut v = DMat3::IDENTITY;
        for _ in 0..64 {
            let off = [(0usize, 1usize), (0, 2), (1, 2)];
            let (p, q) = off
                .into_iter()
                .max_by(|x, y| a.col(x.1)[x.0].abs().total_cmp(&a.col(y.1)[y.0].abs()))
                .unwrap_or((0, 1));
            let apq = a.col(q)[p];
            if apq.abs() < 1e-15 * (a.col(p)[p].abs() + a.col(q)[q].abs()).max(1e-300) {
                break;
            }
            let theta = 0.5 * (2.0 * apq).atan2(a.col(q)[q] - a.col(p)[p]);
            let (s, c) = theta.sin_cos();
            let mut j = DMat3::IDENTITY;
            let mut cols = [j.x_axis, j.y_axis, j.z_axis];
            cols[p][p] = c;
            cols[q][q] = c;
            cols[q][p] = s;
            cols[p][q] = -s;
            j = DMat3::from_cols(cols[0], cols[1], cols[2]);
            a = j.transpose() * a * j;
            v *= j;
        }
        if v.determinant() < 0.0 {
            v = DMat3::from_cols(-v.x_axis, v.y_axis, v.z_axis);
        }
        let mv = m * v;
        let mut sigma = DVec3::new(mv.x_axis.length(), mv.y_axis.length(), mv.z_axis.length());
        let mut u = DMat3::from_cols(
            mv.x_axis / sigma.x,
            mv.y_axis / sigma.y,
            mv.z_axis / sigma.z,
        );
        if u.determinant() < 0.0 {
            u = DMat3::from_cols(-u.x_axis, u.y_axis, u.z_axis);
            sigma.x = -sigma.x;
        }
        (
            DQuat::from_mat3(&u).normalize(),
            sigma,
            DQuat::from_mat3(&v.transpose()).normalize(),
        )
    }
}

/// The triangles of `mesh` grouped by `material_of(triangle)`, each group
/// with only the vertices it uses (attributes kept), in order of first use.
pub fn split_by_material(mesh: &Mesh, material_of: impl Fn(usize) -> u32) -> Vec<(u32, Mesh)> {
    let mut groups: Vec<(u32, Mesh, HashMap<u32, u32>)> = Vec::new();
    for (t, tri) in mesh.triangles.iter().enumerate() {
        let m = material_of(t);
        let k = match groups.iter().position(|g| g.0 == m) {
            Some(k) => k,
            None => {
                groups.push((m, Mesh::default(), HashMap::new()));
                groups.len() - 1
            }
        };
        let (_, part, remap) = &mut groups[k];
        let new = tri.map(|i| {
            *remap.entry(i).or_insert_with(|| {
                let n = part.positions.len() as u32;
                part.positions.push(mesh.positions[i as usize]);
                if mesh.has_normals() {
                    part.normals.push(mesh.normals[i as usize]);
                }
                if mesh.has_uvs() {
                    part.uvs.push(mesh.uvs[i as usize]);
                }
                n
            })
        });
        part.triangles.push(new);
    }
    groups.into_iter().map(|(m, mesh, _)| (m, mesh)).collect()
}

/// `name` as an identifier every format accepts: ASCII letters, digits and
/// `_`, not starting with a digit.
pub fn identifier(name: &str) -> String {
    let mut s: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if s.is_empty() || s.starts_with(|c: char| c.is_ascii_digit()) {
        s.insert(0, '_');
    }
    s
}

/// Makes names unique by appending `_2`, `_3`, ... to repeats.
fn unique(names: impl Iterator<Item = String>) -> Vec<String> {
    let mut taken = std::collections::HashSet::new();
    let mut out = Vec::new();
    for n in names {
        let mut name = n.clone();
        let mut k = 1;
        while taken.contains(&name) {
            k += 1;
            name = format!("{n}_{k}");
        }
        taken.insert(name.clone());
        out.push(name);
    }
    out
}

/// The material's type as the scene file names it.
pub fn material_kind(m: &Material) -> &'static str {
    match m {
        Material::Diffuse(_) => "diffuse",
        Material::Phong(_) => "phong",
        Material::Conductor(_) => "conductor",
        Material::Dielectric(_) => "dielectric",
        Material::Leaf(_) => "leaf",
        Material::Emissive(_) => "emissive",
    }
}

/// A number as text: f64's shortest round trip, in exponent form when
/// very small or large (Rust's plain form would spell out every zero).
pub fn num(x: f64) -> String {
    if x == 0.0 {
        return "0".into();
    }
    if x.abs() < 1e-4 || x.abs() >= 1e15 {
        return format!("{x:e}");
    }
    format!("{x}")
}

/// A number that came from f32 as text (its shortest f32 round trip).
pub fn num32(x: f64) -> String {
    let f = x as f32;
    if f == 0.0 {
        return "0".into();
    }
    if f.abs() < 1e-4 || f.abs() >= 1e15 {
        return format!("{f:e}");
    }
    format!("{f}")
}

/// Three numbers joined by `sep`; `f32` prints each as the f32 it came
/// from (colours, directions), else as an f64 (positions).
pub fn triple(v: DVec3, sep: &str, f32: bool) -> String {
    let f = if f32 { num32 } else { num };
    format!("{}{sep}{}{sep}{}", f(v.x), f(v.y), f(v.z))
}

/// An RGB colour's three numbers joined by `sep`.
pub fn color(c: Vec3, sep: &str) -> String {
    triple(c.as_dvec3(), sep, true)
}

/// Reflectance at normal incidence of a conductor with index eta + i k.
pub fn conductor_f0(eta: Vec3, k: Vec3) -> Vec3 {
    ((eta - 1.0) * (eta - 1.0) + k * k) / ((eta + 1.0) * (eta + 1.0) + k * k)
}

/// A material as the metallic-roughness model of glTF and
/// UsdPreviewSurface: (base colour, metallic, perceptual roughness), with
/// what the model cannot hold noted.
pub fn metallic_roughness(ex: &Export, name: &str, m: &Material, target: &str) -> (Vec3, f32, f32) {
    let phong_roughness = |n: f32| (2.0 / (n + 2.0)).sqrt().sqrt();
    match m {
        Material::Diffuse(d) => (d.reflectance, 0.0, 1.0),
        Material::Leaf(l) => {
            ex.unmapped_note(format!(
                "leaf \"{name}\": {target} has no diffuse transmission; the front colour"
            ));
            (l.reflectance[0], 0.0, 1.0)
        }
        Material::Phong(p) => {
            let k = p.coeffs();
            ex.unmapped_note(format!(
                "phong \"{name}\": kd as the base colour, roughness from the exponent; ka, kr, kt dropped"
            ));
            (k.kd * p.scale(), 0.0, phong_roughness(k.exponent))
        }
        Material::Conductor(c) => {
            let f0 = match c.fresnel {
                crate::render::material::ConductorFresnel::Complex { eta, k } => {
                    conductor_f0(eta, k)
                }
                crate::render::material::ConductorFresnel::Schlick { f0 } => f0,
            };
            if c.ggx.is_some_and(|g| g.alpha_x != g.alpha_y) {
                ex.unmapped_note(format!(
                    "conductor \"{name}\": anisotropic roughness written as its geometric mean"
                ));
            }
            let alpha = c.ggx.map_or(0.0, |g| (g.alpha_x * g.alpha_y).sqrt());
            (f0, 1.0, alpha.sqrt())
        }
        Material::Dielectric(d) => (d.tint, 0.0, 0.0),
        Material::Emissive(_) => (Vec3::ZERO, 0.0, 1.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trs_and_nested_rotations_reproduce_the_map() {
        let r = DQuat::from_euler(glam::EulerRot::YXZ, 0.7, -0.3, 1.1);
        let a = Affine {
            linear: DMat3::from_quat(r) * DMat3::from_diagonal(DVec3::new(-2.0, 0.5, 3.0)),
            translation: DVec3::new(1.0, 2.0, 3.0),
        };
        let (t, q, s) = a.trs().unwrap();
        let back = DMat3::from_quat(q) * DMat3::from_diagonal(s);
        assert!(
            (back - a.linear).abs_diff_eq(DMat3::ZERO, 1e-12),
            "{back} vs {}",
            a.linear
        );
        assert_eq!(t, a.translation);
        let shear = Affine {
            linear: DMat3::from_cols_array(&[1.0, 0.0, 0.0, 0.8, 1.0, 0.0, 0.1, -0.4, 2.0]),
            translation: DVec3::ZERO,
        };
        assert!(shear.trs().is_none());
        for m in [shear, a] {
            let (u, s, v) = m.rotation_scale_rotation();
            let back = DMat3::from_quat(u) * DMat3::from_diagonal(s) * DMat3::from_quat(v);
            assert!(
                (back - m.linear).abs_diff_eq(DMat3::ZERO, 1e-9),
                "{back} vs {}",
                m.linear
            );
        }
    }

    #[test]
    fn split_keeps_attributes_and_compacts_vertices() {
        let mesh = Mesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z],
            normals: vec![Vec3::Z; 4],
            triangles: vec![[0, 1, 2], [1, 3, 2]],
            material_slots: vec![0, 1],
            ..Mesh::default()
        };
        let parts = split_by_material(&mesh, |t| [5, 7][t]);
        assert_eq!(parts.len(), 2);
        assert_eq!(parts[1].0, 7);
        assert_eq!(parts[1].1.positions, vec![Vec3::X, Vec3::Z, Vec3::Y]);
        assert_eq!(parts[1].1.triangles, vec![[0, 1, 2]]);
        assert_eq!(parts[1].1.normals.len(), 3);
        assert_eq!(identifier("spruce:0"), "spruce_0");
        assert_eq!(identifier("3d"), "_3d");
        assert_eq!(
            unique(["a", "b", "a", "a"].into_iter().map(String::from)),
            ["a", "b", "a_2", "a_3"]
        );
    }
}
