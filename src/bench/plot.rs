//! Log-log line plots with decade ticks, one line per metric and a legend,
//! drawn with the `image` crate and the small bitmap font and line helpers
//! of [`crate::output::draw`] (shared with the ecosystem plots).
//!
//! ```
//! use sylva::bench::plot::{Panel, log_log};
//! let panel = Panel { title: "TIME PER RAY (NS)", x_label: "INSTANCES",
//!     series: vec![("PRIMARY", vec![(1e3, 50.0), (1e7, 120.0)])] };
//! let img = log_log(&[panel], 640, 360);
//! assert_eq!(img.dimensions(), (640, 360));
//! ```

use image::{Rgb, RgbImage};

use super::SweepResult;
use crate::output::draw::{hline, line, palette, text, text_width, vline};

/// One panel: a title, an x-axis label and named series of (x, y) points
/// (non-positive or non-finite points are left out).
pub struct Panel<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub series: Vec<(&'a str, Vec<(f64, f64)>)>,
}

/// Decade range `[floor(log10 lo), ceil(log10 hi)]`, at least one decade.
pub fn decades(lo: f64, hi: f64) -> (i32, i32) {
    let a = lo.log10().floor() as i32;
    let b = (hi.log10().ceil() as i32).max(a + 1);
    (a, b)
}

/// Panels stacked vertically, each log-log with decade ticks and grid lines.
pub fn log_log(panels: &[Panel], width: u32, height: u32) -> RgbImage {
    let (width, height) = (width.max(320), height.max(200));
    let mut img = RgbImage::from_pixel(width, height, Rgb([255, 255, 255]));
    let n = panels.len().max(1) as u32;
    let panel_h = height / n;
    let (left, right) = (90u32, width - 24);
    for (pi, panel) in panels.iter().enumerate() {
        let top = pi as u32 * panel_h + 28;
        let bottom = (pi as u32 + 1) * panel_h - 40;
        let pts = || {
            panel
                .series
                .iter()
                .flat_map(|(_, s)| s.iter())
                .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        };
        let (xlo, xhi) = pts().fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.0), a.1.max(p.0)));
        let (ylo, yhi) = pts().fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.1), a.1.max(p.1)));
        if xlo > xhi {
            text(&mut img, left, top, "NO DATA", Rgb([0, 0, 0]));
            continue;
        }
        let (x0, x1) = decades(xlo, xhi);
        let (y0, y1) = decades(ylo, yhi);
        let px = |x: f64| {
            left as f64 + (x.log10() - x0 as f64) / (x1 - x0) as f64 * (right - left) as f64
        };
        let py = |y: f64| {
            bottom as f64 - (y.log10() - y0 as f64) / (y1 - y0) as f64 * (bottom - top) as f64
        };
        let grey = Rgb([225, 225, 225]);
        let ink = Rgb([60, 60, 60]);
        // Decade grid, ticks and labels ("1E3").
        for e in y0..=y1 {
            let y = py(10f64.powi(e)) as u32;
            hline(&mut img, left, right, y, grey);
            hline(&mut img, left - 4, left, y, Rgb([0, 0, 0]));
            let label = format!("1E{e}");
            text(
                &mut img,
                left.saturating_sub(8 + text_width(&label)),
                y.saturating_sub(5),
                &label,
                ink,
            );
        }
        for e in x0..=x1 {
            let x = px(10f64.powi(e)) as u32;
            vline(&mut img, x, top, bottom, grey);
            vline(&mut img, x, bottom, bottom + 4, Rgb([0, 0, 0]));
            let label = format!("1E{e}");
            text(
                &mut img,
                x.saturating_sub(text_width(&label) / 2),
                bottom + 8,
                &label,
                ink,
            );
        }
        hline(&mut img, left, right, bottom, Rgb([0, 0, 0]));
        vline(&mut img, left, top, bottom, Rgb([0, 0, 0]));
        text(
            &mut img,
            left + 6,
            top.saturating_sub(20),
            panel.title,
            Rgb([0, 0, 0]),
        );
        text(
            &mut img,
            right.saturating_sub(text_width(panel.x_label)),
            bottom + 22,
            panel.x_label,
            Rgb([0, 0, 0]),
        );
        // Lines with a 5x5 marker at each point.
        for (si, (_, s)) in panel.series.iter().enumerate() {
            let c = palette(si);
            let good: Vec<(f32, f32)> = s
                .iter()
                .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
                .map(|&(x, y)| (px(x) as f32, py(y) as f32))
                .collect();
            for w in good.windows(2) {
                line(&mut img, w[0], w[1], c);
            }
            for &(x, y) in &good {
                for dy in 0..5 {
                    hline(
                        &mut img,
                        (x as u32).saturating_sub(2),
                        x as u32 + 2,
                        (y as u32 + dy).saturating_sub(2),
                        c,
                    );
                }
            }
        }
        // Legend, top right inside the axes, on white.
        let wide = panel
            .series
            .iter()
            .map(|(n, _)| text_width(n))
            .max()
            .unwrap_or(0);
        let x = right.saturating_sub(wide + 40);
        for y in top + 2..top + 10 + 16 * panel.series.len() as u32 {
            hline(&mut img, x - 4, right - 2, y, Rgb([255, 255, 255]));
        }
        let mut ly = top + 6;
        for (si, (name, _)) in panel.series.iter().enumerate() {
            for dy in 0..8 {
                hline(&mut img, x, x + 16, ly + dy, palette(si));
            }
            text(&mut img, x + 22, ly - 1, name, Rgb([0, 0, 0]));
            ly += 16;
        }
    }
    img
}

