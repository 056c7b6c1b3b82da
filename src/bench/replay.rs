//! Ray replay (`sylva trace`): a batch of rays from a file, traced against
//! a scene, one result per ray, so hits can be compared ray for ray with
//! another tracer's.
//!
//! **Ray file**: raw little-endian `f32`, six per ray, no header:
//!
//! ```text
//! ox oy oz dx dy dz   ox oy oz dx dy dz   ...      (24 bytes a ray)
//! ```
//!
//! The direction need not be unit length; distances are in its units
//! (`hit = o + t d`), over `t` in `[0, inf)`.
//!
//! **Hit file**: one little-endian `f32` per ray, in order. Closest hit:
//! the hit's `t`, `+inf` for a miss. Any hit (`--any-hit`): `1.0` when
//! something is hit, `+inf` for a miss (the any-hit query stops at the
//! first hit it finds, whose `t` is not the closest and not reported).
//!
//! A ray with a NaN or infinite component, or a zero direction, is
//! *invalid*: it is counted, reported, and written as a miss (`+inf`).
//!
//! ```
//! use sylva::bench::replay::{Mode, parse_rays, trace_rays};
//! use sylva::accel::TwoLevelBvh;
//! use sylva::geometry::Analytic;
//! use glam::Vec3;
//! let scene = TwoLevelBvh::build(vec![], vec![],
//!     vec![Analytic::Sphere { center: Vec3::new(0.0, 0.0, -5.0), radius: 1.0 }]);
//! let bytes: Vec<u8> = [0.0f32, 0.0, 0.0, 0.0, 0.0, -2.0, f32::NAN, 0.0, 0.0, 0.0, 0.0, 1.0]
//!     .iter().flat_map(|x| x.to_le_bytes()).collect();
//! let rays = parse_rays(&bytes);
//! let out = trace_rays(&scene, glam::DVec3::ZERO, &rays, Mode::Closest);
//! assert_eq!((out.hits, out.invalid), (1, 1));
//! assert!((out.t[0] - 2.0).abs() < 1e-5 && out.t[1] == f32::INFINITY);
//! ```

use std::io::Read;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use glam::{DVec3, Vec3A};
use rayon::prelude::*;

use super::BenchError;
use crate::accel::{Ray, TwoLevelBvh};

/// Bytes per ray in a ray file.
pub const RAY_BYTES: u64 = 24;
/// Rays read and traced per chunk (24 MiB of input).
pub const CHUNK_RAYS: usize = 1 << 20;

/// Closest hit or any hit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    Closest,
    Any,
    /// Closest hit, counting the work done ([`TraceOutput::counts`]):
    /// slower, for analysis.
    Counted,
}

/// Results of one batch.
#[derive(Clone, Debug, Default)]
pub struct TraceOutput {
    /// One value per ray (see the module docs).
    pub t: Vec<f32>,
    pub hits: u64,
    pub invalid: u64,
    /// Time spent tracing (not reading), with the sort of
    /// [`Order::Sorted`].
    pub trace_time: Duration,
    /// Nodes, triangles and instances visited, with [`Mode::Counted`].
    pub counts: crate::accel::TraversalCounts,
}

/// The rays of raw little-endian bytes (a multiple of 24 bytes; a
/// trailing partial ray is ignored, [`read_rays`] rejects it first).
pub fn parse_rays(bytes: &[u8]) -> Vec<[f32; 6]> {
    bytes
        .chunks_exact(RAY_BYTES as usize)
        .map(|c| {
            let mut r = [0f32; 6];
            for (k, v) in r.iter_mut().enumerate() {
                *v = f32::from_le_bytes([c[4 * k], c[4 * k + 1], c[4 * k + 2], c[4 * k + 3]]);
            }
            r
        })
        .collect()
}

