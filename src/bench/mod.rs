//! The scaling sweep behind `sylva bench`, its CSV and its log-log plot,
//! and the ray replay behind `sylva trace` ([`trace`]).
//!
//! **The sweep.** A fixed prototype set (three trees grown from
//! `ecosystems/plants/*.lsys` with seed 1, one BLAS each, built once), a
//! ground quad and a fixed camera; the instance count runs over log steps
//! from `min` to `max`. Placement is random but deterministic (keyed by
//! (seed, index), [`crate::bench::forest::instances`]: yaw, scale 0.7..1.3)
//! over a square whose side grows with the count, `side = sqrt(n /
//! DENSITY)`, so that the density stays constant and what the camera sees
//! (from the centre of the square, 20 m up, looking 45 degrees down)
//! is statistically the same at every step: the growth of the time per ray
//! is the cost of the deeper TLAS alone.
//!
//! For each count: TLAS build time, bytes per instance
//! ([`crate::accel::MemoryReport::bytes_per_instance`]), resident memory
//! (current, its growth over the step, and the step's peak: the kernel's
//! `VmHWM` is reset before each step through `/proc/self/clear_refs` where
//! permitted, else it is the process-wide monotone peak), primary-ray and
//! shadow-ray throughput over a fixed batch (512 x 512 camera rays in 16
//! views from 16 eyes, [`primary_rays`]; shadow rays from every
//! primary hit toward the sun), and path-traced samples per
//! second (the real integrator, [`crate::render::render_world`], on a small
//! film). Ray batches are timed five times and the median counts; times per
//! ray are wall time over all threads. Baseline in the same run: the flattened single-level BVH (every
//! instance's triangles copied to world space into one BLAS), where its
//! estimated memory fits under the limit and its triangle count under
//! `flat_max_triangles`. LOD on against off: each prototype gets the
//! [`crate::lod::LodChain`] the renders build ([`prototype_lod_chains`]: the
//! plant LOD builder from full detail for the grammars, quadric
//! simplification for the synthetic trees; up to 6 levels), each instance
//! the coarsest level whose error projects to at most one pixel of the
//! 512 x 512 ray batch ([`crate::lod::select_level`]), and the same rays are
//! traced again.
//!
//! **Stopping.** Before each step the memory it needs is estimated as the
//! current resident set plus `count x` the peak bytes per instance measured
//! at the previous step (512 B before the first); the sweep stops before a
//! step whose estimate passes the limit. If even the first step does not
//! fit, [`BenchError::LimitTooSmall`].
//!
//! ```no_run
//! use sylva::bench::{SweepConfig, Prototypes, run_sweep};
//! let cfg = SweepConfig { min: 1000, max: 10_000, prototypes: Prototypes::Synthetic,
//!                         ..SweepConfig::default() };
//! let result = run_sweep(&cfg, &mut |_| {}).unwrap();
//! print!("{}", result.table());
//! ```

pub mod forest;
pub mod lod_maps;
pub mod plot;
pub mod rays;
pub mod replay;

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::{Affine3A, Vec2, Vec3, Vec3A};
use rayon::prelude::*;

use crate::accel::{Blas, Hit, Instance, Ray, TwoLevelBvh};
use crate::geometry::{Analytic, Mesh};
use crate::lod::{LodChain, select_level};
use crate::lsystem::{Detail, LSystem};
use crate::render::camera::Camera;
use crate::render::light::Light;
use crate::render::material::Material;
use crate::render::spawn::shadow_ray;
use crate::render::warp::Distribution1D;
use crate::render::world::{ShadingMesh, World};
use crate::render::{FilmSettings, IntegratorKind, filter::Filter};

/// Trees per square metre (one per 50 m^2: crowns of 2..4 m radius).
pub const DENSITY: f64 = 1.0 / 50.0;
/// Side of the primary-ray batch (512 x 512 = 262144 rays).
pub const RAY_SIDE: u32 = 512;
/// Path-traced film: 64 x 64 pixels at 4 samples, depth 4.
pub const PATH_SIDE: u32 = 64;
pub const PATH_SPP: u32 = 4;
pub const PATH_DEPTH: u32 = 4;
/// Peak bytes per instance assumed before the first step is measured.
pub const FIRST_STEP_BYTES_PER_INSTANCE: u64 = 512;
/// Peak bytes per triangle assumed for the flattened baseline's build
/// (world positions, corners, boxes, the binary BVH, triangle blocks).
pub const FLAT_BYTES_PER_TRIANGLE: u64 = 320;

/// The grammars, detail presets and seed of the fixed prototype set.
pub const GRAMMARS: [(&str, &str); 3] = [
    ("abop_fig_2_6_monopodial.lsys", "medium"),
    ("abop_fig_2_7_sympodial.lsys", "medium"),
    ("conifer.lsys", "lowest"),
];
pub const GRAMMAR_SEED: u64 = 1;

/// Where the prototypes come from.
#[derive(Clone, Debug)]
pub enum Prototypes {
    /// [`GRAMMARS`] in this folder (normally `ecosystems/plants`).
    Grammars(PathBuf),
    /// Procedural trees of [`crate::bench::forest::tree`] (6.0k, 11.7k,
    /// 17.8k triangles): no files needed, for tests.
    Synthetic,
}

