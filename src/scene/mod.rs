//! The ecosystem / scene file (TOML) and its assembly into a render
//! [`World`].
//!
//! Three steps, as pbrt-v4 separates parsing from rendering: serde structs
//! ([`SceneFile`], every table `deny_unknown_fields`) -> validation with the
//! file, line and field of each mistake -> [`build`] into the world.
//! Relative paths resolve against the file's folder.
//!
//! ```toml
//! [render]
//! width = 640
//! height = 360
//! spp = 16
//! seed = 7
//! integrator = "path"      # or "whitted"
//! max_depth = 6
//! exposure = 1.0           # PNG exposure multiplier
//! filter = "gaussian"      # or "tent", "box"
//!
//! [camera]
//! position = [0.0, 1.5, 6.0]
//! look_at = [0.0, 0.7, 0.0]
//! fov = 40.0
//!
//! [sun]
//! direction = [0.5, 0.8, 0.3]
//! irradiance = 1000.0
//! angular_diameter = 0.53
//!
//! [sky]
//! type = "preetham"
//! turbidity = 3.0
//!
//! [[material]]
//! name = "clay"
//! type = "diffuse"
//! color = [0.8, 0.5, 0.3]
//!
//! [[mesh]]
//! file = "meshes/teapot.obj"     # PLY (ascii or binary), OBJ, or glTF (see [`gltf`])
//! material = "clay"              # or materials = ["a", "b"] by slot
//! translate = [0.0, 0.0, 0.0]
//! rotate = [0.0, 30.0, 0.0]      # degrees about x, then y, then z
//! scale = 1.0                    # or [sx, sy, sz]
//!
//! [[sphere]]
//! center = [1.0, 0.5, 0.0]
//! radius = 0.5
//! material = "clay"
//!
//! [[box]]
//! min = [-1.0, 0.0, -1.0]
//! max = [-0.5, 0.5, -0.5]
//! material = "clay"
//!
//! [[quad]]                          # a parallelogram; emissive = area light
//! origin = [0.0, 3.0, 0.0]
//! edge_u = [1.0, 0.0, 0.0]
//! edge_v = [0.0, 0.0, 1.0]
//! material = "lamp"
//!
//! [ground]                          # a square ground plane at y = height
//! height = 0.0
//! size = 100.0
//! material = "clay"
//!
//! [[point_light]]
//! position = [0.0, 4.0, 0.0]
//! intensity = [20.0, 20.0, 20.0]    # W/sr
//! ```

pub mod camera_path;
pub mod file;
pub mod gltf;
pub mod groups;
pub mod params;
pub mod plants;
pub mod prototypes;
pub mod terrain_rules;
pub mod textures;

pub use file::*;
pub use prototypes::{Level, LodPolicy, Prototype};

