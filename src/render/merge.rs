//! Merging parts of a render (rectangles and sample ranges, see
//! [`super::region`]) into the whole image, as `sylva merge` does.
//!
//! The parts must belong together (one scene hash, options, seed, frame,
//! size and sample count), no two may hold the same sample of the same
//! pixel, and together they must hold every sample of every pixel. A pixel
//! held whole by one part is copied; a pixel whose samples are spread over
//! parts is the [`super::film::finish`] of its parts' exact sums added, so
//! the merge is the single render bit for bit.

use super::film::{Film, PixelSum, Pixels, finish};
use super::region::{Region, SampleRange};
use crate::output::partial::{Part, PartHeader};
use glam::Vec3;
use std::path::PathBuf;

/// A part and the file it came from (for messages).
pub struct NamedPart {
    pub path: PathBuf,
    pub part: Part,
}

impl NamedPart {
    fn region(&self) -> Region {
        let [x0, y0, x1, y1] = self.part.header.region;
        Region { x0, y0, x1, y1 }
    }

    fn samples(&self) -> SampleRange {
        let [start, end] = self.part.header.samples;
        SampleRange { start, end }
    }
}

/// Why parts do not merge.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    #[error("no parts to merge")]
    Empty,
    #[error("{} belongs to another {what} ({theirs}) than {} ({ours})", other.display(), first.display())]
    Mismatch {
        what: &'static str,
        first: PathBuf,
        ours: String,
        other: PathBuf,
        theirs: String,
    },
    #[error("{}: region {region} or samples {samples} lie outside the image or its spp, or its pixels do not fill them", path.display())]
    Outside {
        path: PathBuf,
        region: Region,
        samples: SampleRange,
    },
    #[error("{} and {} overlap: both hold samples {samples} of pixels {region}", a.display(), b.display())]
    Overlap {
        a: PathBuf,
        b: PathBuf,
        region: Region,
        samples: SampleRange,
    },
    #[error(
        "the parts leave {count} pixels incomplete, within {bounds} (x0,y0,x1,y1): pixel ({x}, {y}) has {have} of its {spp} samples; a tile or sample range is missing"
    )]
    Missing {
        count: u64,
        bounds: Region,
        x: u32,
        y: u32,
        have: u64,
        spp: u32,
    },
}

