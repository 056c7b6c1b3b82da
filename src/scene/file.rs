//! The serde structs of the scene file, one per table: the one model of the
//! file that `render`, `info`, `trace` and `simulate` read. Every table
//! rejects unknown fields; tables whose mistakes are found after parsing
//! are kept `Spanned` so that errors can point at their line. The tables
//! that are the simulator's parameters (`[terrain]`, `[species.ecology]`,
//! `[simulation]`) are the ecosystem module's own parameter structs.

use crate::ecosystem::terrain::TerrainDesc;
use crate::ecosystem::{SimulationDesc, SpeciesEcology};
use crate::render::FilmSettings;
use crate::render::IntegratorKind;
use crate::render::atmosphere::AtmosphereDesc;
use crate::render::filter::Filter;
use crate::render::material::MaterialDesc;
use crate::render::sky::SkyDesc;
use serde::Deserialize;
use toml::Spanned;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// Required to render (see [`super::LoadedScene::render`]); `simulate`
    /// does without.
    #[serde(default)]
    pub render: Option<Spanned<RenderDesc>>,
    /// Required to render, as `[render]`.
    #[serde(default)]
    pub camera: Option<Spanned<CameraDesc>>,
    #[serde(default)]
    pub sun: Option<Spanned<SunDesc>>,
    #[serde(default)]
    pub sky: Option<Spanned<SkyDesc>>,
    /// The air: aerial perspective and fog.
    #[serde(default)]
    pub atmosphere: Option<Spanned<AtmosphereDesc>>,
    /// Textures drawn at load, named for material fields.
    #[serde(default, rename = "texture")]
    pub textures: Vec<Spanned<super::textures::TextureDesc>>,
    #[serde(default, rename = "material")]
    pub materials: Vec<Spanned<MaterialDesc>>,
    #[serde(default, rename = "mesh")]
    pub meshes: Vec<MeshDesc>,
    #[serde(default, rename = "sphere")]
    pub spheres: Vec<SphereDesc>,
    #[serde(default, rename = "box")]
    pub boxes: Vec<BoxDesc>,
    #[serde(default, rename = "quad")]
    pub quads: Vec<QuadDesc>,
    #[serde(default)]
    pub ground: Option<GroundDesc>,
    #[serde(default, rename = "point_light")]
    pub point_lights: Vec<Spanned<PointLightDesc>>,
    /// The ground plants grow on (see [`crate::ecosystem::terrain`]).
    #[serde(default)]
    pub terrain: Option<Spanned<TerrainDesc>>,
    /// Plant species: grammar, variants, ecology, materials.
    #[serde(default)]
    pub species: Vec<Spanned<SpeciesDesc>>,
    /// How plants are placed (simulation or direct placement).
    #[serde(default)]
    pub simulation: Option<Spanned<SimulationDesc>>,
    /// Groups: prototypes that are sets of instances (multi-level
    /// instancing, see [`super::groups`]).
    #[serde(default, rename = "group")]
    pub groups: Vec<Spanned<super::groups::GroupDesc>>,
    /// Instance files or inline transforms placing prototypes.
    #[serde(default, rename = "instances")]
    pub instance_sets: Vec<InstancesDesc>,
    #[serde(default)]
    pub lod: Option<Spanned<LodDesc>>,
}

/// One `[[species]]` entry: what the plant looks like (a grammar, a mesh
/// or a generator's preset, its material slots) and its ecology.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SpeciesDesc {
    pub name: String,
    pub ecology: SpeciesEcology,
    #[serde(default)]
    pub grammar: Option<std::path::PathBuf>,
    #[serde(default)]
    pub variants: Option<u32>,
    #[serde(default)]
    pub mesh: Option<std::path::PathBuf>,
    /// A plant generator instead of a grammar or mesh: `"weber-penn"` or
    /// `"phyllotaxis"` (see [`crate::plants`]).
    #[serde(default)]
    pub generator: Option<String>,
    /// A `[[group]]` that draws the species (a patch of grass clumps): the
    /// simulation places the group where it places a plant; no grammar,
    /// mesh or generator, one variant.
    #[serde(default)]
    pub group: Option<String>,
    /// The generator's preset, e.g. `"quaking_aspen"`.
    #[serde(default)]
    pub preset: Option<String>,
    /// `[species.overrides]`: the preset's parameters changed by name.
    #[serde(default)]
    pub overrides: Option<toml::Table>,
    #[serde(default)]
    pub materials: Option<toml::Table>,
    /// Grammar leaves (`~(leaf, s)`) as cards into an atlas of this many
    /// cells per side, 1..=16 (overrides the grammar's `#define leaf_cards`).
    #[serde(default)]
    pub leaf_cards: Option<u32>,
}

fn pixel_error() -> f32 {
    1.0
}
fn yes() -> bool {
    true
}

