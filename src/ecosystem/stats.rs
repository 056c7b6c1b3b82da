//! Per-step statistics of a simulation: plant count and mean radius per
//! species, written as CSV and drawn as a PNG plot.
//!
//! CSV (one row per step, step 0 the initial seedlings; mass is `r^3`):
//!
//! ```text
//! step,oak_count,oak_mean_radius,oak_mean_mass,grass_count,grass_mean_radius,grass_mean_mass
//! 0,1000,0.3,0.027,1000,0.01,0.000001
//! 1,987,0.33,0.036,1712,0.018,0.000006
//! ```
//!
//! The plot has two panels over the years, population on top and mean
//! radius below, one coloured line per species, labelled axes and a legend
//! (drawn with a built-in 3x5 pixel font, so no font files are needed).

use std::fmt::Write as _;
use std::path::Path;

use image::{Rgb, RgbImage};

use super::{EcosystemError, Plant, Species, Terrain};
use crate::output::draw::{hline, line, palette, text, text_width, vline};

/// Counts and mean radii per step and species.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Stats {
    pub species: Vec<String>,
    pub steps: Vec<u32>,
    /// Row-major: `counts[row * species.len() + s]`.
    pub counts: Vec<u64>,
    /// Row-major like `counts`; 0 where a species has no plants.
    pub mean_radius: Vec<f32>,
    /// Mean of `radius^3` (a mass proxy), row-major like `counts`.
    pub mean_mass: Vec<f32>,
}

impl Stats {
    pub fn new(species: Vec<String>) -> Self {
        Self {
            species,
            ..Self::default()
        }
    }