use crate::accel::{self, Instance};
use crate::geometry::{self, Analytic, Mesh};
use crate::render::camera::Camera;
use crate::render::light::Light;
use crate::render::material::{Material, MaterialTextures};
use crate::render::sky::Sky;
use crate::render::terrain_rules::TerrainRules;
use crate::render::warp::Distribution1D;
use crate::render::world::{ShadingMesh, SurfaceTextures, World};
use glam::{Affine3A, Vec3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Errors loading or validating a scene, each naming the file and, where
/// there is one, the line, column and field.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}:{line}:{column}: {message}", path.display())]
    At {
        path: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
    #[error(transparent)]
    Mesh(#[from] geometry::ply::MeshError),
    #[error(transparent)]
    Gltf(#[from] geometry::gltf::GltfError),
}

/// A parsed scene file with its location, for messages and relative paths.
pub struct LoadedScene {
    pub path: PathBuf,
    pub text: String,
    pub file: SceneFile,
}

impl LoadedScene {
    pub fn base_dir(&self) -> &Path {
        self.path.parent().unwrap_or(Path::new("."))
    }

    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.base_dir().join(p)
        }
    }

    /// An error about a validation error's field path (`species[0].ecology.
    /// min_distance`): at the field's own line ([`field_line`]), else at
    /// `span`.
    pub fn error_at_field(
        &self,
        field: &str,
        span: std::ops::Range<usize>,
        message: impl Into<String>,
    ) -> SceneError {
        match field_line(&self.text, field) {
            Some((line, column)) => SceneError::At {
                path: self.path.clone(),
                line,
                column,
                message: message.into(),
            },
            None => self.error_at(span, message),
        }
    }

    /// Every file the scene reads besides itself (meshes, instance files,
    /// the environment map, and its ecosystem's grammars, meshes and maps),
    /// resolved: outputs must not overwrite them.
    pub fn input_files(&self) -> Vec<PathBuf> {
        let f = &self.file;
        let mut out: Vec<PathBuf> = Vec::new();
        out.extend(f.meshes.iter().map(|m| self.resolve(m.file.get_ref())));
        out.extend(
            f.instance_sets
                .iter()
                .filter_map(|i| i.file.as_ref())
                .map(|p| self.resolve(p.get_ref())),
        );
        out.extend(
            f.groups
                .iter()
                .flat_map(|g| &g.get_ref().members)
                .filter_map(|m| m.get_ref().file.as_ref())
                .map(|p| self.resolve(p.get_ref())),
        );
        if let Some(file) = f.sky.as_ref().and_then(|s| s.get_ref().file.as_ref()) {
            out.push(self.resolve(Path::new(file)));
        }
        out.extend(self.ecosystem_input_files());
        out
    }

    /// `[render]`, which rendering needs (`simulate` does not).
    pub fn render(&self) -> Result<&toml::Spanned<RenderDesc>, SceneError> {
        self.file
            .render
            .as_ref()
            .ok_or_else(|| self.missing("[render]"))
    }

    /// `[camera]`, which rendering needs (`simulate` does not).
    pub fn camera(&self) -> Result<&toml::Spanned<CameraDesc>, SceneError> {
        self.file
            .camera
            .as_ref()
            .ok_or_else(|| self.missing("[camera]"))
    }

    fn missing(&self, table: &str) -> SceneError {
        SceneError::Invalid {
            path: self.path.clone(),
            message: format!("no {table} table: rendering needs one"),
        }
    }

    /// An error at a byte span of the file.
    ///
    /// When the message quotes a field (`"fov" must be ...`) that the
    /// span's text sets on a line of its own, the error points at that line
    /// instead of the start of the table.
    pub fn error_at(&self, span: std::ops::Range<usize>, message: impl Into<String>) -> SceneError {
        let message = message.into();
        let at = quoted_key(&message)
            .and_then(|key| key_offset(&self.text, span.clone(), key))
            .unwrap_or(span.start);
        let (line, column) = line_col(&self.text, at);
        SceneError::At {
            path: self.path.clone(),
            line,
            column,
            message,
        }
    }
}

/// The field a message is about: its first `"name"` that looks like a TOML
/// key.
fn quoted_key(message: &str) -> Option<&str> {
    let key = message.split('"').nth(1)?;
    (!key.is_empty() && key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')).then_some(key)
}

/// Byte offset of the line `key = ...` (the key's first character) in the
/// table that starts at `span` (a table's span may cover only its header)
/// or its sub-tables (`[species.ecology]` below `[[species]]`): up to the
/// next other table header.
fn key_offset(text: &str, span: std::ops::Range<usize>, key: &str) -> Option<usize> {
    let start = span.start.min(text.len());
    let start = text[..start].rfind('\n').map_or(0, |i| i + 1);
    let header = text[start..].lines().next().unwrap_or("").trim();
    let name = header.trim_matches(|c| c == '[' || c == ']');
    let sub = format!("[{name}.");
    let mut offset = start;
    for (k, line) in text[start..].split_inclusive('\n').enumerate() {
        let trimmed = line.trim_start();
        if k > 0
            && trimmed.starts_with('[')
            && !(header.starts_with('[') && trimmed.starts_with(&sub))
        {
            break;
        }
        if let Some(rest) = trimmed.strip_prefix(key)
            && rest.trim_start().starts_with('=')
        {
            return Some(offset + (line.len() - trimmed.len()));
        }
        offset += line.len();
    }
    None
}

/// Line and column of a validation error's field path (`simulation.
/// max_plants`, `species[2].ecology.min_distance`, `terrain.resolution`)
/// in a TOML file's text, when the file sets it on a line of its own.
pub fn field_line(text: &str, field: &str) -> Option<(usize, usize)> {
    // The table (with its index): `terrain.rule[1]` of
    // `terrain.rule[1].max_slope`, `species[2]`, else the first part.
    let head = match field.find(']') {
        Some(i) => &field[..=i],
        None => field.split('.').next()?,
    };
    let (table, index) = match head.split_once('[') {
        Some((t, i)) => (t, Some(i.trim_end_matches(']').parse::<usize>().ok()?)),
        None => (head, None),
    };
    let want = match index {
        Some(_) => format!("[[{table}]]"),
        None => format!("[{table}]"),
    };
    let (mut seen, mut offset, mut found) = (0, 0, None);
    for line in text.split_inclusive('\n') {
        if line.trim() == want {
            if index.is_none_or(|i| i == seen) {
                found = Some(offset);
                break;
            }
            seen += 1;
        }
        offset += line.len();
    }
    let at = found?;
    // The field's own line, else its table's header (a whole-table error,
    // or a sub-table that is missing).
    let key = field.rsplit('.').next()?;
    let o = (key != head)
        .then(|| key_offset(text, at..at, key))
        .flatten()
        .unwrap_or(at);
    Some(line_col(text, o))
}

/// 1-based line and column of byte `offset` in `text`.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// Names the table and key at byte `offset`, as "[table] field `key`: ",
/// from the nearest table header above and the key on that line.
pub fn field_at(text: &str, offset: usize) -> String {
    let offset = offset.min(text.len());
    let line_start = text[..offset].rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next().unwrap_or("");
    let header = text[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| l.split('#').next().unwrap_or(l).trim().to_string());
    let key = line
        .split_once('=')
        .map(|(k, _)| k.trim())
        .filter(|k| !k.is_empty() && !k.starts_with('['));
    match (header, key) {
        (Some(h), Some(k)) => format!("{h} field `{k}`: "),
        (None, Some(k)) => format!("field `{k}`: "),
        (Some(_), None) if line.trim_start().starts_with('[') => String::new(),
        (Some(h), None) => format!("{h}: "),
        (None, None) => String::new(),
    }
}

/// Reads and parses a scene file (no validation beyond the types).
pub fn load(path: &Path) -> Result<LoadedScene, SceneError> {
    let text = crate::input::read_to_string(path).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse(path, text)
}

/// A TOML error as (line, column, message naming the table and field):
/// one line, as every other error here, not toml's multi-line excerpt.
pub fn toml_error(text: &str, e: &toml::de::Error) -> (usize, usize, String) {
    let (line, column) = e.span().map_or((0, 0), |s| line_col(text, s.start));
    let place = e
        .span()
        .map(|s| field_at(text, s.start))
        .unwrap_or_default();
    (line, column, format!("{place}{}", e.message().trim()))
}

/// Parses scene text; `path` names it in messages and anchors relative paths.
pub fn parse(path: &Path, text: String) -> Result<LoadedScene, SceneError> {
    let file: SceneFile = toml::from_str(&text).map_err(|e| {
        let (line, column, message) = toml_error(&text, &e);
        SceneError::At {
            path: path.to_path_buf(),
            line,
            column,
            message,
        }
    })?;
    Ok(LoadedScene {
        path: path.to_path_buf(),
        text,
        file,
    })
}

/// What building found that the user should hear about.
#[derive(Clone, Debug, Default)]
pub struct BuildReport {
    pub warnings: Vec<String>,
    /// Level-of-detail statistics of the placement.
    pub lod: plants::LodStats,
    /// Seconds spent in each phase of the build, in order.
    pub timings: Vec<(&'static str, f64)>,
    /// Bytes of textures (mip levels included) and vertex tangents.
    pub texture_bytes: usize,
    /// Image files loaded as textures (each once).
    pub texture_files: usize,
    /// The normal maps baked for coarse levels of detail.
    pub normal_maps: NormalMapReport,
}

/// Normal maps baked for coarse levels (`[lod] bake_normals`): how many
/// and their bytes, over every prototype level and over the levels in use.
#[derive(Clone, Copy, Debug, Default)]
pub struct NormalMapReport {
    pub baked: usize,
    pub baked_bytes: usize,
    pub in_use: usize,
    pub in_use_bytes: usize,
}

impl NormalMapReport {
    fn of(protos: &[Prototype], in_use: &prototypes::NormalMaps) -> NormalMapReport {
        let all = protos.iter().flat_map(|p| p.normal_maps.iter().flatten());
        let used = in_use.iter().flatten();
        NormalMapReport {
            baked: all.clone().count(),
            baked_bytes: all.map(|m| m.memory_bytes()).sum(),
            in_use: used.clone().count(),
            in_use_bytes: used.map(|m| m.memory_bytes()).sum(),
        }
    }
}

/// Options from the command line that override the file.
#[derive(Clone, Debug, Default)]
pub struct Overrides {
    pub spp: Option<u32>,
    pub seed: Option<u64>,
    pub width: Option<u32>,
    pub height: Option<u32>,
    /// `Some(false)`: every instance at full detail (`--lod off`).
    pub lod: Option<bool>,
    /// TLAS build quality (`--tlas`); `None`: balanced.
    pub tlas: Option<accel::TlasQuality>,
    /// Most TLAS references per instance (`--rebraid`, 1..=8; 1: whole
    /// instances only); `None`: [`accel::DEFAULT_REBRAID`].
    pub rebraid: Option<usize>,
    /// Open an instance only where its groups' summed half areas are below
    /// this times its whole box's (`--rebraid-gain`); `None`:
    /// [`accel::REBRAID_GAIN`].
    pub rebraid_gain: Option<f32>,
}

/// Most pixels an image may have (8192 x 8192): the film keeps 40 bytes a
/// pixel (colour, albedo, normal, depth), 2.7 GB at this size.
pub const MAX_PIXELS: u64 = 1 << 26;

impl Overrides {
    /// Checks the command-line values as the file's are checked, naming
    /// the flag.
    pub fn validate(&self) -> Result<(), String> {
        for (v, flag) in [(self.width, "--width"), (self.height, "--height")] {
            if let Some(v) = v
                && !(1..=65536).contains(&v)
            {
                return Err(format!("{flag} {v}: must be in 1..=65536"));
            }
        }
        if let (Some(w), Some(h)) = (self.width, self.height)
            && w as u64 * h as u64 > MAX_PIXELS
        {
            return Err(format!(
                "--width {w} --height {h}: more than {MAX_PIXELS} pixels"
            ));
        }
        if self.spp == Some(0) {
            return Err("--spp must be at least 1".into());
        }
        if let Some(r) = self.rebraid
            && !(1..=8).contains(&r)
        {
            return Err(format!("--rebraid {r}: must be in 1..=8"));
        }
        if let Some(g) = self.rebraid_gain
            && !(g.is_finite() && g >= 0.0)
        {
            return Err(format!("--rebraid-gain {g}: must be finite and >= 0"));
        }
        Ok(())
    }
}

/// Assembles the render world from a loaded scene, with the file's camera.
pub fn build(
    scene: &LoadedScene,
    overrides: &Overrides,
) -> Result<(World, BuildReport), SceneError> {
    let mut prepared = prepare(scene, overrides)?;
    let instances = std::mem::take(&mut prepared.instances);
    let pose = CameraPose::of_file(scene.camera()?.get_ref());
    assemble(scene, &prepared, instances, &pose)
}

/// [`build`] without the acceleration structure (and without the BLAS
/// unless `with_blas`), with the file's camera: what an export writes.
pub fn build_parts(
    scene: &LoadedScene,
    overrides: &Overrides,
    with_blas: bool,
) -> Result<(Assembled, BuildReport), SceneError> {
    let mut prepared = prepare(scene, overrides)?;
    let instances = std::mem::take(&mut prepared.instances);
    let pose = CameraPose::of_file(scene.camera()?.get_ref());
    assemble_parts(scene, &prepared, instances, &pose, with_blas)
}

/// What a build does not redo when only the camera moves: materials,
/// prototypes (grown plants, loaded meshes and their detail chains) and
/// instances placed in world space.
pub struct Prepared {
    materials: Vec<Material>,
    by_name: HashMap<String, u32>,
    textures: SurfaceTextures,
    protos: Vec<Prototype>,
    /// `[[group]]`s resolved against `protos`.
    groups: groups::Groups,
    /// World-space placements (each instance's BLAS field its prototype,
    /// or [`groups::GROUP_BIT`] | a group).
    pub instances: Vec<Instance>,
    policy: LodPolicy,
    width: u32,
    height: u32,
    tlas: accel::TlasOptions,
    report: BuildReport,
    terrain_rules: Option<TerrainRules>,
}

/// Where the camera is and what it sees: the part of `[camera]` an
/// animation path moves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraPose {
    pub position: Vec3,
    pub look_at: Vec3,
    /// Vertical field of view, degrees.
    pub fov: f32,
}

impl CameraPose {
    pub fn of_file(c: &CameraDesc) -> CameraPose {
        CameraPose {
            position: Vec3::from(c.position),
            look_at: Vec3::from(c.look_at),
            fov: c.fov,
        }
    }
}

/// A phase timer for the build report.
fn lap_timer() -> impl FnMut(&mut BuildReport, &'static str) {
    let mut clock = std::time::Instant::now();
    move |report: &mut BuildReport, phase: &'static str| {
        report.timings.push((phase, clock.elapsed().as_secs_f64()));
        clock = std::time::Instant::now();
    }
}

/// The camera-independent first half of [`build`]: grows, simulates and
/// places the plants and loads the meshes, once for every frame.
pub fn prepare(scene: &LoadedScene, overrides: &Overrides) -> Result<Prepared, SceneError> {
    let f = &scene.file;
    let mut report = BuildReport::default();
    let mut lap = lap_timer();
    let (width, height) = image_size(scene, overrides)?;
    camera_path::validate(scene)?;
    let SceneMaterials {
        mut materials,
        by_name,
        mut textures,
    } = build_materials(scene)?;
    let rule_binding = terrain_rules::bind(scene, &mut materials, &mut textures, &by_name)?;
    lap(&mut report, "materials and drawn textures");
    let lookup = |name: &toml::Spanned<String>| lookup_material(scene, &by_name, name);

    // --- Prototypes and their placements ---
    let policy = lod_policy(scene, overrides)?;
    // Every [[mesh]] and species variant is at least one prototype level:
    // too many fail here, before any mesh is loaded.
    let variants: usize = f
        .species
        .iter()
        .map(|sp| sp.get_ref().variants.unwrap_or(1) as usize)
        .sum();
    check_counts(&scene.path, f.meshes.len() + variants, 0)?;
    let mut protos: Vec<Prototype> = Vec::new();
    let mut instances: Vec<Instance> = Vec::new();
    add_meshes(
        scene,
        &lookup,
        &policy,
        &mut protos,
        &mut instances,
        &mut report,
    )?;
    lap(&mut report, "meshes");
    let terrain_rules = plants::add_ecosystem(
        scene,
        &lookup,
        &mut protos,
        &mut instances,
        &mut report,
        &policy,
        rule_binding,
    )?;
    lap(&mut report, "plants (grow, simulate or place)");
    let groups = groups::resolve(scene, &protos)?;
    if !groups.groups.is_empty() {
        lap(&mut report, "groups");
    }
    for set in &f.instance_sets {
        plants::add_instance_set(scene, set, &protos, &mut instances, &mut report)?;
    }
    let tlas = accel::TlasOptions {
        rebraid: overrides.rebraid.unwrap_or(accel::DEFAULT_REBRAID),
        rebraid_gain: overrides.rebraid_gain.unwrap_or(accel::REBRAID_GAIN),
        ..accel::TlasOptions::with_quality(overrides.tlas.unwrap_or(accel::TlasQuality::Balanced))
    };
    Ok(Prepared {
        materials,
        by_name,
        textures,
        protos,
        groups,
        instances,
        policy,
        width,
        height,
        tlas,
        report,
        terrain_rules,
    })
}

/// A scene built up to, not including, its acceleration structure: what
/// [`assemble`] turns into a [`World`], and what an export writes out.
/// Positions are relative to `origin` (the camera), as in the world.
pub struct Assembled {
    /// Shading data of each prototype level in use, in BLAS order.
    pub shading: Vec<ShadingMesh>,
    /// Which prototype and level each entry of `shading` is.
    pub levels: plants::UsedLevels,
    /// The prototypes' names (`[[mesh]]` names, `species:variant`,
    /// `terrain`), by prototype index.
    pub prototype_names: Vec<String>,
    /// One BLAS per entry of `shading`; empty when not asked for.
    pub blas: Vec<accel::Blas>,
    /// Every instance (its `blas` indexes `shading`, or `shading.len() + g`
    /// for group `g` of `groups`), in the order placed.
    pub instances: Vec<Instance>,
    /// Groups in use, per (group, level), children first: their members
    /// (as [`accel::TwoLevelBvh::build_grouped`] takes them); empty without
    /// `[[group]]`.
    pub groups: Vec<Vec<Instance>>,
    pub analytic: Vec<Analytic>,
    pub analytic_materials: Vec<u32>,
    /// In the order of the file's `[[material]]` tables.
    pub materials: Vec<Material>,
    /// The textures the materials read (see [`SurfaceTextures`]).
    pub textures: SurfaceTextures,
    /// Terrain material rules (`[[terrain.rule]]`), if any.
    pub terrain_rules: Option<TerrainRules>,
    pub lights: Vec<Light>,
    pub emitters: HashMap<(u32, u32), u32>,
    pub sky: Option<crate::render::sky::Sky>,
    pub camera: Camera,
    /// Where the camera is in the file's coordinates (see [`World::origin`]).
    pub origin: glam::DVec3,
    pub atmosphere: Option<crate::render::atmosphere::Atmosphere>,
}

/// The camera-dependent second half of [`build`]: [`assemble_parts`] and
/// the TLAS over its instances, bound into a [`World`].
pub fn assemble(
    scene: &LoadedScene,
    prepared: &Prepared,
    instances: Vec<Instance>,
    pose: &CameraPose,
) -> Result<(World, BuildReport), SceneError> {
    let (a, mut report) = assemble_parts(scene, prepared, instances, pose, true)?;
    let mut lap = lap_timer();
    let mut accel =
        accel::TwoLevelBvh::build_grouped(a.blas, a.groups, a.instances, a.analytic, prepared.tlas)
            .map_err(|e| scene.error_at(0..0, format!("groups: {e}")))?;
    lap(&mut report, "TLAS");
    let mut textures = a.textures;
    bind_mesh_textures(&mut textures, &a.shading, &mut accel);
    report.texture_bytes = textures.set.memory_bytes()
        + textures
            .tangents
            .iter()
            .map(|t| t.len() * 16)
            .sum::<usize>();
    report.texture_files = textures.set.file_count();
    let mut world = World {
        accel,
        shading: a.shading,
        analytic_materials: a.analytic_materials,
        materials: a.materials,
        lights: a.lights,
        light_distribution: Distribution1D::new(&[]),
        emitters: a.emitters,
        sky: a.sky,
        sun: None,
        sky_light: None,
        camera: a.camera,
        origin: a.origin,
        ray_offset_scale: 1.0,
        textures,
        terrain_rules: a.terrain_rules,
        atmosphere: a.atmosphere,
    };
    world.finish_lights();
    Ok((world, report))
}

/// Everything [`assemble`] builds but the TLAS (and the BLAS unless
/// `with_blas`; an export needs only the meshes): the camera at `pose`,
/// everything moved to its frame, level of detail, analytic shapes and
/// lights over `instances` (those of `prepared`, moved or cloned).
pub fn assemble_parts(
    scene: &LoadedScene,
    prepared: &Prepared,
    mut instances: Vec<Instance>,
    pose: &CameraPose,
    with_blas: bool,
) -> Result<(Assembled, BuildReport), SceneError> {
    let f = &scene.file;
    let mut report = prepared.report.clone();
    let mut lap = lap_timer();
    let materials = prepared.materials.clone();
    let mut textures = prepared.textures.clone();
    let by_name = &prepared.by_name;
    let lookup = |name: &toml::Spanned<String>| lookup_material(scene, by_name, name);

    // --- Camera (level-of-detail selection needs it) ---
    let (camera, origin) = build_camera(scene, prepared.width, prepared.height, pose)?;
    // Everything is stored relative to the camera from here on (see
    // `build_camera`).
    for inst in &mut instances {
        *inst = inst.relative_to(origin);
    }

    // --- Level of detail per instance; BLAS only for the levels in use ---
    let selected = plants::select_and_build_grouped(
        &prepared.protos,
        &prepared.groups,
        &mut instances,
        &camera,
        &prepared.policy,
        with_blas,
    );
    let (shading, blas, levels, groups) = (
        selected.shading,
        selected.blas,
        selected.used,
        selected.groups,
    );
    report.lod = selected.stats;
    let baked_normals = plants::normal_maps_in_use(&prepared.protos, &levels);
    report.normal_maps = NormalMapReport::of(&prepared.protos, &baked_normals);
    textures.baked_normals = baked_normals;

    let (analytic, analytic_materials) = analytic_shapes(scene, origin, &lookup)?;

    // --- Lights ---
    let (mut lights, sky) = declared_lights(scene, origin)?;
    let mut emitters: HashMap<(u32, u32), u32> = HashMap::new();
    add_emissive_triangles(&shading, &instances, &materials, &mut lights, &mut emitters);
    let shapes = AnalyticShapes {
        shapes: &analytic,
        materials: &analytic_materials,
    };
    add_emissive_shapes(shapes, &materials, &mut lights, &mut emitters, &mut report);

    // --- The air ---
    let atmosphere = match &f.atmosphere {
        Some(desc) => Some(
            desc.get_ref()
                .build(origin.y)
                .map_err(|e| scene.error_at(desc.span(), format!("atmosphere: {e}")))?,
        ),
        None => None,
    };
    lap(&mut report, "level of detail and BLAS");
    check_counts(&scene.path, shading.len() + groups.len(), instances.len())?;
    let assembled = Assembled {
        shading,
        levels,
        prototype_names: prepared.protos.iter().map(|p| p.name.clone()).collect(),
        blas,
        instances,
        groups,
        analytic,
        analytic_materials,
        materials,
        textures,
        lights,
        emitters,
        sky,
        camera,
        origin,
        atmosphere,
        terrain_rules: prepared.terrain_rules.clone(),
    };
    Ok((assembled, report))
}

/// The image size (the file's, or the command line's), checked with the
/// rest of `[render]`.
fn image_size(scene: &LoadedScene, overrides: &Overrides) -> Result<(u32, u32), SceneError> {
    let render = scene.render()?;
    let (width, height) = (
        overrides.width.unwrap_or(render.get_ref().width),
        overrides.height.unwrap_or(render.get_ref().height),
    );
    validate_render(scene)?;
    if width as u64 * height as u64 > MAX_PIXELS {
        return Err(scene.error_at(
            render.span(),
            format!("render: {width} x {height} is more than {MAX_PIXELS} pixels (8192 x 8192)"),
        ));
    }
    Ok((width, height))
}

// --- Materials ---

/// Every `[[material]]`, built, the index of each by name, and the
/// textures they read (each file loaded once; no bindings when no
/// material reads a texture).
struct SceneMaterials {
    materials: Vec<Material>,
    by_name: HashMap<String, u32>,
    textures: SurfaceTextures,
}

fn build_materials(scene: &LoadedScene) -> Result<SceneMaterials, SceneError> {
    let mut materials: Vec<Material> = Vec::new();
    let mut textures = SurfaceTextures::default();
    let mut by_name: HashMap<String, u32> = HashMap::new();
    textures::draw_textures(scene, &mut textures.set)?;
    for m in &scene.file.materials {
        let (built, bound) = m
            .get_ref()
            .build_textured(&mut textures.set, scene.base_dir())
            .map_err(|e| scene.error_at(m.span(), e.to_string()))?;
        textures.materials.push(bound);
        if by_name
            .insert(m.get_ref().name.clone(), materials.len() as u32)
            .is_some()
        {
            return Err(scene.error_at(
                m.span(),
                format!("material \"{}\" is defined twice", m.get_ref().name),
            ));
        }
        materials.push(built);
    }
    if textures.materials.iter().all(|t| t.is_empty()) {
        textures.materials.clear();
    }
    Ok(SceneMaterials {
        materials,
        by_name,
        textures,
    })
}

/// The index of a named material, or an error listing the defined ones.
fn lookup_material(
    scene: &LoadedScene,
    by_name: &HashMap<String, u32>,
    name: &toml::Spanned<String>,
) -> Result<u32, SceneError> {
    by_name.get(name.get_ref()).copied().ok_or_else(|| {
        let mut known: Vec<&str> = by_name.keys().map(|s| s.as_str()).collect();
        known.sort();
        scene.error_at(
            name.span(),
            format!(
                "unknown material \"{}\" (defined: {})",
                name.get_ref(),
                known.join(", ")
            ),
        )
    })
}

// --- Prototypes ---

/// Level-of-detail selection as `[lod]` and `--lod` ask.
fn lod_policy(scene: &LoadedScene, overrides: &Overrides) -> Result<LodPolicy, SceneError> {
    let f = &scene.file;
    let lod_desc = f.lod.as_ref().map(|l| l.get_ref());
    // Off unless the file has a [lod] table: on the conifer forest, the
    // peers' 10^5 forest and the 10^7 stress ecosystem, LOD (now keeping
    // coverage) saved no time once its build is counted and took more
    // memory (docs/PERFORMANCE.md, "Level of detail").
    let enabled = overrides.lod.unwrap_or(lod_desc.is_some_and(|l| l.enabled));
    let pixel_error = lod_desc.map_or(1.0, |l| l.pixel_error);
    if let Some(l) = &f.lod
        && !(pixel_error >= 0.0 && pixel_error.is_finite())
    {
        return Err(scene.error_at(
            l.span(),
            format!("lod: \"pixel_error\" = {pixel_error} must be a number >= 0 (pixels)"),
        ));
    }
    Ok(LodPolicy {
        enabled,
        pixel_error,
        bake_normals: lod_desc.is_none_or(|l| l.bake_normals),
    })
}

/// Every `[[mesh]]` as a prototype, placed once unless `place = false`.
fn add_meshes(
    scene: &LoadedScene,
    lookup: &dyn Fn(&toml::Spanned<String>) -> Result<u32, SceneError>,
    policy: &LodPolicy,
    protos: &mut Vec<Prototype>,
    instances: &mut Vec<Instance>,
    report: &mut BuildReport,
) -> Result<(), SceneError> {
    for (mi, desc) in scene.file.meshes.iter().enumerate() {
        if gltf::is_gltf(desc.file.get_ref()) {
            gltf::add_meshes(scene, desc, mi, lookup, protos, instances, report, policy)?;
            continue;
        }
        let path = scene.resolve(desc.file.get_ref());
        let (mesh, slot_names, degenerate) =
            load_mesh(&path).map_err(|e| scene.error_at(desc.file_span(), format!("mesh: {e}")))?;
        if degenerate > 0 {
            report.warnings.push(format!(
                "{}: skipped {degenerate} zero-area triangles",
                path.display()
            ));
        }
        if mesh.triangles.is_empty() {
            report.warnings.push(format!(
                "{}: mesh has no triangles; skipped",
                path.display()
            ));
            continue;
        }
        let slot_materials = mesh_materials(scene, desc, &slot_names, lookup)?;
        let top_slot = mesh.material_slots.iter().copied().max().unwrap_or(0) as usize;
        if desc.material.is_none() && top_slot >= slot_materials.len() {
            return Err(scene.error_at(
                desc.file_span(),
                format!(
                    "mesh: {} gives a face material slot {top_slot}, but \"materials\" names {} (slots 0..{})",
                    path.display(),
                    slot_materials.len(),
                    slot_materials.len()
                ),
            ));
        }
        let name = desc.name.clone().unwrap_or_else(|| format!("mesh#{mi}"));
        if protos.iter().any(|p| p.name == name) {
            return Err(scene.error_at(
                desc.file_span(),
                format!("prototype name \"{name}\" is used twice"),
            ));
        }
        let proto = protos.len() as u32;
        let (levels, maps) = plants::lod_levels_for_mesh(mesh, policy);
        protos.push(Prototype::new(name, levels, slot_materials).with_normal_maps(maps));
        if desc.place.unwrap_or(true) {
            let transform = desc
                .transform()
                .world_from_object()
                .map_err(|m| scene.error_at(desc.file_span(), m))?;
            instances.push(
                Instance::new(&transform, proto)
                    .map_err(|e| scene.error_at(desc.file_span(), format!("transform: {e}")))?,
            );
        }
    }
    Ok(())
}

// --- Camera ---

/// The camera, checked, at the render origin, and that origin: the
/// camera's position in the file's world (f64).
///
/// Everything is stored relative to the camera (in f64 as it is moved),
/// so rounding depends on distances from the camera, not on where the
/// file's world origin is: the same image at 20 km.
fn build_camera(
    scene: &LoadedScene,
    width: u32,
    height: u32,
    pose: &CameraPose,
) -> Result<(Camera, glam::DVec3), SceneError> {
    let camera = scene.camera()?;
    let c = camera.get_ref();
    let (position, look_at) = (pose.position, pose.look_at);
    let up = Vec3::from(c.up);
    let at = |message: String| scene.error_at(camera.span(), message);
    if (look_at - position).length_squared() == 0.0
        || (look_at - position).cross(up).length_squared() == 0.0
    {
        return Err(at(
            "camera: \"look_at\" must differ from \"position\" and not lie along \"up\"".into(),
        ));
    }
    if !(pose.fov > 0.0 && pose.fov < 180.0) {
        return Err(at("camera: \"fov\" must be in (0, 180) degrees".into()));
    }
    if !(position.is_finite() && look_at.is_finite() && up.is_finite()) {
        return Err(at(
            "camera: \"position\", \"look_at\" and \"up\" must be finite".into(),
        ));
    }
    if !(c.aperture >= 0.0 && c.aperture.is_finite()) {
        return Err(at(format!(
            "camera: \"aperture\" = {} must be >= 0 (lens radius, m)",
            c.aperture
        )));
    }
    if let Some(d) = c.focus_distance
        && c.aperture > 0.0
        && !(d > 0.0 && d.is_finite())
    {
        return Err(at(format!(
            "camera: \"focus_distance\" = {d} must be > 0 (m)"
        )));
    }
    // A pinhole (aperture 0) has no focus: any focus_distance is ignored.
    let focus = match c.focus_distance {
        Some(d) if c.aperture > 0.0 => d,
        _ => (look_at - position).length(),
    };
    // --- Render origin at the camera ---
    let origin = position.as_dvec3();
    let camera = Camera::new(
        Vec3::ZERO,
        (look_at.as_dvec3() - origin).as_vec3(),
        up,
        pose.fov,
        width,
        height,
        c.aperture.max(0.0),
        focus,
    );
    Ok((camera, origin))
}

// --- Analytic shapes ---

/// The spheres, boxes, quads and ground square, relative to the render
/// origin, and the material of each.
fn analytic_shapes(
    scene: &LoadedScene,
    origin: glam::DVec3,
    lookup: &dyn Fn(&toml::Spanned<String>) -> Result<u32, SceneError>,
) -> Result<(Vec<Analytic>, Vec<u32>), SceneError> {
    let f = &scene.file;
    let rel = |p: Vec3| (p.as_dvec3() - origin).as_vec3();
    let mut analytic: Vec<Analytic> = Vec::new();
    let mut analytic_materials: Vec<u32> = Vec::new();
    let mut push_shape =
        |shape: Analytic, material: &toml::Spanned<String>| -> Result<(), SceneError> {
            shape
                .validate()
                .map_err(|m| scene.error_at(material.span(), m))?;
            analytic_materials.push(lookup(material)?);
            analytic.push(shape);
            Ok(())
        };
    for s in &f.spheres {
        push_shape(
            Analytic::Sphere {
                center: rel(s.center.into()),
                radius: s.radius,
            },
            &s.material,
        )?;
    }
    for b in &f.boxes {
        push_shape(
            Analytic::Box {
                min: rel(b.min.into()),
                max: rel(b.max.into()),
            },
            &b.material,
        )?;
    }
    for q in &f.quads {
        push_shape(
            Analytic::Quad {
                origin: rel(q.origin.into()),
                edge_u: q.edge_u.into(),
                edge_v: q.edge_v.into(),
            },
            &q.material,
        )?;
    }
    if let Some(g) = &f.ground {
        if !(g.size.is_finite() && g.size > 0.0) {
            return Err(scene.error_at_field(
                "ground.size",
                g.material.span(),
                format!("ground: \"size\" = {} must be finite and > 0", g.size),
            ));
        }
        let h = g.size as f64 * 0.5;
        let [cx, cz] = g.center;
        let corner = glam::DVec3::new(cx - h, g.height as f64, cz - h);
        push_shape(
            Analytic::Quad {
                origin: (corner - origin).as_vec3(),
                edge_u: Vec3::new(0.0, 0.0, g.size),
                edge_v: Vec3::new(g.size, 0.0, 0.0),
            },
            &g.material,
        )?;
    }
    Ok((analytic, analytic_materials))
}

// --- Lights ---

/// The lights the file declares: `[sun]`, `[sky]` (and the sky itself)
/// and every `[[point_light]]`, in that order.
fn declared_lights(
    scene: &LoadedScene,
    origin: glam::DVec3,
) -> Result<(Vec<Light>, Option<Sky>), SceneError> {
    let f = &scene.file;
    let mut lights: Vec<Light> = Vec::new();
    if let Some(sun) = &f.sun {
        lights.push(sun_light(scene, sun)?);
    }
    let sun_dir = f
        .sun
        .as_ref()
        .map(|s| Vec3::from(s.get_ref().direction).normalize())
        .unwrap_or(Vec3::Y);
    let sky = match &f.sky {
        Some(desc) => {
            let sky = desc
                .get_ref()
                .build(sun_dir, scene.base_dir())
                .map_err(|e| scene.error_at(desc.span(), format!("sky: {e}")))?;
            lights.push(Light::Sky);
            Some(sky)
        }
        None => None,
    };
    for ps in &f.point_lights {
        let p = ps.get_ref();
        if !p.intensity.iter().all(|c| *c >= 0.0 && c.is_finite())
            || !p.position.iter().all(|c| c.is_finite())
        {
            return Err(scene.error_at(
                ps.span(),
                format!(
                    "point_light: \"intensity\" = {:?} must be finite and >= 0 per channel, \"position\" finite",
                    p.intensity
                ),
            ));
        }
        let position = (Vec3::from(p.position).as_dvec3() - origin).as_vec3();
        lights.push(Light::Point {
            position,
            intensity: p.intensity.into(),
        });
    }
    Ok((lights, sky))
}

/// `[sun]`, checked.
fn sun_light(scene: &LoadedScene, sun_s: &toml::Spanned<SunDesc>) -> Result<Light, SceneError> {
    let sun = sun_s.get_ref();
    let dir = Vec3::from(sun.direction);
    if !dir.is_finite() || dir.length_squared() == 0.0 {
        return Err(scene.error_at(sun_s.span(), "sun: \"direction\" must be a non-zero vector"));
    }
    let field_error = |message: String| Err(scene.error_at(sun_s.span(), message));
    if !(sun.irradiance.is_finite() && sun.irradiance >= 0.0) {
        return field_error(format!(
            "sun: \"irradiance\" = {} must be finite and >= 0",
            sun.irradiance
        ));
    }
    if !(0.0..=20.0).contains(&sun.angular_diameter) {
        return field_error(format!(
            "sun: \"angular_diameter\" = {} must be within [0, 20] degrees",
            sun.angular_diameter
        ));
    }
    if !sun.color.iter().all(|c| *c >= 0.0 && c.is_finite()) {
        return field_error(format!(
            "sun: \"color\" = {:?} must be finite and >= 0 per channel",
            sun.color
        ));
    }
    Ok(Light::sun(
        dir,
        Vec3::from(sun.color) * sun.irradiance,
        sun.angular_diameter,
    ))
}

/// A triangle light for every emissive triangle of every instance, keyed
/// `(instance, triangle)` in `emitters`.
fn add_emissive_triangles(
    shading: &[ShadingMesh],
    instances: &[Instance],
    materials: &[Material],
    lights: &mut Vec<Light>,
    emitters: &mut HashMap<(u32, u32), u32>,
) {
    let emissive_blas: Vec<bool> = shading
        .iter()
        .map(|sm| {
            sm.slot_materials
                .iter()
                .any(|&m| materials[m as usize].is_emissive())
        })
        .collect();
    for (i, inst) in instances.iter().enumerate() {
        // A group's members are not lights (they shade as emitters when
        // hit, unsampled).
        if !emissive_blas
            .get(inst.blas() as usize)
            .copied()
            .unwrap_or(false)
        {
            continue;
        }
        let sm = &shading[inst.blas() as usize];
        let world_from = inst.world_from_instance();
        for t in 0..sm.mesh.triangles.len() {
            let mat = &materials[sm.material_of(t) as usize];
            if let Material::Emissive(_) = mat {
                let corners = sm.mesh.corners(t).map(|p| world_from.transform_point3(p));
                let le = mat.emitted(Vec3::Z);
                let two_sided = mat.emitted(Vec3::NEG_Z) != Vec3::ZERO;
                emitters.insert((i as u32, t as u32), lights.len() as u32);
                lights.push(Light::triangle(corners, le, two_sided));
            }
        }
    }
}

/// The analytic shapes and the material of each.
#[derive(Clone, Copy)]
struct AnalyticShapes<'a> {
    shapes: &'a [Analytic],
    materials: &'a [u32],
}

