//! The competition model: plants as growing circles (Deussen et al. 1998,
//! after the vlab `ecosystem` model of Lane and Prusinkiewicz).
//!
//! Each plant is a circle of radius `r` (its crown) with height
//! `h = max_height * r / max_radius`, a site suitability `s` (the product of
//! its species' response curves at its position), an age and a lifespan.
//! Its competitive vigour is `h * s`: tall plants on good sites win.
//!
//! One step is one year:
//! 1. **Competition.** For every pair of overlapping circles the one with
//!    the lower vigour (then the smaller radius, then a per-plant random tag)
//!    is dominated. If the winner is at least twice as tall it *overtops*
//!    the loser: the loser is shaded. Otherwise the two crowd each other at
//!    the same height and the loser is eliminated (the vlab rule, which
//!    gives self-thinning). All pairs are judged on the state at the start
//!    of the step, so the outcome does not depend on any visiting order.
//! 2. **Fate.** Eliminated plants die. The others age a year and die when
//!    older than their lifespan, or with probability
//!    `mortality + stress_mortality * (1 - s) + (shaded ? 1 - shade_tolerance : 0)`.
//!    Shade-intolerant plants thus vanish under a canopy while tolerant ones
//!    persist beneath it: succession.
//! 3. **Growth.** Survivors grow along their curve with rate
//!    `growth_rate * s * v * (shaded ? shade_tolerance : 1)`, `v` a per-plant
//!    vigour in [0.8, 1.2] (so a cohort on a uniform site still differentiates).
//! 4. **Seeding.** Plants older than `maturity_age` produce
//!    `seeds_per_year * s * (shaded ? shade_tolerance : 1)` seeds (the fraction
//!    as a probability), dispersed with a Gaussian kernel of standard
//!    deviation `dispersal`; a seed establishes as a seedling of radius
//!    `seedling_radius` with probability equal to the suitability where it
//!    lands (seeds off the terrain are lost). Seedlings beyond `max_plants`
//!    are not sown (every parent's seed count is scaled by the same factor,
//!    so no region is favoured).
//!
//! When the canopy closes, crowding removes the smaller plants while the
//! survivors keep growing: density falls as mean size rises, and since
//! closed crowns tile the ground, `N * r^2` stays about constant, so mean
//! mass `r^3` follows `N^(-3/2)` (Yoda's self-thinning law).
//!
//! A [`MultiGrid`](super::grid::MultiGrid) finds overlapping pairs in time
//! linear in the plant count. Randomness is keyed by (seed, step, plant
//! index) after a deterministic sort, competition writes commutative
//! atomic ORs, and seeds are gathered in chunk order, so results are bitwise
//! identical for any number of threads.

use std::sync::atomic::{AtomicU8, Ordering::Relaxed};

use glam::Vec2;
use rand::{Rng, RngExt};
use rayon::prelude::*;

use super::grid::MultiGrid;
use super::stats::Stats;
use super::{
    EcosystemError, Plant, Progress, SimResult, SimulationDesc, Species, Terrain, Warning, key,
    mix64, rng, unit,
};

const CROWDED: u8 = 1;
const SHADED: u8 = 2;
/// A winner at least this many times taller overtops (shades) the loser.
const OVERTOP: f32 = 2.0;
/// Plants per seeding chunk; fixed, so the gathering order never depends on threads.
const CHUNK: usize = 4096;

const STREAM_INIT: u64 = 1;
const STREAM_FATE: u64 = 2;
const STREAM_SEED: u64 = 3;

/// A plant during simulation: 32 bytes, no heap data.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub(crate) struct SimPlant {
    pub x: f32,
    pub z: f32,
    pub r: f32,
    pub age: f32,
    /// Site suitability in (0, 1].
    pub fitness: f32,
    pub lifespan: f32,
    /// Random bits drawn at birth: vigour, yaw, tilt, variant, tie-break.
    pub tag: u32,
    pub species: u16,
    pub _pad: u16,
}

const _: () = assert!(std::mem::size_of::<SimPlant>() == 32);

/// Suitability of `(x, z)` for a species.
#[inline]
pub(crate) fn suitability(terrain: &Terrain, sp: &Species, x: f32, z: f32) -> f32 {
    sp.ecology.suitability(
        terrain.height(x, z),
        terrain.slope_at(x, z),
        terrain.moisture_at(x, z),
    )
}

