//! Right at landscape scale: images that do not depend on where the world's
//! origin is or on the spawned rays' offsets, spawned rays that never hit
//! their own surface, LOD that keeps coverage, and agreement with Mitsuba 3
//! on the peers' forest near the origin (`tests/data/peers_forest_1e3/`).

use glam::{Affine3A, DVec3, Quat, Vec3, Vec3A};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use std::path::{Path, PathBuf};
use sylva::accel::{self, Ray};
use sylva::geometry::{Analytic, Mesh};
use sylva::render::camera::Camera;
use sylva::render::material::Material;
use sylva::render::spawn::{shadow_ray, spawn_ray};
use sylva::render::warp::Distribution1D;
use sylva::render::world::{ShadingMesh, World};
use sylva::render::{Film, FilmSettings, render_world};

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/peers_forest_1e3")
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-landscape-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Renders scene text (resolved against `dir`) with `--lod` `lod`, the
/// world's offsets scaled by `offset_scale`.
fn render(text: &str, dir: &Path, lod: bool, spp: u32, offset_scale: f32) -> Film {
    let scene = sylva::scene::parse(&dir.join("scene.toml"), text.to_string()).unwrap();
    let r = scene.render().unwrap().get_ref();
    let settings = FilmSettings {
        spp,
        ..r.film_settings()
    };
    let overrides = sylva::scene::Overrides {
        lod: Some(lod),
        ..Default::default()
    };
    let mut world = sylva::scene::build(&scene, &overrides).unwrap().0;
    world.ray_offset_scale = offset_scale;
    render_world(&world, r.integrator, r.max_depth, &settings, &|_, _| {})
}

/// Means of the 8-row bands of 8x8 blocks (as `shared/peers/exr_compare.py`
/// computes them), and the image mean.
fn bands(width: usize, height: usize, color: &[Vec3]) -> (Vec<f64>, f64) {
    let luma = |c: &Vec3| (c.x as f64 + c.y as f64 + c.z as f64) / 3.0;
    let w8 = width / 8 * 8;
    let b = (0..height / 8)
        .map(|band| {
            let rows = band * 8..band * 8 + 8;
            let sum: f64 = rows
                .flat_map(|y| color[y * width..y * width + w8].iter())
                .map(luma)
                .sum();
            sum / (8 * w8) as f64
        })
        .collect();
    let mean = color.iter().map(luma).sum::<f64>() / color.len() as f64;
    (b, mean)
}

/// Mean ratio and the worst band ratio of `a` against `reference`.
fn compare(a: &Film, reference: (&[Vec3], usize, usize)) -> (f64, f64) {
    let (rc, w, h) = reference;
    assert_eq!((a.width as usize, a.height as usize), (w, h));
    let (ba, ma) = bands(w, h, &a.color);
    let (br, mr) = bands(w, h, rc);
    let worst = ba
        .iter()
        .zip(&br)
        .map(|(x, y)| x / y)
        .max_by(|x, y| (x - 1.0).abs().total_cmp(&(y - 1.0).abs()))
        .unwrap();
    (ma / mr, worst)
}

fn forest_text() -> String {
    std::fs::read_to_string(data_dir().join("forest_1000.toml")).unwrap()
}

/// The peers' forest with direct light only (`max_depth = 1`).
fn direct(text: &str) -> String {
    text.replace("max_depth = 4", "max_depth = 1")
}

// --- Agreement with Mitsuba 3 near the origin ---

/// 10^3 trees, 160x90: Sylva at 64 spp against Mitsuba 3's 1024-spp render
/// (tests/data/peers_forest_1e3/README.md has its command), with level of
/// detail off and on (the coarse levels with their baked normal maps):
/// mean within 1%, every 8-row band within 3%. And LOD against `--lod off`
/// (same seed): mean within 1%, every band within 2%.
#[test]
fn peers_forest_agrees_with_mitsuba_with_and_without_lod() {
    let (w, h, mitsuba) =
        sylva::output::exr::read_exr_rgb(&data_dir().join("mitsuba_1024spp.exr")).unwrap();
    let text = forest_text();
    let off = render(&text, &data_dir(), false, 64, 1.0);
    let on = render(&text, &data_dir(), true, 64, 1.0);
    for (name, film) in [("--lod off", &off), ("--lod on", &on)] {
        let (mean, worst) = compare(film, (&mitsuba, w, h));
        println!("{name} against Mitsuba: mean x{mean:.4}, worst band x{worst:.4}");
        assert!((mean - 1.0).abs() < 0.01, "{name}: mean x{mean}");
        assert!((worst - 1.0).abs() < 0.03, "{name}: worst band x{worst}");
    }
    let (mean, worst) = compare(&on, (&off.color, w, h));
    println!("--lod on against --lod off: mean x{mean:.4}, worst band x{worst:.4}");
    assert!((mean - 1.0).abs() < 0.01, "LOD: mean x{mean}");
    assert!((worst - 1.0).abs() < 0.02, "LOD: worst band x{worst}");
}