/// A light for every emissive sphere and quad, keyed `(ANALYTIC, shape)`
/// in `emitters`; emissive boxes only glow, with a warning.
fn add_emissive_shapes(
    analytic: AnalyticShapes,
    materials: &[Material],
    lights: &mut Vec<Light>,
    emitters: &mut HashMap<(u32, u32), u32>,
    report: &mut BuildReport,
) {
    for (i, shape) in analytic.shapes.iter().enumerate() {
        let mat = &materials[analytic.materials[i] as usize];
        if !mat.is_emissive() {
            continue;
        }
        let le = mat.emitted(Vec3::Z);
        let two_sided = mat.emitted(Vec3::NEG_Z) != Vec3::ZERO;
        let light = match *shape {
            Analytic::Sphere { center, radius } => Light::Sphere {
                center,
                radius,
                radiance: le,
            },
            Analytic::Quad {
                origin,
                edge_u,
                edge_v,
            } => Light::Quad {
                origin,
                edge_u,
                edge_v,
                normal: edge_u.cross(edge_v).normalize(),
                area: shape.area(),
                radiance: le,
                two_sided,
            },
            Analytic::Box { .. } => {
                report
                    .warnings
                    .push(format!("box {i} is emissive but boxes are not sampled as lights; it glows only when hit"));
                continue;
            }
        };
        emitters.insert((accel::Hit::ANALYTIC, i as u32), lights.len() as u32);
        lights.push(light);
    }
}

