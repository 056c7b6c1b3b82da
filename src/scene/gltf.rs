//! glTF 2.0 files (`.gltf`, `.glb`) as prototype and instance sources
//! (the reader is [`crate::geometry::gltf`]).
//!
//! A `[[mesh]]` entry with a glTF file makes every mesh of the file a
//! prototype, named `NAME:K` for the glTF mesh index `K` (`NAME` is the
//! entry's `name`, default `mesh#N`). With `place = true` (the default)
//! they are placed as the file's nodes place them (the hierarchy's
//! transforms and `EXT_mesh_gpu_instancing`), under the entry's own
//! transform. Material slots are the file's materials by index: one
//! `material` for all, a `materials` list by glTF material index (a
//! primitive without a material takes the slot after the last), or, with
//! neither, Sylva materials named as the glTF materials.
//!
//! An `[[instances]]` entry with a glTF file places the file's nodes and
//! GPU instances, each glTF mesh `K` as the prototype `NAME:K` of the
//! `[[mesh]]` entry reading the same file, or of the entry named by
//! `prototype`.
//!
//! ```toml
//! [[mesh]]
//! file = "forest.glb"      # meshes "forest:0", "forest:1", ...
//! name = "forest"
//! material = "bark"
//! place = false            # prototypes only
//!
//! [[instances]]
//! file = "forest.glb"      # its nodes and GPU instances
//! # prototype = "forest"   # default: the [[mesh]] entry reading this file
//! ```

use super::prototypes::Prototype;
use super::{BuildReport, InstancesDesc, LoadedScene, MeshDesc, SceneError, plants};
use crate::accel::Instance;
use crate::geometry::Mesh;
use crate::geometry::gltf::GltfFile;
use glam::{Affine3A, DAffine3};
use std::path::Path;

/// Whether `path` names a glTF file (by extension).
pub fn is_gltf(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("gltf") || e.eq_ignore_ascii_case("glb"))
}

/// The prototype name of glTF mesh `k` from the entry named `entry`.
fn prototype_name(entry: &str, k: usize) -> String {
    format!("{entry}:{k}")
}

fn to_affine(m: &DAffine3) -> Affine3A {
    Affine3A::from_mat3_translation(m.matrix3.as_mat3(), m.translation.as_vec3())
}

/// Adds the `[[mesh]]` entry `mi` that reads a glTF file: its meshes as
/// prototypes and, unless `place = false`, its instances.
#[allow(clippy::too_many_arguments)]
pub fn add_meshes(
    scene: &LoadedScene,
    desc: &MeshDesc,
    mi: usize,
    lookup: &dyn Fn(&toml::Spanned<String>) -> Result<u32, SceneError>,
    protos: &mut Vec<Prototype>,
    instances: &mut Vec<Instance>,
    report: &mut BuildReport,
    policy: &super::LodPolicy,
) -> Result<(), SceneError> {
    let path = scene.resolve(desc.file.get_ref());
    let at = |e: String| scene.error_at(desc.file_span(), format!("mesh: {e}"));
    let file = GltfFile::open(&path).map_err(|e| at(e.to_string()))?;
    let slot_materials = super::mesh_materials(scene, desc, &file.slot_names(), lookup)?;
    let entry = desc.name.clone().unwrap_or_else(|| format!("mesh#{mi}"));
    let mut ids: Vec<Option<u32>> = Vec::with_capacity(file.mesh_count());
    for k in 0..file.mesh_count() {
        let (mesh, r) = file.mesh(k).map_err(|e| at(e.to_string()))?;
        if r.degenerate > 0 || r.skipped > 0 {
            report.warnings.push(format!(
                "{}: mesh {k}: skipped {} zero-area triangles and {} point or line primitives",
                path.display(),
                r.degenerate,
                r.skipped
            ));
        }
        if mesh.triangles.is_empty() {
            report.warnings.push(format!(
                "{}: mesh {k} has no triangles; skipped",
                path.display()
            ));
            ids.push(None);
            continue;
        }
        let name = prototype_name(&entry, k);
        if protos.iter().any(|p| p.name == name) {
            return Err(scene.error_at(
                desc.file_span(),
                format!("prototype name \"{name}\" is used twice"),
            ));
        }
        ids.push(Some(protos.len() as u32));
        let (levels, maps) = plants::lod_levels_for_mesh(mesh, policy);
        protos.push(Prototype::new(name, levels, slot_materials.clone()).with_normal_maps(maps));
    }
    if desc.place.unwrap_or(true) {
        let placed = desc
            .transform()
            .world_from_object()
            .map_err(|m| scene.error_at(desc.file_span(), m))?;
        let (m3, t) = (placed.matrix3, placed.translation);
        let world = DAffine3::from_mat3_translation(
            glam::Mat3::from(m3).as_dmat3(),
            glam::Vec3::from(t).as_dvec3(),
        );
        place(&file, &ids, &world, instances).map_err(|e| at(e.to_string()))?;
    }
    Ok(())
}