// --- Translation invariance ---

/// The forest's instance file with every translation moved by `offset`,
/// written to `dir`, and the scene text moved with it (camera, look-at,
/// ground centre).
fn translated(dir: &Path, offset: DVec3) -> String {
    let inst = std::fs::read_to_string(data_dir().join("instances_1000.inst")).unwrap();
    let moved: String = inst
        .lines()
        .map(|line| {
            let mut parts = line.split_whitespace();
            let name = parts.next().unwrap();
            let mut v: Vec<f64> = parts.map(|x| x.parse().unwrap()).collect();
            for (r, o) in [offset.x, offset.y, offset.z].iter().enumerate() {
                v[r * 4 + 3] += o;
            }
            let nums: Vec<String> = v.iter().map(|x| format!("{}", *x as f32)).collect();
            format!("{name} {}\n", nums.join(" "))
        })
        .collect();
    std::fs::write(dir.join("instances.inst"), moved).unwrap();
    let protos = data_dir().join("protos");
    let mut text = direct(&forest_text())
        .replace("instances_1000.inst", "instances.inst")
        .replace("\"protos/", &format!("\"{}/", protos.display()));
    for key in ["position", "look_at"] {
        let start = text.find(&format!("{key} = [")).unwrap();
        let end = start + text[start..].find(']').unwrap();
        let v: Vec<f64> = text[start + key.len() + 4..end]
            .split(',')
            .map(|x| x.trim().parse().unwrap())
            .collect();
        let p = DVec3::new(v[0], v[1], v[2]) + offset;
        text.replace_range(start..=end, &format!("{key} = [{}, {}, {}]", p.x, p.y, p.z));
    }
    text.replace(
        "[ground]\n",
        &format!("[ground]\ncenter = [{}, {}]\n", offset.x, offset.z),
    )
}

/// The forest and its camera moved 1, 10 and 100 km from the origin (in x
/// and z) render as at the origin: mean within 0.5%, every band within 2%
/// (same seed; the input's own f32 rounding of positions, 8 mm at 100 km,
/// is all that differs).
#[test]
fn images_do_not_depend_on_where_the_origin_is() {
    let dir = temp_dir("translate");
    let at = |d: f64| {
        render(
            &translated(&dir, DVec3::new(d, 0.0, -d)),
            &dir,
            false,
            16,
            1.0,
        )
    };
    let origin = at(0.0);
    let (w, h) = (origin.width as usize, origin.height as usize);
    for d in [1e3, 1e4, 1e5] {
        let moved = at(d);
        let (mean, worst) = compare(&moved, (&origin.color, w, h));
        println!("moved {d} m: mean x{mean:.4}, worst band x{worst:.4}");
        assert!((mean - 1.0).abs() < 0.005, "{d} m: mean x{mean}");
        assert!((worst - 1.0).abs() < 0.02, "{d} m: worst band x{worst}");
    }
}

// --- Offsets converge ---

/// The spawned rays' error bounds scaled by 1, 4 and 16: the image does not
/// change between 1 and 4 (every band within 1%), so the offsets are tight
/// enough that the answer no longer depends on them; offsets of a
/// centimetre and more (x4096: far-field points' bounds) do brighten it,
/// which shows the comparison can see the effect it guards against.
#[test]
fn images_converge_as_ray_offsets_shrink() {
    let text = direct(&forest_text());
    let films: Vec<Film> = [1.0, 4.0, 16.0, 4096.0]
        .iter()
        .map(|&k| render(&text, &data_dir(), false, 16, k))
        .collect();
    let (w, h) = (films[0].width as usize, films[0].height as usize);
    let reference = (&films[0].color[..], w, h);
    for (k, film) in [4.0, 16.0].iter().zip(&films[1..3]) {
        let (mean, worst) = compare(film, reference);
        println!("bounds x{k}: mean x{mean:.4}, worst band x{worst:.4}");
        assert!((worst - 1.0).abs() < 0.01, "x{k}: worst band x{worst}");
    }
    let (mean, worst) = compare(&films[3], reference);
    println!("bounds x4096: mean x{mean:.4}, worst band x{worst:.4}");
    assert!(
        worst > 1.02,
        "x4096 should skip occluders: worst band x{worst}"
    );
}

