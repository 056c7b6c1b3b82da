//! Ecosystems: a terrain, species with ecological parameters, and the plants
//! they grow into.
//!
//! Three ways to populate a terrain (`[simulation] mode`):
//! * `"simulate"`: the competition model of Deussen et al. 1998 (the vlab
//!   `ecosystem` model, after Lane and Prusinkiewicz): plants are circles that
//!   grow, seed, age and die; overlapping circles compete; see [`simulate`].
//! * `"poisson"`: Poisson-disk placement per species with `min_distance`,
//!   thinned by density maps and the preference curves; see [`placement`].
//! * `"clustered"`: a Thomas (Gaussian) or Matern (disk) cluster process.
//!
//! The ecosystem file is the scene file, read by [`crate::scene`] (one
//! serde model, `scene::SceneFile`): its `[terrain]`, `[[species]]` and
//! `[simulation]` tables reach this module as [`EcosystemParams`].
//!
//! ```toml
//! [terrain]
//! size = [200.0, 200.0]
//! [terrain.noise]
//! frequency = 0.01
//! height = 20.0
//!
//! [[species]]
//! name = "birch"
//! grammar = "plants/birch.lsys"   # read by the L-system stage, ignored here
//! variants = 3
//! [species.ecology]
//! max_radius = 3.0
//! max_height = 15.0
//! growth_rate = 0.25
//! lifespan = 80.0
//! seeds_per_year = 4.0
//!
//! [simulation]
//! mode = "simulate"         # "simulate" (default), "poisson" or "clustered"
//! steps = 150               # years
//! seed = 1
//! initial_plants = 2000     # per species (or initial_density, plants per m^2 per species)
//! max_plants = 1000000      # cap on living plants; seedlings beyond it are not sown
//! density_map = "map.png"   # optional greyscale map scaling direct placement of every species
//! poisson_passes = 10       # dart-throwing passes per cell in "poisson" mode
//! [simulation.cluster]      # for mode = "clustered"
//! kernel = "thomas"         # "thomas" (Gaussian offsets) or "matern" (uniform in a disk)
//! parents_per_hectare = 4.0
//! plants_per_cluster = 12.0 # mean (Poisson)
//! radius = 6.0              # m: sigma (thomas) or disk radius (matern); default the species' dispersal
//! ```
//!
//! Species with `ground_cover = true` are not simulated: they are placed
//! after the others, in their gaps ([`placement::ground_cover`]). The
//! terrain may be ringed by a coarse horizon terrain ([`horizon`]).
//!
//! The result is a list of [`Plant`]s (position on the terrain surface, yaw,
//! tilt, scale from age) and per-step [`stats::Stats`]; [`to_instances`]
//! turns plants into an instance file with prototypes named `species:variant`.

pub mod grid;
pub mod horizon;
pub mod noise;
pub mod placement;
pub mod simulate;
pub mod species;
pub mod stats;
pub mod terrain;

use std::fmt;
use std::path::{Path, PathBuf};

use glam::{Affine3A, Mat3A, Vec3, Vec3A};
use serde::{Deserialize, Serialize};

use crate::geometry::instance_file::{InstanceFileError, InstanceList, InstanceRecord};

pub use simulate::simulate;
pub use species::{GrowthCurve, SpeciesEcology, Trapezoid};
pub use stats::Stats;
pub use terrain::{GreyMap, Terrain, TerrainDesc};

/// A validation failure: the dotted path of the field and what is wrong.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct ValidationError {
    pub field: String,
    pub message: String,
}

impl ValidationError {
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            message: message.into(),
        }
    }
}

fn file_prefix(file: &Option<PathBuf>) -> String {
    file.as_ref()
        .map(|f| format!("{}: ", f.display()))
        .unwrap_or_default()
}