/// `[lod]`: per-instance level-of-detail selection.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LodDesc {
    /// `false` renders every instance at full detail.
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Largest projected geometric error, in pixels.
    #[serde(default = "pixel_error")]
    pub pixel_error: f32,
    /// Bake each coarse level's normal map from the full level (where it
    /// lowers the shading error).
    #[serde(default = "yes")]
    pub bake_normals: bool,
}

impl Default for LodDesc {
    fn default() -> Self {
        LodDesc {
            enabled: true,
            pixel_error: 1.0,
            bake_normals: true,
        }
    }
}

/// `[[instances]]`: many placements of prototypes, from an instance file
/// (text or binary, prototypes named in the file) or inline.
///
/// ```toml
/// [[instances]]
/// file = "forest.instb"
///
/// [[instances]]
/// prototype = "rock"
/// transforms = [[1, 0, 0, 5,  0, 1, 0, 0,  0, 0, 1, 2]]   # row-major 3x4
/// ```
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InstancesDesc {
    #[serde(default)]
    pub file: Option<Spanned<std::path::PathBuf>>,
    #[serde(default)]
    pub prototype: Option<Spanned<String>>,
    #[serde(default)]
    pub transforms: Option<Spanned<Vec<crate::input::Exact<f32, 12>>>>,
}

fn default_spp() -> u32 {
    16
}
fn default_depth() -> u32 {
    6
}
fn one() -> f32 {
    1.0
}
fn default_filter() -> String {
    "gaussian".into()
}
fn default_integrator() -> IntegratorKind {
    IntegratorKind::Path
}

/// `[render]`: image size, samples, seed, integrator.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderDesc {
    pub width: u32,
    pub height: u32,
    #[serde(default = "default_spp")]
    pub spp: u32,
    #[serde(default)]
    pub seed: u64,
    #[serde(default = "default_integrator")]
    pub integrator: IntegratorKind,
    #[serde(default = "default_depth")]
    pub max_depth: u32,
    #[serde(default = "one")]
    pub exposure: f32,
    #[serde(default = "default_filter")]
    pub filter: String,
}

impl RenderDesc {
    /// The film this table asks for (the filter's name is checked when the
    /// scene loads).
    pub fn film_settings(&self) -> FilmSettings {
        FilmSettings {
            width: self.width,
            height: self.height,
            spp: self.spp,
            seed: self.seed,
            filter: Filter::by_name(&self.filter).unwrap_or_default(),
        }
    }
}

fn up() -> [f32; 3] {
    [0.0, 1.0, 0.0]
}

/// `[camera]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraDesc {
    #[serde(deserialize_with = "crate::input::exact")]
    pub position: [f32; 3],
    #[serde(deserialize_with = "crate::input::exact")]
    pub look_at: [f32; 3],
    #[serde(default = "up")]
    #[serde(deserialize_with = "crate::input::exact")]
    pub up: [f32; 3],
    /// Vertical field of view in degrees.
    pub fov: f32,
    /// Lens radius in metres; 0 is a pinhole.
    #[serde(default)]
    pub aperture: f32,
    /// Distance to the plane in focus; default: the look-at distance.
    #[serde(default)]
    pub focus_distance: Option<f32>,
    /// An animation: the camera's pose per frame (see
    /// [`super::camera_path`]).
    #[serde(default)]
    pub path: Option<Spanned<CameraPathDesc>>,
}

fn full_turn() -> f32 {
    360.0
}

/// `[camera.path]`: keyframes the camera passes through (a Catmull-Rom
/// spline in frame time), or a turntable orbit.
///
/// ```toml
/// [camera.path]
/// frames = 48              # frames 0..48
/// type = "keyframes"       # or "turntable"
/// [[camera.path.key]]
/// frame = 0
/// position = [0.0, 2.0, 8.0]
/// look_at = [0.0, 1.0, 0.0]
/// fov = 40.0               # optional, default [camera] fov
/// [[camera.path.key]]
/// frame = 47
/// position = [6.0, 3.0, 4.0]
/// look_at = [0.0, 1.0, 0.0]
///
/// # type = "turntable": [camera] position orbits `center` (default
/// # [camera] look_at) about the vertical, `degrees` over `frames` frames
/// # (default 360: frame `frames` would be frame 0 again).
/// ```
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraPathDesc {
    /// Frames in the animation, numbered 0..frames.
    pub frames: u32,
    #[serde(rename = "type", default)]
    pub kind: CameraPathKind,
    #[serde(default, rename = "key")]
    pub keys: Vec<CameraKeyDesc>,
    /// Turntable: the point orbited (default: `[camera] look_at`).
    #[serde(default, deserialize_with = "crate::input::exact_opt")]
    pub center: Option<[f32; 3]>,
    /// Turntable: degrees turned over `frames` frames.
    #[serde(default = "full_turn")]
    pub degrees: f32,
}

