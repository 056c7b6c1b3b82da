//! A mip-mapped image: levels built once at load by 2x2 box filtering,
//! looked up bilinearly within a level and linearly between two levels
//! (trilinear filtering), with repeat or clamp addressing.
//!
//! Texel `(x, y)` of a `w x h` level covers `u` in `[x / w, (x + 1) / w)`
//! and `v` in `[1 - (y + 1) / h, 1 - y / h)`: row 0 is the image's top and
//! `v` grows upward, as in OBJ, PLY and every DCC tool; a texel's value sits
//! at its centre.

use glam::{Vec2, Vec4};

/// How coordinates outside `[0, 1]` address the image.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Wrap {
    /// Tiles: `u` and `u + 1` read the same texel.
    #[default]
    Repeat,
    /// Edges extend: coordinates are clamped to the image.
    Clamp,
}

/// One level: `channels` floats per texel, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
struct Level {
    width: u32,
    height: u32,
    texels: Vec<f32>,
}

/// An image with its mip chain (level 0 the full image, the last 1 x 1).
#[derive(Clone, Debug, PartialEq)]
pub struct MipMap {
    levels: Vec<Level>,
    channels: usize,
    wrap: Wrap,
}

impl MipMap {
    /// Builds the chain from `texels` (`width * height * channels` floats,
    /// rows top to bottom). `channels` is 1 to 4.
    ///
    /// # Panics
    /// When the sizes disagree or are zero (the loaders check them first).
    pub fn new(width: u32, height: u32, channels: usize, texels: Vec<f32>, wrap: Wrap) -> MipMap {
        assert!(width > 0 && height > 0 && (1..=4).contains(&channels));
        assert_eq!(texels.len(), width as usize * height as usize * channels);
        let mut levels = vec![Level {
            width,
            height,
            texels,
        }];
        while let Some(last) = levels.last()
            && (last.width > 1 || last.height > 1)
        {
            let next = downsample(last, channels);
            levels.push(next);
        }
        MipMap {
            levels,
            channels,
            wrap,
        }
    }

    pub fn width(&self) -> u32 {
        self.levels[0].width
    }

    pub fn height(&self) -> u32 {
        self.levels[0].height
    }

    pub fn channels(&self) -> usize {
        self.channels
    }

    pub fn level_count(&self) -> usize {
        self.levels.len()
    }

    pub fn wrap(&self) -> Wrap {
        self.wrap
    }

    /// Bytes held by every level.
    pub fn memory_bytes(&self) -> usize {
        self.levels
            .iter()
            .map(|l| l.texels.len() * std::mem::size_of::<f32>())
            .sum()
    }

    /// Texel `(x, y)` of `level` as RGBA: a grey texel is `(g, g, g, 1)`,
    /// grey + alpha `(g, g, g, a)`, RGB `(r, g, b, 1)`.
    pub fn texel(&self, level: usize, x: u32, y: u32) -> Vec4 {
        let l = &self.levels[level];
        let i = (y as usize * l.width as usize + x as usize) * self.channels;
        let t = &l.texels[i..i + self.channels];
        match self.channels {
            1 => Vec4::new(t[0], t[0], t[0], 1.0),
            2 => Vec4::new(t[0], t[0], t[0], t[1]),
            3 => Vec4::new(t[0], t[1], t[2], 1.0),
            _ => Vec4::new(t[0], t[1], t[2], t[3]),
        }
    }

    /// Bilinear lookup in one level.
    pub fn bilinear(&self, level: usize, uv: Vec2) -> Vec4 {
        let level = level.min(self.levels.len() - 1);
        let l = &self.levels[level];
        let x = uv.x * l.width as f32 - 0.5;
        let y = (1.0 - uv.y) * l.height as f32 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (xa, xb) = (self.address(x0, l.width), self.address(x0 + 1.0, l.width));
        let (ya, yb) = (self.address(y0, l.height), self.address(y0 + 1.0, l.height));
        let top = self
            .texel(level, xa, ya)
            .lerp(self.texel(level, xb, ya), fx);
        let bottom = self
            .texel(level, xa, yb)
            .lerp(self.texel(level, xb, yb), fx);
        top.lerp(bottom, fy)
    }

    /// Trilinear lookup at level of detail `lod` (0 = full resolution;
    /// clamped to the chain).
    pub fn trilinear(&self, uv: Vec2, lod: f32) -> Vec4 {
        let top = (self.levels.len() - 1) as f32;
        let lod = if lod.is_nan() {
            0.0
        } else {
            lod.clamp(0.0, top)
        };
        let l0 = lod.floor();
        let f = lod - l0;
        let a = self.bilinear(l0 as usize, uv);
        if f == 0.0 {
            return a;
        }
        a.lerp(self.bilinear(l0 as usize + 1, uv), f)
    }

    /// The texel index of integer coordinate `i` in a row or column of `n`.
    #[inline]
    fn address(&self, i: f32, n: u32) -> u32 {
        if !i.is_finite() {
            return 0;
        }
        match self.wrap {
            Wrap::Repeat => i.rem_euclid(n as f32).min((n - 1) as f32) as u32,
            Wrap::Clamp => i.clamp(0.0, (n - 1) as f32) as u32,
        }
    }
}

/// The next level: each texel the mean of the (up to) 2 x 2 texels it
/// covers; an odd last row or column is averaged into the texel beside it.
fn downsample(l: &Level, channels: usize) -> Level {
    let (w, h) = ((l.width / 2).max(1), (l.height / 2).max(1));
    let mut texels = vec![0.0; w as usize * h as usize * channels];
    let span = |i: u32, n: u32, m: u32| {
        let lo = i * 2;
        let hi = if i == m - 1 { n } else { (lo + 2).min(n) };
        lo..hi.max(lo + 1)
    };
    for y in 0..h {
        for x in 0..w {
            let (xs, ys) = (span(x, l.width, w), span(y, l.height, h));
            let count = (xs.len() * ys.len()) as f32;
            let out = (y as usize * w as usize + x as usize) * channels;
            for sy in ys.clone() {
                for sx in xs.clone() {
                    let i = (sy as usize * l.width as usize + sx as usize) * channels;
                    for c in 0..channels {
                        texels[out + c] += l.texels[i + c];
                    }
                }
            }
            for c in 0..channels {
                texels[out + c] /= count;
            }
        }
    }
    Level {
        width: w,
        height: h,
        texels,
    }
}