/// Errors of the ecosystem stage.
#[derive(Debug, thiserror::Error)]
pub enum EcosystemError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// TOML syntax or shape.
    #[error("{}:{line}:{column}: {message}", path.display())]
    Parse {
        path: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    #[error("{}{error}", file_prefix(file))]
    Invalid {
        file: Option<PathBuf>,
        error: ValidationError,
    },
    #[error("heightmap {}: {reason}", path.display())]
    Heightmap { path: PathBuf, reason: String },
    #[error("image {}: {reason}", path.display())]
    Image { path: PathBuf, reason: String },
    #[error(transparent)]
    Instances(#[from] InstanceFileError),
}

impl From<ValidationError> for EcosystemError {
    fn from(error: ValidationError) -> Self {
        Self::Invalid { file: None, error }
    }
}

/// Something worth telling the user that does not stop the run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Warning {
    /// No sample of the terrain suits the species' preferences.
    NoHabitat { species: String },
    /// The living-plant cap was reached (first step it happened).
    CapReached { step: u32, max_plants: u64 },
    /// Fewer initial seedlings per species than asked: `max_plants` shared
    /// among the species allows only `sown`.
    InitialCapped { requested: u64, sown: u64 },
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Warning::NoHabitat { species } => write!(
                f,
                "species '{species}': no place on the terrain suits its altitude, slope and \
                 moisture preferences; it will not grow"
            ),
            Warning::CapReached { step, max_plants } => write!(
                f,
                "step {step}: the cap of {max_plants} plants was reached; fewer seedlings are sown"
            ),
            Warning::InitialCapped { requested, sown } => write!(
                f,
                "{requested} initial plants per species asked, {sown} sown: max_plants divided \
                 among the species allows no more"
            ),
        }
    }
}

/// How the terrain is populated.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    #[default]
    Simulate,
    Poisson,
    Clustered,
}

/// Offsets of a cluster process.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ClusterKernel {
    /// Gaussian offsets with standard deviation `radius`.
    #[default]
    Thomas,
    /// Uniform offsets in a disk of `radius`.
    Matern,
}

/// `[simulation.cluster]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ClusterDesc {
    #[serde(default)]
    pub kernel: ClusterKernel,
    /// Cluster centres per hectare (10 000 m^2), per species.
    pub parents_per_hectare: f32,
    /// Mean plants per cluster.
    pub plants_per_cluster: f32,
    /// Cluster radius (m); default the species' dispersal.
    #[serde(default)]
    pub radius: Option<f32>,
}

fn default_steps() -> u32 {
    100
}
fn default_max_plants() -> u64 {
    1_000_000
}
fn default_passes() -> u32 {
    10
}

/// The `[simulation]` table (see the module docs).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SimulationDesc {
    #[serde(default)]
    pub mode: Mode,
    /// Years simulated.
    #[serde(default = "default_steps")]
    pub steps: u32,
    #[serde(default)]
    pub seed: u64,
    /// Initial seedlings per species (default 1000 unless `initial_density` is given).
    #[serde(default)]
    pub initial_plants: Option<u64>,
    /// Initial seedlings per m^2 per species.
    #[serde(default)]
    pub initial_density: Option<f32>,
    /// Cap on living plants.
    #[serde(default = "default_max_plants")]
    pub max_plants: u64,
    /// Greyscale map scaling direct placement for every species.
    #[serde(default)]
    pub density_map: Option<PathBuf>,
    /// Dart-throwing passes per grid cell in Poisson-disk placement.
    #[serde(default = "default_passes")]
    pub poisson_passes: u32,
    #[serde(default)]
    pub cluster: Option<ClusterDesc>,
}

impl Default for SimulationDesc {
    fn default() -> Self {
        Self {
            mode: Mode::Simulate,
            steps: default_steps(),
            seed: 0,
            initial_plants: None,
            initial_density: None,
            max_plants: default_max_plants(),
            density_map: None,
            poisson_passes: default_passes(),
            cluster: None,
        }
    }
}

/// Largest number of plants any mode produces: the most instances a scene
/// holds (`accel::MAX_INSTANCES`, 2^28 - 1).
pub const PLANT_LIMIT: u64 = (1 << 28) - 1;

/// Peak bytes one plant may cost from placement to render (the stress
/// ecosystem peaks at about 230 bytes an instance). `max_plants` times this
/// must fit in the memory limit (75% of the machine's), so that a file
/// asking for more plants than memory holds is an error before anything
/// is allocated, not an out-of-memory kill.
pub const BYTES_PER_PLANT: u64 = 256;