/// Sweep parameters.
#[derive(Clone, Debug)]
pub struct SweepConfig {
    pub min: u64,
    pub max: u64,
    pub steps_per_decade: u32,
    /// Bytes the process may use ([`default_memory_limit`]).
    pub memory_limit: u64,
    pub prototypes: Prototypes,
    /// Placement seed.
    pub seed: u64,
    /// The flattened baseline is skipped above this many triangles.
    pub flat_max_triangles: u64,
    /// Run the flattened baseline at all.
    pub flat: bool,
    /// Run the LOD-on measurement ([`crate::lod`] chains, 1 pixel budget).
    pub lod: bool,
}

impl Default for SweepConfig {
    fn default() -> Self {
        SweepConfig {
            min: 1000,
            max: 10_000_000,
            steps_per_decade: 2,
            memory_limit: default_memory_limit().unwrap_or(4 << 30),
            prototypes: Prototypes::Grammars(PathBuf::from("ecosystems/plants")),
            seed: 42,
            flat_max_triangles: 50_000_000,
            flat: true,
            lod: true,
        }
    }
}

/// Errors of the sweep and of the ray replay.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error("--max ({max}) is below --min ({min})")]
    MaxBelowMin { min: u64, max: u64 },
    #[error("{field} must be at least 1 (got {value})")]
    NotPositive { field: &'static str, value: u64 },
    #[error(
        "memory limit {limit} bytes is too small to run one step: {count} instances need about {needed} bytes (prototype BLAS and process {base} bytes + {per} bytes per instance)"
    )]
    LimitTooSmall {
        limit: u64,
        count: u64,
        needed: u64,
        base: u64,
        per: u64,
    },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
    /// A ray count out of range (`sylva rays --count`).
    #[error("{0}")]
    Count(String),
    #[error(transparent)]
    Grammar(#[from] crate::lsystem::Error),
    #[error(transparent)]
    Scene(#[from] crate::scene::SceneError),
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
}

pub use crate::sys::{default_memory_limit, reset_peak_rss, rss};

/// The instance counts: `min`, every `10^(k / steps_per_decade)` strictly
/// between, and `max`.
pub fn counts(min: u64, max: u64, steps_per_decade: u32) -> Result<Vec<u64>, BenchError> {
    if min < 1 {
        return Err(BenchError::NotPositive {
            field: "--min",
            value: min,
        });
    }
    if steps_per_decade < 1 {
        return Err(BenchError::NotPositive {
            field: "--steps-per-decade",
            value: 0,
        });
    }
    if max < min {
        return Err(BenchError::MaxBelowMin { min, max });
    }
    let spd = steps_per_decade as f64;
    let mut out = vec![min];
    let mut k = ((min as f64).log10() * spd).floor() as i64;
    loop {
        k += 1;
        let c = 10f64.powf(k as f64 / spd).round() as u64;
        if c >= max {
            break;
        }
        if c > *out.last().unwrap() {
            out.push(c);
        }
    }
    if max > min {
        out.push(max);
    }
    Ok(out)
}

/// One step of the sweep. `None` fields: not measured (baseline skipped).
#[derive(Clone, Debug, Default)]
pub struct Row {
    pub instances: u64,
    pub side_m: f64,
    pub tlas_build_s: f64,
    pub blas_build_s: f64,
    pub bytes_per_instance: f64,
    pub accel_bytes: u64,
    pub effective_triangles: u64,
    pub rss_bytes: u64,
    pub rss_growth_bytes: i64,
    pub peak_rss_bytes: u64,
    pub primary_mrays: f64,
    pub primary_hit_fraction: f64,
    pub shadow_mrays: f64,
    pub path_samples_per_s: f64,
    pub flat_build_s: Option<f64>,
    pub flat_bytes_per_instance: Option<f64>,
    pub flat_primary_mrays: Option<f64>,
    pub flat_shadow_mrays: Option<f64>,
    pub lod_primary_mrays: Option<f64>,
    pub lod_shadow_mrays: Option<f64>,
    /// Triangles summed over instances with LOD on.
    pub lod_effective_triangles: Option<u64>,
}

impl Row {
    /// Wall time per primary ray in ns (all threads).
    pub fn primary_ns(&self) -> f64 {
        1e3 / self.primary_mrays
    }
    pub fn shadow_ns(&self) -> f64 {
        1e3 / self.shadow_mrays
    }
}

/// What the sweep produced.
#[derive(Clone, Debug, Default)]
pub struct SweepResult {
    pub rows: Vec<Row>,
    pub threads: usize,
    pub unique_triangles: u64,
    pub blas_bytes: u64,
    pub blas_build_s: f64,
    /// Names of the prototypes and their triangle counts.
    pub prototypes: Vec<(String, usize)>,
    /// Why the sweep ended before `max`, if it did.
    pub stopped: Option<String>,
    /// Notes on skipped baselines.
    pub notes: Vec<String>,
    /// Whether the per-step peak could be reset.
    pub peak_is_per_step: bool,
}

/// Progress events for the front end.
pub enum Event<'a> {
    /// Step `index` of `total` starts with `count` instances.
    Step {
        index: usize,
        total: usize,
        count: u64,
    },
    /// A stage of the current step starts (of [`STAGES`]).
    Stage(usize),
    Done(&'a Row),
}

/// The stages of one step, in order.
pub const STAGES: [&str; 7] = ["place", "tlas", "primary", "shadow", "path", "flat", "lod"];

/// The CSV header (one row per step; empty cells: baseline skipped).
pub const CSV_HEADER: &str = "instances,side_m,tlas_build_s,blas_build_s,bytes_per_instance,accel_bytes,effective_triangles,rss_bytes,rss_growth_bytes,peak_rss_bytes,primary_mrays,primary_ns_per_ray,primary_hit_fraction,shadow_mrays,shadow_ns_per_ray,path_samples_per_s,flat_build_s,flat_bytes_per_instance,flat_primary_mrays,flat_primary_ns_per_ray,flat_shadow_mrays,lod_primary_mrays,lod_primary_ns_per_ray,lod_shadow_mrays,lod_effective_triangles";

impl SweepResult {
    pub fn to_csv(&self) -> String {
        let opt = |v: Option<f64>| v.map(|x| format!("{x:.6}")).unwrap_or_default();
        let mut s = String::from(CSV_HEADER);
        s.push('\n');
        for r in &self.rows {
            s.push_str(&format!(
                "{},{:.1},{:.6},{:.6},{:.3},{},{},{},{},{},{:.4},{:.2},{:.4},{:.4},{:.2},{:.1},{},{},{},{},{},{},{},{},{}\n",
                r.instances,
                r.side_m,
                r.tlas_build_s,
                r.blas_build_s,
                r.bytes_per_instance,
                r.accel_bytes,
                r.effective_triangles,
                r.rss_bytes,
                r.rss_growth_bytes,
                r.peak_rss_bytes,
                r.primary_mrays,
                r.primary_ns(),
                r.primary_hit_fraction,
                r.shadow_mrays,
                r.shadow_ns(),
                r.path_samples_per_s,
                opt(r.flat_build_s),
                opt(r.flat_bytes_per_instance),
                opt(r.flat_primary_mrays),
                opt(r.flat_primary_mrays.map(|m| 1e3 / m)),
                opt(r.flat_shadow_mrays),
                opt(r.lod_primary_mrays),
                opt(r.lod_primary_mrays.map(|m| 1e3 / m)),
                opt(r.lod_shadow_mrays),
                r.lod_effective_triangles.map(|t| t.to_string()).unwrap_or_default(),
            ));
        }
        s
    }

    /// A fixed-width table for the terminal.
    pub fn table(&self) -> String {
        let mut s = format!(
            "{:>10} {:>9} {:>8} {:>9} {:>9} {:>8} {:>8} {:>8} {:>9} {:>9} {:>9} {:>8}\n",
            "instances",
            "tlas s",
            "B/inst",
            "RSS MiB",
            "peak MiB",
            "prim ns",
            "shad ns",
            "Mrays/s",
            "path S/s",
            "flat ns",
            "flat B/i",
            "LOD ns"
        );
        let mib = |b: u64| b as f64 / (1024.0 * 1024.0);
        for r in &self.rows {
            s.push_str(&format!(
                "{:>10} {:>9.3} {:>8.1} {:>9.1} {:>9.1} {:>8.1} {:>8.1} {:>8.2} {:>9.0} {:>9} {:>9} {:>8}\n",
                r.instances,
                r.tlas_build_s,
                r.bytes_per_instance,
                mib(r.rss_bytes),
                mib(r.peak_rss_bytes),
                r.primary_ns(),
                r.shadow_ns(),
                r.primary_mrays,
                r.path_samples_per_s,
                r.flat_primary_mrays
                    .map(|m| format!("{:.1}", 1e3 / m))
                    .unwrap_or_else(|| "-".into()),
                r.flat_bytes_per_instance
                    .map(|b| format!("{b:.0}"))
                    .unwrap_or_else(|| "-".into()),
                r.lod_primary_mrays
                    .map(|m| format!("{:.1}", 1e3 / m))
                    .unwrap_or_else(|| "-".into()),
            ));
        }
        s
    }

    /// Primary time per ray at the last step over the first.
    pub fn time_growth(&self) -> Option<f64> {
        let (a, b) = (self.rows.first()?, self.rows.last()?);
        Some(b.primary_ns() / a.primary_ns())
    }

    /// Writes `bench.csv` and `bench.png` into `dir`, atomically.
    pub fn write(&self, dir: &Path) -> Result<(PathBuf, PathBuf), BenchError> {
        let csv = dir.join("bench.csv");
        crate::output::write_atomic(&csv, self.to_csv().as_bytes()).map_err(|source| {
            BenchError::Io {
                path: csv.clone(),
                source,
            }
        })?;
        let png = dir.join("bench.png");
        let img = plot::sweep_plot(self, 900, 720);
        crate::output::png::write_png_rgb8(&png, img.width(), img.height(), img.as_raw())?;
        Ok((csv, png))
    }
}

/// Creates `dir` if needed and checks that a file can be written in it.
pub fn check_out_dir(dir: &Path) -> Result<(), BenchError> {
    let io = |source| BenchError::Io {
        path: dir.to_path_buf(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(io)?;
    let probe = dir.join(format!(".sylva-bench-probe-{}", std::process::id()));
    std::fs::write(&probe, b"").map_err(io)?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// The prototype meshes, their names and their materials by slot.
pub fn prototype_meshes(p: &Prototypes) -> Result<Vec<(String, Mesh)>, BenchError> {
    match p {
        Prototypes::Synthetic => Ok([6000usize, 11_700, 17_800]
            .iter()
            .enumerate()
            .map(|(i, &t)| {
                let m = forest::tree(i as u64 + 1, t);
                let mesh = Mesh {
                    positions: m.positions,
                    triangles: m.triangles,
                    ..Mesh::default()
                };
                (format!("synthetic tree {}", i + 1), mesh)
            })
            .collect()),
        Prototypes::Grammars(dir) => {
            if !dir.is_dir() {
                return Err(BenchError::Invalid {
                    path: dir.clone(),
                    message: "grammar folder not found (give --plants DIR or --synthetic)".into(),
                });
            }
            GRAMMARS
                .iter()
                .map(|&(file, detail)| {
                    let path = dir.join(file);
                    let l = LSystem::parse_file(&path)?;
                    let preset = Detail::preset(detail).unwrap_or_default();
                    let (mesh, _) = l.grow(None, GRAMMAR_SEED, &preset)?;
                    if mesh.triangles.is_empty() {
                        return Err(BenchError::Invalid {
                            path,
                            message: "grammar grows no triangles".into(),
                        });
                    }
                    Ok((format!("{file} ({detail})"), mesh))
                })
                .collect()
        }
    }
}

/// The LOD chains of the prototypes, as the renders build them: for the
/// grammars the plant LOD builder ([`LodChain::from_lsystem`]: the same
/// string re-tessellated coarser, thin branches pruned, leaves thinned with
/// area compensation, from full detail), for the synthetic trees quadric
/// simplification of `meshes` ([`LodChain::from_mesh`]).
pub fn prototype_lod_chains(
    p: &Prototypes,
    meshes: &[(String, Mesh)],
) -> Result<Vec<LodChain>, BenchError> {
    let levels = crate::scene::plants::MAX_LEVELS;
    match p {
        Prototypes::Synthetic => Ok(meshes
            .par_iter()
            .map(|(_, m)| LodChain::from_mesh(m, levels))
            .collect()),
        Prototypes::Grammars(dir) => GRAMMARS
            .par_iter()
            .map(|&(file, _)| {
                let l = LSystem::parse_file(dir.join(file))?;
                let s = l.derive(None, GRAMMAR_SEED)?;
                LodChain::from_lsystem(&l, &s, levels).map_err(|e| match e {
                    crate::lod::LodError::LSystem(e) => BenchError::Grammar(e),
                })
            })
            .collect(),
    }
}

/// The path-traced film's camera over a square of side `side`: from the centre, 20 m up,
/// looking 45 degrees down across the forest; vertical fov 50 degrees, so
/// the top rows meet the ground within 55 m: inside the square from about
/// 300 instances on (half side 61 m), so every step sees the same kind of
/// view and no rays escape past the edge.
pub fn camera(side: f32, width: u32, height: u32) -> Camera {
    camera_at(side, (0.5, 0.5), width, height)
}

/// [`camera`] with the eye above `(fx * side, fz * side)` instead of the
/// centre (`at = (fx, fz)`), looking the same way.
pub fn camera_at(side: f32, at: (f32, f32), width: u32, height: u32) -> Camera {
    let (x, z) = (at.0 * side, at.1 * side);
    let eye = Vec3::new(x, 20.0, z);
    let target = Vec3::new(x + 18.97, 0.0, z + 6.32);
    Camera::new(eye, target, Vec3::Y, 50.0, width, height, 0.0, 1.0)
}

/// Direction to the sun (unit).
pub fn to_sun() -> Vec3 {
    Vec3::new(0.5, 0.8, 0.3).normalize()
}

/// The ground: an analytic quad over `[0, side]^2`, facing up.
pub fn ground(side: f32) -> Analytic {
    Analytic::Quad {
        origin: Vec3::ZERO,
        edge_u: Vec3::new(0.0, 0.0, side),
        edge_v: Vec3::new(side, 0.0, 0.0),
    }
}

/// Materials: 0 bark, 1 leaf, 2 ground.
fn materials() -> Vec<Material> {
    vec![
        Material::diffuse(Vec3::new(0.25, 0.17, 0.1)),
        Material::diffuse(Vec3::new(0.12, 0.35, 0.08)),
        Material::diffuse(Vec3::new(0.3, 0.28, 0.22)),
    ]
}

/// A render world over `accel` (whose analytic primitive 0 is the ground).
fn world(accel: TwoLevelBvh, shading: Vec<ShadingMesh>, side: f32) -> World {
    let mut w = World {
        accel,
        shading,
        analytic_materials: vec![2],
        materials: materials(),
        lights: vec![Light::sun(to_sun(), Vec3::splat(1000.0), 0.53)],
        light_distribution: Distribution1D::new(&[]),
        emitters: Default::default(),
        sky: None,
        sun: None,
        sky_light: None,
        camera: camera(side, PATH_SIDE, PATH_SIDE),
        origin: glam::DVec3::ZERO,
        ray_offset_scale: 1.0,
        textures: Default::default(),
        atmosphere: None,
        terrain_rules: None,
    };
    w.finish_lights();
    w
}

/// Views in the primary-ray batch. One view sees only some 60 trees, so
/// which trees happened to stand in front of it swung the time per ray by
/// 2x between neighbouring steps (and a view from the centre alone kept a
/// per-step bias, the same few trees every run); 16 views from 16 eyes
/// average over 16 neighbourhoods.
pub const VIEWS: u32 = 16;

/// The eyes of the [`VIEWS`] views: 20 m up, on a circle of a quarter of
/// the side around the square's centre, each looking at the centre.
pub fn view_eyes(side: f32) -> Vec<(Vec3, Vec3)> {
    let c = side * 0.5;
    let r = side * 0.25;
    (0..VIEWS)
        .map(|v| {
            let a = std::f32::consts::TAU * (v as f32 + 0.5) / VIEWS as f32;
            let (sa, ca) = a.sin_cos();
            let eye = Vec3::new(c + r * ca, 20.0, c + r * sa);
            // 45 degrees down, towards the centre.
            let target = Vec3::new(eye.x - 20.0 * ca, 0.0, eye.z - 20.0 * sa);
            (eye, target)
        })
        .collect()
}

/// The fixed primary-ray batch for a square of side `side`: [`VIEWS`]
/// views of `RAY_SIDE / 4` squared rays ([`view_eyes`]), vertical fov 50
/// degrees: the top rows meet the ground within 55 m, inside the square
/// from about 300 instances on. `RAY_SIDE^2` rays in all.
pub fn primary_rays(side: f32) -> Vec<Ray> {
    let n = RAY_SIDE / 4;
    let mut rays = Vec::with_capacity((RAY_SIDE * RAY_SIDE) as usize);
    for (eye, target) in view_eyes(side) {
        let cam = Camera::new(eye, target, Vec3::Y, 50.0, n, n, 0.0, 1.0);
        rays.extend((0..n * n).map(|i| {
            let film = Vec2::new((i % n) as f32 + 0.5, (i / n) as f32 + 0.5);
            let (o, d) = cam.generate_ray(film, Vec2::splat(0.5));
            Ray::new(Vec3A::from(o), Vec3A::from(d), 0.0, f32::INFINITY)
        }));
    }
    rays
}

/// Repetitions of each ray batch; the median counts.
pub const REPEATS: usize = 5;

/// The median of [`REPEATS`] runs of `f`, in seconds, and its result.
fn median_of<T>(mut f: impl FnMut() -> T) -> (f64, T) {
    let mut times = [0.0f64; REPEATS];
    let mut out = None;
    for t in times.iter_mut() {
        let start = Instant::now();
        let r = f();
        *t = start.elapsed().as_secs_f64();
        out = Some(r);
    }
    times.sort_by(f64::total_cmp);
    (times[REPEATS / 2].max(1e-9), out.expect("REPEATS >= 1"))
}

/// Primary and shadow throughput (Mrays/s) and the primary hit fraction.
fn trace_throughput(world: &World, rays: &[Ray]) -> (f64, f64, f64) {
    let (secs, hits) =
        median_of(|| -> Vec<Hit> { rays.par_iter().map(|r| world.intersect(r)).collect() });
    let primary = rays.len() as f64 / secs / 1e6;
    let sun = to_sun();
    let shadow: Vec<Ray> = rays
        .par_iter()
        .zip(&hits)
        .filter(|(_, h)| h.is_hit())
        .map(|(r, h)| shadow_ray(&world.surface(r, h), sun, f32::INFINITY))
        .collect();
    let (secs, blocked) = median_of(|| shadow.par_iter().filter(|r| world.occluded(r)).count());
    std::hint::black_box(blocked);
    let shadow_mrays = shadow.len() as f64 / secs / 1e6;
    (
        primary,
        shadow_mrays,
        shadow.len() as f64 / rays.len() as f64,
    )
}

/// The prototypes of the sweep, built once: one BLAS and shading mesh per
/// prototype, and with LOD on, a chain of levels with one BLAS each.
struct SweepPrototypes {
    blas: Vec<Blas>,
    /// Seconds to build `blas`.
    blas_build_s: f64,
    /// Lent to each step's world and taken back.
    shading: Vec<ShadingMesh>,
    /// Each prototype's reach from its base (largest horizontal radius or
    /// height), for the LOD distance.
    radii: Vec<f32>,
    chains: Vec<LodChain>,
    lod_blas: Vec<Blas>,
    /// `lod_base[p]` is the first LOD BLAS of prototype p.
    lod_base: Vec<u32>,
    lod_shading: Vec<ShadingMesh>,
}

/// Runs the sweep; `event` reports progress.
pub fn run_sweep(
    cfg: &SweepConfig,
    event: &mut dyn FnMut(Event),
) -> Result<SweepResult, BenchError> {
    let steps = counts(cfg.min, cfg.max, cfg.steps_per_decade)?;
    if cfg.memory_limit == 0 {
        return Err(BenchError::NotPositive {
            field: "--memory-limit",
            value: 0,
        });
    }
    let (mut protos, mut result) = sweep_prototypes(cfg)?;

    // --- The memory check of the first step ---
    let (base, _) = rss();
    let mut per = FIRST_STEP_BYTES_PER_INSTANCE;
    let needed = base + steps[0] * per;
    if needed > cfg.memory_limit {
        return Err(BenchError::LimitTooSmall {
            limit: cfg.memory_limit,
            count: steps[0],
            needed,
            base,
            per,
        });
    }

    for (index, &n) in steps.iter().enumerate() {
        let (now, _) = rss();
        let estimate = now + n * per;
        if estimate > cfg.memory_limit {
            result.stopped = Some(format!(
                "stopped before {n} instances: estimated {estimate} bytes > limit {} bytes",
                cfg.memory_limit
            ));
            break;
        }
        event(Event::Step {
            index,
            total: steps.len(),
            count: n,
        });
        result.peak_is_per_step = reset_peak_rss();
        let (rss_before, _) = rss();
        let row = measure_step(cfg, &mut protos, n, rss_before, &mut result.notes, event);
        // Peak bytes per instance of this step (the flat baseline aside),
        // the estimate for the next one.
        let step_peak = if result.peak_is_per_step {
            row.peak_rss_bytes.saturating_sub(rss_before)
        } else {
            row.rss_bytes.saturating_sub(rss_before)
        };
        per = (step_peak / n)
            .max(row.bytes_per_instance as u64 + 52)
            .max(64);
        event(Event::Done(&row));
        result.rows.push(row);
    }
    Ok(result)
}

/// The prototypes' meshes, BLAS and LOD chains, and the result's
/// prototype figures and notes.
fn sweep_prototypes(cfg: &SweepConfig) -> Result<(SweepPrototypes, SweepResult), BenchError> {
    let meshes = prototype_meshes(&cfg.prototypes)?;
    let t0 = Instant::now();
    let blas: Vec<Blas> = meshes
        .par_iter()
        .map(|(_, m)| Blas::build(&m.positions, &m.triangles))
        .collect();
    let blas_build_s = t0.elapsed().as_secs_f64();
    let mut result = SweepResult {
        threads: rayon::current_num_threads(),
        unique_triangles: meshes.iter().map(|(_, m)| m.triangles.len() as u64).sum(),
        blas_bytes: blas.iter().map(|b| b.memory_bytes() as u64).sum(),
        blas_build_s,
        prototypes: meshes
            .iter()
            .map(|(n, m)| (n.clone(), m.triangles.len()))
            .collect(),
        ..SweepResult::default()
    };
    // LOD chains, one BLAS per level.
    let chains: Vec<LodChain> = if cfg.lod {
        prototype_lod_chains(&cfg.prototypes, &meshes)?
    } else {
        Vec::new()
    };
    let lod_blas: Vec<Blas> = chains
        .iter()
        .flat_map(|c| c.levels.iter())
        .collect::<Vec<_>>()
        .par_iter()
        .map(|l| Blas::build(&l.mesh.positions, &l.mesh.triangles))
        .collect();
    let mut lod_base = Vec::new();
    let mut lod_shading = Vec::new();
    for c in &chains {
        lod_base.push(lod_shading.len() as u32);
        for l in &c.levels {
            lod_shading.push(ShadingMesh {
                mesh: l.mesh.clone(),
                slot_materials: vec![0, 1, 1],
            });
        }
    }
    let radii: Vec<f32> = meshes
        .iter()
        .map(|(_, m)| {
            m.positions
                .iter()
                .fold(0.0f32, |r, p| r.max(Vec2::new(p.x, p.z).length().max(p.y)))
        })
        .collect();
    if cfg.lod {
        result.notes.push(format!(
            "LOD on: {} chains of {:?} levels ({:?} triangles), coarsest level within 1 pixel at {}x{}",
            match cfg.prototypes {
                Prototypes::Synthetic => "quadric",
                Prototypes::Grammars(_) => "plant (from full detail)",
            },
            chains.iter().map(|c| c.levels.len()).collect::<Vec<_>>(),
            chains.iter().map(|c| c.triangle_counts()).collect::<Vec<_>>(),
            RAY_SIDE,
            RAY_SIDE
        ));
    }
    let shading: Vec<ShadingMesh> = meshes
        .into_iter()
        .map(|(_, mesh)| ShadingMesh {
            mesh,
            // slot 0 bark, 1 leaf, 2 flower (drawn as leaf)
            slot_materials: vec![0, 1, 1],
        })
        .collect();
    let protos = SweepPrototypes {
        blas,
        blas_build_s,
        shading,
        radii,
        chains,
        lod_blas,
        lod_base,
        lod_shading,
    };
    Ok((protos, result))
}

/// One step of the sweep: `n` instances placed, the TLAS built, rays and
/// paths traced, then the flat baseline and the LOD run if asked.
fn measure_step(
    cfg: &SweepConfig,
    protos: &mut SweepPrototypes,
    n: u64,
    rss_before: u64,
    notes: &mut Vec<String>,
    event: &mut dyn FnMut(Event),
) -> Row {
    let side = ((n as f64) / DENSITY).sqrt() as f32;

    // --- Place and build the TLAS ---
    event(Event::Stage(0));
    let instances = forest::instances(cfg.seed, n as usize, side, protos.blas.len() as u32);
    event(Event::Stage(1));
    let t = Instant::now();
    let accel = TwoLevelBvh::build(protos.blas.clone(), instances, vec![ground(side)]);
    let tlas_build_s = t.elapsed().as_secs_f64();
    let mem = accel.memory();
    let w = world(accel, std::mem::take(&mut protos.shading), side);

    // --- Rays ---
    event(Event::Stage(2));
    let rays = primary_rays(side);
    let (primary_mrays, shadow_mrays, hit_fraction) = trace_throughput(&w, &rays);
    event(Event::Stage(3));

    // --- Path tracing with the real integrator ---
    event(Event::Stage(4));
    let path_samples_per_s = path_throughput(&w);
    let (rss_bytes, peak_rss_bytes) = rss();

    // --- Flattened baseline ---
    event(Event::Stage(5));
    let eff_tris = mem.effective_triangles;
    let flat_need = rss_bytes + eff_tris * FLAT_BYTES_PER_TRIANGLE;
    let flat = if !cfg.flat {
        None
    } else if eff_tris > cfg.flat_max_triangles {
        note_once(
            notes,
            format!(
                "flat baseline skipped from {n} instances: {eff_tris} triangles > --flat-max-triangles {}",
                cfg.flat_max_triangles
            ),
        );
        None
    } else if flat_need > cfg.memory_limit {
        note_once(
            notes,
            format!(
                "flat baseline skipped from {n} instances: estimated {flat_need} bytes > limit {}",
                cfg.memory_limit
            ),
        );
        None
    } else {
        Some(flat_baseline(&w, side, &rays))
    };

    // --- LOD on: each instance switches to its level's BLAS ---
    event(Event::Stage(6));
    let lod = if cfg.lod {
        Some(lod_throughput(protos, w, side, &rays))
    } else {
        let World { shading: back, .. } = w;
        protos.shading = back;
        None
    };

    Row {
        instances: n,
        side_m: side as f64,
        tlas_build_s,
        blas_build_s: protos.blas_build_s,
        bytes_per_instance: mem.bytes_per_instance(),
        accel_bytes: mem.total_bytes() as u64,
        effective_triangles: eff_tris,
        rss_bytes,
        rss_growth_bytes: rss_bytes as i64 - rss_before as i64,
        peak_rss_bytes,
        primary_mrays,
        primary_hit_fraction: hit_fraction,
        shadow_mrays,
        path_samples_per_s,
        flat_build_s: flat.map(|f| f.0),
        flat_bytes_per_instance: flat.map(|f| f.1 / n as f64),
        flat_primary_mrays: flat.map(|f| f.2),
        flat_shadow_mrays: flat.map(|f| f.3),
        lod_primary_mrays: lod.map(|l| l.0),
        lod_shadow_mrays: lod.map(|l| l.1),
        lod_effective_triangles: lod.map(|l| l.2),
    }
}

/// Camera samples per second of the path tracer on a `PATH_SIDE` square
/// image at `PATH_SPP` samples.
fn path_throughput(w: &World) -> f64 {
    let settings = FilmSettings {
        width: PATH_SIDE,
        height: PATH_SIDE,
        spp: PATH_SPP,
        seed: 1,
        filter: Filter::default(),
    };
    let t = Instant::now();
    let film =
        crate::render::render_world(w, IntegratorKind::Path, PATH_DEPTH, &settings, &|_, _| {});
    std::hint::black_box(&film.color);
    (PATH_SIDE * PATH_SIDE * PATH_SPP) as f64 / t.elapsed().as_secs_f64()
}

/// Primary and shadow Mrays/s and the effective triangles with every
/// instance at the LOD level its distance to the nearest view selects.
/// The full-detail world is dropped (its shading meshes handed back)
/// before the LOD one is built.
fn lod_throughput(
    protos: &mut SweepPrototypes,
    w: World,
    side: f32,
    rays: &[Ray],
) -> (f64, f64, u64) {
    // Resolution and fov of one view, at each view's eye.
    let cam = camera(side, RAY_SIDE / 4, RAY_SIDE / 4);
    let eyes = view_eyes(side);
    let lod_instances: Vec<Instance> = (0..w.accel.instance_count() as u32)
        .into_par_iter()
        .map(|i| {
            let inst = w.accel.instance(i);
            let p = inst.blas() as usize;
            let m = inst.world_from_instance();
            let scale = m.matrix3.x_axis.length();
            let centre = Vec3::from(m.translation);
            // Distance to the nearest of the views' eyes.
            let near = eyes
                .iter()
                .map(|(e, _)| (centre - *e).length())
                .fold(f32::INFINITY, f32::min);
            let d = (near - protos.radii[p] * scale).max(0.0);
            let level = select_level(
                &protos.chains[p].errors(),
                scale,
                d,
                cam.pixel_footprint(1.0),
                1.0,
            );
            inst.with_blas(protos.lod_base[p] + level as u32)
        })
        .collect();
    let World { shading: back, .. } = w;
    protos.shading = back;
    let accel = TwoLevelBvh::build(protos.lod_blas.clone(), lod_instances, vec![ground(side)]);
    let tris = accel.memory().effective_triangles;
    let lw = world(accel, std::mem::take(&mut protos.lod_shading), side);
    let (p, sh, _) = trace_throughput(&lw, rays);
    let World { shading: back, .. } = lw;
    protos.lod_shading = back;
    (p, sh, tris)
}

fn note_once(notes: &mut Vec<String>, s: String) {
    if !notes.iter().any(|n| n.starts_with(&s[..24.min(s.len())])) {
        notes.push(s);
    }
}

/// Builds the single-level BVH of every instance's triangles in world
/// space and measures it on the same rays: (build s, bytes, primary
/// Mrays/s, shadow Mrays/s).
fn flat_baseline(w: &World, side: f32, rays: &[Ray]) -> (f64, f64, f64, f64) {
    let t = Instant::now();
    let insts: Vec<Instance> = w.accel.instances().collect();
    // Vertex and triangle offsets per instance, then a parallel fill.
    let mut voff = Vec::with_capacity(insts.len() + 1);
    let (mut v, mut tr) = (0usize, 0usize);
    for inst in &insts {
        voff.push(v);
        let m = &w.shading[inst.blas() as usize].mesh;
        v += m.positions.len();
        tr += m.triangles.len();
    }
    let mut positions = vec![Vec3::ZERO; v];
    let mut triangles = vec![[0u32; 3]; tr];
    let mut pos_chunks: Vec<&mut [Vec3]> = Vec::with_capacity(insts.len());
    let mut tri_chunks: Vec<&mut [[u32; 3]]> = Vec::with_capacity(insts.len());
    {
        let (mut p, mut q) = (positions.as_mut_slice(), triangles.as_mut_slice());
        for inst in &insts {
            let m = &w.shading[inst.blas() as usize].mesh;
            let (a, rest) = p.split_at_mut(m.positions.len());
            let (b, rest2) = q.split_at_mut(m.triangles.len());
            pos_chunks.push(a);
            tri_chunks.push(b);
            p = rest;
            q = rest2;
        }
    }
    pos_chunks
        .into_par_iter()
        .zip(tri_chunks)
        .enumerate()
        .for_each(|(i, (pc, tc))| {
            let inst = &insts[i];
            let m = &w.shading[inst.blas() as usize].mesh;
            let world_from = inst.world_from_instance();
            for (o, p) in pc.iter_mut().zip(&m.positions) {
                *o = world_from.transform_point3(*p);
            }
            let base = voff[i] as u32;
            for (o, t) in tc.iter_mut().zip(&m.triangles) {
                *o = t.map(|k| k + base);
            }
        });
    let blas = Blas::build(&positions, &triangles);
    drop((positions, triangles));
    let scene = TwoLevelBvh::build(
        vec![blas],
        vec![Instance::new(&Affine3A::IDENTITY, 0).expect("identity")],
        vec![ground(side)],
    );
    let build_s = t.elapsed().as_secs_f64();
    let bytes = scene.memory().total_bytes() as f64;
    let (secs, hits) =
        median_of(|| -> Vec<Hit> { rays.par_iter().map(|r| scene.intersect(r)).collect() });
    let primary = rays.len() as f64 / secs / 1e6;
    let sun = Vec3A::from(to_sun());
    // Shadow origins from the flat hits, offset along the ray's reverse
    // (world normals of the flat BLAS are not kept).
    let shadow: Vec<Ray> = rays
        .iter()
        .zip(&hits)
        .filter(|(_, h)| h.is_hit())
        .map(|(r, h)| {
            let p = r.origin + r.direction * h.t * (1.0 - 1e-4);
            Ray::new(p, sun, 1e-4, f32::INFINITY)
        })
        .collect();
    let (secs, blocked) = median_of(|| shadow.par_iter().filter(|r| scene.occluded(r)).count());
    std::hint::black_box(blocked);
    let shadow_mrays = shadow.len() as f64 / secs / 1e6;
    (build_s, bytes, primary, shadow_mrays)
}

/// User plus system CPU seconds of this process so far (Linux
/// `/proc/self/stat`; 0 elsewhere). On a shared machine, rays per
/// CPU-second are steadier than wall-clock rates.
pub fn cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // Fields after the parenthesised command name; utime and stime are
    // the 14th and 15th fields of the line, in clock ticks (100 per second).
    let f: Vec<&str> = s
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let tick = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_are_log_steps_with_both_ends() {
        assert_eq!(
            counts(1000, 100_000, 2).unwrap(),
            vec![1000, 3162, 10_000, 31_623, 100_000]
        );
        assert_eq!(counts(5, 5, 2).unwrap(), vec![5]);
        assert_eq!(counts(1500, 4000, 2).unwrap(), vec![1500, 3162, 4000]);
        assert!(matches!(
            counts(10, 5, 2),
            Err(BenchError::MaxBelowMin { min: 10, max: 5 })
        ));
        assert!(counts(0, 5, 2).is_err());
        assert!(counts(1, 5, 0).is_err());
    }
}
