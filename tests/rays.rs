//! `sylva rays` and `sylva trace --expect`: camera rays are the film's own
//! camera rays in the file's coordinates, every kind's answer key agrees
//! 100% with `sylva trace` on the same file, the orders are permutations
//! of the scanline order, and a wrong key fails with exit status 1 (2 for
//! an error).

use glam::{DVec3, Vec2, Vec3};
use std::path::{Path, PathBuf};
use std::process::Command;
use sylva::render::sampler::Sampler;
use sylva::render::{FilmSettings, filter::Filter};

/// Far from the file's origin, so that rays must be moved back into the
/// file's coordinates: the camera at (5000, 2, -3000).
const SCENE: &str = r#"
[render]
width = 24
height = 16
spp = 2
max_depth = 3
filter = "box"
seed = 3
[camera]
position = [5000.0, 2.0, -3000.0]
look_at = [5000.0, 0.5, -3006.0]
fov = 50.0
[sun]
direction = [0.4, 1.0, 0.2]
irradiance = 1000.0
[sky]
type = "constant"
color = [0.3, 0.4, 0.6]
[[material]]
name = "white"
type = "diffuse"
color = [0.7, 0.7, 0.7]
[[sphere]]
center = [5000.0, 0.8, -3006.0]
radius = 0.8
material = "white"
[ground]
height = 0.0
size = 200.0
center = [5000.0, -3000.0]
material = "white"
"#;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-rays-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn sylva(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_sylva"))
        .args(args)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.code().unwrap_or(-1), text)
}

