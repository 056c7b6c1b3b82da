//! `sylva diff`: compare two linear EXR renders (RMSE and maximum absolute
//! difference per channel), e.g. LOD on against `--lod off`.

use std::path::PathBuf;

/// Compare two EXR images of the same size: prints RMSE, maximum absolute
/// difference and the mean of the first image, over all RGB channels.
#[derive(clap::Args, Debug)]
pub struct DiffArgs {
    /// The reference image (linear EXR written by `sylva render --exr`).
    pub reference: PathBuf,
    /// The image to compare with it.
    pub other: PathBuf,
    /// Fail (exit status 1) when the RMSE is above this: for scripts and CI.
    /// Errors (a missing or unreadable file, different sizes) exit with 2.
    #[arg(long)]
    pub max_rmse: Option<f64>,
    /// Fail (exit status 1) when the largest difference is above this.
    #[arg(long)]
    pub max_difference: Option<f64>,
}

/// RMSE, maximum absolute difference and reference mean over all channels.
pub fn compare(a: &[glam::Vec3], b: &[glam::Vec3]) -> (f64, f64, f64) {
    let mut se = 0.0f64;
    let mut max = 0.0f64;
    let mut mean = 0.0f64;
    for (x, y) in a.iter().zip(b) {
        for c in 0..3 {
            let d = (x[c] - y[c]) as f64;
            se += d * d;
            max = max.max(d.abs());
            mean += x[c] as f64;
        }
    }
    let n = (a.len() * 3).max(1) as f64;
    ((se / n).sqrt(), max, mean / n)
}

pub fn run(args: DiffArgs) -> anyhow::Result<()> {
    for (flag, t) in [
        ("--max-rmse", args.max_rmse),
        ("--max-difference", args.max_difference),
    ] {
        if let Some(t) = t {
            anyhow::ensure!(t >= 0.0, "{flag} {t}: must be a number >= 0");
        }
    }
    for p in [&args.reference, &args.other] {
        anyhow::ensure!(
            p.extension().is_some_and(|e| e.eq_ignore_ascii_case("exr")),
            "{}: diff compares linear EXR files (.exr)",
            p.display()
        );
    }
    let (wa, ha, a) =
        sylva::output::exr::read_exr_rgb(&args.reference).map_err(anyhow::Error::msg)?;
    let (wb, hb, b) = sylva::output::exr::read_exr_rgb(&args.other).map_err(anyhow::Error::msg)?;
    anyhow::ensure!(
        (wa, ha) == (wb, hb),
        "{} is {wa}x{ha} but {} is {wb}x{hb}",
        args.reference.display(),
        args.other.display()
    );
    let (rmse, max, mean) = compare(&a, &b);
    println!(
        "{}x{}: RMSE {rmse:.6}, max |difference| {max:.6}, reference mean {mean:.6} (RMSE {:.3}% of the mean)",
        wa,
        ha,
        100.0 * rmse / mean.max(1e-12)
    );
    if let Some(t) = args.max_rmse.filter(|&t| rmse.is_nan() || rmse > t) {
        return Err(AboveThreshold(format!("RMSE {rmse:.6} is above --max-rmse {t}")).into());
    }
    if let Some(t) = args.max_difference.filter(|&t| max.is_nan() || max > t) {
        return Err(AboveThreshold(format!(
            "max |difference| {max:.6} is above --max-difference {t}"
        ))
        .into());
    }
    Ok(())
}

/// The images differ by more than a threshold: exit status 1 (any other
/// error is 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct AboveThreshold(pub String);

#[cfg(test)]
mod tests {
    use glam::Vec3;

    #[test]
    fn compare_is_hand_computed() {
        let a = vec![Vec3::new(1.0, 1.0, 1.0), Vec3::new(0.0, 0.0, 0.0)];
        let b = vec![Vec3::new(1.0, 1.0, 4.0), Vec3::new(0.0, 0.0, 0.0)];
        let (rmse, max, mean) = super::compare(&a, &b);
        assert!((rmse - (9.0f64 / 6.0).sqrt()).abs() < 1e-12);
        assert_eq!(max, 3.0);
        assert!((mean - 0.5).abs() < 1e-12);
    }
}