/// Checks a ray file before any work: a regular file's size must be a
/// multiple of 24 bytes. Returns its ray count, or `None` for a pipe or a
/// device, whose rays are counted as they are read ([`trace_file`]).
pub fn check_ray_file(path: &Path) -> Result<Option<u64>, BenchError> {
    let meta = std::fs::metadata(path).map_err(|source| BenchError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    if !meta.is_file() {
        return Ok(None);
    }
    let len = meta.len();
    if len % RAY_BYTES != 0 {
        return Err(partial_ray(path, len));
    }
    Ok(Some(len / RAY_BYTES))
}

fn partial_ray(path: &Path, len: u64) -> BenchError {
    BenchError::Invalid {
        path: path.to_path_buf(),
        message: format!(
            "size {len} bytes is not a multiple of 24 (six little-endian f32 per ray); {} trailing bytes",
            len % RAY_BYTES
        ),
    }
}

/// A ray of the file, or None if it is invalid; its origin moved into the
/// frame of a world whose origin is at `origin` (`World::origin`).
#[inline]
fn to_ray(r: &[f32; 6], origin: DVec3) -> Option<Ray> {
    let o = (DVec3::new(r[0] as f64, r[1] as f64, r[2] as f64) - origin).as_vec3a();
    let d = Vec3A::new(r[3], r[4], r[5]);
    (o.is_finite() && d.is_finite() && d != Vec3A::ZERO).then(|| Ray::new(o, d, 0.0, f32::INFINITY))
}

/// The order a batch of rays is traced in. The answers are the same bits
/// either way, and come back in the given order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Order {
    /// One ray after another, as given (as Embree's `rtcIntersect1` loop
    /// traces them).
    Given,
    /// In the coherent order of [`crate::accel::ray_order`] (each chunk of
    /// a file, [`CHUNK_RAYS`], sorted as a whole), the sort timed with the
    /// tracing.
    Sorted,
}

/// Rays traced as one task in [`Order::Given`].
const TASK_RAYS: usize = 4096;

/// Traces a batch in parallel, in the given order.
pub fn trace_rays(
    scene: &TwoLevelBvh,
    origin: DVec3,
    rays: &[[f32; 6]],
    mode: Mode,
) -> TraceOutput {
    trace_rays_in(scene, origin, rays, mode, Order::Given)
}

/// Traces a batch in parallel, in `order`.
pub fn trace_rays_in(
    scene: &TwoLevelBvh,
    origin: DVec3,
    rays: &[[f32; 6]],
    mode: Mode,
    order: Order,
) -> TraceOutput {
    let start = Instant::now();
    let (t, tally) = match order {
        Order::Given => trace_parallel(scene, origin, rays, mode),
        Order::Sorted => {
            let sorted = crate::accel::ray_order::coherent_copy(rays, |r| {
                (Vec3A::new(r[0], r[1], r[2]), Vec3A::new(r[3], r[4], r[5]))
            });
            match sorted {
                None => trace_parallel(scene, origin, rays, mode),
                Some(sorted) => {
                    let (sorted_t, tally) = trace_parallel(scene, origin, &sorted, mode);
                    let mut t = vec![f32::INFINITY; rays.len()];
                    for (&(_, i), &v) in sorted.iter().zip(&sorted_t) {
                        t[i as usize] = v;
                    }
                    (t, tally)
                }
            }
        }
    };
    TraceOutput {
        t,
        hits: tally.hits,
        invalid: tally.invalid,
        counts: tally.counts,
        trace_time: start.elapsed(),
    }
}

/// Traces `rays` in parallel runs of [`TASK_RAYS`], each one ray after
/// another: the answers in order, and the tally.
fn trace_parallel<R: FileRay>(
    scene: &TwoLevelBvh,
    origin: DVec3,
    rays: &[R],
    mode: Mode,
) -> (Vec<f32>, Tally) {
    let mut t = vec![f32::INFINITY; rays.len()];
    let tally = t
        .par_chunks_mut(TASK_RAYS)
        .zip(rays.par_chunks(TASK_RAYS))
        .map(|(out, rays)| trace_serial(scene, origin, rays, mode, out))
        .reduce(Tally::default, Tally::add);
    (t, tally)
}

/// A ray of a file, alone or with its index (as sorted).
trait FileRay: Sync {
    fn ray(&self) -> &[f32; 6];
}

impl FileRay for [f32; 6] {
    #[inline]
    fn ray(&self) -> &[f32; 6] {
        self
    }
}

impl FileRay for ([f32; 6], u32) {
    #[inline]
    fn ray(&self) -> &[f32; 6] {
        &self.0
    }
}

/// What a run of rays found.
#[derive(Default)]
struct Tally {
    hits: u64,
    invalid: u64,
    counts: crate::accel::TraversalCounts,
}

