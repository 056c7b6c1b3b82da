//! Renders split over processes (issue 21): tiles, regions and sample
//! ranges merge into the single render bit for bit, for both integrators;
//! merge refuses parts that do not belong together; a render killed half
//! way resumes to the same bytes; camera paths pass through their keys.

use std::path::{Path, PathBuf};
use std::process::Command;
use sylva::output::partial::{Part, PartHeader, fnv1a64};
use sylva::render::merge::{MergeError, NamedPart, merge};
use sylva::render::region::{Region, SampleRange, split};
use sylva::render::{Film, FilmSettings, IntegratorKind, PartSpec, World};
use sylva::scene::LoadedScene;

const STILL_LIFE: &str = "ecosystems/still_life.toml";

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-farm-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The still life (meshes, so camera rays go in packets; glass, mirror,
/// depth of field) with the given integrator.
fn still_life(integrator: &str) -> LoadedScene {
    let text = std::fs::read_to_string(STILL_LIFE).unwrap().replace(
        "integrator = \"path\"",
        &format!("integrator = \"{integrator}\""),
    );
    sylva::scene::parse(Path::new(STILL_LIFE), text).unwrap()
}

struct Setup {
    scene: LoadedScene,
    world: World,
    settings: FilmSettings,
    kind: IntegratorKind,
    depth: u32,
}

fn setup(integrator: &str, width: u32, height: u32, spp: u32) -> Setup {
    let scene = still_life(integrator);
    let r = scene.render().unwrap().get_ref();
    let (kind, depth) = (r.integrator, r.max_depth);
    let overrides = sylva::scene::Overrides {
        width: Some(width),
        height: Some(height),
        ..Default::default()
    };
    let world = sylva::scene::build(&scene, &overrides).unwrap().0;
    let settings = FilmSettings {
        width,
        height,
        spp,
        seed: 3,
        ..r.film_settings()
    };
    Setup {
        scene,
        world,
        settings,
        kind,
        depth,
    }
}

impl Setup {
    fn whole(&self) -> Film {
        sylva::render::render_world(
            &self.world,
            self.kind,
            self.depth,
            &self.settings,
            &|_, _| {},
        )
    }

    fn part(&self, region: Region, samples: SampleRange) -> NamedPart {
        let spec = PartSpec { region, samples };
        let film = sylva::render::render_part_world(
            &self.world,
            self.kind,
            self.depth,
            &self.settings,
            &spec,
            Vec::new(),
            &|_| {},
            &|_, _| {},
        );
        let s = &self.settings;
        NamedPart {
            path: format!("part {region} {samples}").into(),
            part: Part {
                header: PartHeader {
                    scene: fnv1a64(self.scene.text.as_bytes()),
                    options: "lod=file,tlas=balanced".into(),
                    seed: s.seed,
                    frame: 0,
                    width: s.width,
                    height: s.height,
                    spp: s.spp,
                    samples: [samples.start, samples.end],
                    region: [region.x0, region.y0, region.x1, region.y1],
                    exposure: 1.0,
                },
                pixels: film.pixels,
            },
        }
    }
}

/// Every channel of two films, bit for bit.
fn assert_same_bits(a: &Film, b: &Film, what: &str) {
    let bits3 = |v: &[glam::Vec3]| -> Vec<[u32; 3]> {
        v.iter().map(|p| p.to_array().map(f32::to_bits)).collect()
    };
    assert_eq!((a.width, a.height), (b.width, b.height), "{what}");
    assert!(bits3(&a.color) == bits3(&b.color), "{what}: colour differs");
    assert!(
        bits3(&a.albedo) == bits3(&b.albedo),
        "{what}: albedo differs"
    );
    assert!(
        bits3(&a.normal) == bits3(&b.normal),
        "{what}: normal differs"
    );
    let d = |v: &[f32]| -> Vec<u32> { v.iter().map(|x| x.to_bits()).collect() };
    assert!(d(&a.depth) == d(&b.depth), "{what}: depth differs");
}

/// N = 1, 3, 7, 16 tiles of a 23 x 13 image (both prime), and every
/// one-pixel region of a 5 x 3 corner, merge into the single render.
#[test]
fn tiles_and_one_pixel_regions_merge_to_the_single_render() {
    for integrator in ["path", "whitted"] {
        let s = setup(integrator, 23, 13, 6);
        let whole = s.whole();
        assert!(
            whole.color.iter().any(|c| c.x > 0.0),
            "{integrator}: a black image"
        );
        for n in [1, 3, 7, 16] {
            let parts = split(23, 13, n)
                .unwrap()
                .into_iter()
                .map(|r| s.part(r, SampleRange::all(6)))
                .collect();
            let (merged, _) = merge(parts).unwrap();
            assert_same_bits(&merged, &whole, &format!("{integrator}, {n} tiles"));
        }
        // One-pixel regions for a corner, one rectangle for the rest.
        let mut parts = vec![
            s.part(
                Region {
                    x0: 5,
                    y0: 0,
                    x1: 23,
                    y1: 13,
                },
                SampleRange::all(6),
            ),
            s.part(
                Region {
                    x0: 0,
                    y0: 3,
                    x1: 5,
                    y1: 13,
                },
                SampleRange::all(6),
            ),
        ];
        for y in 0..3 {
            for x in 0..5 {
                let pixel = Region {
                    x0: x,
                    y0: y,
                    x1: x + 1,
                    y1: y + 1,
                };
                parts.push(s.part(pixel, SampleRange::all(6)));
            }
        }
        let (merged, _) = merge(parts).unwrap();
        assert_same_bits(&merged, &whole, &format!("{integrator}, one-pixel regions"));
    }
}

/// Sample ranges (split inside a packet of camera rays, and mixed with
/// tiles) merge into the full sample count bit for bit.
#[test]
fn sample_ranges_merge_to_the_full_count() {
    for integrator in ["path", "whitted"] {
        let s = setup(integrator, 17, 11, 11);
        let whole = s.whole();
        let full = Region::full(17, 11);
        let range = |a, b| SampleRange { start: a, end: b };
        let two = vec![s.part(full, range(0, 3)), s.part(full, range(3, 11))];
        let (merged, _) = merge(two).unwrap();
        assert_same_bits(&merged, &whole, &format!("{integrator}: 0..3 + 3..11"));
        // The top half in three ranges, the bottom half whole.
        let (top, bottom) = (
            Region {
                x0: 0,
                y0: 0,
                x1: 17,
                y1: 5,
            },
            Region {
                x0: 0,
                y0: 5,
                x1: 17,
                y1: 11,
            },
        );
        let mixed = vec![
            s.part(top, range(5, 11)),
            s.part(bottom, range(0, 11)),
            s.part(top, range(0, 1)),
            s.part(top, range(1, 5)),
        ];
        let (merged, _) = merge(mixed).unwrap();
        assert_same_bits(&merged, &whole, &format!("{integrator}: ranges and tiles"));
    }
}

#[test]
fn merge_refuses_parts_that_do_not_belong_together() {
    let s = setup("path", 9, 7, 4);
    let [a, b]: [Region; 2] = split(9, 7, 2).unwrap().try_into().unwrap();
    let all = SampleRange::all(4);
    let message = |parts: Vec<NamedPart>| -> String {
        let e: MergeError = merge(parts).expect_err("merge must fail");
        e.to_string()
    };
    // Another scene file.
    let mut other = s.part(b, all);
    other.part.header.scene ^= 1;
    other.path = "other-scene.exr".into();
    let m = message(vec![s.part(a, all), other]);
    assert!(
        m.contains("other-scene.exr") && m.contains("another scene"),
        "{m}"
    );
    // Another seed.
    let mut seeded = s.part(b, all);
    seeded.part.header.seed = 99;
    let m = message(vec![s.part(a, all), seeded]);
    assert!(m.contains("another seed (99)"), "{m}");
    // Overlapping regions, and overlapping sample ranges of one region.
    let wide = Region {
        x0: 0,
        y0: 0,
        x1: b.x0 + 1,
        y1: 7,
    };
    let m = message(vec![s.part(wide, all), s.part(b, all)]);
    let column = format!("pixels {},0,{},7", b.x0, b.x0 + 1);
    assert!(m.contains("overlap") && m.contains(&column), "{m}");
    let full = Region::full(9, 7);
    let range = |x, y| SampleRange { start: x, end: y };
    let m = message(vec![s.part(full, range(0, 3)), s.part(full, range(2, 4))]);
    assert!(m.contains("overlap") && m.contains("samples 2..3"), "{m}");
    // A missing tile, and a missing sample range.
    let m = message(vec![s.part(a, all)]);
    assert!(
        m.contains(&format!("{} pixels incomplete", b.pixels())) && m.contains(&b.to_string()),
        "{m}"
    );
    let m = message(vec![s.part(full, range(0, 3))]);
    assert!(m.contains("has 3 of its 4 samples"), "{m}");
}

fn sylva() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sylva"))
}