fn validate_render(scene: &LoadedScene) -> Result<(), SceneError> {
    let render = scene.render()?;
    let r = render.get_ref();
    let at = |m: &str| scene.error_at(render.span(), m.to_string());
    for (name, v) in [("width", r.width), ("height", r.height)] {
        if !(1..=65536).contains(&v) {
            return Err(at(&format!(
                "render: \"{name}\" = {v} must be in 1..=65536"
            )));
        }
    }
    if r.spp == 0 {
        return Err(at("render: \"spp\" must be at least 1"));
    }
    if r.max_depth > 1024 {
        return Err(at("render: \"max_depth\" must be at most 1024"));
    }
    if !(r.exposure > 0.0 && r.exposure.is_finite()) {
        return Err(at("render: \"exposure\" must be a positive number"));
    }
    if crate::render::filter::Filter::by_name(&r.filter).is_none() {
        return Err(at(
            "render: \"filter\" must be \"gaussian\", \"tent\" or \"box\"",
        ));
    }
    Ok(())
}

/// Loads a PLY, OBJ or glTF mesh by extension (a glTF file's meshes
/// placed by its nodes, merged into one); returns the mesh, the slot names
/// (OBJ's `usemtl`, glTF's materials), and the count of dropped zero-area
/// triangles.
pub fn load_mesh(path: &Path) -> Result<(Mesh, Vec<String>, usize), SceneError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("ply") => {
            let (m, r) = geometry::ply::read_ply(path)?;
            Ok((m, Vec::new(), r.degenerate))
        }
        Some("obj") => {
            let (m, r, names) = geometry::obj::read_obj(path)?;
            Ok((m, names, r.degenerate))
        }
        Some("gltf" | "glb") => gltf::merged_mesh(path),
        _ => Err(SceneError::Invalid {
            path: path.to_path_buf(),
            message: "unknown mesh format (expected .ply, .obj, .gltf or .glb)".into(),
        }),
    }
}

