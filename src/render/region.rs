//! Parts of a render: a rectangle of the image and a range of each pixel's
//! samples, and the deterministic split of an image into `N` tiles.
//!
//! Every sample draws from its own stream keyed by (seed, pixel, sample)
//! and a pixel's samples are summed exactly ([`super::film::PixelSum`]), so
//! a region or a sample range rendered anywhere is the same numbers the
//! whole image holds there, and parts merge to the single render bit for
//! bit.

use std::fmt;

/// A rectangle of pixels, `x0..x1` by `y0..y1` (half-open, image
/// coordinates, origin top-left).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Region {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

/// Samples `start..end` of every pixel, of `spp` in all.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SampleRange {
    pub start: u32,
    pub end: u32,
}

/// A region or sample range that does not fit the image.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RegionError {
    #[error("region {0}: expected x0,y0,x1,y1 (four whole numbers, x0 < x1, y0 < y1)")]
    RegionSyntax(String),
    #[error("region {region} is not inside the {width}x{height} image")]
    OutsideImage {
        region: Region,
        width: u32,
        height: u32,
    },
    #[error("tile {0}: expected I/N with 0 <= I < N (e.g. 0/4)")]
    TileSyntax(String),
    #[error("{tiles} tiles: the {width}x{height} image has only {pixels} pixels", pixels = *width as u64 * *height as u64)]
    TooManyTiles { tiles: u32, width: u32, height: u32 },
    #[error("sample range {0}: expected a..b with a < b (e.g. 0..64)")]
    RangeSyntax(String),
    #[error("sample range {range} is not inside 0..{spp} (the samples per pixel)")]
    RangeOutside { range: SampleRange, spp: u32 },
}

impl Region {
    pub fn full(width: u32, height: u32) -> Region {
        Region {
            x0: 0,
            y0: 0,
            x1: width,
            y1: height,
        }
    }

    pub fn width(&self) -> u32 {
        self.x1 - self.x0
    }

    pub fn height(&self) -> u32 {
        self.y1 - self.y0
    }

    pub fn pixels(&self) -> usize {
        self.width() as usize * self.height() as usize
    }

    /// `x0,y0,x1,y1`.
    pub fn parse(text: &str) -> Result<Region, RegionError> {
        let bad = || RegionError::RegionSyntax(text.to_string());
        let v: Vec<u32> = text
            .split(',')
            .map(|s| s.trim().parse::<u32>().map_err(|_| bad()))
            .collect::<Result<_, _>>()?;
        match v[..] {
            [x0, y0, x1, y1] if x0 < x1 && y0 < y1 => Ok(Region { x0, y0, x1, y1 }),
            _ => Err(bad()),
        }
    }

    /// Fails unless the region lies inside a `width x height` image.
    pub fn check_inside(&self, width: u32, height: u32) -> Result<(), RegionError> {
        if self.x0 < self.x1 && self.y0 < self.y1 && self.x1 <= width && self.y1 <= height {
            Ok(())
        } else {
            Err(RegionError::OutsideImage {
                region: *self,
                width,
                height,
            })
        }
    }

    pub fn contains(&self, x: u32, y: u32) -> bool {
        (self.x0..self.x1).contains(&x) && (self.y0..self.y1).contains(&y)
    }

    /// The overlap of two regions, if any.
    pub fn intersect(&self, other: &Region) -> Option<Region> {
        let r = Region {
            x0: self.x0.max(other.x0),
            y0: self.y0.max(other.y0),
            x1: self.x1.min(other.x1),
            y1: self.y1.min(other.y1),
        };
        (r.x0 < r.x1 && r.y0 < r.y1).then_some(r)
    }

    /// The `TILE x TILE` blocks the render loop walks, row by row from the
    /// region's top-left corner (the last row and column may be smaller).
    pub fn blocks(&self, tile: u32) -> Vec<Region> {
        let mut out = Vec::new();
        for y0 in (self.y0..self.y1).step_by(tile as usize) {
            for x0 in (self.x0..self.x1).step_by(tile as usize) {
                out.push(Region {
                    x0,
                    y0,
                    x1: (x0 + tile).min(self.x1),
                    y1: (y0 + tile).min(self.y1),
                });
            }
        }
        out
    }
}

impl fmt::Display for Region {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "{},{},{},{}", self.x0, self.y0, self.x1, self.y1)
    }
}

impl SampleRange {
    pub fn all(spp: u32) -> SampleRange {
        SampleRange { start: 0, end: spp }
    }

    pub fn len(&self) -> u32 {
        self.end - self.start
    }

    pub fn is_empty(&self) -> bool {
        self.end <= self.start
    }

    /// `a..b`.
    pub fn parse(text: &str) -> Result<SampleRange, RegionError> {
        let bad = || RegionError::RangeSyntax(text.to_string());
        let (a, b) = text.split_once("..").ok_or_else(bad)?;
        let start = a.trim().parse::<u32>().map_err(|_| bad())?;
        let end = b.trim().parse::<u32>().map_err(|_| bad())?;
        if start >= end {
            return Err(bad());
        }
        Ok(SampleRange { start, end })
    }