impl SimulationDesc {
    pub fn validate(&self) -> Result<(), ValidationError> {
        if self.initial_plants.is_some() && self.initial_density.is_some() {
            return Err(ValidationError::new(
                "simulation.initial_density",
                "give initial_plants or initial_density, not both",
            ));
        }
        if let Some(d) = self.initial_density {
            species::non_negative("simulation.initial_density", d)?;
        }
        if self.steps > 100_000 {
            return Err(ValidationError::new(
                "simulation.steps",
                format!("{} years is more than 100000", self.steps),
            ));
        }
        if self.max_plants == 0 || self.max_plants > PLANT_LIMIT {
            return Err(ValidationError::new(
                "simulation.max_plants",
                format!("must be in [1, {PLANT_LIMIT}], got {}", self.max_plants),
            ));
        }
        if self.poisson_passes == 0 || self.poisson_passes > 1000 {
            return Err(ValidationError::new(
                "simulation.poisson_passes",
                format!("must be in [1, 1000], got {}", self.poisson_passes),
            ));
        }
        if let Some(c) = &self.cluster {
            species::non_negative(
                "simulation.cluster.parents_per_hectare",
                c.parents_per_hectare,
            )?;
            species::non_negative(
                "simulation.cluster.plants_per_cluster",
                c.plants_per_cluster,
            )?;
            if let Some(r) = c.radius {
                species::non_negative("simulation.cluster.radius", r)?;
            }
        }
        if self.mode == Mode::Clustered && self.cluster.is_none() {
            return Err(ValidationError::new(
                "simulation.cluster",
                "mode = \"clustered\" needs a [simulation.cluster] table",
            ));
        }
        Ok(())
    }
}

/// A species as the simulator takes it: a `[[species]]` entry of the
/// scene file without what other stages read (grammar, mesh, materials).
#[derive(Clone, Debug, PartialEq)]
pub struct SpeciesParams {
    pub name: String,
    pub ecology: SpeciesEcology,
    /// Number of prototypes to draw from (>= 1).
    pub variants: u16,
}

/// Everything the simulator takes from a scene file: `[terrain]`, the
/// species and `[simulation]`. The scene module reads the file and fills
/// it ([`crate::scene`]); this module never sees the file itself.
#[derive(Clone, Debug, PartialEq)]
pub struct EcosystemParams {
    pub terrain: TerrainDesc,
    pub species: Vec<SpeciesParams>,
    pub simulation: SimulationDesc,
    /// Folder relative paths (heightmap, moisture and density maps)
    /// resolve against.
    pub base_dir: PathBuf,
}

/// A species ready to simulate.
#[derive(Clone, Debug, PartialEq)]
pub struct Species {
    pub name: String,
    pub ecology: SpeciesEcology,
    /// Number of prototypes to draw from (>= 1).
    pub variants: u16,
    /// Loaded `ecology.density_map`.
    pub density: Option<GreyMap>,
}

impl Species {
    pub fn new(name: impl Into<String>, ecology: SpeciesEcology) -> Self {
        let variants = ecology.variants.unwrap_or(1).max(1);
        Self {
            name: name.into(),
            ecology,
            variants,
            density: None,
        }
    }
}

/// A loaded, validated ecosystem.
#[derive(Clone, Debug)]
pub struct Ecosystem {
    pub terrain: Terrain,
    pub species: Vec<Species>,
    pub simulation: SimulationDesc,
    /// Loaded `simulation.density_map`.
    pub density: Option<GreyMap>,
}