/// Marks the BLAS whose materials cut out for the alpha test, and builds
/// vertex tangents for the meshes a normal-mapped material covers.
fn bind_mesh_textures(
    textures: &mut SurfaceTextures,
    shading: &[ShadingMesh],
    accel: &mut accel::TwoLevelBvh,
) {
    if textures.materials.is_empty() {
        return;
    }
    let uses = |sm: &ShadingMesh, pick: fn(&MaterialTextures) -> bool| {
        sm.slot_materials
            .iter()
            .any(|&m| textures.materials.get(m as usize).is_some_and(pick))
    };
    let mut tangents = Vec::with_capacity(shading.len());
    for (b, sm) in shading.iter().enumerate() {
        if uses(sm, |t| t.alpha.is_some()) {
            accel.set_cutout(b, true);
        }
        tangents.push(if uses(sm, |t| t.normal_map.is_some()) {
            crate::geometry::tangent::vertex_tangents(&sm.mesh)
        } else {
            Vec::new()
        });
    }
    if tangents.iter().any(|t| !t.is_empty()) {
        textures.tangents = tangents;
    }
}

/// The material of each slot of a mesh: one `material` for all, a
/// `materials` list by slot, or OBJ `usemtl` names matched to materials.
fn mesh_materials(
    scene: &LoadedScene,
    desc: &MeshDesc,
    slot_names: &[String],
    lookup: &dyn Fn(&toml::Spanned<String>) -> Result<u32, SceneError>,
) -> Result<Vec<u32>, SceneError> {
    match (&desc.material, &desc.materials) {
        (Some(m), None) => Ok(vec![lookup(m)?]),
        (None, Some(list)) if !list.is_empty() => list.iter().map(lookup).collect(),
        (None, None) if !slot_names.is_empty() => slot_names
            .iter()
            .map(|n| lookup(&toml::Spanned::new(desc.file_span(), n.clone())))
            .collect(),
        _ => Err(scene.error_at(
            desc.file_span(),
            "mesh: give exactly one of \"material\" or a non-empty \"materials\" list",
        )),
    }
}