/// Checks every species and the simulation table; warns about species no
/// terrain sample can host.
pub(crate) fn check_inputs(
    terrain: &Terrain,
    species: &[Species],
    sim: &SimulationDesc,
) -> Result<Vec<Warning>, EcosystemError> {
    sim.validate()?;
    let need = sim.max_plants.saturating_mul(super::BYTES_PER_PLANT);
    if let Some(limit) = crate::sys::exceeds_memory_limit(need) {
        return Err(super::ValidationError::new(
            "simulation.max_plants",
            format!(
                "{} plants may need {:.1} GB ({} B each), more than the {:.1} GB this machine allows (75% of its memory); lower max_plants",
                sim.max_plants,
                need as f64 / 1e9,
                super::BYTES_PER_PLANT,
                limit as f64 / 1e9
            ),
        )
        .into());
    }
    if species.len() > u16::MAX as usize {
        return Err(super::ValidationError::new("species", "more than 65535 species").into());
    }
    let mut warnings = Vec::new();
    for (i, s) in species.iter().enumerate() {
        s.ecology.validate(&format!("species[{i}].ecology"))?;
        if s.variants == 0 {
            return Err(super::ValidationError::new(
                format!("species[{i}].variants"),
                "must be at least 1",
            )
            .into());
        }
        if !has_habitat(terrain, s) {
            warnings.push(Warning::NoHabitat {
                species: s.name.clone(),
            });
        }
    }
    Ok(warnings)
}

/// Whether some terrain sample suits the species.
pub(crate) fn has_habitat(terrain: &Terrain, sp: &Species) -> bool {
    (0..terrain.heights.len()).into_par_iter().any(|k| {
        sp.ecology
            .suitability(terrain.heights[k], terrain.slope[k], terrain.moisture[k])
            > 0.0
    })
}

/// The output form of a plant.
#[inline]
pub(crate) fn finish(terrain: &Terrain, sp: &Species, p: &SimPlant) -> Plant {
    let h = mix64(p.tag as u64 ^ 0x5851_f42d_4c95_7f2d);
    Plant {
        species: p.species,
        variant: ((h >> 8) % sp.variants as u64) as u16,
        position: glam::Vec3::new(p.x, terrain.height(p.x, p.z), p.z),
        yaw: unit(h) * std::f32::consts::TAU,
        tilt: unit(mix64(h)) * sp.ecology.max_tilt.to_radians(),
        scale: p.r / sp.ecology.max_radius,
        age: p.age,
    }
}

/// Per-plant growth vigour in [0.8, 1.2].
#[inline]
fn vigour_factor(tag: u32) -> f32 {
    0.8 + 0.4 * unit(mix64(tag as u64 ^ 0x1405_7b7e_f767_814f))
}

/// Precomputed per-species constants of the hot loops.
#[derive(Clone, Copy)]
struct Params {
    h_per_r: f32,
    tolerance: f32,
    r0: f32,
    lifespan: f32,
    maturity: f32,
    seeds: f32,
    dispersal: f32,
    mortality: f32,
    stress: f32,
}

impl Params {
    fn of(s: &Species) -> Self {
        let e = &s.ecology;
        Params {
            h_per_r: e.max_height / e.max_radius,
            tolerance: e.shade_tolerance,
            r0: e.seedling_radius(),
            lifespan: e.lifespan,
            maturity: e.maturity_age(),
            seeds: e.seeds_per_year,
            dispersal: e.dispersal(),
            mortality: e.mortality,
            stress: e.stress_mortality,
        }
    }
}

/// The buffers one step reuses: the competition grid and its scratch
/// space, the per-plant fate flags, query discs and seed counts.
struct StepBuffers {
    grid: MultiGrid,
    scratch: Vec<SimPlant>,
    flags: Vec<AtomicU8>,
    discs: Vec<[f32; 4]>,
    seed_counts: Vec<u32>,
}