// --- No self-intersection ---

/// A world of `instances` of one mesh plus a ground quad under them.
fn world_of(mesh: Mesh, instances: Vec<accel::Instance>, ground: Analytic) -> World {
    let blas = accel::Blas::build(&mesh.positions, &mesh.triangles);
    let mut w = World {
        accel: accel::TwoLevelBvh::build(vec![blas], instances, vec![ground]),
        shading: vec![ShadingMesh {
            mesh,
            slot_materials: vec![0],
        }],
        analytic_materials: vec![0],
        materials: vec![Material::diffuse(Vec3::splat(0.5))],
        lights: vec![],
        light_distribution: Distribution1D::new(&[]),
        emitters: Default::default(),
        sky: None,
        sun: None,
        sky_light: None,
        camera: Camera::new(Vec3::ZERO, Vec3::Z, Vec3::Y, 45.0, 4, 4, 0.0, 1.0),
        origin: DVec3::ZERO,
        ray_offset_scale: 1.0,
        textures: Default::default(),
        atmosphere: None,
        terrain_rules: None,
    };
    w.finish_lights();
    w
}

/// A leaf: a 5 cm x 3 cm quad, two triangles.
fn leaf() -> Mesh {
    Mesh {
        positions: vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(0.05, 0.0, 0.0),
            Vec3::new(0.05, 0.0, 0.03),
            Vec3::new(0.0, 0.0, 0.03),
        ],
        triangles: vec![[0, 1, 2], [0, 2, 3]],
        ..Mesh::default()
    }
}

/// Points on leaves (under random rotations, non-uniform scales of 0.3-3
/// and positions 1 m to 10^5 m from the render's origin, in every
/// direction) and on the ground beneath them, found by rays as the
/// renderer finds them: bounces and shadow feelers spawned from them in
/// random directions on either side never hit the triangle they start on.
#[test]
fn spawned_rays_never_hit_their_own_surface() {
    let (tried, self_hits) = spawn_from_leaves_and_ground(1.0);
    println!("{tried} spawned rays, {self_hits} self-hits");
    assert!(tried > 20_000, "{tried}");
    assert_eq!(self_hits, 0);
    // Without offsets the same rays do hit their own triangles: the count
    // above can see what it guards against.
    let (_, unguarded) = spawn_from_leaves_and_ground(0.0);
    println!("without offsets: {unguarded} self-hits");
    assert!(unguarded > tried / 100, "{unguarded}");
}