fn f32s(path: &Path) -> Vec<f32> {
    std::fs::read(path)
        .unwrap()
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

fn scene_file(dir: &Path) -> PathBuf {
    let p = dir.join("scene.toml");
    std::fs::write(&p, SCENE).unwrap();
    p
}

fn write_rays(
    dir: &Path,
    scene: &Path,
    kind: &str,
    count: &str,
    order: &str,
) -> (PathBuf, PathBuf) {
    let rays = dir.join(format!("{kind}-{order}.f32"));
    let hits = dir.join(format!("{kind}-{order}-hits.f32"));
    let (code, out) = sylva(&[
        "rays",
        scene.to_str().unwrap(),
        "--kind",
        kind,
        "--count",
        count,
        "--order",
        order,
        "-o",
        rays.to_str().unwrap(),
        "--hits",
        hits.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{out}");
    (rays, hits)
}

/// Two passes of camera rays: ray `k` is sample `k / 384` of pixel
/// `k % 384`, the film's own camera ray moved by the world's origin; and
/// (independently of that code) each starts at the camera and passes
/// through its pixel's box-filter footprint.
#[test]
fn camera_rays_are_the_films_camera_rays_in_file_coordinates() {
    let dir = temp_dir("camera");
    let scene_path = scene_file(&dir);
    let (rays, _) = write_rays(&dir, &scene_path, "camera", "768", "scanline");
    let got = f32s(&rays);
    assert_eq!(got.len(), 768 * 6);
    let scene = sylva::scene::load(&scene_path).unwrap();
    let (world, _) = sylva::scene::build(&scene, &Default::default()).unwrap();
    let settings = FilmSettings {
        width: 24,
        height: 16,
        spp: 2,
        seed: 3,
        filter: Filter::by_name("box").unwrap(),
    };
    let eye = Vec3::new(5000.0, 2.0, -3000.0);
    for k in 0..768u32 {
        let (pass, pixel) = (k / 384, k % 384);
        let (x, y) = (pixel % 24, pixel / 24);
        let mut sampler = Sampler::new(3, pixel as u64, pass as u64);
        let r = sylva::render::film::camera_ray(&world, &settings, x, y, pass, &mut sampler);
        let o = (r.origin.as_dvec3() + world.origin).as_vec3();
        let want = [o.x, o.y, o.z, r.direction.x, r.direction.y, r.direction.z];
        let g: [f32; 6] = got[k as usize * 6..k as usize * 6 + 6].try_into().unwrap();
        assert_eq!(g, want, "ray {k}");
        assert_eq!(
            Vec3::new(g[0], g[1], g[2]),
            eye,
            "ray {k} starts at the camera"
        );
        let d = Vec3::new(g[3], g[4], g[5]);
        let f: Vec2 = world.camera.project(d * 10.0).unwrap();
        assert!(
            f.x >= x as f32 - 1e-3
                && f.x <= x as f32 + 1.001
                && f.y >= y as f32 - 1e-3
                && f.y <= y as f32 + 1.001,
            "ray {k} of pixel ({x}, {y}) lands at {f}"
        );
    }
    assert_eq!(world.origin, DVec3::new(5000.0, 2.0, -3000.0));
    let _ = std::fs::remove_dir_all(&dir);
}

/// `sylva rays --hits` is the key `sylva trace --expect` checks: 100% for
/// every kind; a key with one hit turned into a miss fails with status 1;
/// a key of the wrong length is an error, status 2.
#[test]
fn answer_keys_agree_with_trace_and_wrong_keys_fail() {
    let dir = temp_dir("keys");
    let scene = scene_file(&dir);
    let s = scene.to_str().unwrap();
    for kind in ["camera", "shadow", "diffuse", "path"] {
        let (rays, hits) = write_rays(&dir, &scene, kind, "2000", "scanline");
        let t = f32s(&hits);
        assert_eq!(t.len(), 2000, "{kind}");
        let hit = t.iter().filter(|v| v.is_finite()).count();
        assert!(
            hit > 0 && (kind == "shadow" || hit < 2000),
            "{kind}: {hit} hits of 2000"
        );
        let (code, out) = sylva(&[
            "trace",
            s,
            "--rays",
            rays.to_str().unwrap(),
            "--expect",
            hits.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{kind}: {out}");
        assert!(
            out.contains("hit or miss 1.000000 (2000 of 2000)"),
            "{kind}: {out}"
        );
        assert!(out.contains("t within 1e-4 1.000000"), "{kind}: {out}");
        if kind == "camera" {
            let mut wrong = t.clone();
            let k = wrong.iter().position(|v| v.is_finite()).unwrap();
            wrong[k] = f32::INFINITY;
            let bad = dir.join("wrong.f32");
            let bytes: Vec<u8> = wrong.iter().flat_map(|v| v.to_le_bytes()).collect();
            std::fs::write(&bad, bytes).unwrap();
            let args = [
                "trace",
                s,
                "--rays",
                rays.to_str().unwrap(),
                "--expect",
                bad.to_str().unwrap(),
                "--min-agreement",
                "1",
            ];
            let (code, out) = sylva(&args);
            assert_eq!(code, 1, "{out}");
            assert!(
                out.contains(&format!("first ray that disagrees: {k}")),
                "{out}"
            );
            std::fs::write(&bad, [0u8; 8]).unwrap();
            let (code, out) = sylva(&args);
            assert_eq!(code, 2, "{out}");
            assert!(
                out.contains("2 values, but") && out.contains("2000 rays"),
                "{out}"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Morton and random orders hold the scanline rays (and their hits),
/// each once, in another order.
#[test]
fn morton_and_random_orders_are_permutations_of_scanline() {
    let dir = temp_dir("orders");
    let scene = scene_file(&dir);
    let records = |rays: &Path, hits: &Path| -> Vec<[u32; 7]> {
        let (r, h) = (f32s(rays), f32s(hits));
        h.iter()
            .enumerate()
            .map(|(k, t)| {
                let mut rec = [0u32; 7];
                for i in 0..6 {
                    rec[i] = r[k * 6 + i].to_bits();
                }
                rec[6] = t.to_bits();
                rec
            })
            .collect()
    };
    let (r, h) = write_rays(&dir, &scene, "path", "1500", "scanline");
    let scanline = records(&r, &h);
    let mut sorted = scanline.clone();
    sorted.sort();
    for order in ["morton", "random"] {
        let (r, h) = write_rays(&dir, &scene, "path", "1500", order);
        let other = records(&r, &h);
        assert_ne!(other, scanline, "{order} is another order");
        let mut s = other.clone();
        s.sort();
        assert_eq!(s, sorted, "{order} holds the same rays");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