/// Runs the competition model for `sim.steps` years.
///
/// `progress` is called after every step. Errors come from invalid
/// parameters; a species without habitat is a [`Warning`] in the result.
pub fn simulate(
    terrain: &Terrain,
    species: &[Species],
    sim: &SimulationDesc,
    mut progress: impl FnMut(Progress),
) -> Result<SimResult, EcosystemError> {
    let mut warnings = check_inputs(terrain, species, sim)?;
    let mut stats = Stats::new(species.iter().map(|s| s.name.clone()).collect());
    if species.is_empty() {
        return Ok(SimResult {
            plants: Vec::new(),
            stats,
            warnings,
        });
    }
    let params: Vec<Params> = species.iter().map(Params::of).collect();
    let origin = terrain.min_corner();
    let mut plants = initial_seedlings(terrain, species, &params, sim, &mut warnings);

    let max_r = species
        .iter()
        .map(|s| s.ecology.max_radius)
        .fold(0.0f32, f32::max);
    let min_r0 = params.iter().map(|p| p.r0).fold(f32::MAX, f32::min);
    let mut buf = StepBuffers {
        grid: MultiGrid::new(origin, terrain.size, 2.0 * min_r0, max_r),
        scratch: Vec::new(),
        flags: Vec::new(),
        discs: Vec::new(),
        seed_counts: Vec::new(),
    };
    record(&mut stats, 0, &plants, species.len());
    let mut cap_warned = false;

    for step in 0..sim.steps {
        compete(&mut plants, &params, &mut buf);
        fate_and_growth(&mut plants, species, &params, sim.seed, step, &mut buf);
        let survivors = plants.iter().filter(|p| p.r > 0.0).count() as u64;
        record(&mut stats, step + 1, &plants, species.len());

        // --- seeding -------------------------------------------------------------
        let mut seedlings: Vec<SimPlant> = Vec::new();
        if step + 1 < sim.steps {
            let total: u64 = buf.seed_counts.iter().map(|&c| c as u64).sum();
            let room = sim.max_plants.saturating_sub(survivors);
            if total > room && !cap_warned {
                warnings.push(Warning::CapReached {
                    step: step + 1,
                    max_plants: sim.max_plants,
                });
                cap_warned = true;
            }
            let keep = if total == 0 {
                0.0
            } else {
                (room as f64 / total as f64).min(1.0) as f32
            };
            if keep > 0.0 {
                let sowing = Sowing {
                    terrain,
                    species,
                    params: &params,
                    keep,
                    seed: sim.seed,
                    step,
                };
                seedlings = sowing.seedlings(&plants, &buf.seed_counts);
            }
            seedlings.truncate(room as usize);
        }
        plants.retain(|p| p.r > 0.0);
        plants.extend_from_slice(&seedlings);
        progress(Progress {
            done: step as u64 + 1,
            total: sim.steps as u64,
            plants: plants.len() as u64,
        });
    }

    let out = plants
        .par_iter()
        .map(|p| finish(terrain, &species[p.species as usize], p))
        .collect();
    Ok(SimResult {
        plants: out,
        stats,
        warnings,
    })
}

/// The first seedlings: `initial_plants` (or `initial_density` times the
/// area) per species, capped by `max_plants`, each placed by rejection on
/// the site's suitability.
fn initial_seedlings(
    terrain: &Terrain,
    species: &[Species],
    params: &[Params],
    sim: &SimulationDesc,
    warnings: &mut Vec<Warning>,
) -> Vec<SimPlant> {
    let seed = sim.seed;
    let area = terrain.size.x * terrain.size.y;
    let origin = terrain.min_corner();
    let requested = match (sim.initial_plants, sim.initial_density) {
        (Some(n), _) => n,
        (None, Some(d)) => (d as f64 * area as f64).round() as u64,
        (None, None) => 1000,
    };
    let per_species = requested.min(sim.max_plants / species.len() as u64);
    if per_species < requested {
        warnings.push(Warning::InitialCapped {
            requested,
            sown: per_species,
        });
    }
    let mut plants: Vec<SimPlant> = Vec::new();
    for (s, sp) in species.iter().enumerate() {
        if warnings.contains(&Warning::NoHabitat {
            species: sp.name.clone(),
        }) {
            continue;
        }
        let p = params[s];
        let placed: Vec<SimPlant> = (0..per_species as usize)
            .into_par_iter()
            .with_min_len(1024)
            .filter_map(|k| {
                let mut g = rng(key(seed, STREAM_INIT, s as u64, k as u64));
                // Rejection by suitability; bounded so a species with a tiny
                // habitat cannot hang the run.
                for _ in 0..64 {
                    let x = origin.x + g.random::<f32>() * terrain.size.x;
                    let z = origin.y + g.random::<f32>() * terrain.size.y;
                    let f = suitability(terrain, sp, x, z);
                    if f > 0.0 && g.random::<f32>() < f {
                        return Some(SimPlant {
                            x,
                            z,
                            r: p.r0,
                            age: 0.0,
                            fitness: f,
                            lifespan: p.lifespan * (0.75 + 0.5 * g.random::<f32>()),
                            tag: g.next_u32(),
                            species: s as u16,
                            _pad: 0,
                        });
                    }
                }
                None
            })
            .collect();
        plants.extend_from_slice(&placed);
    }
    plants
}