fn run_ok(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{cmd:?} failed: {stderr}");
    stderr
}

/// The command line end to end: `render --tile` parts written as EXRs and
/// `merge` give the bytes of `render --exr`; a part of another seed is
/// refused with a message naming both files.
#[test]
fn tiles_from_the_command_line_merge_to_the_same_bytes() {
    let dir = temp_dir("cli");
    let size = ["--width", "31", "--height", "19", "--spp", "3", "-q"];
    run_ok(
        sylva()
            .arg("render")
            .arg(STILL_LIFE)
            .args(size)
            .arg("-o")
            .arg(dir.join("single.png"))
            .arg("--exr")
            .arg(dir.join("single.exr")),
    );
    let mut parts = Vec::new();
    for i in 0..3 {
        let p = dir.join(format!("tile{i}.exr"));
        run_ok(
            sylva()
                .arg("render")
                .arg(STILL_LIFE)
                .args(size)
                .args(["--tile", &format!("{i}/3")])
                .arg("-o")
                .arg(&p),
        );
        parts.push(p);
    }
    run_ok(
        sylva()
            .arg("merge")
            .args(&parts)
            .arg("-o")
            .arg(dir.join("merged.exr"))
            .arg("--png")
            .arg(dir.join("merged.png")),
    );
    let read = |n: &str| std::fs::read(dir.join(n)).unwrap();
    assert!(
        read("merged.exr") == read("single.exr"),
        "the merged EXR differs"
    );
    assert!(
        read("merged.png") == read("single.png"),
        "the merged PNG differs"
    );
    let seeded = dir.join("seeded.exr");
    run_ok(
        sylva()
            .arg("render")
            .arg(STILL_LIFE)
            .args(size)
            .args(["--tile", "2/3", "--seed", "8"])
            .arg("-o")
            .arg(&seeded),
    );
    let out = sylva()
        .arg("merge")
        .arg(&parts[0])
        .arg(&parts[1])
        .arg(&seeded)
        .arg("-o")
        .arg(dir.join("bad.exr"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("seeded.exr belongs to another seed (8)") && err.contains("tile0.exr"),
        "{err}"
    );
    assert!(!dir.join("bad.exr").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A render killed (SIGKILL) after some blocks reached its checkpoint,
/// then run again, writes the bytes of an uninterrupted render and
/// removes the checkpoint.
#[test]
fn a_killed_render_resumes_to_the_same_bytes() {
    let dir = temp_dir("resume");
    let args = |name: &str| -> Vec<std::ffi::OsString> {
        let mut v: Vec<std::ffi::OsString> = [
            "render",
            STILL_LIFE,
            "--width",
            "160",
            "--height",
            "96",
            "--spp",
            "48",
            "--threads",
            "1",
            "--checkpoint-every",
            "0",
            "-o",
        ]
        .iter()
        .map(Into::into)
        .collect();
        v.push(dir.join(format!("{name}.png")).into());
        v.push("--exr".into());
        v.push(dir.join(format!("{name}.exr")).into());
        v
    };
    run_ok(sylva().args(args("whole")).arg("-q"));
    let folder = dir.join("resumed.png.checkpoint");
    let mut child = sylva().args(args("resumed")).arg("-q").spawn().unwrap();
    let start = std::time::Instant::now();
    let chunks = |f: &Path| {
        std::fs::read_dir(f)
            .map(|d| {
                d.filter_map(Result::ok)
                    .filter(|e| e.file_name().to_string_lossy().ends_with(".bin"))
                    .count()
            })
            .unwrap_or(0)
    };
    while chunks(&folder) < 3 {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the render ended before it was killed"
        );
        assert!(start.elapsed().as_secs() < 120, "no checkpoint appeared");
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    child.kill().unwrap();
    assert!(!child.wait().unwrap().success());
    assert!(
        !dir.join("resumed.png").exists(),
        "a killed render wrote its image"
    );
    let stderr = run_ok(sylva().args(args("resumed")));
    let line = stderr
        .lines()
        .find(|l| l.starts_with("resuming from"))
        .unwrap_or_else(|| panic!("no resume: {stderr}"));
    // "resuming from ...: K of N blocks done"
    let words: Vec<&str> = line.rsplit(": ").next().unwrap().split(' ').collect();
    let (done, total): (usize, usize) = (words[0].parse().unwrap(), words[2].parse().unwrap());
    assert!(done >= 3 && done < total, "{line}");
    let read = |n: &str| std::fs::read(dir.join(n)).unwrap();
    assert!(
        read("resumed.png") == read("whole.png"),
        "the resumed PNG differs"
    );
    assert!(
        read("resumed.exr") == read("whole.exr"),
        "the resumed EXR differs"
    );
    assert!(!folder.exists(), "the checkpoint was not removed");
    std::fs::remove_dir_all(&dir).unwrap();
}

const ANIMATED: &str = r#"
[render]
width = 12
height = 8
spp = 2
[camera]
position = [0.0, 1.0, 5.0]
look_at = [0.0, 0.5, 0.0]
fov = 40.0
[camera.path]
frames = 30
[[camera.path.key]]
frame = 0
position = [0.0, 1.0, 5.0]
look_at = [0.0, 0.5, 0.0]
[[camera.path.key]]
frame = 7
position = [3.0, 1.5, 4.0]
look_at = [0.2, 0.5, 0.0]
fov = 30.0
[[camera.path.key]]
frame = 19
position = [4.0, 2.5, -1.0]
look_at = [0.0, 0.7, 0.3]
fov = 50.0
[[camera.path.key]]
frame = 29
position = [-2.0, 1.0, -4.0]
look_at = [0.0, 0.5, 0.0]
[sky]
type = "constant"
color = [0.5, 0.6, 0.9]
[[material]]
name = "clay"
type = "diffuse"
color = [0.8, 0.5, 0.3]
[[sphere]]
center = [0.0, 0.5, 0.0]
radius = 0.5
material = "clay"
[ground]
material = "clay"
"#;

/// Catmull-Rom through the keys: each key's frame gives its pose exactly
/// (fov defaulting to [camera]'s), in between the curve moves on, and
/// before the first and after the last key it holds still.
#[test]
fn camera_paths_pass_through_their_keyframes() {
    use sylva::scene::camera_path::pose_at;
    let scene = sylva::scene::parse(Path::new("anim.toml"), ANIMATED.into()).unwrap();
    let camera = scene.camera().unwrap().get_ref();
    let keys = &camera.path.as_ref().unwrap().get_ref().keys;
    for k in keys {
        let p = pose_at(camera, k.frame);
        assert_eq!(p.position.to_array(), k.position, "frame {}", k.frame);
        assert_eq!(p.look_at.to_array(), k.look_at, "frame {}", k.frame);
        assert_eq!(p.fov, k.fov.unwrap_or(camera.fov), "frame {}", k.frame);
    }
    let poses: Vec<_> = (0..30).map(|f| pose_at(camera, f)).collect();
    for w in poses.windows(2) {
        assert!(w[0] != w[1], "the camera stops between keys");
        // Smooth: no frame-to-frame jump beyond a metre on this path.
        assert!((w[0].position - w[1].position).length() < 1.0);
    }
    assert_eq!(pose_at(camera, 40), poses[29]);

    // A turntable keeps its distance and turns 90 degrees in a quarter.
    let turn = ANIMATED.replace("frames = 30\n", "frames = 40\ntype = \"turntable\"\n");
    let turn = turn
        .split("[[camera.path.key]]")
        .next()
        .unwrap()
        .to_string()
        + "[sky]\ntype = \"constant\"\n";
    let scene = sylva::scene::parse(Path::new("turn.toml"), turn).unwrap();
    let camera = scene.camera().unwrap().get_ref();
    let center = glam::Vec3::from(camera.look_at);
    let start = glam::Vec3::from(camera.position) - center;
    for f in [0, 10, 17, 39] {
        let p = pose_at(camera, f);
        let r = p.position - center;
        assert!((r.length() - start.length()).abs() < 1e-5, "frame {f}");
        assert_eq!(p.look_at, center);
        let angle = f64::from(start.x * r.z - start.z * r.x)
            .atan2(f64::from(start.x * r.x + start.z * r.z));
        let expected = -(f as f64) / 40.0 * std::f64::consts::TAU;
        let wrapped = (angle - expected).rem_euclid(std::f64::consts::TAU);
        assert!(
            wrapped.min(std::f64::consts::TAU - wrapped) < 1e-5,
            "frame {f}: {angle}"
        );
    }
}

/// `--frames 6..8` (the scene built once) writes, for frame 7, the bytes of
/// `--frame 7`, and that frame is the still render from key 7's pose.
#[test]
fn frames_render_the_path_poses() {
    let dir = temp_dir("frames");
    std::fs::write(dir.join("anim.toml"), ANIMATED).unwrap();
    let key7 = ANIMATED
        .replace(
            "position = [0.0, 1.0, 5.0]\nlook_at = [0.0, 0.5, 0.0]\nfov = 40.0",
            "position = [3.0, 1.5, 4.0]\nlook_at = [0.2, 0.5, 0.0]\nfov = 30.0",
        )
        .split("[camera.path]")
        .collect::<Vec<_>>()
        .join("[camera.unused]");
    let key7 = key7.replace("[camera.unused]", "[unused]");
    // The still: the path's tables are cut out of the file.
    let still: String = {
        let mut keep = true;
        key7.lines()
            .filter(|l| {
                if l.starts_with('[') {
                    keep = !(l.starts_with("[unused]") || l.starts_with("[[camera.path.key]]"));
                }
                keep && !l.starts_with("frames =")
            })
            .map(|l| format!("{l}\n"))
            .collect()
    };
    std::fs::write(dir.join("still.toml"), still).unwrap();
    run_ok(
        sylva()
            .arg("render")
            .arg(dir.join("anim.toml"))
            .args(["--frames", "6..8", "-q", "-o"])
            .arg(dir.join("f###.exr")),
    );
    run_ok(
        sylva()
            .arg("render")
            .arg(dir.join("anim.toml"))
            .args(["--frame", "7", "-q", "-o"])
            .arg(dir.join("one.exr")),
    );
    run_ok(
        sylva()
            .arg("render")
            .arg(dir.join("still.toml"))
            .args(["-q", "-o"])
            .arg(dir.join("still.exr")),
    );
    let read = |n: &str| std::fs::read(dir.join(n)).unwrap();
    assert!(dir.join("f006.exr").exists());
    assert!(
        read("f007.exr") == read("one.exr"),
        "--frames and --frame differ"
    );
    assert!(
        read("f007.exr") == read("still.exr"),
        "frame 7 is not key 7's view"
    );
    assert!(
        read("f006.exr") != read("f007.exr"),
        "the camera did not move"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