impl EcosystemParams {
    /// Checks every value, naming the field path (`species[1].ecology.
    /// lifespan`) of the first wrong one.
    pub fn validate(&self) -> Result<(), ValidationError> {
        self.terrain.validate()?;
        self.simulation.validate()?;
        if self.species.len() > u16::MAX as usize {
            return Err(ValidationError::new("species", "more than 65535 species"));
        }
        for (i, s) in self.species.iter().enumerate() {
            let field = format!("species[{i}]");
            // Instance files name prototypes `species:variant`, one token
            // without whitespace or '#'.
            if s.name.is_empty()
                || s.name
                    .contains(|c: char| c.is_whitespace() || c == ':' || c == '#')
            {
                return Err(ValidationError::new(
                    format!("{field}.name"),
                    format!("'{}' must be non-empty without spaces, ':' or '#'", s.name),
                ));
            }
            if self.species[..i].iter().any(|o| o.name == s.name) {
                return Err(ValidationError::new(
                    format!("{field}.name"),
                    format!("'{}' is used by an earlier species", s.name),
                ));
            }
            s.ecology.validate(&format!("{field}.ecology"))?;
        }
        Ok(())
    }

    /// Loads the terrain and maps.
    pub fn build(&self) -> Result<Ecosystem, EcosystemError> {
        let terrain = Terrain::from_desc(&self.terrain, &self.base_dir)?;
        let mut species = Vec::with_capacity(self.species.len());
        for s in &self.species {
            let mut sp = Species::new(s.name.clone(), s.ecology.clone());
            sp.variants = s.variants.max(1);
            if let Some(p) = &s.ecology.density_map {
                sp.density = Some(GreyMap::load(&self.base_dir.join(p))?);
            }
            species.push(sp);
        }
        let density = match &self.simulation.density_map {
            Some(p) => Some(GreyMap::load(&self.base_dir.join(p))?),
            None => None,
        };
        Ok(Ecosystem {
            terrain,
            species,
            simulation: self.simulation.clone(),
            density,
        })
    }
}

/// Progress of a run: `done` out of `total` units (years or species).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Progress {
    pub done: u64,
    pub total: u64,
    /// Living plants so far.
    pub plants: u64,
}

/// What a run produces.
#[derive(Clone, Debug, Default)]
pub struct SimResult {
    pub plants: Vec<Plant>,
    /// Per-step statistics (empty for direct placement).
    pub stats: Stats,
    pub warnings: Vec<Warning>,
}

impl Ecosystem {
    /// Populates the terrain as `[simulation] mode` asks, then places the
    /// ground-cover species in the gaps the others leave
    /// ([`placement::ground_cover`]). The per-step statistics cover the
    /// species the mode placed.
    pub fn run(&self, progress: impl FnMut(Progress)) -> Result<SimResult, EcosystemError> {
        let (cover, placed): (Vec<usize>, Vec<usize>) =
            (0..self.species.len()).partition(|&s| self.species[s].ecology.ground_cover);
        if cover.is_empty() {
            return self.run_mode(&self.species, progress);
        }
        let subset: Vec<Species> = placed.iter().map(|&s| self.species[s].clone()).collect();
        let mut result = self.run_mode(&subset, progress)?;
        for p in &mut result.plants {
            p.species = placed[p.species as usize] as u16;
        }
        placement::ground_cover(
            &self.terrain,
            &self.species,
            &cover,
            &self.simulation,
            self.density.as_ref(),
            &mut result,
        )?;
        Ok(result)
    }

    fn run_mode(
        &self,
        species: &[Species],
        progress: impl FnMut(Progress),
    ) -> Result<SimResult, EcosystemError> {
        let (terrain, sim, density) = (&self.terrain, &self.simulation, self.density.as_ref());
        match self.simulation.mode {
            Mode::Simulate => simulate(terrain, species, sim, progress),
            Mode::Poisson => placement::poisson(terrain, species, sim, density, progress),
            Mode::Clustered => placement::clustered(terrain, species, sim, density, progress),
        }
    }

    /// The instance list of `plants`, prototypes named `species:variant`.
    pub fn instances(&self, plants: &[Plant]) -> InstanceList {
        to_instances(plants, &self.species)
    }
}

/// A placed plant. 32 bytes, `Copy`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct Plant {
    /// Index into the species list.
    pub species: u16,
    /// Prototype variant, `< variants` of the species.
    pub variant: u16,
    /// On the terrain surface.
    pub position: Vec3,
    /// Rotation about y (radians).
    pub yaw: f32,
    /// Lean about the plant's own x axis (radians).
    pub tilt: f32,
    /// Uniform scale: radius / max radius of the species.
    pub scale: f32,
    /// Years.
    pub age: f32,
}