    pub fn check_inside(&self, spp: u32) -> Result<(), RegionError> {
        if self.start < self.end && self.end <= spp {
            Ok(())
        } else {
            Err(RegionError::RangeOutside { range: *self, spp })
        }
    }

    pub fn overlaps(&self, other: &SampleRange) -> bool {
        self.start < other.end && other.start < self.end
    }
}

impl fmt::Display for SampleRange {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "{}..{}", self.start, self.end)
    }
}

/// `I/N`: tile `I` (0-based, as Slurm numbers array tasks) of `N`.
pub fn parse_tile(text: &str) -> Result<(u32, u32), RegionError> {
    let bad = || RegionError::TileSyntax(text.to_string());
    let (i, n) = text.split_once('/').ok_or_else(bad)?;
    let i = i.trim().parse::<u32>().map_err(|_| bad())?;
    let n = n.trim().parse::<u32>().map_err(|_| bad())?;
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

/// The `tiles` rectangles a `width x height` image is split into, in
/// order: `rows` bands of near-equal height (about square tiles), each cut
/// into near-equal columns, the first `tiles % rows` bands one column more.
/// Every tile holds at least one pixel, and together they cover the image
/// once.
pub fn split(width: u32, height: u32, tiles: u32) -> Result<Vec<Region>, RegionError> {
    if tiles == 0 || tiles as u64 > width as u64 * height as u64 {
        return Err(RegionError::TooManyTiles {
            tiles,
            width,
            height,
        });
    }
    // Rows for square tiles, at least enough that no band needs more
    // columns than the image is wide, at most one per pixel row.
    let square = ((tiles as f64 * height as f64 / width as f64).sqrt().round() as u32).max(1);
    let rows = square.max(tiles.div_ceil(width)).min(height).min(tiles);
    let cut = |len: u32, parts: u32, k: u32| (len as u64 * k as u64 / parts as u64) as u32;
    let mut out = Vec::with_capacity(tiles as usize);
    for r in 0..rows {
        let cols = tiles / rows + u32::from(r < tiles % rows);
        let (y0, y1) = (cut(height, rows, r), cut(height, rows, r + 1));
        for c in 0..cols {
            out.push(Region {
                x0: cut(width, cols, c),
                y0,
                x1: cut(width, cols, c + 1),
                y1,
            });
        }
    }
    Ok(out)
}

/// Tile `index` of [`split`].
pub fn tile(width: u32, height: u32, index: u32, tiles: u32) -> Result<Region, RegionError> {
    let all = split(width, height, tiles)?;
    all.get(index as usize)
        .copied()
        .ok_or(RegionError::TileSyntax(format!("{index}/{tiles}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every split covers each pixel exactly once with non-empty tiles.
    #[test]
    fn splits_cover_the_image_once() {
        for (w, h) in [(1, 1), (7, 3), (13, 17), (64, 36), (1, 97), (101, 1)] {
            for n in [1, 2, 3, 4, 7, 16, 64] {
                if n as u64 > w as u64 * h as u64 {
                    assert!(split(w, h, n).is_err());
                    continue;
                }
                let tiles = split(w, h, n).unwrap();
                assert_eq!(tiles.len(), n as usize);
                let mut count = vec![0u32; (w * h) as usize];
                for t in &tiles {
                    assert!(t.pixels() > 0, "{w}x{h} / {n}: empty {t}");
                    t.check_inside(w, h).unwrap();
                    for y in t.y0..t.y1 {
                        for x in t.x0..t.x1 {
                            count[(y * w + x) as usize] += 1;
                        }
                    }
                }
                assert!(count.iter().all(|&c| c == 1), "{w}x{h} / {n}");
            }
        }
    }

    #[test]
    fn parses_and_refuses() {
        assert_eq!(
            Region::parse("1,2,3,4").unwrap(),
            Region {
                x0: 1,
                y0: 2,
                x1: 3,
                y1: 4
            }
        );
        assert!(Region::parse("3,2,1,4").is_err());
        assert!(Region::parse("1,2,3").is_err());
        assert_eq!(parse_tile("3/4").unwrap(), (3, 4));
        assert!(parse_tile("4/4").is_err());
        assert!(parse_tile("1/0").is_err());
        assert_eq!(
            SampleRange::parse("8..16").unwrap(),
            SampleRange { start: 8, end: 16 }
        );
        assert!(SampleRange::parse("16..8").is_err());
        assert!(
            SampleRange::parse("0..32")
                .unwrap()
                .check_inside(16)
                .is_err()
        );
        assert!(
            Region::parse("0,0,10,10")
                .unwrap()
                .check_inside(8, 8)
                .is_err()
        );
    }
}
