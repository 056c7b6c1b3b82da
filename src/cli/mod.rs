//! Command-line front end: argument parsing and progress only.

pub mod bench;
pub mod diff;
pub mod export;
pub mod farm;
pub mod info;
pub mod lsys;
pub mod merge;
pub mod rays;
pub mod render;
pub mod simulate;
pub mod texture;
pub mod trace;

use indicatif::{ProgressBar, ProgressStyle};

/// A progress bar on stderr (hidden when stderr is not a terminal).
pub fn progress_bar(total: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix:>10} [{bar:40}] {pos}/{len} {elapsed_precise} eta {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_prefix(what.to_string());
    bar
}

/// Peak resident set size of this process in bytes (Linux `VmHWM`).
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Bytes as a short human string.
pub fn human_bytes(b: u64) -> String {
    let b = b as f64;
    if b >= 1024.0 * 1024.0 * 1024.0 {
        format!("{:.2} GiB", b / (1024.0 * 1024.0 * 1024.0))
    } else if b >= 1024.0 * 1024.0 {
        format!("{:.1} MiB", b / (1024.0 * 1024.0))
    } else if b >= 1024.0 {
        format!("{:.1} KiB", b / 1024.0)
    } else {
        format!("{b} B")
    }
}

/// Checks, before any work, that every output can be written, that no two
/// name the same file and that none is one of the `inputs` (a scene,
/// grammar or ray file the command reads).
pub fn check_outputs(
    outputs: &[&std::path::Path],
    inputs: &[impl AsRef<std::path::Path>],
) -> anyhow::Result<()> {
    for (k, out) in outputs.iter().enumerate() {
        if let Some(input) = inputs
            .iter()
            .map(|i| i.as_ref())
            .find(|i| sylva::output::same_file(out, i))
        {
            anyhow::bail!(
                "the output {} would overwrite the input {}",
                out.display(),
                input.display()
            );
        }
        if let Some(other) = outputs[..k]
            .iter()
            .find(|o| sylva::output::same_file(out, o))
        {
            anyhow::bail!(
                "two outputs name the same file: {} and {}",
                other.display(),
                out.display()
            );
        }
        render::check_writable(out)?;
    }
    Ok(())
}

/// Most worker threads `--threads` takes (each has a stack; far more than
/// cores only slows the work).
pub const MAX_THREADS: usize = 1024;

/// Checks a `--threads` value.
pub fn check_threads(threads: Option<usize>) -> anyhow::Result<()> {
    if let Some(n) = threads {
        anyhow::ensure!(
            (1..=MAX_THREADS).contains(&n),
            "--threads must be in 1..={MAX_THREADS}"
        );
    }
    Ok(())
}

/// Runs `f` on a rayon pool of `threads` threads (all cores when `None`).
pub fn with_threads<T: Send>(
    threads: Option<usize>,
    f: impl FnOnce() -> T + Send,
) -> anyhow::Result<T> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    check_threads(threads)?;
    if let Some(n) = threads {
        builder = builder.num_threads(n);
    }
    let pool = builder.build()?;
    Ok(pool.install(f))
}
