//! Direct placement: Poisson-disk and clustered point processes, thinned by
//! density maps and the species' preference curves.
//!
//! **Poisson disk** (`mode = "poisson"`): each species gets a Poisson-disk
//! set with its own `min_distance` over the whole terrain, independently of
//! the other species (grass grows under trees). The set is built by
//! grid-based dart throwing (after Dunbar and Humphreys 2006, with the
//! phase-parallel scheme of Wei 2008): a grid of cells `d / sqrt(2)` wide
//! holds at most one point each; in each pass every empty cell throws one
//! dart, uniform in the cell, kept if no point lies within `d` (only the
//! 5x5 neighbourhood can). Cells are grouped in tiles of 16x16 and tiles in
//! four colours like a 2x2 checkerboard: tiles of one colour are at least a
//! tile apart, so they fill in parallel without ever reading a cell another
//! thread writes, and each tile runs all its passes before the next colour
//! starts. A dart's position is a hash of (seed, species, cell, pass), so
//! the set is identical for any number of threads.
//!
//! The set is then thinned: a point survives with probability
//! `density_map * species.density_map * suitability`, which keeps the
//! minimum distance and makes the density proportional to that product.
//! Plants get a random age in `[0.25, 1] x lifespan` and the size their
//! growth curve gives at that age and site.
//!
//! **Clustered** (`mode = "clustered"`): cluster centres form a Poisson
//! process (`parents_per_hectare`) over the terrain grown by the cluster
//! reach (so edges are not thinner); each has a Poisson number of plants
//! (mean `plants_per_cluster`) offset by a Gaussian of standard deviation
//! `radius` (Thomas process) or uniformly in a disk of `radius` (Matern
//! cluster process), then thinned as above.

use std::f32::consts::SQRT_2;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

use glam::Vec2;
use rand::{Rng, RngExt};
use rayon::prelude::*;

use super::simulate::{SimPlant, check_inputs, finish, suitability};
use super::{
    ClusterKernel, EcosystemError, GreyMap, Plant, Progress, SimResult, SimulationDesc, Species,
    Stats, Terrain, ValidationError, Warning, key, mix64, rng, unit,
};

const TILE: usize = 16;
const EMPTY: u64 = u64::MAX;
/// Points per d^2 of a saturated dart-throwing set (packing about 0.55).
const SATURATION: f64 = 0.7;
/// Largest grid a species may allocate (8 bytes a cell: 2 GiB).
const MAX_CELLS: u64 = 1 << 28;
/// Most candidate plants a cluster process may generate before thinning.
const MAX_CANDIDATES: f64 = 2.0e9;

const STREAM_DART: u64 = 11;
const STREAM_THIN: u64 = 12;
const STREAM_CLUSTER: u64 = 13;
const STREAM_CANOPY: u64 = 14;

#[inline]
fn pack(p: Vec2) -> u64 {
    ((p.x.to_bits() as u64) << 32) | p.y.to_bits() as u64
}

#[inline]
fn unpack(v: u64) -> Vec2 {
    Vec2::new(f32::from_bits((v >> 32) as u32), f32::from_bits(v as u32))
}

/// A Poisson-disk set with minimum distance `d` over `[lo, hi]`
/// (see the module docs), in row-major cell order.
pub fn poisson_disk(lo: Vec2, hi: Vec2, d: f32, seed: u64, passes: u32) -> Vec<Vec2> {
    let ext = hi - lo;
    if !(d > 0.0 && ext.x > 0.0 && ext.y > 0.0) {
        return Vec::new();
    }
    let c = d / SQRT_2;
    let nx = ((ext.x / c).ceil() as usize).max(1);
    let nz = ((ext.y / c).ceil() as usize).max(1);
    let cells: Vec<AtomicU64> = (0..nx * nz)
        .into_par_iter()
        .map(|_| AtomicU64::new(EMPTY))
        .collect();
    let (tx, tz) = (nx.div_ceil(TILE), nz.div_ceil(TILE));
    let d2 = d * d;
    for colour in 0..4 {
        let (ax, az) = (colour & 1, colour >> 1);
        let tiles: Vec<(usize, usize)> = (0..tz)
            .filter(|t| t % 2 == az)
            .flat_map(|j| (0..tx).filter(|t| t % 2 == ax).map(move |i| (i, j)))
            .collect();
        tiles.par_iter().for_each(|&(ti, tj)| {
            let (x0, x1) = (ti * TILE, ((ti + 1) * TILE).min(nx));
            let (z0, z1) = (tj * TILE, ((tj + 1) * TILE).min(nz));
            for pass in 0..passes {
                for cz in z0..z1 {
                    for cx in x0..x1 {
                        let idx = cz * nx + cx;
                        if cells[idx].load(Relaxed) != EMPTY {
                            continue;
                        }
                        let h = key(seed, STREAM_DART, idx as u64, pass as u64);
                        let p = lo + c * Vec2::new(cx as f32 + unit(h), cz as f32 + unit(h << 24));
                        if p.x > hi.x || p.y > hi.y {
                            continue;
                        }
                        if free(&cells, nx, nz, cx, cz, p, d2) {
                            cells[idx].store(pack(p), Relaxed);
                        }
                    }
                }
            }
        });
    }
    cells
        .par_chunks(nx)
        .flat_map_iter(|row| {
            row.iter()
                .map(|v| v.load(Relaxed))
                .filter(|&v| v != EMPTY)
                .map(unpack)
        })
        .collect()
}

