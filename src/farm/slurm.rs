//! Slurm job arrays: one array task per (frame, tile), running `sylva
//! render --tile I/N [--frame K]`, and a merge job that depends on the
//! whole array and runs `sylva merge` once per frame.
//!
//! The output folder (shared by the nodes, like the scene and the `sylva`
//! binary) holds `render.sbatch`, `merge.sbatch`, `parts/` (the partial
//! EXRs), `logs/` and the results: `image.exr` and `image.png` for a still,
//! `frame_NNNN.exr` and `.png` per frame for an animation. A task that is
//! requeued after a node failure resumes from its checkpoint in `parts/`.

use std::path::{Path, PathBuf};

/// What to submit.
#[derive(Clone, Debug)]
pub struct SlurmJob {
    /// The `sylva` binary the nodes run (absolute).
    pub sylva: PathBuf,
    /// The scene file (absolute).
    pub scene: PathBuf,
    /// The output folder (absolute).
    pub dir: PathBuf,
    pub tiles: u32,
    /// Frames `a..b` of the scene's camera path; `None` renders the still.
    pub frames: Option<(u32, u32)>,
    pub partition: Option<String>,
    /// Wall-clock limit per task, in Slurm's notation (`1:00:00`).
    pub time: Option<String>,
    /// CPUs per render task (each renders with that many threads).
    pub cpus_per_task: u32,
    /// Further `sylva render` options (`--width 640 --spp 64`), passed on.
    pub render_args: Vec<String>,
    /// The job name in `squeue`.
    pub name: String,
}

impl SlurmJob {
    /// Array tasks in all: tiles times frames.
    pub fn tasks(&self) -> u64 {
        let frames = self.frames.map_or(1, |(a, b)| (b - a) as u64);
        self.tiles as u64 * frames
    }

    /// The merged EXR of a frame (`None`: the still).
    pub fn merged(&self, frame: Option<u32>) -> PathBuf {
        match frame {
            Some(f) => self.dir.join(format!("frame_{f:04}.exr")),
            None => self.dir.join("image.exr"),
        }
    }
}

/// `s` quoted for bash (single quotes, `'` as `'\''`).
pub fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

fn quote_path(p: &Path) -> String {
    quote(&p.to_string_lossy())
}

fn directives(job: &SlurmJob, name: &str, log: &str) -> String {
    let mut s = String::from("#!/bin/bash\n");
    s += &format!("#SBATCH --job-name={name}\n");
    s += &format!(
        "#SBATCH --output={}\n",
        job.dir.join("logs").join(log).display()
    );
    if let Some(p) = &job.partition {
        s += &format!("#SBATCH --partition={p}\n");
    }
    if let Some(t) = &job.time {
        s += &format!("#SBATCH --time={t}\n");
    }
    s
}

/// The array job: task `k` renders tile `k % tiles` of frame `a + k / tiles`.
pub fn render_script(job: &SlurmJob) -> String {
    let mut s = directives(job, &job.name, "render-%A_%a.out");
    s += &format!("#SBATCH --array=0-{}\n", job.tasks() - 1);
    s += &format!("#SBATCH --cpus-per-task={}\n", job.cpus_per_task);
    s += "# Written by `sylva farm slurm`: one task per (frame, tile).\n";
    s += "set -euo pipefail\n";
    s += "task=${SLURM_ARRAY_TASK_ID}\n";
    s += &format!("tile=$((task % {}))\n", job.tiles);
    let extra: Vec<String> = job.render_args.iter().map(|a| quote(a)).collect();
    let mut cmd = format!(
        "exec {} render {} --tile \"$tile/{}\"",
        quote_path(&job.sylva),
        quote_path(&job.scene),
        job.tiles
    );
    let part = match job.frames {
        Some((a, _)) => {
            s += &format!("frame=$(({a} + task / {}))\n", job.tiles);
            cmd += " --frame \"$frame\"";
            "frame_$(printf %04d \"$frame\")_tile_$(printf %04d \"$tile\").exr"
        }
        None => "tile_$(printf %04d \"$tile\").exr",
    };
    for a in extra {
        cmd += &format!(" {a}");
    }
    cmd += &format!(
        " --threads \"${{SLURM_CPUS_PER_TASK:-1}}\" --quiet -o {}/\"{part}\"\n",
        quote_path(&job.dir.join("parts"))
    );
    s + &cmd
}

/// The part files of a frame (`None`: the still), in tile order.
pub fn part_names(job: &SlurmJob, frame: Option<u32>) -> Vec<PathBuf> {
    (0..job.tiles)
        .map(|t| {
            let name = match frame {
                Some(f) => format!("frame_{f:04}_tile_{t:04}.exr"),
                None => format!("tile_{t:04}.exr"),
            };
            job.dir.join("parts").join(name)
        })
        .collect()
}

/// The merge job, run after every array task succeeded: one `sylva merge`
/// per frame, to `image.exr` / `.png` or `frame_NNNN.exr` / `.png`.
pub fn merge_script(job: &SlurmJob) -> String {
    let mut s = directives(job, &format!("{}-merge", job.name), "merge-%j.out");
    s += "# Written by `sylva farm slurm`: merges the parts of each frame.\n";
    s += "set -euo pipefail\n";
    let frames: Vec<Option<u32>> = match job.frames {
        Some((a, b)) => (a..b).map(Some).collect(),
        None => vec![None],
    };
    for f in frames {
        let exr = job.merged(f);
        let parts: Vec<String> = part_names(job, f).iter().map(|p| quote_path(p)).collect();
        s += &format!(
            "{} merge --quiet -o {} --png {} \\\n    {}\n",
            quote_path(&job.sylva),
            quote_path(&exr),
            quote_path(&exr.with_extension("png")),
            parts.join(" \\\n    ")
        );
    }
    s
}

/// The job id `sbatch --parsable` prints (`ID` or `ID;cluster`).
pub fn parse_job_id(stdout: &str) -> Option<u64> {
    stdout.trim().split(';').next()?.trim().parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn job(frames: Option<(u32, u32)>) -> SlurmJob {
        SlurmJob {
            sylva: "/opt/sylva".into(),
            scene: "/data/it's.toml".into(),
            dir: "/scratch/out".into(),
            tiles: 4,
            frames,
            partition: Some("gpu".into()),
            time: Some("1:00:00".into()),
            cpus_per_task: 2,
            render_args: vec!["--spp".into(), "64".into()],
            name: "sylva".into(),
        }
    }

    #[test]
    fn array_covers_every_tile_and_frame() {
        let still = render_script(&job(None));
        assert!(still.contains("#SBATCH --array=0-3\n"), "{still}");
        assert!(still.contains("#SBATCH --partition=gpu\n#SBATCH --time=1:00:00\n"));
        assert!(still.contains("'/data/it'\\''s.toml' --tile \"$tile/4\" '--spp' '64'"));
        assert!(!still.contains("--frame"));
        let anim = render_script(&job(Some((10, 13))));
        assert!(anim.contains("#SBATCH --array=0-11\n"));
        assert!(anim.contains("frame=$((10 + task / 4))\n"));
        let merge = merge_script(&job(Some((10, 13))));
        assert_eq!(merge.matches(" merge --quiet").count(), 3);
        assert!(merge.contains("frame_0012_tile_0003.exr"));
        assert!(merge.contains("/scratch/out/frame_0011.png"));
        assert_eq!(parse_job_id("1234;cluster\n"), Some(1234));
        assert_eq!(parse_job_id("77\n"), Some(77));
        assert_eq!(parse_job_id("error"), None);
    }
}