/// How a camera path moves.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraPathKind {
    #[default]
    Keyframes,
    Turntable,
}

/// `[[camera.path.key]]`: the camera's pose at one frame.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraKeyDesc {
    pub frame: u32,
    #[serde(deserialize_with = "crate::input::exact")]
    pub position: [f32; 3],
    #[serde(deserialize_with = "crate::input::exact")]
    pub look_at: [f32; 3],
    #[serde(default)]
    pub fov: Option<f32>,
}

fn white() -> [f32; 3] {
    [1.0, 1.0, 1.0]
}
fn sun_diameter() -> f32 {
    0.53
}

/// `[sun]`: a distant disc light.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SunDesc {
    /// Toward the sun (need not be unit length).
    #[serde(deserialize_with = "crate::input::exact")]
    pub direction: [f32; 3],
    /// Irradiance at normal incidence, W/m^2.
    pub irradiance: f32,
    /// Degrees; the real sun is 0.53.
    #[serde(default = "sun_diameter")]
    pub angular_diameter: f32,
    #[serde(default = "white")]
    #[serde(deserialize_with = "crate::input::exact")]
    pub color: [f32; 3],
}

/// A scale: one number or one per axis.
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(untagged)]
pub enum Scale {
    Uniform(f32),
    Axes([f32; 3]),
}

/// Object-to-world placement: translate * rotate (x, then y, then z,
/// degrees) * scale, or an explicit row-major 3x4 `matrix`.
#[derive(Clone, Debug, Default)]
pub struct TransformDesc {
    pub translate: Option<[f32; 3]>,
    pub rotate: Option<[f32; 3]>,
    pub scale: Option<Scale>,
    pub matrix: Option<[f32; 12]>,
}

/// `[[mesh]]`: a PLY or OBJ file placed once.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshDesc {
    pub file: Spanned<std::path::PathBuf>,
    /// Prototype name for `[[instances]]` (default `mesh#N`).
    #[serde(default)]
    pub name: Option<String>,
    /// Place the mesh once with its own transform (default true); `false`
    /// makes it a prototype only.
    #[serde(default)]
    pub place: Option<bool>,
    #[serde(default)]
    pub material: Option<Spanned<String>>,
    #[serde(default)]
    pub materials: Option<Vec<Spanned<String>>>,
    #[serde(default, deserialize_with = "crate::input::exact_opt")]
    pub translate: Option<[f32; 3]>,
    #[serde(default, deserialize_with = "crate::input::exact_opt")]
    pub rotate: Option<[f32; 3]>,
    #[serde(default)]
    pub scale: Option<Scale>,
    #[serde(default, deserialize_with = "crate::input::exact_opt")]
    pub matrix: Option<[f32; 12]>,
}

impl MeshDesc {
    pub fn file_span(&self) -> std::ops::Range<usize> {
        self.file.span()
    }

    pub fn transform(&self) -> TransformDesc {
        TransformDesc {
            translate: self.translate,
            rotate: self.rotate,
            scale: self.scale,
            matrix: self.matrix,
        }
    }
}

/// `[[sphere]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereDesc {
    #[serde(deserialize_with = "crate::input::exact")]
    pub center: [f32; 3],
    pub radius: f32,
    pub material: Spanned<String>,
}

/// `[[box]]`: axis-aligned.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxDesc {
    #[serde(deserialize_with = "crate::input::exact")]
    pub min: [f32; 3],
    #[serde(deserialize_with = "crate::input::exact")]
    pub max: [f32; 3],
    pub material: Spanned<String>,
}

/// `[[quad]]`: the parallelogram origin + s edge_u + t edge_v, facing
/// edge_u x edge_v.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuadDesc {
    #[serde(deserialize_with = "crate::input::exact")]
    pub origin: [f32; 3],
    #[serde(deserialize_with = "crate::input::exact")]
    pub edge_u: [f32; 3],
    #[serde(deserialize_with = "crate::input::exact")]
    pub edge_v: [f32; 3],
    pub material: Spanned<String>,
}

fn ground_size() -> f32 {
    1000.0
}

/// `[ground]`: a square at `height`, `size` metres across, centred on the
/// origin, facing up.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundDesc {
    #[serde(default)]
    pub height: f32,
    /// The square's centre (x, z), default the origin.
    #[serde(default)]
    #[serde(deserialize_with = "crate::input::exact")]
    pub center: [f64; 2],
    #[serde(default = "ground_size")]
    pub size: f32,
    pub material: Spanned<String>,
}

/// `[[point_light]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointLightDesc {
    #[serde(deserialize_with = "crate::input::exact")]
    pub position: [f32; 3],
    /// W/sr per channel.
    #[serde(deserialize_with = "crate::input::exact")]
    pub intensity: [f32; 3],
}