/// No stored point within `sqrt(d2)` of `p` (cell `(cx, cz)`).
#[inline]
fn free(cells: &[AtomicU64], nx: usize, nz: usize, cx: usize, cz: usize, p: Vec2, d2: f32) -> bool {
    let (cx, cz) = (cx as isize, cz as isize);
    for dz in -2..=2isize {
        let z = cz + dz;
        if z < 0 || z >= nz as isize {
            continue;
        }
        for dx in -2..=2isize {
            let x = cx + dx;
            // Corner cells are at least d away.
            if x < 0 || x >= nx as isize || (dx.abs() == 2 && dz.abs() == 2) {
                continue;
            }
            let v = cells[z as usize * nx + x as usize].load(Relaxed);
            if v != EMPTY && unpack(v).distance_squared(p) < d2 {
                return false;
            }
        }
    }
    true
}

/// Probability of keeping a point: maps times suitability.
#[inline]
fn keep_probability(terrain: &Terrain, sp: &Species, global: Option<&GreyMap>, p: Vec2) -> f32 {
    let (u, v) = terrain.uv(p.x, p.y);
    let m = global.map_or(1.0, |g| g.sample(u, v))
        * sp.density.as_ref().map_or(1.0, |g| g.sample(u, v));
    if m <= 0.0 {
        return 0.0;
    }
    m * suitability(terrain, sp, p.x, p.y)
}

/// Mean keep probability over a 64x64 lattice: to estimate counts up front.
fn mean_keep(terrain: &Terrain, sp: &Species, global: Option<&GreyMap>) -> f64 {
    let lo = terrain.min_corner();
    let mut sum = 0.0;
    for j in 0..64 {
        for i in 0..64 {
            let p = lo + terrain.size * Vec2::new((i as f32 + 0.5) / 64.0, (j as f32 + 0.5) / 64.0);
            sum += keep_probability(terrain, sp, global, p) as f64;
        }
    }
    sum / 4096.0
}

/// A plant of species `s` at `p` with a random age; `None` if thinned away.
#[inline]
fn place(
    terrain: &Terrain,
    species: &[Species],
    s: usize,
    global: Option<&GreyMap>,
    p: Vec2,
    h: u64,
) -> Option<Plant> {
    let sp = &species[s];
    if !terrain.contains(p.x, p.y) {
        return None;
    }
    let keep = keep_probability(terrain, sp, global, p);
    if !(keep > 0.0 && unit(h) < keep) {
        return None;
    }
    let e = &sp.ecology;
    let fitness = suitability(terrain, sp, p.x, p.y);
    let h2 = mix64(h);
    let age = e.lifespan * (0.25 + 0.75 * unit(h2));
    let r = e.grow(e.seedling_radius(), age, fitness);
    let sim = SimPlant {
        x: p.x,
        z: p.y,
        r,
        age,
        fitness,
        lifespan: e.lifespan,
        tag: (mix64(h2) >> 32) as u32,
        species: s as u16,
        _pad: 0,
    };
    Some(finish(terrain, sp, &sim))
}

fn too_many(name: &str, estimate: f64, max: u64) -> EcosystemError {
    ValidationError::new(
        "simulation.max_plants",
        format!(
            "species '{name}' would place about {estimate:.0} plants, more than max_plants = {max}; \
             raise max_plants or the species' min_distance"
        ),
    )
    .into()
}