const _: () = assert!(std::mem::size_of::<Plant>() == 32);

impl Plant {
    /// `translate(position) * rotate_y(yaw) * rotate_x(tilt) * scale`.
    pub fn world_from_object(&self) -> Affine3A {
        let m = Mat3A::from_rotation_y(self.yaw)
            * Mat3A::from_rotation_x(self.tilt)
            * Mat3A::from_diagonal(Vec3::splat(self.scale));
        Affine3A::from_mat3_translation(m.into(), self.position)
    }
}

/// Row-major 3x4 `[m00 m01 m02 m03 m10 ...]` of an affine transform.
pub fn affine_rows(a: &Affine3A) -> [f32; 12] {
    let (c, t): (Mat3A, Vec3A) = (a.matrix3, a.translation);
    [
        c.x_axis.x, c.y_axis.x, c.z_axis.x, t.x, //
        c.x_axis.y, c.y_axis.y, c.z_axis.y, t.y, //
        c.x_axis.z, c.y_axis.z, c.z_axis.z, t.z,
    ]
}

/// Prototype names `name:variant` of every variant of every species, in
/// species order, and the index of each species' first one.
pub fn prototype_names(species: &[Species]) -> (Vec<String>, Vec<u32>) {
    let mut prototypes = Vec::new();
    let mut first = Vec::with_capacity(species.len());
    for s in species {
        first.push(prototypes.len() as u32);
        for v in 0..s.variants {
            prototypes.push(format!("{}:{v}", s.name));
        }
    }
    (prototypes, first)
}

#[inline]
fn record(p: &Plant, species: &[Species], first: &[u32]) -> InstanceRecord {
    InstanceRecord {
        prototype: first[p.species as usize]
            + (p.variant as u32).min(species[p.species as usize].variants as u32 - 1),
        world_from_object: affine_rows(&p.world_from_object()),
    }
}

/// Plants to an instance list (prototypes from [`prototype_names`]).
pub fn to_instances(plants: &[Plant], species: &[Species]) -> InstanceList {
    let (prototypes, first) = prototype_names(species);
    let records = plants.iter().map(|p| record(p, species, &first)).collect();
    InstanceList {
        prototypes,
        records,
    }
}

/// Writes plants as an instance file without building the list in memory.
pub fn write_instances(
    path: &Path,
    plants: &[Plant],
    species: &[Species],
) -> Result<(), EcosystemError> {
    let (prototypes, first) = prototype_names(species);
    crate::geometry::instance_file::write_records(
        path,
        &prototypes,
        plants.len() as u64,
        plants.iter().map(|p| record(p, species, &first)),
    )?;
    Ok(())
}

// --- keyed randomness -------------------------------------------------------

/// SplitMix64 finaliser: a bijective mix of 64 bits.
#[inline]
pub(crate) fn mix64(mut x: u64) -> u64 {
    x ^= x >> 30;
    x = x.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x ^= x >> 27;
    x = x.wrapping_mul(0x94d0_49bb_133f_11eb);
    x ^ (x >> 31)
}

/// A key from a seed and indices; different index tuples give independent keys.
#[inline]
pub(crate) fn key(seed: u64, a: u64, b: u64, c: u64) -> u64 {
    mix64(mix64(mix64(mix64(seed ^ 0x243f_6a88_85a3_08d3) ^ a) ^ b) ^ c)
}

/// A PCG stream for a key.
#[inline]
pub(crate) fn rng(k: u64) -> rand_pcg::Pcg32 {
    // The key is already well mixed: use it as the state directly.
    rand_pcg::Pcg32::new(k, 0xa02b_dbf7_bb3c_0a7b)
}

/// A uniform f32 in [0, 1) from the top bits of a hash.
#[inline]
pub(crate) fn unit(h: u64) -> f32 {
    (h >> 40) as f32 * (1.0 / 16_777_216.0)
}
