//! Per-step statistics of a simulation: plant count and mean radius per
//! species, written as CSV and drawn as a PNG plot.
//!
//! CSV (one row per step, step 0 the initial seedlings):
//!
//! ```text
//! step,oak_count,oak_mean_radius,grass_count,grass_mean_radius
//! 0,1000,0.3,1000,0.01
//! 1,987,0.33,1712,0.018
//! ```
//!
//! The plot has two panels over the years, population on top and mean
//! radius below, one coloured line per species, labelled axes and a legend
//! (drawn with a built-in 3x5 pixel font, so no font files are needed).

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

use image::{Rgb, RgbImage};

use super::EcosystemError;

/// Counts and mean radii per step and species.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Stats {
    pub species: Vec<String>,
    pub steps: Vec<u32>,
    /// Row-major: `counts[row * species.len() + s]`.
    pub counts: Vec<u64>,
    /// Row-major like `counts`; 0 where a species has no plants.
    pub mean_radius: Vec<f32>,
}

impl Stats {
    pub fn new(species: Vec<String>) -> Self {
        Self {
            species,
            ..Self::default()
        }
    }

    pub fn push(&mut self, step: u32, counts: &[u64], mean_radius: &[f32]) {
        debug_assert_eq!(counts.len(), self.species.len());
        self.steps.push(step);
        self.counts.extend_from_slice(counts);
        self.mean_radius.extend_from_slice(mean_radius);
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    pub fn count(&self, row: usize, species: usize) -> u64 {
        self.counts[row * self.species.len() + species]
    }

    pub fn radius(&self, row: usize, species: usize) -> f32 {
        self.mean_radius[row * self.species.len() + species]
    }

    /// Total plants of a row.
    pub fn total(&self, row: usize) -> u64 {
        let n = self.species.len();
        self.counts[row * n..(row + 1) * n].iter().sum()
    }

    pub fn to_csv(&self) -> String {
        let mut s = String::from("step");
        for name in &self.species {
            let _ = write!(s, ",{name}_count,{name}_mean_radius");
        }
        s.push('\n');
        for row in 0..self.len() {
            let _ = write!(s, "{}", self.steps[row]);
            for sp in 0..self.species.len() {
                let _ = write!(s, ",{},{}", self.count(row, sp), self.radius(row, sp));
            }
            s.push('\n');
        }
        s
    }

    pub fn write_csv(&self, path: &Path) -> Result<(), EcosystemError> {
        let io = |source| EcosystemError::Io {
            path: path.to_owned(),
            source,
        };
        let mut f = std::fs::File::create(path).map_err(io)?;
        f.write_all(self.to_csv().as_bytes()).map_err(io)
    }

    /// Draws the two-panel plot.
    pub fn plot(&self, width: u32, height: u32) -> RgbImage {
        let (width, height) = (width.max(320), height.max(240));
        let mut img = RgbImage::from_pixel(width, height, Rgb([255, 255, 255]));
        let n = self.species.len();
        let last = self.steps.last().copied().unwrap_or(1).max(1) as f32;
        let panel_h = (height - 60) / 2;
        let left = 80;
        let right = width - 20;
        let panels = [
            ("PLANTS", 20, true),
            ("MEAN RADIUS (M)", 40 + panel_h, false),
        ];
        for (title, top, counts) in panels {
            let bottom = top + panel_h - 30;
            let value = |row: usize, s: usize| {
                if counts {
                    self.count(row, s) as f32
                } else {
                    self.radius(row, s)
                }
            };
            let vmax = (0..self.len())
                .flat_map(|r| (0..n).map(move |s| (r, s)))
                .map(|(r, s)| value(r, s))
                .fold(0.0f32, f32::max);
            let tick = nice_step(vmax.max(1e-6) / 4.0);
            let ymax = (vmax / tick).ceil().max(1.0) * tick;
            let to_px = |step: f32, v: f32| {
                let x = left as f32 + step / last * (right - left) as f32;
                let y = bottom as f32 - v / ymax * (bottom - top) as f32;
                (x, y)
            };
            // Grid lines and y ticks.
            let mut v = 0.0;
            while v <= ymax * 1.0001 {
                let (_, y) = to_px(0.0, v);
                hline(&mut img, left, right, y as u32, Rgb([225, 225, 225]));
                let label = fmt_value(v, tick);
                text(&mut img, left - 6 - text_width(&label), y as u32 - 5, &label, Rgb([60, 60, 60]));
                v += tick;
            }
            let xt = nice_step(last / 6.0);
            let mut s = 0.0;
            while s <= last * 1.0001 {
                let (x, _) = to_px(s, 0.0);
                vline(&mut img, x as u32, bottom, bottom + 4, Rgb([0, 0, 0]));
                let label = fmt_value(s, xt);
                text(&mut img, x as u32 - text_width(&label) / 2, bottom + 8, &label, Rgb([60, 60, 60]));
                s += xt;
            }
            // Axes.
            hline(&mut img, left, right, bottom, Rgb([0, 0, 0]));
            vline(&mut img, left, top, bottom, Rgb([0, 0, 0]));
            text(&mut img, left + 6, top.saturating_sub(14).max(2), title, Rgb([0, 0, 0]));
            if !counts {
                text(&mut img, right - text_width("YEAR"), bottom + 22, "YEAR", Rgb([0, 0, 0]));
            }
            // Lines.
            for sp in 0..n {
                let c = palette(sp);
                for row in 1..self.len() {
                    let a = to_px(self.steps[row - 1] as f32, value(row - 1, sp));
                    let b = to_px(self.steps[row] as f32, value(row, sp));
                    line(&mut img, a, b, c);
                }
            }
            // Legend.
            if counts {
                let mut y = top + 6;
                for (sp, name) in self.species.iter().enumerate() {
                    let label = name.to_uppercase();
                    let x = right - 30 - text_width(&label);
                    for dy in 0..8 {
                        hline(&mut img, x, x + 16, y + dy, palette(sp));
                    }
                    text(&mut img, x + 22, y - 1, &label, Rgb([0, 0, 0]));
                    y += 16;
                }
            }
        }
        img
    }

    /// Writes the plot as PNG.
    pub fn write_plot(&self, path: &Path, width: u32, height: u32) -> Result<(), EcosystemError> {
        self.plot(width, height)
            .save(path)
            .map_err(|e| EcosystemError::Image {
                path: path.to_owned(),
                reason: e.to_string(),
            })
    }
}

fn palette(i: usize) -> Rgb<u8> {
    const P: [[u8; 3]; 8] = [
        [31, 119, 180],
        [44, 160, 44],
        [214, 39, 40],
        [255, 127, 14],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [23, 190, 207],
    ];
    Rgb(P[i % P.len()])
}

/// 1, 2 or 5 times a power of ten, at least `raw`.
fn nice_step(raw: f32) -> f32 {
    let p = 10f32.powf(raw.log10().floor());
    let m = raw / p;
    p * if m <= 1.0 {
        1.0
    } else if m <= 2.0 {
        2.0
    } else if m <= 5.0 {
        5.0
    } else {
        10.0
    }
}

fn fmt_value(v: f32, tick: f32) -> String {
    if v >= 10_000.0 && tick >= 1000.0 {
        format!("{}K", (v / 1000.0).round())
    } else if tick >= 1.0 {
        format!("{}", v.round())
    } else {
        let digits = (-tick.log10().floor()) as usize;
        format!("{v:.digits$}")
    }
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

fn hline(img: &mut RgbImage, x0: u32, x1: u32, y: u32, c: Rgb<u8>) {
    for x in x0..=x1 {
        put(img, x as i64, y as i64, c);
    }
}

fn vline(img: &mut RgbImage, x: u32, y0: u32, y1: u32, c: Rgb<u8>) {
    for y in y0..=y1 {
        put(img, x as i64, y as i64, c);
    }
}

/// A 2-pixel-wide line.
fn line(img: &mut RgbImage, a: (f32, f32), b: (f32, f32), c: Rgb<u8>) {
    let steps = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
    for k in 0..=steps {
        let t = k as f32 / steps as f32;
        let x = (a.0 + t * (b.0 - a.0)).round() as i64;
        let y = (a.1 + t * (b.1 - a.1)).round() as i64;
        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            put(img, x + dx, y + dy, c);
        }
    }
}

/// Glyphs of the 3x5 font: five rows of three bits, top row first.
fn glyph(ch: char) -> [u8; 5] {
    match ch.to_ascii_uppercase() {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        'A' => [2, 5, 7, 5, 5],
        'B' => [6, 5, 6, 5, 6],
        'C' => [3, 4, 4, 4, 3],
        'D' => [6, 5, 5, 5, 6],
        'E' => [7, 4, 6, 4, 7],
        'F' => [7, 4, 6, 4, 4],
        'G' => [3, 4, 5, 5, 3],
        'H' => [5, 5, 7, 5, 5],
        'I' => [7, 2, 2, 2, 7],
        'J' => [1, 1, 1, 5, 2],
        'K' => [5, 5, 6, 5, 5],
        'L' => [4, 4, 4, 4, 7],
        'M' => [5, 7, 7, 5, 5],
        'N' => [6, 5, 5, 5, 5],
        'O' => [2, 5, 5, 5, 2],
        'P' => [6, 5, 6, 4, 4],
        'Q' => [2, 5, 5, 6, 3],
        'R' => [6, 5, 6, 5, 5],
        'S' => [3, 4, 2, 1, 6],
        'T' => [7, 2, 2, 2, 2],
        'U' => [5, 5, 5, 5, 7],
        'V' => [5, 5, 5, 5, 2],
        'W' => [5, 5, 7, 7, 5],
        'X' => [5, 5, 2, 5, 5],
        'Y' => [5, 5, 2, 2, 2],
        'Z' => [7, 1, 2, 4, 7],
        '.' => [0, 0, 0, 0, 2],
        '-' => [0, 0, 7, 0, 0],
        '_' => [0, 0, 0, 0, 7],
        ':' => [0, 2, 0, 2, 0],
        '(' => [1, 2, 2, 2, 1],
        ')' => [4, 2, 2, 2, 4],
        '/' => [1, 1, 2, 4, 4],
        _ => [0; 5],
    }
}

const SCALE: u32 = 2;

fn text_width(s: &str) -> u32 {
    s.chars().count() as u32 * 4 * SCALE
}

fn text(img: &mut RgbImage, x: u32, y: u32, s: &str, c: Rgb<u8>) {
    for (k, ch) in s.chars().enumerate() {
        let g = glyph(ch);
        let gx = x + k as u32 * 4 * SCALE;
        for (row, bits) in g.iter().enumerate() {
            for col in 0..3 {
                if bits & (4 >> col) != 0 {
                    for sy in 0..SCALE {
                        for sx in 0..SCALE {
                            put(
                                img,
                                (gx + col * SCALE + sx) as i64,
                                (y + row as u32 * SCALE + sy) as i64,
                                c,
                            );
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_and_plot() {
        let mut s = Stats::new(vec!["oak".into(), "grass".into()]);
        s.push(0, &[10, 100], &[0.1, 0.01]);
        s.push(1, &[9, 150], &[0.5, 0.02]);
        assert_eq!(
            s.to_csv(),
            "step,oak_count,oak_mean_radius,grass_count,grass_mean_radius\n0,10,0.1,100,0.01\n1,9,0.5,150,0.02\n"
        );
        assert_eq!(s.total(1), 159);
        let img = s.plot(640, 480);
        // The grass line (second colour) is drawn somewhere.
        assert!(img.pixels().any(|p| *p == palette(1)));
        assert!(img.pixels().any(|p| *p == palette(0)));
    }

    #[test]
    fn nice_steps() {
        assert_eq!(nice_step(0.3), 0.5);
        assert_eq!(nice_step(17.0), 20.0);
        assert_eq!(nice_step(2400.0), 5000.0);
    }
}