/// Poisson-disk placement of every species (see the module docs).
pub fn poisson(
    terrain: &Terrain,
    species: &[Species],
    sim: &SimulationDesc,
    global: Option<&GreyMap>,
    mut progress: impl FnMut(Progress),
) -> Result<SimResult, EcosystemError> {
    let warnings = check_inputs(terrain, species, sim)?;
    let mut plants = Vec::new();
    let sampler = DiskSampler {
        terrain,
        species,
        sim,
        global,
    };
    for s in 0..species.len() {
        // The limits are checked even for a species without habitat.
        let placed = sampler.place(s, plants.len(), 1.0, |_, _| true)?;
        plants.extend_from_slice(&placed);
        progress(Progress {
            done: s as u64 + 1,
            total: species.len() as u64,
            plants: plants.len() as u64,
        });
    }
    Ok(placed_result(plants, sim, species, warnings))
}

/// Places the ground-cover species `cover` (indices into `species`) by
/// Poisson-disk sampling in the gaps of the plants already in `result`:
/// a point under one of their crowns survives with probability
/// `shade_tolerance` (a [`Canopy`] raster holds the crowns). Meadows thus
/// fill the clearings the simulation leaves, the ground above the tree
/// line and along the forest's edges, and thin out beneath it.
pub fn ground_cover(
    terrain: &Terrain,
    species: &[Species],
    cover: &[usize],
    sim: &SimulationDesc,
    global: Option<&GreyMap>,
    result: &mut SimResult,
) -> Result<(), EcosystemError> {
    let canopy = Canopy::of(terrain, species, &result.plants);
    let sampler = DiskSampler {
        terrain,
        species,
        sim,
        global,
    };
    for &s in cover {
        let sp = &species[s];
        if !super::simulate::has_habitat(terrain, sp) {
            result.warnings.push(Warning::NoHabitat {
                species: sp.name.clone(),
            });
            continue;
        }
        let tolerance = sp.ecology.shade_tolerance;
        let open = 1.0 - canopy.fraction() * (1.0 - tolerance as f64);
        let placed = sampler.place(s, result.plants.len(), open, |p, h| {
            !canopy.covered(p) || unit(h) < tolerance
        })?;
        result.plants.extend_from_slice(&placed);
    }
    if result.plants.len() as u64 > sim.max_plants {
        result.plants.truncate(sim.max_plants as usize);
        result.warnings.push(Warning::CapReached {
            step: 0,
            max_plants: sim.max_plants,
        });
    }
    Ok(())
}

/// One species' Poisson-disk set over the terrain, thinned.
struct DiskSampler<'a> {
    terrain: &'a Terrain,
    species: &'a [Species],
    sim: &'a SimulationDesc,
    global: Option<&'a GreyMap>,
}

impl DiskSampler<'_> {
    /// The plants of species `s` (`already` placed before them count
    /// against `max_plants`): points of its Poisson-disk set that `keep`
    /// (given the point and a hash; it keeps about `kept` of them) and the
    /// maps and suitability accept.
    fn place(
        &self,
        s: usize,
        already: usize,
        kept: f64,
        keep: impl Fn(Vec2, u64) -> bool + Sync,
    ) -> Result<Vec<Plant>, EcosystemError> {
        let (terrain, sim, sp) = (self.terrain, self.sim, &self.species[s]);
        let lo = terrain.min_corner();
        let hi = lo + terrain.size;
        let area = (terrain.size.x * terrain.size.y) as f64;
        let d = sp.ecology.min_distance();
        let cells = area / (d as f64 * d as f64 / 2.0);
        let estimate =
            SATURATION * area / (d as f64 * d as f64) * mean_keep(terrain, sp, self.global) * kept;
        if cells > MAX_CELLS as f64 {
            return Err(ValidationError::new(
                format!("species[{s}].ecology.min_distance"),
                format!(
                    "species '{}': min_distance = {d} m over this terrain needs about {cells:.0} \
                     sampling cells, more than the {MAX_CELLS} Poisson-disk sampling allows; \
                     raise min_distance",
                    sp.name
                ),
            )
            .into());
        }
        if already as f64 + estimate > sim.max_plants as f64 * 1.05 {
            return Err(too_many(&sp.name, estimate, sim.max_plants));
        }
        if !super::simulate::has_habitat(terrain, sp) {
            return Ok(Vec::new());
        }
        let seed = mix64(sim.seed ^ ((s as u64) << 48));
        let points = poisson_disk(lo, hi, d, seed, sim.poisson_passes);
        Ok(points
            .par_iter()
            .enumerate()
            .with_min_len(4096)
            .filter_map(|(k, &p)| {
                let h = key(sim.seed, STREAM_THIN, s as u64, k as u64);
                if !keep(p, mix64(h ^ STREAM_CANOPY)) {
                    return None;
                }
                place(terrain, self.species, s, self.global, p, h)
            })
            .collect())
    }
}

