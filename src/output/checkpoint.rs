//! Checkpoints: the finished blocks of an interrupted render, kept beside
//! its output so that the same command, run again, renders only what is
//! missing and writes the same bytes.
//!
//! The checkpoint of `out.png` is the folder `out.png.checkpoint/`. It
//! holds chunk files `blocks-NNNNNN.bin`, each written atomically (a
//! temporary, then a rename) with the blocks finished since the previous
//! one, so a process killed at any moment leaves whole chunks only. A chunk
//! is, little-endian: the magic `SYLVCKPT`, u32 version 1, the key (u32
//! length, UTF-8: everything that decides the pixels: scene hash, options,
//! seed, frame, size, samples, region), u32 block count, then per block
//! `x0 y0 x1 y1` (u32), a kind byte (0 finished: R G B, albedo, normal,
//! depth as f32 per pixel; 1 sums: nine i128 per pixel; 2 sums and an f32
//! depth) and the pixels. A chunk with another key is ignored. The folder
//! is removed once the outputs are written.

use super::partial::{Finished, PixelSum, Pixels};
use glam::Vec3;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

const MAGIC: &[u8; 8] = b"SYLVCKPT";
const VERSION: u32 = 1;

/// A finished block: `[x0, y0, x1, y1]` and its pixels.
pub type SavedBlock = ([u32; 4], Pixels);

/// The checkpoint folder of an output.
pub fn folder_for(output: &Path) -> PathBuf {
    let mut name = output.file_name().unwrap_or_default().to_os_string();
    name.push(".checkpoint");
    output.with_file_name(name)
}

/// Collects finished blocks and writes them in chunks at most every
/// `interval` (every block when it is zero).
pub struct CheckpointWriter {
    folder: PathBuf,
    key: String,
    interval: Duration,
    state: Mutex<Pending>,
}

struct Pending {
    blocks: Vec<SavedBlock>,
    since: Instant,
    next_chunk: u32,
    error: Option<std::io::Error>,
}

impl CheckpointWriter {
    /// A writer into `folder` (created with its first chunk, so a run
    /// stopped before one leaves no folder), numbering chunks after the
    /// ones already there.
    pub fn new(folder: PathBuf, key: String, interval: Duration) -> std::io::Result<Self> {
        let next_chunk = chunk_files(&folder)?
            .iter()
            .filter_map(|p| chunk_number(p))
            .max()
            .map_or(0, |n| n + 1);
        Ok(CheckpointWriter {
            folder,
            key,
            interval,
            state: Mutex::new(Pending {
                blocks: Vec::new(),
                since: Instant::now(),
                next_chunk,
                error: None,
            }),
        })
    }

    /// Adds a finished block; writes a chunk when the interval has passed.
    pub fn add(&self, block: SavedBlock) {
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        s.blocks.push(block);
        if s.since.elapsed() >= self.interval {
            self.write_pending(&mut s);
        }
    }

    /// Writes what is pending; returns the first write error, if any.
    pub fn flush(&self) -> std::io::Result<()> {
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        self.write_pending(&mut s);
        s.error.take().map_or(Ok(()), Err)
    }

    fn write_pending(&self, s: &mut Pending) {
        s.since = Instant::now();
        if s.blocks.is_empty() || s.error.is_some() {
            return;
        }
        let bytes = encode(&self.key, &s.blocks);
        let path = self.folder.join(format!("blocks-{:06}.bin", s.next_chunk));
        let written =
            std::fs::create_dir_all(&self.folder).and_then(|()| super::write_atomic(&path, &bytes));
        match written {
            Ok(()) => {
                s.blocks.clear();
                s.next_chunk += 1;
            }
            Err(e) => s.error = Some(e),
        }
    }

    /// Removes the checkpoint (after the outputs are written).
    pub fn remove(self) -> std::io::Result<()> {
        remove(&self.folder)
    }
}

/// Removes a checkpoint folder and its chunks.
pub fn remove(folder: &Path) -> std::io::Result<()> {
    match std::fs::remove_dir_all(folder) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    }
}

/// The blocks of the chunks in `folder` written under `key`, and the
/// number of chunks skipped for another key or a damaged body.
pub fn load(folder: &Path, key: &str) -> (Vec<SavedBlock>, usize) {
    let mut blocks = Vec::new();
    let mut skipped = 0;
    for path in chunk_files(folder).unwrap_or_default() {
        match crate::input::read(&path)
            .ok()
            .and_then(|bytes| decode(&bytes, key))
        {
            Some(b) => blocks.extend(b),
            None => skipped += 1,
        }
    }
    (blocks, skipped)
}

fn chunk_number(p: &Path) -> Option<u32> {
    let name = p.file_name()?.to_str()?;
    name.strip_prefix("blocks-")?
        .strip_suffix(".bin")?
        .parse()
        .ok()
}

fn chunk_files(folder: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = match std::fs::read_dir(folder) {
        Ok(dir) => dir
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| chunk_number(p).is_some())
            .collect(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(e),
    };
    files.sort();
    Ok(files)
}