/// The transform fields shared by meshes and instance declarations.
impl TransformDesc {
    pub fn world_from_object(&self) -> Result<Affine3A, String> {
        if let Some(m) = &self.matrix {
            if self.translate.is_some() || self.rotate.is_some() || self.scale.is_some() {
                return Err("give either \"matrix\" or translate/rotate/scale, not both".into());
            }
            let r = |i: usize| Vec3::new(m[i * 4], m[i * 4 + 1], m[i * 4 + 2]);
            let cols = glam::Mat3::from_cols(r(0), r(1), r(2)).transpose();
            return Ok(Affine3A::from_mat3_translation(
                cols,
                Vec3::new(m[3], m[7], m[11]),
            ));
        }
        let t = Vec3::from(self.translate.unwrap_or([0.0; 3]));
        let [rx, ry, rz] = self.rotate.unwrap_or([0.0; 3]).map(f32::to_radians);
        let rot = glam::Quat::from_euler(glam::EulerRot::ZYX, rz, ry, rx);
        let s = match self.scale {
            None => Vec3::ONE,
            Some(Scale::Uniform(s)) => Vec3::splat(s),
            Some(Scale::Axes(a)) => Vec3::from(a),
        };
        Ok(Affine3A::from_scale_rotation_translation(s, rot, t))
    }
}