/// The ground under the crowns of a set of plants, rasterised: a bit per
/// cell of at least 0.25 m (at most 4096 cells a side).
pub struct Canopy {
    lo: Vec2,
    cell: Vec2,
    nx: usize,
    nz: usize,
    covered: Vec<bool>,
}

impl Canopy {
    /// Largest raster side, in cells.
    const MAX_SIDE: usize = 4096;

    /// The crowns of `plants` (discs of `scale * max_radius` about their
    /// positions) over `terrain`.
    pub fn of(terrain: &Terrain, species: &[Species], plants: &[Plant]) -> Self {
        let lo = terrain.min_corner();
        let side = |e: f32| ((e / 0.25).ceil() as usize).clamp(1, Self::MAX_SIDE);
        let (nx, nz) = (side(terrain.size.x), side(terrain.size.y));
        let cell = terrain.size / Vec2::new(nx as f32, nz as f32);
        let mut covered = vec![false; nx * nz];
        for p in plants {
            let r = p.scale * species[p.species as usize].ecology.max_radius;
            let c = Vec2::new(p.position.x, p.position.z);
            let a = ((c - Vec2::splat(r) - lo) / cell).floor().max(Vec2::ZERO);
            let b = ((c + Vec2::splat(r) - lo) / cell)
                .ceil()
                .min(Vec2::new(nx as f32, nz as f32));
            for j in a.y as usize..b.y as usize {
                for i in a.x as usize..b.x as usize {
                    let centre = lo + cell * Vec2::new(i as f32 + 0.5, j as f32 + 0.5);
                    if centre.distance_squared(c) <= r * r {
                        covered[j * nx + i] = true;
                    }
                }
            }
        }
        Self {
            lo,
            cell,
            nx,
            nz,
            covered,
        }
    }

    /// The fraction of the terrain under crowns.
    pub fn fraction(&self) -> f64 {
        let n = self.covered.par_iter().filter(|&&c| c).count();
        n as f64 / self.covered.len() as f64
    }

    /// Whether `p` lies under a crown (the cell holding it).
    #[inline]
    pub fn covered(&self, p: Vec2) -> bool {
        let q = ((p - self.lo) / self.cell).floor();
        if q.x < 0.0 || q.y < 0.0 {
            return false;
        }
        let (i, j) = (q.x as usize, q.y as usize);
        i < self.nx && j < self.nz && self.covered[j * self.nx + i]
    }
}

/// The result of a direct placement: plants capped at `max_plants` (with a
/// warning when that cut), no per-step statistics.
fn placed_result(
    mut plants: Vec<Plant>,
    sim: &SimulationDesc,
    species: &[Species],
    mut warnings: Vec<Warning>,
) -> SimResult {
    if plants.len() as u64 > sim.max_plants {
        plants.truncate(sim.max_plants as usize);
        warnings.push(Warning::CapReached {
            step: 0,
            max_plants: sim.max_plants,
        });
    }
    SimResult {
        plants,
        stats: Stats::new(species.iter().map(|s| s.name.clone()).collect()),
        warnings,
    }
}

/// A Poisson-distributed count with mean `lambda` (Knuth below 30, a
/// rounded normal above).
fn poisson_count(g: &mut impl Rng, lambda: f64) -> u64 {
    if lambda <= 0.0 {
        0
    } else if lambda < 30.0 {
        let l = (-lambda).exp();
        let mut k = 0;
        let mut p = 1.0;
        loop {
            p *= g.random::<f64>();
            if p <= l {
                return k;
            }
            k += 1;
        }
    } else {
        let n = (-2.0 * (1.0 - g.random::<f64>()).ln()).sqrt()
            * (std::f64::consts::TAU * g.random::<f64>()).cos();
        (lambda + lambda.sqrt() * n).round().max(0.0) as u64
    }
}