fn encode(key: &str, blocks: &[SavedBlock]) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend_from_slice(MAGIC);
    let u32s = |out: &mut Vec<u8>, v: u32| out.extend_from_slice(&v.to_le_bytes());
    u32s(&mut out, VERSION);
    u32s(&mut out, key.len() as u32);
    out.extend_from_slice(key.as_bytes());
    u32s(&mut out, blocks.len() as u32);
    for (region, pixels) in blocks {
        for v in region {
            u32s(&mut out, *v);
        }
        let f32s = |out: &mut Vec<u8>, v: f32| out.extend_from_slice(&v.to_le_bytes());
        match pixels {
            Pixels::Finished(f) => {
                out.push(0);
                for i in 0..f.color.len() {
                    for v in [f.color[i], f.albedo[i], f.normal[i]] {
                        v.to_array().iter().for_each(|c| f32s(&mut out, *c));
                    }
                    f32s(&mut out, f.depth[i]);
                }
            }
            Pixels::Sums { sums, depth } => {
                out.push(if depth.is_empty() { 1 } else { 2 });
                for (i, s) in sums.iter().enumerate() {
                    for c in s.channels() {
                        out.write_all(&c.to_le_bytes()).ok();
                    }
                    if let Some(d) = depth.get(i) {
                        f32s(&mut out, *d);
                    }
                }
            }
        }
    }
    out
}

/// A little-endian reader over a chunk's bytes.
struct Reader<'a>(&'a [u8]);

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Option<&[u8]> {
        if self.0.len() < n {
            return None;
        }
        let (a, b) = self.0.split_at(n);
        self.0 = b;
        Some(a)
    }
    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }
    fn f32(&mut self) -> Option<f32> {
        Some(f32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }
    fn vec3(&mut self) -> Option<Vec3> {
        Some(Vec3::new(self.f32()?, self.f32()?, self.f32()?))
    }
    fn i128(&mut self) -> Option<i128> {
        Some(i128::from_le_bytes(self.take(16)?.try_into().ok()?))
    }
}

fn decode(bytes: &[u8], key: &str) -> Option<Vec<SavedBlock>> {
    let mut r = Reader(bytes);
    if r.take(8)? != MAGIC || r.u32()? != VERSION {
        return None;
    }
    let len = r.u32()? as usize;
    if r.take(len)? != key.as_bytes() {
        return None;
    }
    let count = r.u32()?;
    let mut blocks = Vec::new();
    for _ in 0..count {
        let region = [r.u32()?, r.u32()?, r.u32()?, r.u32()?];
        let [x0, y0, x1, y1] = region;
        if x0 >= x1 || y0 >= y1 {
            return None;
        }
        let n = (x1 - x0) as usize * (y1 - y0) as usize;
        let kind = r.take(1)?[0];
        let per_pixel = match kind {
            0 => 40,
            1 => 144,
            2 => 148,
            _ => return None,
        };
        // Bounded by the bytes there: a damaged count cannot allocate more.
        if r.0.len() < n.checked_mul(per_pixel)? {
            return None;
        }
        let pixels = if kind == 0 {
            let mut f = Finished::default();
            for _ in 0..n {
                f.color.push(r.vec3()?);
                f.albedo.push(r.vec3()?);
                f.normal.push(r.vec3()?);
                f.depth.push(r.f32()?);
            }
            Pixels::Finished(f)
        } else {
            let (mut sums, mut depth) = (Vec::with_capacity(n), Vec::new());
            for _ in 0..n {
                let mut c = [0i128; 9];
                for v in &mut c {
                    *v = r.i128()?;
                }
                sums.push(PixelSum::from_channels(c));
                if kind == 2 {
                    depth.push(r.f32()?);
                }
            }
            Pixels::Sums { sums, depth }
        };
        blocks.push((region, pixels));
    }
    r.0.is_empty().then_some(blocks)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_round_trip_and_other_keys_are_ignored() {
        let dir = std::env::temp_dir().join(format!("sylva-ckpt-{}", std::process::id()));
        let folder = folder_for(&dir.join("out.png"));
        let finished = Pixels::Finished(Finished {
            color: vec![Vec3::new(1.0, 2.0, 3.0); 2],
            albedo: vec![Vec3::splat(0.5); 2],
            normal: vec![Vec3::Y; 2],
            depth: vec![1.5, f32::INFINITY],
        });
        let sums = Pixels::Sums {
            sums: vec![PixelSum::from_channels([-7, 1 << 100, 3, 4, 5, 6, 7, 8, 9])],
            depth: vec![2.0],
        };
        let w = CheckpointWriter::new(folder.clone(), "key".into(), Duration::ZERO).unwrap();
        w.add(([0, 0, 2, 1], finished.clone()));
        w.add(([2, 0, 3, 1], sums.clone()));
        w.flush().unwrap();
        let (blocks, skipped) = load(&folder, "key");
        assert_eq!(skipped, 0);
        assert_eq!(blocks, vec![([0, 0, 2, 1], finished), ([2, 0, 3, 1], sums)]);
        let (other, skipped) = load(&folder, "another key");
        assert!(other.is_empty());
        assert_eq!(skipped, 2);
        w.remove().unwrap();
        assert!(!folder.exists());
        std::fs::remove_dir_all(&dir).ok();
    }
}
