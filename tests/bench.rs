//! Benchmark and ray-replay tests: `sylva trace` against brute force on a
//! small scene of meshes, spheres and boxes; NaN rays; bad input to
//! `sylva trace` and `sylva bench` (clear errors naming the file); a tiny
//! sweep through the library. Sizes are small: seconds, not minutes.

use std::path::{Path, PathBuf};
use std::process::Command;

use glam::{Affine3A, DVec3, EulerRot, Quat, Vec3, Vec3A};
use rand::RngExt;
use rand_pcg::Pcg64Mcg;
use sylva::accel::Ray;
use sylva::bench::forest;
use sylva::bench::replay::{self, Mode};
use sylva::bench::{BenchError, Prototypes, SweepConfig};
use sylva::geometry::{Analytic, Mesh};

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-bench-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn sylva(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sylva"))
        .args(args)
        .output()
        .expect("run sylva")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn read_f32s(path: &Path) -> Vec<f32> {
    std::fs::read(path)
        .unwrap()
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

const SPHERE_SCENE: &str = r#"
[render]
width = 8
height = 8
[camera]
position = [0.0, 0.0, 5.0]
look_at = [0.0, 0.0, 0.0]
fov = 40.0
[[material]]
name = "grey"
type = "diffuse"
color = [0.5, 0.5, 0.5]
[[sphere]]
center = [0.0, 0.0, -5.0]
radius = 1.0
material = "grey"
"#;

/// The mesh placements of the brute-force scene: (translate, rotate
/// degrees about x then y then z, uniform scale).
const PLACEMENTS: [([f32; 3], [f32; 3], f32); 3] = [
    ([0.0, -1.0, 0.0], [0.0, 0.0, 0.0], 0.3),
    ([2.5, -1.0, 1.0], [10.0, 70.0, -5.0], 0.25),
    ([-2.0, -1.5, -1.5], [0.0, 200.0, 15.0], 0.4),
];

fn world_from(t: [f32; 3], r: [f32; 3], s: f32) -> Affine3A {
    let [rx, ry, rz] = r.map(f32::to_radians);
    Affine3A::from_scale_rotation_translation(
        Vec3::splat(s),
        Quat::from_euler(EulerRot::ZYX, rz, ry, rx),
        Vec3::from(t),
    )
}

/// Writes the brute-force scene: a small tree mesh placed three times,
/// two spheres and a box. Returns the scene file, the world-space
/// triangles and the analytic shapes.
fn brute_scene(dir: &Path) -> (PathBuf, Vec<[DVec3; 3]>, Vec<Analytic>) {
    let tree = forest::tree(3, 400);
    let mesh = Mesh {
        positions: tree.positions.clone(),
        triangles: tree.triangles.clone(),
        ..Mesh::default()
    };
    sylva::geometry::ply::write_ply(&dir.join("tree.ply"), &mesh).unwrap();
    let mut text = String::from(
        r#"
[render]
width = 8
height = 8
[lod]
enabled = false    # brute force sees the full meshes
[camera]
position = [0.0, 0.0, 10.0]
look_at = [0.0, 0.0, 0.0]
fov = 40.0
[[material]]
name = "grey"
type = "diffuse"
color = [0.5, 0.5, 0.5]
[[sphere]]
center = [1.0, 1.5, 0.5]
radius = 0.8
material = "grey"
[[sphere]]
center = [-1.5, 0.5, 2.0]
radius = 0.5
material = "grey"
[[box]]
min = [-0.5, -2.0, -3.0]
max = [0.5, -0.5, -2.0]
material = "grey"
"#,
    );
    let mut tris = Vec::new();
    for (t, r, sc) in PLACEMENTS {
        text.push_str(&format!(
            "[[mesh]]\nfile = \"tree.ply\"\nmaterial = \"grey\"\ntranslate = {t:?}\nrotate = {r:?}\nscale = {sc:?}\n"
        ));
        let m = world_from(t, r, sc);
        for tri in &tree.triangles {
            tris.push(tri.map(|i| m.transform_point3(tree.positions[i as usize]).as_dvec3()));
        }
    }
    let analytic = vec![
        Analytic::Sphere {
            center: Vec3::new(1.0, 1.5, 0.5),
            radius: 0.8,
        },
        Analytic::Sphere {
            center: Vec3::new(-1.5, 0.5, 2.0),
            radius: 0.5,
        },
        Analytic::Box {
            min: Vec3::new(-0.5, -2.0, -3.0),
            max: Vec3::new(0.5, -0.5, -2.0),
        },
    ];
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    (path, tris, analytic)
}

/// Möller–Trumbore in f64, without the inside test: (t, the smallest
/// barycentric, negative outside the triangle).
fn tri_hit(o: DVec3, d: DVec3, [p0, p1, p2]: [DVec3; 3]) -> Option<(f64, f64)> {
    let (e1, e2) = (p1 - p0, p2 - p0);
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-300 {
        return None;
    }
    let s = o - p0;
    let u = s.dot(p) / det;
    let q = s.cross(e1);
    let v = d.dot(q) / det;
    let t = e2.dot(q) / det;
    (t > 0.0).then_some((t, u.min(v).min(1.0 - u - v)))
}

/// The nearest hit at t > 0 of a sphere (the quadratic) or a box (slabs),
/// in f64: a reference independent of `Analytic::intersect`.
fn analytic_hit(o: DVec3, d: DVec3, a: &Analytic) -> Option<f64> {
    match *a {
        Analytic::Sphere { center, radius } => {
            let oc = o - center.as_dvec3();
            let (qa, qb, qc) = (
                d.dot(d),
                2.0 * oc.dot(d),
                oc.dot(oc) - (radius as f64).powi(2),
            );
            let disc = qb * qb - 4.0 * qa * qc;
            if disc < 0.0 {
                return None;
            }
            let (t0, t1) = (
                (-qb - disc.sqrt()) / (2.0 * qa),
                (-qb + disc.sqrt()) / (2.0 * qa),
            );
            [t0, t1].into_iter().find(|&t| t > 0.0)
        }
        Analytic::Box { min, max } => {
            let (lo, hi) = (min.as_dvec3(), max.as_dvec3());
            let (mut near, mut far) = (0.0f64, f64::INFINITY);
            for k in 0..3 {
                let (t0, t1) = ((lo[k] - o[k]) / d[k], (hi[k] - o[k]) / d[k]);
                near = near.max(t0.min(t1));
                far = far.min(t0.max(t1));
            }
            (near <= far && far > 0.0).then_some(if near > 0.0 { near } else { far })
        }
        _ => unreachable!("the brute-force scene has spheres and boxes only"),
    }
}

/// Brute force closest hit over every triangle and every analytic shape:
/// (t or inf, whether a triangle passing within 1e-4 of the ray, in
/// barycentrics, lies at or before that hit: f32 may decide it either way).
fn brute(ray: &[f32; 6], tris: &[[DVec3; 3]], analytic: &[Analytic]) -> (f64, bool) {
    let o = DVec3::new(ray[0] as f64, ray[1] as f64, ray[2] as f64);
    let d = DVec3::new(ray[3] as f64, ray[4] as f64, ray[5] as f64);
    let mut best = f64::INFINITY;
    let mut edge_ts = Vec::new();
    for tri in tris {
        if let Some((t, margin)) = tri_hit(o, d, *tri) {
            if margin >= 0.0 && t < best {
                best = t;
            }
            if margin.abs() < 1e-4 {
                edge_ts.push(t);
            }
        }
    }
    for a in analytic {
        if let Some(t) = analytic_hit(o, d, a) {
            best = best.min(t);
        }
    }
    let near_edge = edge_ts.iter().any(|&t| t <= best * (1.0 + 1e-4) + 1e-6);
    (best, near_edge)
}

/// Rays from a sphere of radius 8 toward points near the centre, with
/// direction lengths from 0.3 to 3 (t is in those units).
fn random_rays(n: usize, seed: u64) -> Vec<[f32; 6]> {
    let mut r = Pcg64Mcg::new(seed as u128 | 1);
    (0..n)
        .map(|_| {
            let o = loop {
                let p = Vec3::new(
                    r.random_range(-1.0..1.0f32),
                    r.random_range(-1.0..1.0),
                    r.random_range(-1.0..1.0),
                );
                if p.length_squared() > 0.01 && p.length_squared() <= 1.0 {
                    break p.normalize() * 8.0;
                }
            };
            let target = Vec3::new(
                r.random_range(-3.0..3.0),
                r.random_range(-2.0..2.0),
                r.random_range(-3.0..3.0),
            );
            let d = (target - o).normalize() * r.random_range(0.3..3.0f32);
            [o.x, o.y, o.z, d.x, d.y, d.z]
        })
        .collect()
}

#[test]
fn trace_agrees_with_brute_force_closest_and_any_hit() {
    let dir = temp_dir("brute");
    let (scene, tris, analytic) = brute_scene(&dir);
    let rays = random_rays(3000, 9);
    let rays_path = dir.join("rays.f32");
    replay::write_rays(&rays_path, &rays).unwrap();
    let hits_path = dir.join("hits.f32");
    let out = sylva(&[
        "trace",
        s(&scene),
        "--rays",
        s(&rays_path),
        "--hits",
        s(&hits_path),
        "--threads",
        "2",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("rays 3000"), "{stdout}");
    let got = read_f32s(&hits_path);
    assert_eq!(got.len(), rays.len());
    let (mut hits, mut mesh_hits, mut edge_cases) = (0, 0, 0);
    for (i, ray) in rays.iter().enumerate() {
        let (want, near_edge) = brute(ray, &tris, &analytic);
        let g = got[i] as f64;
        let agree = if want.is_infinite() {
            g.is_infinite()
        } else {
            (g - want).abs() <= 1e-4 * want.max(1.0)
        };
        if !agree {
            assert!(near_edge, "ray {i}: trace {g}, brute force {want}");
            edge_cases += 1;
        }
        if want.is_finite() {
            hits += 1;
            if analytic.iter().all(|a| {
                let r = Ray::new(
                    Vec3A::new(ray[0], ray[1], ray[2]),
                    Vec3A::new(ray[3], ray[4], ray[5]),
                    0.0,
                    f32::INFINITY,
                );
                a.intersect(&r)
                    .is_none_or(|(t, _)| (t as f64 - want).abs() > 1e-6)
            }) {
                mesh_hits += 1;
            }
        }
    }
    // The scene is hit from many sides, meshes included; edge cases are rare.
    assert!(
        hits > 400 && mesh_hits > 100,
        "{hits} hits, {mesh_hits} on meshes"
    );
    assert!(edge_cases <= 3, "{edge_cases}");

    // Any hit: 1.0 exactly where closest hit found something.
    let any_path = dir.join("any.f32");
    let out = sylva(&[
        "trace",
        s(&scene),
        "--rays",
        s(&rays_path),
        "--hits",
        s(&any_path),
        "--any-hit",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let any = read_f32s(&any_path);
    for (i, (&a, &c)) in any.iter().zip(&got).enumerate() {
        assert_eq!(a == 1.0, c.is_finite(), "ray {i}");
        assert!(a == 1.0 || a == f32::INFINITY);
    }
}

#[test]
fn nan_and_degenerate_rays_are_counted_as_misses() {
    let dir = temp_dir("nan");
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, SPHERE_SCENE).unwrap();
    let rays = vec![
        [0.0, 0.0, 0.0, 0.0, 0.0, -2.0], // hits at t = 2 (units of |d| = 2)
        [f32::NAN, 0.0, 0.0, 0.0, 0.0, -1.0], // NaN origin
        [0.0, 0.0, 0.0, 0.0, f32::NAN, -1.0], // NaN direction
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],  // zero direction
        [0.0, 0.0, 0.0, 0.0, 0.0, f32::INFINITY],
        [0.0, 0.0, 0.0, 0.0, 0.0, 1.0], // misses
    ];
    let rays_path = dir.join("rays.f32");
    replay::write_rays(&rays_path, &rays).unwrap();
    let hits_path = dir.join("hits.f32");
    let out = sylva(&[
        "trace",
        s(&scene),
        "--rays",
        s(&rays_path),
        "--hits",
        s(&hits_path),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("rays 6, hits 1"), "{stdout}");
    assert!(stdout.contains("counted as misses) 4"), "{stdout}");
    let got = read_f32s(&hits_path);
    assert!((got[0] - 2.0).abs() < 1e-5, "{got:?}");
    assert!(got[1..].iter().all(|t| *t == f32::INFINITY), "{got:?}");

    // The library gives the same counts.
    let world = sylva::scene::build(
        &sylva::scene::parse(&scene, SPHERE_SCENE.into()).unwrap(),
        &Default::default(),
    )
    .unwrap()
    .0;
    let lib = replay::trace_rays(&world.accel, world.origin, &rays, Mode::Closest);
    assert_eq!((lib.hits, lib.invalid), (1, 4));
}

#[test]
fn ray_file_not_a_multiple_of_24_bytes_is_rejected() {
    let dir = temp_dir("size");
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, SPHERE_SCENE).unwrap();
    let rays = dir.join("odd_rays.f32");
    std::fs::write(&rays, [0u8; 50]).unwrap();
    let out = sylva(&["trace", s(&scene), "--rays", s(&rays)]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("odd_rays.f32")
            && err.contains("not a multiple of 24")
            && err.contains("2 trailing"),
        "{err}"
    );
    assert!(matches!(
        replay::check_ray_file(&rays),
        Err(BenchError::Invalid { .. })
    ));
    // A missing ray file names itself too.
    let out = sylva(&["trace", s(&scene), "--rays", s(&dir.join("nope.f32"))]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("nope.f32"));
}

#[test]
fn trace_into_an_unwritable_folder_fails_before_tracing() {
    let dir = temp_dir("trace-out");
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, SPHERE_SCENE).unwrap();
    let rays = dir.join("rays.f32");
    replay::write_rays(&rays, &[[0.0, 0.0, 0.0, 0.0, 0.0, -1.0]]).unwrap();
    // A folder below a regular file cannot exist, even for root.
    let blocker = dir.join("a_file");
    std::fs::write(&blocker, b"x").unwrap();
    let hits = blocker.join("hits.f32");
    let out = sylva(&["trace", s(&scene), "--rays", s(&rays), "--hits", s(&hits)]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("cannot write the output") && err.contains("hits.f32: Not a directory"),
        "{err}"
    );
}

#[test]
fn bench_rejects_max_below_min() {
    let dir = temp_dir("minmax");
    let out = sylva(&[
        "bench",
        "--min",
        "1e4",
        "--max",
        "1e3",
        "--out",
        s(&dir),
        "--synthetic",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--max (1000) is below --min (10000)"), "{err}");
    let out = sylva(&["bench", "--min", "-5", "--out", s(&dir)]);
    assert!(!out.status.success());
    let out = sylva(&["bench", "--min", "1.5", "--out", s(&dir)]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("whole number"));
}

#[test]
fn bench_rejects_a_memory_limit_too_small_for_one_step() {
    let dir = temp_dir("limit");
    let out = sylva(&[
        "bench",
        "--min",
        "1000",
        "--max",
        "1000",
        "--memory-limit",
        "1e6",
        "--out",
        s(&dir),
        "--synthetic",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("memory limit 1000000 bytes is too small to run one step"),
        "{err}"
    );
    assert!(!dir.join("bench.csv").exists());
}

#[test]
fn bench_rejects_an_unwritable_out_folder() {
    let dir = temp_dir("benchout");
    let blocker = dir.join("a_file");
    std::fs::write(&blocker, b"x").unwrap();
    let out_dir = blocker.join("results");
    let out = sylva(&["bench", "--synthetic", "--out", s(&out_dir)]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("a_file/results"), "{err}");
}

/// The inputs are checked before the output folder is made (issue 22: it
/// was left behind, empty).
#[test]
fn bench_rejects_a_missing_grammar_folder() {
    let dir = temp_dir("plants");
    let out = dir.join("o");
    let bench = |plants: &Path| {
        let args = ["bench", "--min", "10", "--max", "10", "--plants"];
        fails(&[&args[..], &[s(plants), "--out", s(&out)]].concat(), "")
    };
    let err = bench(&dir.join("no_plants_here"));
    assert!(
        err.contains("no_plants_here") && err.contains("--synthetic"),
        "{err}"
    );
    assert!(!out.exists());
    // A grammar that does not parse is found before the folder is made too.
    let plants = dir.join("plants");
    std::fs::create_dir(&plants).unwrap();
    for (file, _) in sylva::bench::GRAMMARS {
        std::fs::write(plants.join(file), "Axiom: F\nF -->\n").unwrap();
    }
    assert!(bench(&plants).contains("expected a header"));
    assert!(!out.exists());
}

/// A two-step sweep through the library: rows, flat memory, the CSV and
/// the plot.
#[test]
fn small_sweep_measures_every_column() {
    let dir = temp_dir("sweep");
    let cfg = SweepConfig {
        min: 100,
        max: 300,
        prototypes: Prototypes::Synthetic,
        ..SweepConfig::default()
    };
    let mut steps = 0;
    let r = sylva::bench::run_sweep(&cfg, &mut |e| {
        if let sylva::bench::Event::Done(_) = e {
            steps += 1;
        }
    })
    .unwrap();
    assert_eq!(steps, 2);
    assert_eq!(
        r.rows.iter().map(|r| r.instances).collect::<Vec<_>>(),
        vec![100, 300]
    );
    // forest::tree makes its count to within two triangles.
    assert!(
        r.unique_triangles.abs_diff(35_500) <= 6,
        "{}",
        r.unique_triangles
    );
    for row in &r.rows {
        // 50-byte records plus the TLAS share (64-byte target).
        assert!(
            row.bytes_per_instance >= 50.0 && row.bytes_per_instance <= 80.0,
            "{}",
            row.bytes_per_instance
        );
        assert!(row.primary_mrays > 0.0 && row.shadow_mrays > 0.0 && row.path_samples_per_s > 0.0);
        assert!(
            row.primary_hit_fraction > 0.5,
            "{}",
            row.primary_hit_fraction
        );
        // The flat copy holds every instance's triangles: thousands of
        // times the instanced bytes.
        let flat = row.flat_bytes_per_instance.unwrap();
        assert!(flat > 100.0 * row.bytes_per_instance, "{flat}");
    }
    let (csv, png) = r.write(&dir).unwrap();
    let text = std::fs::read_to_string(csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 3);
    assert_eq!(lines[0], sylva::bench::CSV_HEADER);
    let cols = lines[0].split(',').count();
    assert!(lines[1..].iter().all(|l| l.split(',').count() == cols));
    assert!(lines[1].starts_with("100,"));
    let img = image::open(png).unwrap();
    assert_eq!((img.width(), img.height()), (900, 720));

    // A limit below the first step's need is refused before any step.
    let tight = SweepConfig {
        memory_limit: 1_000_000,
        ..cfg
    };
    assert!(matches!(
        sylva::bench::run_sweep(&tight, &mut |_| {}),
        Err(BenchError::LimitTooSmall { .. })
    ));
}

// --- Command-line input checks (render, grow, simulate) ---------------------

/// Runs `sylva`, which must fail with `want` in its message; returns it.
fn fails(args: &[&str], want: &str) -> String {
    let out = sylva(args);
    let e = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(
        !out.status.success() && e.contains(want),
        "{args:?}: {e} (want {want})"
    );
    e
}

/// Runs `sylva`, which must succeed; returns its stdout.
fn succeeds(args: &[&str]) -> String {
    let out = sylva(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The smallest grammar.
const TINY_GRAMMAR: &str = "Axiom: F\nendlsystem\n";

/// A 20 m terrain and one small species placed by Poisson-disk sampling,
/// with `species` lines added to its `[[species]]` table.
fn tuft_ecosystem(species: &str) -> String {
    format!(
        "[terrain]\nsize = [20.0, 20.0]\nresolution = 9\n\
         [[species]]\nname = \"tuft\"\n{species}[species.ecology]\nmax_radius = 0.5\n\
         max_height = 0.4\ngrowth_rate = 0.3\nlifespan = 5.0\n[simulation]\nmode = \"poisson\"\n"
    )
}

/// Outputs that cannot be right are refused before any work, naming the
/// flag or file: the scene file itself, an unknown extension, the same
/// file twice; and so are out-of-range sizes and thread counts. A file's
/// own `spp = 0` names the file, not a flag that was not given.
#[test]
fn render_refuses_bad_outputs_and_values_up_front() {
    let dir = temp_dir("render-refuse");
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, SPHERE_SCENE).unwrap();
    fails(
        &["render", s(&scene), "-q", "-o", s(&scene)],
        "must end in .png or .exr",
    );
    assert_eq!(std::fs::read_to_string(&scene).unwrap(), SPHERE_SCENE);
    let png = dir.join("a.png");
    fails(
        &["render", s(&scene), "-q", "-o", s(&png), "--exr", s(&png)],
        "must end in .exr",
    );
    let exr = dir.join("a.exr");
    fails(
        &["render", s(&scene), "-q", "-o", s(&exr), "--exr", s(&exr)],
        "same file",
    );
    let e = fails(
        &["render", s(&scene), "-q", "-o", s(&dir.join("a.jpg"))],
        ".png or .exr",
    );
    assert!(e.contains("a.jpg"), "{e}");
    for (flag, v) in [("--width", "0"), ("--height", "70000")] {
        fails(
            &["render", s(&scene), "-q", "-o", s(&png), flag, v],
            &format!("{flag} {v}: must be in 1..=65536"),
        );
    }
    let big = ["--width", "60000", "--height", "60000"];
    let args = [&["render", s(&scene), "-q", "-o", s(&png)][..], &big[..]].concat();
    fails(&args, "more than 67108864 pixels");
    fails(
        &[
            "render",
            s(&scene),
            "-q",
            "-o",
            s(&png),
            "--threads",
            "100000",
        ],
        "--threads must be in 1..=1024",
    );
    let zero = dir.join("zero.toml");
    std::fs::write(
        &zero,
        SPHERE_SCENE.replace("height = 8", "height = 8\nspp = 0"),
    )
    .unwrap();
    let e = fails(
        &["render", s(&zero), "-q", "-o", s(&png)],
        "\"spp\" must be at least 1",
    );
    assert!(e.contains("zero.toml:"), "{e}");
    assert!(!png.exists() && !exr.exists());
    // `-o x.exr` writes an EXR (its magic), and --exr beside a PNG both.
    succeeds(&["render", s(&scene), "-q", "-o", s(&exr)]);
    assert_eq!(
        &std::fs::read(&exr).unwrap()[..4],
        &[0x76, 0x2f, 0x31, 0x01]
    );
    let out = sylva(&[
        "render",
        s(&scene),
        "-o",
        s(&png),
        "--exr",
        s(&dir.join("b.exr")),
    ]);
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("wrote ") && e.contains("a.png and ") && e.contains("b.exr"),
        "{e}"
    );
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
}

/// `grow` writes PLY or OBJ only and takes detail levels 0..4; `simulate` checks
/// all its outputs before simulating, so a bad `--stats` path leaves no
/// instance file behind.
#[test]
fn grow_and_simulate_check_their_outputs_first() {
    let dir = temp_dir("grow-sim-refuse");
    let grammar = dir.join("a.lsys");
    std::fs::write(&grammar, TINY_GRAMMAR).unwrap();
    fails(
        &["grow", s(&grammar), "-o", s(&dir.join("a.stl"))],
        "must end in .ply or .obj",
    );
    fails(
        &[
            "grow",
            s(&grammar),
            "--detail",
            "5",
            "-o",
            s(&dir.join("a.ply")),
        ],
        "--detail 5",
    );
    let eco = dir.join("eco.toml");
    std::fs::write(&eco, tuft_ecosystem("")).unwrap();
    let inst = dir.join("plants.instb");
    fails(
        &[
            "simulate",
            s(&eco),
            "-o",
            s(&inst),
            "--stats",
            s(&dir.join("nodir/s.csv")),
        ],
        "nodir/s.csv",
    );
    assert!(!inst.exists());
    fails(
        &["simulate", s(&eco), "-o", s(&inst), "--map-width", "0"],
        "--map-width 0: must be in 16..=16384",
    );
    succeeds(&[
        "simulate",
        s(&eco),
        "-o",
        s(&inst),
        "--stats",
        s(&dir.join("s.csv")),
    ]);
    assert!(inst.exists() && dir.join("s.csv").exists());
}

/// `diff` with a threshold fails when the images differ by more.
#[test]
fn diff_thresholds_set_the_exit_status() {
    let dir = temp_dir("diff-threshold");
    let scene = dir.join("scene.toml");
    // A sky, so that the two seeds' noise differs.
    let lit = format!("{SPHERE_SCENE}[sky]\ntype = \"constant\"\ncolor = [1.0, 1.0, 1.0]\n");
    std::fs::write(&scene, lit).unwrap();
    let (a, b) = (dir.join("a.exr"), dir.join("b.exr"));
    for (out, seed) in [(&a, "1"), (&b, "2")] {
        succeeds(&["render", s(&scene), "-q", "-o", s(out), "--seed", seed]);
    }
    let same = succeeds(&[
        "diff",
        s(&a),
        s(&a),
        "--max-rmse",
        "0",
        "--max-difference",
        "0",
    ]);
    assert!(same.contains("RMSE 0.000000"));
    fails(
        &["diff", s(&a), s(&b), "--max-rmse", "0"],
        "above --max-rmse 0",
    );
    succeeds(&["diff", s(&a), s(&b), "--max-rmse", "1e9"]);
    // Issue 22: 1 only for a difference above a threshold, 2 for errors.
    let status = |args: &[&str]| sylva(args).status.code();
    assert_eq!(status(&["diff", s(&a), s(&b), "--max-rmse", "0"]), Some(1));
    assert_eq!(
        status(&["diff", s(&a), s(&b), "--max-difference", "0"]),
        Some(1)
    );
    assert_eq!(status(&["diff", s(&a), s(&dir.join("none.exr"))]), Some(2));
    let small = dir.join("small.exr");
    succeeds(&["render", s(&scene), "-q", "-o", s(&small), "--width", "4"]);
    assert_eq!(
        status(&["diff", s(&a), s(&small), "--max-rmse", "0"]),
        Some(2)
    );
    assert_eq!(status(&["diff", s(&a), s(&b), "--max-rmse", "-1"]), Some(2));
}

/// Issue 22: `simulate`'s outputs are one set. A write that fails (here a
/// full device) leaves no instance file, no statistics and no temporary.
#[test]
fn r22_simulate_writes_all_its_outputs_or_none() {
    let dir = temp_dir("sim-set");
    let eco = dir.join("eco.toml");
    std::fs::write(&eco, tuft_ecosystem("")).unwrap();
    let (inst, plot) = (dir.join("plants.instb"), dir.join("p.png"));
    let args = ["simulate", s(&eco), "-o", s(&inst), "--plot", s(&plot)];
    let full = [&args[..], &["--stats", "/dev/full"]].concat();
    fails(&full, "/dev/full");
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    names.sort();
    assert_eq!(names, ["eco.toml"]);
    succeeds(&args);
    let before = std::fs::read(&inst).unwrap();
    let plotted = std::fs::read(&plot).unwrap();
    fails(&[&full[..], &["--seed", "9"]].concat(), "/dev/full");
    assert_eq!(
        std::fs::read(&inst).unwrap(),
        before,
        "the old set stays whole"
    );
    assert_eq!(std::fs::read(&plot).unwrap(), plotted);
}

/// Issue 22: rays piped in are read to their end (the count used to come
/// from the size of `/dev/stdin`, 0); a trailing partial ray is an error.
#[test]
fn r22_trace_reads_rays_from_a_pipe() {
    let dir = temp_dir("trace-pipe");
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, SPHERE_SCENE).unwrap();
    let rays: Vec<u8> = random_rays(1000, 5)
        .iter()
        .flat_map(|r| r.iter().flat_map(|x| x.to_le_bytes()))
        .collect();
    let run = |bytes: &[u8]| {
        let mut child = Command::new(env!("CARGO_BIN_EXE_sylva"))
            .args(["trace", s(&scene), "--rays", "/dev/stdin"])
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let mut stdin = child.stdin.take().unwrap();
        let bytes = bytes.to_vec();
        let writer = std::thread::spawn(move || std::io::Write::write_all(&mut stdin, &bytes));
        let out = child.wait_with_output().unwrap();
        let _ = writer.join();
        out
    };
    let out = run(&rays);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.starts_with("rays 1000,"),
        "{text}"
    );
    let out = run(&rays[..rays.len() - 5]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("19 trailing bytes"),
        "{err}"
    );
}

/// No command's output may overwrite one of its inputs or another output;
/// instance files go through the same atomic writer as images (a symbolic
/// link stays a link); `-o /dev/null` renders and writes nothing.
#[test]
fn outputs_never_overwrite_inputs_or_each_other() {
    let dir = temp_dir("no-overwrite");
    let grammar = dir.join("tuft.lsys");
    std::fs::write(&grammar, TINY_GRAMMAR).unwrap();
    let eco = dir.join("eco.toml");
    std::fs::write(&eco, tuft_ecosystem("grammar = \"tuft.lsys\"\n")).unwrap();
    let inst = dir.join("p.instb");
    fails(
        &["simulate", s(&eco), "-o", s(&inst), "--plot", s(&inst)],
        "two outputs name the same file",
    );
    fails(
        &["simulate", s(&eco), "-o", s(&grammar)],
        "would overwrite the input",
    );
    assert_eq!(std::fs::read_to_string(&grammar).unwrap(), TINY_GRAMMAR);
    std::fs::create_dir_all(dir.join("real")).unwrap();
    let link = dir.join("link.instb");
    std::os::unix::fs::symlink("real/p.instb", &link).unwrap();
    succeeds(&["simulate", s(&eco), "-o", s(&link)]);
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert_eq!(
        &std::fs::read(dir.join("real/p.instb")).unwrap()[..8],
        b"SYLVINST"
    );
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, SPHERE_SCENE).unwrap();
    let rays = dir.join("rays.f32");
    replay::write_rays(&rays, &[[0.0, 0.0, 0.0, 0.0, 0.0, -1.0]]).unwrap();
    fails(
        &["trace", s(&scene), "--rays", s(&rays), "--hits", s(&rays)],
        "would overwrite the input",
    );
    succeeds(&["render", s(&scene), "-q", "-o", "/dev/null"]);
    assert!(!std::fs::metadata("/dev/null").unwrap().is_file());
}

/// Validation errors carry the field's own line, from `render` (the scene
/// loader) and from `simulate` alike, even in a species' sub-table.
#[test]
fn ecosystem_validation_errors_name_the_fields_line() {
    let dir = temp_dir("eco-field-line");
    let text = "[render]\nwidth = 8\nheight = 8\n[camera]\nposition = [0.0, 5.0, 20.0]\n\
        look_at = [0.0, 0.0, 0.0]\nfov = 40.0\n[[material]]\nname = \"grey\"\ntype = \"diffuse\"\n\
        [terrain]\nsize = [20.0, 20.0]\nresolution = 9\nmaterial = \"grey\"\n\
        [[species]]\nname = \"tuft\"\ngrammar = \"t.lsys\"\nmaterials = { bark = \"grey\" }\n\
        [species.ecology]\nmax_radius = 0.5\nmax_height = 0.4\ngrowth_rate = 0.3\n\
        lifespan = 5.0\nmin_distance = 0.0001\n\
        [simulation]\nmode = \"poisson\"\nmax_plants = 1000\n";
    let eco = dir.join("eco.toml");
    std::fs::write(&eco, text).unwrap();
    std::fs::write(dir.join("t.lsys"), TINY_GRAMMAR).unwrap();
    let line_of =
        |text: &str, first: &str| text.lines().position(|l| l.starts_with(first)).unwrap() + 1;
    let want = format!(
        "eco.toml:{}:1: species[0].ecology.min_distance",
        line_of(text, "min_distance")
    );
    fails(&["simulate", s(&eco), "-o", s(&dir.join("p.instb"))], &want);
    fails(
        &["render", s(&eco), "-q", "-o", s(&dir.join("p.png"))],
        &want,
    );
    // A whole-table error points at the table's header.
    let both = text.replace(
        "material = \"grey\"\n[[species]]",
        "material = \"grey\"\n[terrain.noise]\nfrequency = 0.1\nheight = 1.0\n\
         [terrain.heightmap]\npath = \"h.png\"\nheight = 1.0\n[[species]]",
    );
    assert_ne!(both, text);
    std::fs::write(&eco, &both).unwrap();
    fails(
        &["simulate", s(&eco), "-o", s(&dir.join("p.instb"))],
        &format!("eco.toml:{}:1: terrain", line_of(&both, "[terrain]")),
    );
}

/// Image inputs (an environment map, a heightmap) are inputs too; flags are
/// named when they are out of range; `info` prints its counts on stdout.
#[test]
fn image_inputs_and_flag_ranges_are_checked() {
    let dir = temp_dir("image-inputs");
    let env = dir.join("env.exr");
    let lit = dir.join("lit.toml");
    std::fs::write(&lit, format!("{SPHERE_SCENE}[sky]\ntype = \"constant\"\n")).unwrap();
    succeeds(&["render", s(&lit), "-q", "-o", s(&env)]);
    let scene = dir.join("env.toml");
    std::fs::write(
        &scene,
        format!("{SPHERE_SCENE}[sky]\ntype = \"envmap\"\nfile = \"env.exr\"\n"),
    )
    .unwrap();
    let before = std::fs::read(&env).unwrap();
    fails(
        &["render", s(&scene), "-q", "-o", s(&env)],
        "would overwrite the input",
    );
    assert_eq!(std::fs::read(&env).unwrap(), before);
    let grammar = dir.join("a.lsys");
    std::fs::write(&grammar, TINY_GRAMMAR).unwrap();
    let ply = dir.join("a.ply");
    fails(
        &["grow", s(&grammar), "--sides", "2", "-o", s(&ply)],
        "--sides 2: must be in 3..=64",
    );
    fails(
        &["derive", s(&grammar), "--limit", "0"],
        "--limit 0: must be in 1..=200000000",
    );
    fails(
        &["diff", s(&env), s(&grammar)],
        "diff compares linear EXR files",
    );
    let stdout = succeeds(&["info", s(&scene)]);
    assert!(
        stdout.contains("instances ") && stdout.contains("memory: "),
        "{stdout}"
    );
}

/// `--order sorted` (the default) traces a shuffled batch in coherent
/// order and gives the bits, counts and tallies of tracing it as given,
/// in every mode, invalid rays included; a wide scanline batch is left as
/// given.
#[test]
fn sorted_trace_matches_given_order() {
    use sylva::accel::{Blas, TwoLevelBvh, ray_order};
    use sylva::bench::replay::{Order, trace_rays_in};
    let tree = forest::tree(3, 600);
    let blas = vec![Blas::build(&tree.positions, &tree.triangles)];
    let scene = TwoLevelBvh::build(blas, forest::instances(9, 3000, 170.0, 1), vec![]);
    let eye = Vec3::new(85.0, 1.7, 85.0);
    let camera = forest::camera_rays(96, 48, eye, eye + Vec3::new(1.0, 0.02, 0.4), 60.0);
    let mut rng = Pcg64Mcg::new(11);
    // Camera rays shuffled, and rays from all over the forest (bounces).
    let mut rays: Vec<[f32; 6]> = forest::shuffled(&camera, 3)
        .iter()
        .map(|r| {
            let (o, d) = (r.origin, r.direction);
            [o.x, o.y, o.z, d.x, d.y, d.z]
        })
        .collect();
    for _ in 0..3000 {
        let mut v = || rng.random_range(-1.0f32..1.0);
        let o = [85.0 + 80.0 * v(), 5.0 + 4.0 * v(), 85.0 + 80.0 * v()];
        rays.push([o[0], o[1], o[2], v(), v(), v()]);
    }
    rays[5] = [0.0, 1.0, 0.0, f32::NAN, 0.0, 1.0];
    rays[700] = [0.0; 6];
    let od = |r: &[f32; 6]| (Vec3A::new(r[0], r[1], r[2]), Vec3A::new(r[3], r[4], r[5]));
    assert!(ray_order::coherent_order(&rays, od).is_some());
    for mode in [Mode::Closest, Mode::Any, Mode::Counted] {
        let given = trace_rays_in(&scene, DVec3::ZERO, &rays, mode, Order::Given);
        let sorted = trace_rays_in(&scene, DVec3::ZERO, &rays, mode, Order::Sorted);
        let bits = |t: &[f32]| t.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&given.t), bits(&sorted.t), "{mode:?}");
        assert_eq!((given.hits, given.invalid), (sorted.hits, sorted.invalid));
        assert_eq!(given.counts, sorted.counts);
        assert_eq!(given.invalid, 2);
        assert!(given.hits > 1000, "{mode:?}: {} hits", given.hits);
    }
    // 128 cells across 1024 columns: 8 rays a cell along a row.
    let scanline: Vec<[f32; 6]> = forest::camera_rays(1024, 16, eye, eye + Vec3::X, 60.0)
        .iter()
        .map(|r| {
            let (o, d) = (r.origin, r.direction);
            [o.x, o.y, o.z, d.x, d.y, d.z]
        })
        .collect();
    assert!(ray_order::coherent_order(&scanline, od).is_none());
}