/// Clustered placement (Thomas or Matern cluster process).
pub fn clustered(
    terrain: &Terrain,
    species: &[Species],
    sim: &SimulationDesc,
    global: Option<&GreyMap>,
    mut progress: impl FnMut(Progress),
) -> Result<SimResult, EcosystemError> {
    let warnings = check_inputs(terrain, species, sim)?;
    let Some(cl) = &sim.cluster else {
        return Err(ValidationError::new(
            "simulation.cluster",
            "clustered placement needs a [simulation.cluster] table",
        )
        .into());
    };
    let mut plants = Vec::new();
    for (s, sp) in species.iter().enumerate() {
        let radius = cl.radius.unwrap_or_else(|| sp.ecology.dispersal());
        let reach = match cl.kernel {
            ClusterKernel::Thomas => 3.0 * radius,
            ClusterKernel::Matern => radius,
        };
        let lo = terrain.min_corner() - Vec2::splat(reach);
        let ext = terrain.size + Vec2::splat(2.0 * reach);
        let lambda = cl.parents_per_hectare as f64 * (ext.x as f64 * ext.y as f64) / 1.0e4;
        let estimate = lambda
            * cl.plants_per_cluster as f64
            * mean_keep(terrain, sp, global)
            * (terrain.size.x * terrain.size.y) as f64
            / (ext.x as f64 * ext.y as f64);
        if !estimate.is_finite() || plants.len() as f64 + estimate > sim.max_plants as f64 * 1.05 {
            return Err(too_many(&sp.name, estimate, sim.max_plants));
        }
        let candidates = lambda * cl.plants_per_cluster as f64;
        if candidates > MAX_CANDIDATES {
            return Err(ValidationError::new(
                "simulation.cluster",
                format!(
                    "species '{}': {candidates:.0} candidate plants before thinning is more than {MAX_CANDIDATES:.0}",
                    sp.name
                ),
            )
            .into());
        }
        if !warnings.contains(&Warning::NoHabitat {
            species: sp.name.clone(),
        }) {
            let mut g = rng(key(sim.seed, STREAM_CLUSTER, s as u64, u64::MAX));
            let parents = poisson_count(&mut g, lambda);
            let placed: Vec<Plant> = (0..parents as usize)
                .into_par_iter()
                .with_min_len(64)
                .flat_map_iter(|k| {
                    let mut g = rng(key(sim.seed, STREAM_CLUSTER, s as u64, k as u64));
                    let c = lo + ext * Vec2::new(g.random(), g.random());
                    let m = poisson_count(&mut g, cl.plants_per_cluster as f64);
                    let mut out = Vec::new();
                    for _ in 0..m {
                        let (u1, u2): (f32, f32) = (g.random(), g.random());
                        let h = g.next_u64();
                        let dist = match cl.kernel {
                            ClusterKernel::Thomas => radius * (-2.0 * (1.0 - u1).ln()).sqrt(),
                            ClusterKernel::Matern => radius * u1.sqrt(),
                        };
                        let p = c + Vec2::from_angle(u2 * std::f32::consts::TAU) * dist;
                        out.extend(place(terrain, species, s, global, p, h));
                    }
                    out
                })
                .collect();
            plants.extend_from_slice(&placed);
        }
        progress(Progress {
            done: s as u64 + 1,
            total: species.len() as u64,
            plants: plants.len() as u64,
        });
    }
    Ok(placed_result(plants, sim, species, warnings))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poisson_count_mean() {
        let mut g = rng(5);
        for lambda in [0.5, 4.0, 80.0] {
            let n = 20_000;
            let draws: Vec<u64> = (0..n).map(|_| poisson_count(&mut g, lambda)).collect();
            let mean = draws.iter().sum::<u64>() as f64 / n as f64;
            let var = draws
                .iter()
                .map(|&k| (k as f64 - mean).powi(2))
                .sum::<f64>()
                / (n - 1) as f64;
            // The mean within 5 standard errors; a Poisson's variance is its
            // mean (rounding lambda, or a Bernoulli at 0.5, fails here).
            assert!(
                (mean - lambda).abs() < 5.0 * (lambda / n as f64).sqrt(),
                "{lambda}: mean {mean}"
            );
            assert!(
                (var / lambda - 1.0).abs() < 0.05,
                "{lambda}: variance {var}"
            );
        }
    }
}