/// The sweep's plot: time per ray (primary, shadow, flat primary) and bytes
/// per instance (instanced TLAS share, all accel bytes, flat) against the
/// instance count.
pub fn sweep_plot(r: &SweepResult, width: u32, height: u32) -> RgbImage {
    let by = |f: &dyn Fn(&super::Row) -> Option<f64>| -> Vec<(f64, f64)> {
        r.rows
            .iter()
            .filter_map(|row| f(row).map(|y| (row.instances as f64, y)))
            .collect()
    };
    let time = Panel {
        title: "TIME PER RAY (NS - WALL CLOCK OVER ALL THREADS)",
        x_label: "INSTANCES",
        series: vec![
            ("PRIMARY (TWO-LEVEL)", by(&|row| Some(row.primary_ns()))),
            ("SHADOW (TWO-LEVEL)", by(&|row| Some(row.shadow_ns()))),
            (
                "PRIMARY (FLAT)",
                by(&|row| row.flat_primary_mrays.map(|m| 1e3 / m)),
            ),
        ],
    };
    let bytes = Panel {
        title: "BYTES PER INSTANCE",
        x_label: "INSTANCES",
        series: vec![
            (
                "INSTANCE AND TLAS SHARE",
                by(&|row| Some(row.bytes_per_instance)),
            ),
            (
                "ALL ACCEL (WITH BLAS)",
                by(&|row| Some(row.accel_bytes as f64 / row.instances as f64)),
            ),
            ("FLAT BVH", by(&|row| row.flat_bytes_per_instance)),
        ],
    };
    log_log(&[time, bytes], width, height)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decade_ranges() {
        assert_eq!(decades(1000.0, 1e7), (3, 7));
        assert_eq!(decades(40.0, 60.0), (1, 2));
        assert_eq!(decades(50.0, 50.0), (1, 2));
    }

    #[test]
    fn lines_are_drawn_in_their_colour() {
        let p = Panel {
            title: "T",
            x_label: "X",
            series: vec![("A", vec![(10.0, 10.0), (1000.0, 1000.0)])],
        };
        let img = log_log(&[p], 400, 300);
        let c = palette(0);
        // The diagonal's midpoint (x = y = 100, the middle of both axes).
        let (left, right, top, bottom) = (90.0, 376.0, 28.0, 260.0);
        let (mx, my) = ((left + right) / 2.0, (top + bottom) / 2.0);
        let found = (-3..=3).any(|dx: i32| {
            (-3..=3).any(|dy: i32| {
                *img.get_pixel((mx as i32 + dx) as u32, (my as i32 + dy) as u32) == c
            })
        });
        assert!(found);
    }
}