/// Competition on the state at the start of a step: every overlapping
/// pair is judged once, the loser flagged `SHADED` (overtopped) or
/// `CROWDED` (killed) in `buf.flags`.
fn compete(plants: &mut Vec<SimPlant>, params: &[Params], buf: &mut StepBuffers) {
    buf.grid
        .rebuild(plants, &mut buf.scratch, |p| (p.x, p.z, p.r));
    let n = plants.len();
    buf.flags.truncate(n);
    buf.flags.par_iter().for_each(|f| f.store(0, Relaxed));
    buf.flags.resize_with(n, || AtomicU8::new(0));
    // The query reads 16-byte discs (x, z, r, vigour); the full plant
    // only for overlapping pairs.
    plants
        .par_iter()
        .map(|p| {
            [
                p.x,
                p.z,
                p.r,
                p.r * params[p.species as usize].h_per_r * p.fitness,
            ]
        })
        .collect_into_vec(&mut buf.discs);
    let plants = &plants[..];
    let discs = &buf.discs;
    let flags = &buf.flags;
    let grid = &buf.grid;
    for (li, lvl) in grid.levels().iter().enumerate() {
        let start = lvl.items.start;
        lvl.items
            .clone()
            .into_par_iter()
            .with_min_len(256)
            .for_each(|i| {
                let [x, z, r, vi] = discs[i];
                let mut own = 0u8;
                grid.for_each_near(0..=li, x, z, r, |j| {
                    let [qx, qz, qr, vj] = discs[j];
                    let (dx, dz) = (qx - x, qz - z);
                    let reach = r + qr;
                    if dx * dx + dz * dz >= reach * reach || j == i {
                        return;
                    }
                    let (p, q) = (&plants[i], &plants[j]);
                    let hi = r * params[p.species as usize].h_per_r;
                    let hj = qr * params[q.species as usize].h_per_r;
                    if beats(q, j, vj, p, i, vi) {
                        own |= if hj >= OVERTOP * hi { SHADED } else { CROWDED };
                    } else if j < start {
                        // A smaller-level neighbour never queries us: judge it here.
                        let e = if hi >= OVERTOP * hj { SHADED } else { CROWDED };
                        flags[j].fetch_or(e, Relaxed);
                    }
                });
                if own != 0 {
                    flags[i].fetch_or(own, Relaxed);
                }
            });
    }
}

/// Each plant's fate after competition (crowded out, dead of age, stress
/// or shade, or grown a year) and its seed count in `buf.seed_counts`;
/// the dead get radius -1.
fn fate_and_growth(
    plants: &mut [SimPlant],
    species: &[Species],
    params: &[Params],
    seed: u64,
    step: u32,
    buf: &mut StepBuffers,
) {
    let flags = &buf.flags;
    buf.seed_counts.clear();
    buf.seed_counts.resize(plants.len(), 0);
    plants
        .par_iter_mut()
        .zip(buf.seed_counts.par_iter_mut())
        .enumerate()
        .with_min_len(1024)
        .for_each(|(i, (p, seeds))| {
            let f = flags[i].load(Relaxed);
            if f & CROWDED != 0 {
                p.r = -1.0;
                return;
            }
            let pr = &params[p.species as usize];
            let eco = &species[p.species as usize].ecology;
            let mut g = rng(key(seed, STREAM_FATE, step as u64, i as u64));
            p.age += 1.0;
            let shaded = f & SHADED != 0;
            let mut p_die = pr.mortality + pr.stress * (1.0 - p.fitness);
            if shaded {
                p_die += 1.0 - pr.tolerance;
            }
            if p.age > p.lifespan || g.random::<f32>() < p_die {
                p.r = -1.0;
                return;
            }
            let light = if shaded { pr.tolerance } else { 1.0 };
            p.r = eco.grow(p.r, 1.0, p.fitness * vigour_factor(p.tag) * light);
            if p.age >= pr.maturity && pr.seeds > 0.0 {
                let e = pr.seeds * p.fitness * light;
                let whole = e.floor();
                *seeds = whole as u32 + u32::from(g.random::<f32>() < e - whole);
            }
        });
}

/// What sowing a step's seeds needs: every parent keeps `keep` of its seeds.
struct Sowing<'a> {
    terrain: &'a Terrain,
    species: &'a [Species],
    params: &'a [Params],
    keep: f32,
    seed: u64,
    step: u32,
}