/// Places the file's instances of the meshes that became prototypes
/// (`ids` by glTF mesh), each under `world`.
fn place(
    file: &GltfFile,
    ids: &[Option<u32>],
    world: &DAffine3,
    instances: &mut Vec<Instance>,
) -> Result<u64, crate::geometry::gltf::GltfError> {
    file.for_each_instance(|mesh, m| {
        let Some(id) = ids[mesh as usize] else {
            return Ok(());
        };
        let inst = Instance::new(&to_affine(&(*world * m)), id).map_err(|e| e.to_string())?;
        instances.push(inst);
        Ok(())
    })
}

/// Most vertices or triangles of a glTF file merged into one mesh.
pub const MAX_MERGED: u64 = 1 << 26;

/// The file's meshes placed by its nodes, merged into one mesh (a
/// species' `mesh`), with the slot names and the dropped triangles.
pub fn merged_mesh(path: &Path) -> Result<(Mesh, Vec<String>, usize), SceneError> {
    let invalid = SceneError::Gltf;
    let file = GltfFile::open(path).map_err(invalid)?;
    let mut meshes = Vec::with_capacity(file.mesh_count());
    let mut degenerate = 0;
    for k in 0..file.mesh_count() {
        let (mesh, r) = file.mesh(k).map_err(invalid)?;
        degenerate += r.degenerate;
        meshes.push(mesh);
    }
    // The merged copies are bounded before any is made: a small file can
    // place a large mesh a million times.
    let (mut vertices, mut triangles) = (0u64, 0u64);
    file.for_each_instance(|k, _| {
        vertices += meshes[k as usize].positions.len() as u64;
        triangles += meshes[k as usize].triangles.len() as u64;
        Ok(())
    })
    .map_err(invalid)?;
    if vertices > MAX_MERGED || triangles > MAX_MERGED {
        return Err(SceneError::Invalid {
            path: path.to_path_buf(),
            message: format!(
                "its nodes place {triangles} triangles ({vertices} vertices), more than the \
                 {MAX_MERGED} a merged mesh may hold; give it as a [[mesh]] entry, which keeps \
                 the instancing"
            ),
        });
    }
    let mut merged = Mesh::default();
    file.for_each_instance(|k, m| {
        let mut part = meshes[k as usize].clone();
        part.transform(&to_affine(&m));
        merged.append(&part);
        Ok(())
    })
    .map_err(invalid)?;
    Ok((merged, file.slot_names(), degenerate))
}

/// Adds an `[[instances]]` entry that reads a glTF file.
pub fn add_instances(
    scene: &LoadedScene,
    set: &InstancesDesc,
    file: &toml::Spanned<std::path::PathBuf>,
    protos: &[Prototype],
    instances: &mut Vec<Instance>,
) -> Result<(), SceneError> {
    let path = scene.resolve(file.get_ref());
    let at = |e: String| scene.error_at(file.span(), format!("instances: {e}"));
    let entry = match &set.prototype {
        Some(p) => p.get_ref().clone(),
        None => {
            let reading = scene
                .file
                .meshes
                .iter()
                .enumerate()
                .find(|(_, m)| scene.resolve(m.file.get_ref()) == path);
            match reading {
                Some((mi, m)) => m.name.clone().unwrap_or_else(|| format!("mesh#{mi}")),
                None => {
                    return Err(at(format!(
                        "{}: no [[mesh]] entry reads this glTF file, so its meshes are no \
                         prototypes; add one (place = false) or name it in \"prototype\"",
                        path.display()
                    )));
                }
            }
        }
    };
    let gltf = GltfFile::open(&path).map_err(|e| at(e.to_string()))?;
    let ids: Vec<Option<u32>> = (0..gltf.mesh_count())
        .map(|k| {
            let name = prototype_name(&entry, k);
            protos.iter().position(|p| p.name == name).map(|i| i as u32)
        })
        .collect();
    if !ids.is_empty() && ids.iter().all(Option::is_none) {
        return Err(at(format!(
            "{}: no prototype \"{}\": the [[mesh]] entry \"{entry}\" must read a glTF file with \
             the same meshes",
            path.display(),
            prototype_name(&entry, 0)
        )));
    }
    place(&gltf, &ids, &DAffine3::IDENTITY, instances).map_err(|e| at(e.to_string()))?;
    Ok(())
}