impl Tally {
    fn add(mut self, o: Tally) -> Tally {
        self.hits += o.hits;
        self.invalid += o.invalid;
        self.counts.add(&o.counts);
        self
    }
}

/// Traces `rays` one after another, their answers to `out`.
fn trace_serial<R: FileRay>(
    scene: &TwoLevelBvh,
    origin: DVec3,
    rays: &[R],
    mode: Mode,
    out: &mut [f32],
) -> Tally {
    let mut tally = Tally::default();
    for (o, r) in out.iter_mut().zip(rays) {
        let Some(ray) = to_ray(r.ray(), origin) else {
            tally.invalid += 1;
            continue;
        };
        let closest = |h: crate::accel::Hit| h.is_hit().then_some(h.t);
        let t = match mode {
            Mode::Closest => closest(scene.intersect(&ray)),
            Mode::Any => scene.occluded(&ray).then_some(1.0),
            Mode::Counted => closest(scene.intersect_counted(&ray, &mut tally.counts)),
        };
        if let Some(t) = t {
            *o = t;
            tally.hits += 1;
        }
    }
    tally
}

/// Reads a ray file in chunks of [`CHUNK_RAYS`] and traces each chunk, so
/// memory holds one chunk of rays plus one `f32` per ray. The file is read
/// to its end, so a pipe works too (at most [`crate::input::STREAM_LIMIT`]
/// bytes of it); a trailing partial ray is an error. Rays are in the scene
/// file's coordinates, moved by `origin` into the world's. With
/// [`Order::Sorted`] a chunk's sorted copy (28 bytes a ray) is held beside it.
pub fn trace_file(
    scene: &TwoLevelBvh,
    origin: DVec3,
    path: &Path,
    mode: Mode,
    order: Order,
) -> Result<TraceOutput, BenchError> {
    let io = |source| BenchError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let size = check_ray_file(path)?;
    let limit = size.map_or(crate::input::STREAM_LIMIT, |n| n * RAY_BYTES);
    let mut reader = file.take(limit + 1);
    let mut out = TraceOutput {
        t: Vec::with_capacity(size.unwrap_or(0) as usize),
        ..TraceOutput::default()
    };
    let mut buf = vec![0u8; CHUNK_RAYS * RAY_BYTES as usize];
    let mut total = 0u64;
    loop {
        let n = fill(&mut reader, &mut buf).map_err(io)?;
        total += n as u64;
        if total > limit {
            return Err(BenchError::Invalid {
                path: path.to_path_buf(),
                message: format!("more than {limit} bytes of rays"),
            });
        }
        let rays = parse_rays(&buf[..n]);
        let part = trace_rays_in(scene, origin, &rays, mode, order);
        out.t.extend_from_slice(&part.t);
        out.hits += part.hits;
        out.invalid += part.invalid;
        out.trace_time += part.trace_time;
        out.counts.add(&part.counts);
        if n < buf.len() {
            break;
        }
    }
    if !total.is_multiple_of(RAY_BYTES) {
        return Err(partial_ray(path, total));
    }
    Ok(out)
}

/// Reads until `buf` is full or the input ends; returns the bytes read.
fn fill(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// Writes one little-endian `f32` per ray, atomically.
pub fn write_hits(path: &Path, t: &[f32]) -> Result<(), BenchError> {
    crate::output::write_atomic_with(path, |w| {
        use std::io::Write;
        for chunk in t.chunks(1 << 16) {
            let bytes: Vec<u8> = chunk.iter().flat_map(|x| x.to_le_bytes()).collect();
            w.write_all(&bytes)?;
        }
        Ok(())
    })
    .map_err(|source| BenchError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes rays as a ray file (`sylva rays`, tests), atomically, a chunk
/// at a time.
pub fn write_rays(path: &Path, rays: &[[f32; 6]]) -> Result<(), BenchError> {
    crate::output::write_atomic_with(path, |w| {
        use std::io::Write;
        for chunk in rays.chunks(1 << 14) {
            let bytes: Vec<u8> = chunk
                .iter()
                .flat_map(|r| r.iter().flat_map(|x| x.to_le_bytes()))
                .collect();
            w.write_all(&bytes)?;
        }
        Ok(())
    })
    .map_err(|source| BenchError::Io {
        path: PathBuf::from(path),
        source,
    })
}