impl Sowing<'_> {
    /// The step's seedlings, in parent order, sown in parallel chunks.
    fn seedlings(&self, plants: &[SimPlant], seed_counts: &[u32]) -> Vec<SimPlant> {
        let chunks: Vec<Vec<SimPlant>> = plants
            .par_chunks(CHUNK)
            .zip(seed_counts.par_chunks(CHUNK))
            .enumerate()
            .map(|(c, (ps, counts))| {
                let mut out = Vec::new();
                for (k, (p, &count)) in ps.iter().zip(counts).enumerate() {
                    if count == 0 {
                        continue;
                    }
                    let i = c * CHUNK + k;
                    sow(
                        self.terrain,
                        self.species,
                        self.params,
                        p,
                        count,
                        self.keep,
                        self.seed,
                        self.step,
                        i,
                        &mut out,
                    );
                }
                out
            })
            .collect();
        let len = chunks.iter().map(Vec::len).sum();
        let mut seedlings = Vec::with_capacity(len);
        for c in &chunks {
            seedlings.extend_from_slice(c);
        }
        seedlings
    }
}

/// `a` (index `ia`, vigour `va`) dominates `b`: higher vigour, then larger,
/// then the larger random tag, then the lower index.
#[inline]
fn beats(a: &SimPlant, ia: usize, va: f32, b: &SimPlant, ib: usize, vb: f32) -> bool {
    if va != vb {
        return va > vb;
    }
    if a.r != b.r {
        return a.r > b.r;
    }
    if a.tag != b.tag {
        return a.tag > b.tag;
    }
    ia < ib
}

/// Disperses `count` seeds of parent `p` (index `i`) into `out`.
#[allow(clippy::too_many_arguments)]
#[inline]
fn sow(
    terrain: &Terrain,
    species: &[Species],
    params: &[Params],
    p: &SimPlant,
    count: u32,
    keep: f32,
    seed: u64,
    step: u32,
    i: usize,
    out: &mut Vec<SimPlant>,
) {
    let s = p.species as usize;
    let pr = &params[s];
    let sp = &species[s];
    let mut g = rng(key(seed, STREAM_SEED, step as u64, i as u64));
    // Thin to the cap first, so the loop never runs over seeds that are
    // not sown (a million plants of 10^4 seeds each would take hours).
    let e = count as f32 * keep;
    let whole = e.floor();
    let count = whole as u32 + u32::from(g.random::<f32>() < e - whole);
    for _ in 0..count {
        // Draw every number whether or not the seed survives, so one seed's
        // fate never shifts the next seed's randomness.
        let u_r: f32 = g.random();
        let angle: f32 = g.random::<f32>() * std::f32::consts::TAU;
        let u_est: f32 = g.random();
        let u_life: f32 = g.random();
        let tag = g.next_u32();
        // Rayleigh radius: the 2D Gaussian kernel with sigma = dispersal.
        let d = pr.dispersal * (-2.0 * (1.0 - u_r).ln()).sqrt();
        let off = Vec2::from_angle(angle) * d;
        let (x, z) = (p.x + off.x, p.z + off.y);
        if !terrain.contains(x, z) {
            continue;
        }
        let f = suitability(terrain, sp, x, z);
        if !(f > 0.0 && u_est < f) {
            continue;
        }
        out.push(SimPlant {
            x,
            z,
            r: pr.r0,
            age: 0.0,
            fitness: f,
            lifespan: pr.lifespan * (0.75 + 0.5 * u_life),
            tag,
            species: p.species,
            _pad: 0,
        });
    }
}

/// Appends a stats row for the living plants (`r > 0`).
fn record(stats: &mut Stats, step: u32, plants: &[SimPlant], n_species: usize) {
    let mut count = vec![0u64; n_species];
    let mut sum = vec![0.0f64; n_species];
    let mut sum3 = vec![0.0f64; n_species];
    for p in plants.iter().filter(|p| p.r > 0.0) {
        count[p.species as usize] += 1;
        sum[p.species as usize] += p.r as f64;
        sum3[p.species as usize] += (p.r as f64).powi(3);
    }
    let mean = |sum: &[f64]| {
        count
            .iter()
            .zip(sum)
            .map(|(&c, &s)| if c > 0 { (s / c as f64) as f32 } else { 0.0 })
            .collect::<Vec<_>>()
    };
    stats.push(step, &count, &mean(&sum), &mean(&sum3));
}