/// What the acceleration structure can hold: at most [`accel::MAX_BLAS`]
/// prototype levels and [`accel::MAX_INSTANCES`] instances.
fn check_counts(path: &Path, blases: usize, instances: usize) -> Result<(), SceneError> {
    let message = if blases > accel::MAX_BLAS {
        format!(
            "{blases} prototype meshes and LOD levels; at most {} fit (fewer [[mesh]] tables, species variants or [lod] levels)",
            accel::MAX_BLAS
        )
    } else if instances > accel::MAX_INSTANCES {
        format!(
            "{instances} instances; a scene holds at most {} (fewer or smaller [[instances]] sets, a smaller terrain or a lower density)",
            accel::MAX_INSTANCES
        )
    } else {
        return Ok(());
    };
    Err(SceneError::Invalid {
        path: path.to_path_buf(),
        message,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_beyond_the_acceleration_structure_are_errors_naming_the_file() {
        let path = Path::new("ecosystems/huge.toml");
        assert!(check_counts(path, accel::MAX_BLAS, accel::MAX_INSTANCES).is_ok());
        let e = check_counts(path, accel::MAX_BLAS + 1, 10)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("ecosystems/huge.toml: 65536 prototype meshes"),
            "{e}"
        );
        let e = check_counts(path, 3, accel::MAX_INSTANCES + 1)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with(
                "ecosystems/huge.toml: 268435456 instances; a scene holds at most 268435455"
            ),
            "{e}"
        );
    }
}