    pub fn push(&mut self, step: u32, counts: &[u64], mean_radius: &[f32], mean_mass: &[f32]) {
        debug_assert_eq!(counts.len(), self.species.len());
        self.steps.push(step);
        self.counts.extend_from_slice(counts);
        self.mean_radius.extend_from_slice(mean_radius);
        self.mean_mass.extend_from_slice(mean_mass);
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

    pub fn mass(&self, row: usize, species: usize) -> f32 {
        self.mean_mass[row * self.species.len() + species]
    }

    /// Total plants of a row.
    pub fn total(&self, row: usize) -> u64 {
        let n = self.species.len();
        self.counts[row * n..(row + 1) * n].iter().sum()
    }

    pub fn to_csv(&self) -> String {
        let mut s = String::from("step");
        for name in &self.species {
            let _ = write!(s, ",{name}_count,{name}_mean_radius,{name}_mean_mass");
        }
        s.push('\n');
        for row in 0..self.len() {
            let _ = write!(s, "{}", self.steps[row]);
            for sp in 0..self.species.len() {
                let _ = write!(
                    s,
                    ",{},{},{}",
                    self.count(row, sp),
                    self.radius(row, sp),
                    self.mass(row, sp)
                );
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
        crate::output::write_atomic(path, self.to_csv().as_bytes()).map_err(io)
    }

    /// Draws the two-panel plot.
    pub fn plot(&self, width: u32, height: u32) -> RgbImage {
        let (width, height) = (width.max(320), height.max(240));
        let mut img = RgbImage::from_pixel(width, height, Rgb([255, 255, 255]));
        let panel_h = (height - 60) / 2;
        let panels = [
            ("PLANTS (LOG SCALE)", 20, true),
            ("MEAN RADIUS (M)", 40 + panel_h, false),
        ];
        for (title, top, counts) in panels {
            let panel = Panel {
                top,
                bottom: top + panel_h - 30,
                left: 80,
                right: width - 20,
                last: self.steps.last().copied().unwrap_or(1).max(1) as f32,
                counts,
            };
            self.draw_panel(&mut img, &panel, title);
        }
        img
    }

    /// The value a panel plots: plant count or mean radius.
    fn value(&self, counts: bool, row: usize, s: usize) -> f32 {
        if counts {
            self.count(row, s) as f32
        } else {
            self.radius(row, s)
        }
    }

    /// One panel: grid, ticks, axes, title, a line per species and, for
    /// counts, the legend.
    fn draw_panel(&self, img: &mut RgbImage, p: &Panel, title: &str) {
        let n = self.species.len();
        let vmax = (0..self.len())
            .flat_map(|r| (0..n).map(move |s| (r, s)))
            .map(|(r, s)| self.value(p.counts, r, s))
            .fold(0.0f32, f32::max);
        let axis = YAxis::new(p.counts, vmax);
        self.draw_ticks(img, p, &axis);
        // Axes.
        hline(img, p.left, p.right, p.bottom, Rgb([0, 0, 0]));
        vline(img, p.left, p.top, p.bottom, Rgb([0, 0, 0]));
        text(
            img,
            p.left + 6,
            p.top.saturating_sub(14).max(2),
            title,
            Rgb([0, 0, 0]),
        );
        if !p.counts {
            text(
                img,
                p.right - text_width("YEAR"),
                p.bottom + 22,
                "YEAR",
                Rgb([0, 0, 0]),
            );
        }
        // Lines.
        for sp in 0..n {
            let c = palette(sp);
            for row in 1..self.len() {
                let a = p.to_px(
                    &axis,
                    self.steps[row - 1] as f32,
                    self.value(p.counts, row - 1, sp),
                );
                let b = p.to_px(&axis, self.steps[row] as f32, self.value(p.counts, row, sp));
                line(img, a, b, c);
            }
        }
        // Legend.
        if p.counts {
            let mut y = p.top + 6;
            for (sp, name) in self.species.iter().enumerate() {
                let label = name.to_uppercase();
                let x = p.right - 30 - text_width(&label);
                for dy in 0..8 {
                    hline(img, x, x + 16, y + dy, palette(sp));
                }
                text(img, x + 22, y - 1, &label, Rgb([0, 0, 0]));
                y += 16;
            }
        }
    }

    /// Grid lines with the y ticks' labels, and the year ticks below.
    fn draw_ticks(&self, img: &mut RgbImage, p: &Panel, axis: &YAxis) {
        for &t in &axis.ticks {
            let y = p.bottom as f32
                - (t - axis.min) / (axis.max - axis.min) * (p.bottom - p.top) as f32;
            hline(img, p.left, p.right, y as u32, Rgb([225, 225, 225]));
            let label = if p.counts {
                fmt_value(10f32.powf(t), 10f32.powf(t).max(1.0))
            } else {
                fmt_value(t, axis.ticks.get(1).copied().unwrap_or(1.0))
            };
            text(
                img,
                p.left.saturating_sub(6 + text_width(&label)),
                (y as u32).saturating_sub(5),
                &label,
                Rgb([60, 60, 60]),
            );
        }
        let xt = nice_step(p.last / 6.0);
        let mut s = 0.0;
        while s <= p.last * 1.0001 {
            let (x, _) = p.to_px(axis, s, 0.0);
            vline(img, x as u32, p.bottom, p.bottom + 4, Rgb([0, 0, 0]));
            let label = fmt_value(s, xt);
            text(
                img,
                (x as u32).saturating_sub(text_width(&label) / 2),
                p.bottom + 8,
                &label,
                Rgb([60, 60, 60]),
            );
            s += xt;
        }
    }

    /// Writes the plot as PNG.
    pub fn write_plot(&self, path: &Path, width: u32, height: u32) -> Result<(), EcosystemError> {
        write_png(path, &self.plot(width, height))
    }
}

/// Where a panel of the statistics plot is, in pixels, and what it shows.
struct Panel {
    top: u32,
    bottom: u32,
    left: u32,
    right: u32,
    /// The last year, at `right`.
    last: f32,
    /// Plant counts (log axis) rather than mean radii.
    counts: bool,
}

impl Panel {
    /// The pixel of `v` at year `step`.
    fn to_px(&self, axis: &YAxis, step: f32, v: f32) -> (f32, f32) {
        let x = self.left as f32 + step / self.last * (self.right - self.left) as f32;
        let y = self.bottom as f32
            - (axis.of(self.counts, v) - axis.min) / (axis.max - axis.min)
                * (self.bottom - self.top) as f32;
        (x, y.min(self.bottom as f32 + 4.0))
    }
}

/// A panel's y axis: counts on a log axis (species differ by orders of
/// magnitude), radii on a linear one.
struct YAxis {
    min: f32,
    max: f32,
    /// In axis units (decades for counts).
    ticks: Vec<f32>,
}

impl YAxis {
    fn new(counts: bool, vmax: f32) -> Self {
        let (min, max, ticks) = if counts {
            let top = vmax.max(1.0).log10().ceil().max(1.0);
            (0.0, top, (0..=top as i32).map(|e| e as f32).collect())
        } else {
            let tick = nice_step(vmax.max(1e-6) / 4.0);
            let top = (vmax / tick).ceil().max(1.0) * tick;
            let k = (top / tick).round() as i32;
            (0.0, top, (0..=k).map(|i| i as f32 * tick).collect())
        };
        YAxis { min, max, ticks }
    }

    /// A value in axis units.
    fn of(&self, counts: bool, v: f32) -> f32 {
        if counts {
            if v >= 1.0 { v.log10() } else { -0.15 }
        } else {
            v
        }
    }
}

/// Writes an RGB image as PNG, atomically.
pub fn write_png(path: &Path, img: &RgbImage) -> Result<(), EcosystemError> {
    crate::output::png::write_png_rgb8(path, img.width(), img.height(), img.as_raw()).map_err(|e| {
        EcosystemError::Image {
            path: path.to_owned(),
            reason: e.to_string(),
        }
    })
}

/// A top-down map of the plants: each a disc of its crown radius in its
/// species' colour (the plot's palette), tall species drawn over short
/// ones, over the terrain shaded by height. `width` pixels across x (in
/// 16..=16384), the height in proportion; a terrain so long in z that the
/// height would pass 16384 pixels is drawn narrower instead, the whole
/// terrain always in view at one scale.
pub fn plot_map(plants: &[Plant], species: &[Species], terrain: &Terrain, width: u32) -> RgbImage {
    let width = width.clamp(16, 16384);
    let px_per_m = (width as f32 / terrain.size.x).min(16384.0 / terrain.size.y);
    let width = ((terrain.size.x * px_per_m).round() as u32).clamp(1, 16384);
    let height = ((terrain.size.y * px_per_m).round() as u32).clamp(1, 16384);
    let lo = terrain.min_corner();
    let (hmin, hmax) = terrain
        .heights
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &h| (a.min(h), b.max(h)));
    let mut img = RgbImage::from_fn(width, height, |x, y| {
        let wx = lo.x + (x as f32 + 0.5) / px_per_m;
        let wz = lo.y + (y as f32 + 0.5) / px_per_m;
        let t = if hmax > hmin {
            (terrain.height(wx, wz) - hmin) / (hmax - hmin)
        } else {
            0.5
        };
        let shade = terrain
            .normal(wx, wz)
            .dot(glam::Vec3::new(-0.5, 0.8, -0.3).normalize())
            .max(0.0);
        let v = (140.0 + 60.0 * t) * (0.6 + 0.4 * shade);
        Rgb([v as u8, (v * 0.97) as u8, (v * 0.85) as u8])
    });
    let tallest = species
        .iter()
        .map(|s| s.ecology.max_height)
        .fold(0.0f32, f32::max);
    let mut order: Vec<usize> = (0..species.len()).collect();
    order.sort_by(|&a, &b| {
        species[a]
            .ecology
            .max_height
            .total_cmp(&species[b].ecology.max_height)
    });
    for &s in &order {
        let c = palette(s);
        let dark = Rgb([c.0[0] / 2, c.0[1] / 2, c.0[2] / 2]);
        // The tallest species is see-through, so the understory shows.
        let alpha = if species[s].ecology.max_height >= tallest && species.len() > 1 {
            0.55
        } else {
            1.0
        };
        for p in plants.iter().filter(|p| p.species as usize == s) {
            let r = (p.scale * species[s].ecology.max_radius * px_per_m).max(0.7);
            let cx = (p.position.x - lo.x) * px_per_m;
            let cz = (p.position.z - lo.y) * px_per_m;
            let (x0, x1) = ((cx - r).floor() as i64, (cx + r).ceil() as i64);
            let (z0, z1) = ((cz - r).floor() as i64, (cz + r).ceil() as i64);
            for y in z0..=z1 {
                for x in x0..=x1 {
                    let d2 = (x as f32 + 0.5 - cx).powi(2) + (y as f32 + 0.5 - cz).powi(2);
                    if d2 <= r * r {
                        let edge = r > 3.0 && d2 > (r - 1.0).powi(2);
                        if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height()
                        {
                            let under = *img.get_pixel(x as u32, y as u32);
                            let top = if edge { dark } else { c };
                            let a = if edge { 1.0 } else { alpha };
                            let mix = |k: usize| {
                                (a * top.0[k] as f32 + (1.0 - a) * under.0[k] as f32) as u8
                            };
                            img.put_pixel(x as u32, y as u32, Rgb([mix(0), mix(1), mix(2)]));
                        }
                    }
                }
            }
        }
    }
    img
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
    if v >= 1.0e6 && tick >= 1.0e5 {
        format!("{}M", v / 1.0e6)
    } else if v >= 10_000.0 && tick >= 1000.0 {
        format!("{}K", (v / 1000.0).round())
    } else if tick >= 1.0 {
        format!("{}", v.round())
    } else {
        let digits = (-tick.log10().floor()) as usize;
        format!("{v:.digits$}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_and_plot() {
        let mut s = Stats::new(vec!["oak".into(), "grass".into()]);
        s.push(0, &[10, 100], &[0.1, 0.01], &[0.001, 0.5]);
        s.push(1, &[9, 150], &[0.5, 0.02], &[0.125, 0.25]);
        assert_eq!(
            s.to_csv(),
            "step,oak_count,oak_mean_radius,oak_mean_mass,grass_count,grass_mean_radius,grass_mean_mass\n\
             0,10,0.1,0.001,100,0.01,0.5\n1,9,0.5,0.125,150,0.02,0.25\n"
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