/// (rays spawned, rays that hit their own triangle) with the error bounds
/// scaled by `offset_scale`.
fn spawn_from_leaves_and_ground(offset_scale: f32) -> (usize, usize) {
    let mut rng = Pcg64::seed_from_u64(17);
    let mut self_hits = 0usize;
    let mut tried = 0usize;
    for &dist in &[1.0f32, 10.0, 100.0, 1e3, 1e4, 1e5] {
        let mut instances = Vec::new();
        for _ in 0..64 {
            let dir = Vec3::new(
                rng.random_range(-1.0..1.0),
                0.0,
                rng.random_range(-1.0..1.0),
            )
            .normalize_or(Vec3::X);
            let pos = dir * dist * rng.random_range(0.5f32..1.0) + Vec3::Y * 2.0;
            let rot = Quat::from_euler(
                glam::EulerRot::YXZ,
                rng.random_range(0.0..6.3),
                rng.random_range(0.0..6.3),
                rng.random_range(0.0..6.3),
            );
            let scale = Vec3::new(
                rng.random_range(0.3..3.0),
                rng.random_range(0.3..3.0),
                rng.random_range(0.3..3.0),
            );
            let m = Affine3A::from_scale_rotation_translation(scale, rot, pos);
            instances.push(accel::Instance::new(&m, 0).unwrap());
        }
        let h = 2.0 * dist;
        let ground = Analytic::Quad {
            origin: Vec3::new(-h, 0.0, -h),
            edge_u: Vec3::new(0.0, 0.0, 2.0 * h),
            edge_v: Vec3::new(2.0 * h, 0.0, 0.0),
        };
        let mut world = world_of(leaf(), instances.clone(), ground);
        world.ray_offset_scale = offset_scale;
        for (i, inst) in instances.iter().enumerate() {
            let w = inst.world_from_instance();
            for _ in 0..64 {
                // Aim at a random point of the leaf from 1 m off it.
                let (u, v) = (rng.random_range(0.0f32..1.0), rng.random_range(0.0f32..1.0));
                let target = w.transform_point3(Vec3::new(0.05 * u, 0.0, 0.03 * v));
                let n = w.matrix3.inverse().transpose() * Vec3A::Y;
                let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                let from = target + Vec3::from(n).normalize() * side;
                let ray = Ray::new(
                    Vec3A::from(from),
                    Vec3A::from((target - from).normalize()),
                    0.0,
                    f32::INFINITY,
                );
                let hit = world.intersect(&ray);
                if hit.instance != i as u32 {
                    continue; // another leaf was in the way
                }
                let s = world.surface(&ray, &hit);
                for _ in 0..4 {
                    let wi = random_unit(&mut rng);
                    tried += 2;
                    let bounce = world.intersect(&spawn_ray(&s, wi, f32::INFINITY));
                    let feeler = shadow_ray(&s, wi, f32::INFINITY);
                    let own = |h: accel::Hit| {
                        h.is_hit() && h.instance == hit.instance && h.prim == hit.prim
                    };
                    self_hits += own(bounce) as usize;
                    let fh = world.intersect(&feeler);
                    self_hits += own(fh) as usize;
                }
            }
        }
        // The ground under the leaves, from above.
        for _ in 0..256 {
            let p = Vec3::new(rng.random_range(-h..h), 0.0, rng.random_range(-h..h));
            let ray = Ray::new(
                Vec3A::from(p + Vec3::Y * 0.5),
                Vec3A::NEG_Y,
                0.0,
                f32::INFINITY,
            );
            let hit = world.intersect(&ray);
            if !hit.is_hit() || hit.instance != accel::Hit::ANALYTIC {
                continue;
            }
            let s = world.surface(&ray, &hit);
            let mut wi = random_unit(&mut rng);
            wi.y = wi.y.abs();
            tried += 1;
            let h2 = world.intersect(&spawn_ray(&s, wi, f32::INFINITY));
            self_hits += (h2.is_hit() && h2.instance == accel::Hit::ANALYTIC) as usize;
        }
    }
    (tried, self_hits)
}

fn random_unit(rng: &mut Pcg64) -> Vec3 {
    loop {
        let v = Vec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        if v.length_squared() > 1e-4 && v.length_squared() <= 1.0 {
            return v.normalize();
        }
    }
}

/// Two leaves 1 mm apart, 10 km from the file's origin with the camera
/// beside them: a feeler toward the sun from the lower leaf's top is
/// stopped by the upper leaf (the offsets are a small fraction of 1 mm
/// there, because the render's origin is the camera), and one from its
/// underside downward is not stopped by the leaf it starts on.
#[test]
fn a_leaf_a_millimetre_above_another_shadows_it_10_km_out() {
    let dir = temp_dir("two-leaves");
    let ply = "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\n\
               property float z\nelement face 4\nproperty list uchar int vertex_indices\n\
               end_header\n0 0 0\n0.05 0 0\n0.05 0 0.03\n0 0 0.03\n\
               0 0.001 0\n0.05 0.001 0\n0.05 0.001 0.03\n0 0.001 0.03\n\
               3 0 1 2\n3 0 2 3\n3 4 5 6\n3 4 6 7\n";
    std::fs::write(dir.join("leaves.ply"), ply).unwrap();
    let (x, z) = (10_000.0f64, -10_000.0f64);
    let text = format!(
        "[render]\nwidth = 8\nheight = 8\nspp = 1\n\n[camera]\nposition = [{}, 1.5, {}]\n\
         look_at = [{x}, 1.0, {z}]\nfov = 40.0\n\n[[material]]\nname = \"leaf\"\ntype = \"diffuse\"\n\
         color = [0.5, 0.5, 0.5]\n\n[[mesh]]\nfile = \"leaves.ply\"\nmaterial = \"leaf\"\n\
         translate = [{x}, 1.0, {z}]\n",
        x - 0.5,
        z - 0.5
    );
    let scene = sylva::scene::parse(&dir.join("scene.toml"), text).unwrap();
    let world = sylva::scene::build(&scene, &Default::default()).unwrap().0;
    // Up through the lower leaf's underside at its middle.
    let below = DVec3::new(x + 0.025, 0.9, z + 0.015);
    let ray = world.scene_ray(below, Vec3::Y, 0.0, f32::INFINITY);
    let hit = world.intersect(&ray);
    assert!(hit.is_hit() && hit.prim < 2, "{hit:?}");
    let s = world.surface(&ray, &hit);
    assert!(s.err.max_element() < 1e-5, "error bound {}", s.err);
    let up = world.intersect(&shadow_ray(&s, Vec3::Y, f32::INFINITY));
    assert!(up.is_hit() && up.prim >= 2, "{up:?}");
    assert!((up.t - 0.001).abs() < 2e-4, "{}", up.t);
    let down = world.intersect(&shadow_ray(&s, Vec3::NEG_Y, f32::INFINITY));
    assert!(!down.is_hit(), "{down:?}");
}