/// The header fields every part must share, named for messages.
fn identity(h: &PartHeader) -> [(&'static str, String); 7] {
    [
        ("scene (file hash)", format!("{:016x}", h.scene)),
        ("set of options", h.options.clone()),
        ("seed", h.seed.to_string()),
        ("frame", h.frame.to_string()),
        ("image size", format!("{}x{}", h.width, h.height)),
        ("sample count (spp)", h.spp.to_string()),
        ("exposure", format!("{:?}", h.exposure)),
    ]
}

/// Checks that the parts belong together and hold every sample once.
pub fn check(parts: &[NamedPart]) -> Result<(), MergeError> {
    let first = parts.first().ok_or(MergeError::Empty)?;
    let ours = identity(&first.part.header);
    for p in &parts[1..] {
        for ((what, a), (_, b)) in ours.iter().zip(identity(&p.part.header)) {
            if *a != b {
                return Err(MergeError::Mismatch {
                    what,
                    first: first.path.clone(),
                    ours: a.clone(),
                    other: p.path.clone(),
                    theirs: b,
                });
            }
        }
    }
    let (w, h) = (first.part.header.width, first.part.header.height);
    let h_spp = first.part.header.spp;
    for p in parts {
        let r = p.region();
        let filled = match &p.part.pixels {
            Pixels::Finished(f) => {
                [f.color.len(), f.albedo.len(), f.normal.len(), f.depth.len()] == [r.pixels(); 4]
            }
            Pixels::Sums { sums, depth } => {
                sums.len() == r.pixels()
                    && depth.len() == r.pixels() * usize::from(p.samples().start == 0)
            }
        };
        let complete = p.samples() == SampleRange::all(h_spp);
        if r.check_inside(w, h).is_err()
            || p.samples().is_empty()
            || p.samples().end > h_spp
            || !filled
            || complete != matches!(p.part.pixels, Pixels::Finished(_))
        {
            return Err(MergeError::Outside {
                path: p.path.clone(),
                region: r,
                samples: p.samples(),
            });
        }
    }
    check_overlaps(parts)?;
    check_coverage(parts)
}

fn check_overlaps(parts: &[NamedPart]) -> Result<(), MergeError> {
    // Sorted by left edge, a part can only overlap those that start before
    // its right edge.
    let mut order: Vec<usize> = (0..parts.len()).collect();
    order.sort_by_key(|&i| parts[i].region().x0);
    for (k, &i) in order.iter().enumerate() {
        let (a, ra) = (&parts[i], parts[i].region());
        for &j in &order[k + 1..] {
            let (b, rb) = (&parts[j], parts[j].region());
            if rb.x0 >= ra.x1 {
                break;
            }
            if let Some(region) = ra.intersect(&rb)
                && a.samples().overlaps(&b.samples())
            {
                let (sa, sb) = (a.samples(), b.samples());
                return Err(MergeError::Overlap {
                    a: a.path.clone(),
                    b: b.path.clone(),
                    region,
                    samples: SampleRange {
                        start: sa.start.max(sb.start),
                        end: sa.end.min(sb.end),
                    },
                });
            }
        }
    }
    Ok(())
}

fn check_coverage(parts: &[NamedPart]) -> Result<(), MergeError> {
    let h = &parts[0].part.header;
    let (w, ht) = (h.width, h.height);
    let mut count = vec![0u64; w as usize * ht as usize];
    for p in parts {
        let r = p.region();
        let n = p.samples().len() as u64;
        for y in r.y0..r.y1 {
            let row = y as usize * w as usize;
            for c in &mut count[row + r.x0 as usize..row + r.x1 as usize] {
                *c += n;
            }
        }
    }
    let mut missing: Option<(Region, u64, u32, u32, u64)> = None;
    for (i, &c) in count.iter().enumerate() {
        if c == h.spp as u64 {
            continue;
        }
        let (x, y) = ((i % w as usize) as u32, (i / w as usize) as u32);
        let m = missing.get_or_insert((
            Region {
                x0: x,
                y0: y,
                x1: x + 1,
                y1: y + 1,
            },
            0,
            x,
            y,
            c,
        ));
        m.0 = Region {
            x0: m.0.x0.min(x),
            y0: m.0.y0.min(y),
            x1: m.0.x1.max(x + 1),
            y1: m.0.y1.max(y + 1),
        };
        m.1 += 1;
    }
    match missing {
        None => Ok(()),
        Some((bounds, count, x, y, have)) => Err(MergeError::Missing {
            count,
            bounds,
            x,
            y,
            have,
            spp: h.spp,
        }),
    }
}

/// Checks the parts ([`check`]) and assembles the image; returns it and
/// the scene's PNG exposure.
pub fn merge(parts: Vec<NamedPart>) -> Result<(Film, f32), MergeError> {
    check(&parts)?;
    let h = parts[0].part.header.clone();
    let (w, n) = (h.width as usize, h.width as usize * h.height as usize);
    let mut film = Film {
        width: h.width,
        height: h.height,
        color: vec![Vec3::ZERO; n],
        albedo: vec![Vec3::ZERO; n],
        normal: vec![Vec3::ZERO; n],
        depth: vec![f32::INFINITY; n],
        rays: 0,
    };
    let mut sums: Vec<PixelSum> = Vec::new();
    let mut summed = Vec::new();
    for p in parts {
        let r = p.region();
        let rw = r.width() as usize;
        let rows = (r.y0 as usize..r.y1 as usize).enumerate();
        match p.part.pixels {
            Pixels::Finished(f) => {
                for (k, y) in rows {
                    let (from, at) = (k * rw..(k + 1) * rw, y * w + r.x0 as usize);
                    let to = at..at + rw;
                    film.color[to.clone()].copy_from_slice(&f.color[from.clone()]);
                    film.albedo[to.clone()].copy_from_slice(&f.albedo[from.clone()]);
                    film.normal[to.clone()].copy_from_slice(&f.normal[from.clone()]);
                    film.depth[to].copy_from_slice(&f.depth[from]);
                }
            }
            Pixels::Sums { sums: s, depth } => {
                if sums.is_empty() {
                    sums = vec![PixelSum::default(); n];
                    summed = vec![false; n];
                }
                for (k, y) in rows {
                    let at = y * w + r.x0 as usize;
                    for i in 0..rw {
                        add(&mut sums[at + i], &s[k * rw + i]);
                        summed[at + i] = true;
                        if !depth.is_empty() {
                            film.depth[at + i] = depth[k * rw + i];
                        }
                    }
                }
            }
        }
    }
    for (i, s) in sums.iter().enumerate() {
        if summed[i] {
            (film.color[i], film.albedo[i], film.normal[i]) = finish(s, h.spp);
        }
    }
    Ok((film, h.exposure))
}

fn add(into: &mut PixelSum, s: &PixelSum) {
    let mut c = into.channels();
    for (a, b) in c.iter_mut().zip(s.channels()) {
        *a = a.saturating_add(b);
    }
    *into = PixelSum::from_channels(c);
}