// --- LOD coverage from the switching distance ---

/// Fraction of a grid of perspective rays, from `eye` toward the mesh's
/// bounding sphere, that the mesh stops.
fn seen_coverage(mesh: &Mesh, center: Vec3, radius: f32, eye: Vec3) -> f64 {
    let blas = accel::Blas::build(&mesh.positions, &mesh.triangles);
    let inst = accel::Instance::new(&Affine3A::IDENTITY, 0).unwrap();
    let scene = accel::TwoLevelBvh::build(vec![blas], vec![inst], vec![]);
    let f = (center - eye).normalize();
    let u = f.any_orthonormal_vector();
    let v = f.cross(u);
    let half = radius / (center - eye).length();
    let n = 96;
    let mut hits = 0;
    for j in 0..n {
        for i in 0..n {
            let a = (2.0 * (i as f32 + 0.5) / n as f32 - 1.0) * half;
            let b = (2.0 * (j as f32 + 0.5) / n as f32 - 1.0) * half;
            let d = (f + u * a + v * b).normalize();
            let ray = Ray::new(Vec3A::from(eye), Vec3A::from(d), 0.0, f32::INFINITY);
            hits += scene.occluded(&ray) as usize;
        }
    }
    hits as f64 / (n * n) as f64
}

/// Every level of the peers' three trees (imported, aggregate leaves) and
/// of a grammar conifer, seen from the distance at which a 640x360 camera
/// with a 36-degree field of view switches to it, from 8 directions 10
/// degrees up, covers within 2% of what the full tree covers from there.
#[test]
fn lod_levels_keep_coverage_from_their_switching_distance() {
    let camera = Camera::new(Vec3::ZERO, Vec3::Z, Vec3::Y, 36.0, 640, 360, 0.0, 1.0);
    let footprint_per_m = camera.pixel_footprint(1.0);
    let mut chains = Vec::new();
    for tree in ["birch", "broadleaf", "conifer"] {
        let (mesh, _) =
            sylva::geometry::ply::read_ply(&data_dir().join(format!("protos/{tree}.ply"))).unwrap();
        chains.push((tree.to_string(), sylva::lod::LodChain::from_mesh(&mesh, 6)));
    }
    let lsys = sylva::lsystem::LSystem::parse_file(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/ecosystems/plants/conifer.lsys"
    )))
    .unwrap();
    let string = lsys.derive(None, 1).unwrap();
    chains.push((
        "conifer grammar".into(),
        sylva::lod::LodChain::from_lsystem(&lsys, &string, 6).unwrap(),
    ));
    for (name, chain) in &chains {
        assert!(
            chain.levels.len() >= 2,
            "{name}: {} levels",
            chain.levels.len()
        );
        let (lo, hi) = chain.levels[0].mesh.bounds().unwrap();
        let (center, radius) = (0.5 * (lo + hi), 0.5 * (hi - lo).length());
        for (k, level) in chain.levels.iter().enumerate().skip(1) {
            let distance = (level.error / footprint_per_m).max(4.0 * radius);
            let (mut full, mut coarse) = (0.0, 0.0);
            for a in 0..8 {
                let az = a as f32 * std::f32::consts::TAU / 8.0;
                let (se, ce) = 10f32.to_radians().sin_cos();
                let eye = center + Vec3::new(ce * az.cos(), se, ce * az.sin()) * distance;
                full += seen_coverage(&chain.levels[0].mesh, center, radius, eye);
                coarse += seen_coverage(&level.mesh, center, radius, eye);
            }
            let ratio = coarse / full;
            println!(
                "{name} level {k}: {} triangles, seen from {distance:.0} m, coverage x{ratio:.4} (recorded error {:.4})",
                level.mesh.triangles.len(),
                chain.coverage_errors[k]
            );
            assert!((ratio - 1.0).abs() < 0.02, "{name} level {k}: x{ratio}");
            assert!(chain.coverage_errors[k] <= sylva::lod::MAX_COVERAGE_ERROR);
        }
    }
}
