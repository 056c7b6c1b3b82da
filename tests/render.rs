//! Render-core integration tests: analytic answers (white furnace, the
//! Whitted mirror sphere, a Lambertian plane under the sun), bitwise
//! determinism across thread counts, and bad scene input.

use glam::Vec3;
use std::path::{Path, PathBuf};
use sylva::render::{Film, render_world};

fn render(text: &str, dir: &Path, threads: usize) -> Film {
    let scene = sylva::scene::parse(&dir.join("scene.toml"), text.to_string()).unwrap();
    let r = scene.render().unwrap().get_ref();
    let settings = r.film_settings();
    let (kind, depth) = (r.integrator, r.max_depth);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let world = sylva::scene::build(&scene, &Default::default()).unwrap().0;
        render_world(&world, kind, depth, &settings, &|_, _| {})
    })
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-test-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A diffuse sphere of albedo 1 under a uniform environment of radiance 1
/// reflects exactly radiance 1 everywhere (pbrt's white furnace).
#[test]
fn white_furnace_diffuse_sphere_is_radiance_one() {
    let text = r#"
        [render]
        width = 24
        height = 24
        spp = 256
        max_depth = 64
        [camera]
        position = [0.0, 0.0, 3.0]
        look_at = [0.0, 0.0, 0.0]
        fov = 30.0
        [sky]
        color = [1.0, 1.0, 1.0]
        [[material]]
        name = "white"
        type = "diffuse"
        color = [1.0, 1.0, 1.0]
        [[sphere]]
        center = [0.0, 0.0, 0.0]
        radius = 1.0
        material = "white"
    "#;
    let film = render(text, &temp_dir("furnace"), 2);
    let mean: Vec3 = film.color.iter().copied().sum::<Vec3>() / film.color.len() as f32;
    for c in 0..3 {
        assert!((mean[c] - 1.0).abs() < 0.01, "mean radiance {mean}");
    }
    // The centre pixel sees the sphere (depth 2) and is also 1.
    let centre = film.color[12 * 24 + 12];
    assert!((film.depth[12 * 24 + 12] - 2.0).abs() < 0.02);
    assert!((centre.x - 1.0).abs() < 0.05, "{centre}");
}

/// The white furnace for the materials that scatter without loss: a smooth
/// dielectric (any path's throughput stays 1, through total internal
/// reflection too), a conductor whose Fresnel is 1 (Schlick F0 = 1, a
/// perfect mirror and a rough one) and a leaf whose reflectance and
/// transmittance sum to 1. Each sphere fills the view and must show
/// radiance 1 (Russian roulette adds noise, not bias). A rough white
/// conductor loses what single-scattering GGX loses (no multiple-scattering
/// term, as in pbrt-v4): 0.876 at alpha 0.3 here, checked to lie in
/// [0.8, 0.95] so that a loss or a gain beyond that shows.
#[test]
fn white_furnace_for_lossless_materials() {
    let dir = temp_dir("furnace-lossless");
    for material in [
        "type = \"dielectric\"\nior = 1.5",
        "type = \"conductor\"\ncolor = [1.0, 1.0, 1.0]\nroughness = 0.0",
        "type = \"conductor\"\ncolor = [1.0, 1.0, 1.0]\nroughness = 0.3",
        "type = \"leaf\"\ncolor = [0.6, 0.6, 0.6]\ntransmittance = [0.4, 0.4, 0.4]",
    ] {
        let text = format!(
            "[render]\nwidth = 16\nheight = 16\nspp = 256\nmax_depth = 64\n\
             [camera]\nposition = [0.0, 0.0, 1.5]\nlook_at = [0.0, 0.0, 0.0]\nfov = 20.0\n\
             [sky]\ncolor = [1.0, 1.0, 1.0]\n\
             [[material]]\nname = \"m\"\n{material}\n\
             [[sphere]]\ncenter = [0.0, 0.0, 0.0]\nradius = 1.0\nmaterial = \"m\"\n"
        );
        let film = render(&text, &dir, 2);
        assert!(
            film.depth.iter().all(|d| d.is_finite()),
            "{material}: the sphere fills the view"
        );
        let mean: Vec3 = film.color.iter().copied().sum::<Vec3>() / film.color.len() as f32;
        let (lo, hi) = if material.contains("0.3") {
            (0.8, 0.95)
        } else {
            (0.99, 1.01)
        };
        for c in 0..3 {
            assert!(
                mean[c] > lo && mean[c] < hi,
                "{material}: mean radiance {mean}"
            );
        }
    }
}

/// Whitted: a perfect mirror (kr = 0.8) in front of a uniform background
/// of 0.5 shows 0.8 * 0.5 = 0.4; nothing else contributes.
#[test]
fn whitted_mirror_sphere_pixel_is_hand_computed() {
    let text = r#"
        [render]
        width = 9
        height = 9
        spp = 1
        integrator = "whitted"
        max_depth = 4
        filter = "box"
        [camera]
        position = [0.0, 0.0, 5.0]
        look_at = [0.0, 0.0, 0.0]
        fov = 40.0
        [sky]
        color = [0.5, 0.5, 0.5]
        [[material]]
        name = "mirror"
        type = "phong"
        kd = [0.0, 0.0, 0.0]
        ks = [0.0, 0.0, 0.0]
        kr = [0.8, 0.8, 0.8]
        [[sphere]]
        center = [0.0, 0.0, 0.0]
        radius = 1.0
        material = "mirror"
    "#;
    let film = render(text, &temp_dir("whitted-mirror"), 1);
    let c = film.color[4 * 9 + 4];
    assert!((c - Vec3::splat(0.4)).abs().max_element() < 1e-5, "{c}");
    // A corner pixel misses the sphere: the background itself.
    assert!((film.color[0] - Vec3::splat(0.5)).abs().max_element() < 1e-6);
}

/// A kd = 0.5 Phong ground plane seen straight down through a 1-degree
/// Whitted camera 1 m above it (the centre pixel, 12, sees the origin); no
/// lights, no sky.
const WHITTED_PLANE: &str = r#"
    [render]
    width = 5
    height = 5
    spp = 1
    integrator = "whitted"
    filter = "box"
    [camera]
    position = [0.0, 1.0, 0.0]
    look_at = [0.0, 0.0, 0.0]
    up = [0.0, 0.0, -1.0]
    fov = 1.0
    [[material]]
    name = "matte"
    type = "phong"
    kd = [0.5, 0.5, 0.5]
    ks = [0.0, 0.0, 0.0]
    [ground]
    size = 10.0
    material = "matte"
"#;

/// Whitted local term: a kd = 0.5 plane lit by a point light of intensity
/// I straight above at height h gives I / h^2 / pi * kd, and the sun of
/// irradiance E at 60 degrees from the normal E / pi * kd * cos 60.
#[test]
fn whitted_phong_diffuse_term_is_hand_computed() {
    let base = WHITTED_PLANE;
    let point = format!(
        "{base}\n[[point_light]]\nposition = [0.0, 2.0, 0.0]\nintensity = [8.0, 8.0, 8.0]\n"
    );
    let film = render(&point, &temp_dir("whitted-point"), 1);
    let expected = 8.0 / 4.0 / std::f32::consts::PI * 0.5;
    let c = film.color[12];
    assert!(
        (c.x - expected).abs() < 1e-3 * expected,
        "{c} vs {expected}"
    );

    let sun = format!(
        "{base}\n[sun]\ndirection = [0.0, 0.5, 0.8660254]\nirradiance = 100.0\nangular_diameter = 0.0\n"
    );
    let film = render(&sun, &temp_dir("whitted-sun"), 1);
    let expected = 100.0 / std::f32::consts::PI * 0.5 * 0.5;
    let c = film.color[12];
    assert!(
        (c.x - expected).abs() < 1e-3 * expected,
        "{c} vs {expected}"
    );
}

/// Whitted shadow feelers: an opaque box between the point light and the
/// plane leaves the lit point black (no ambient, no sky).
#[test]
fn whitted_shadow_feeler_blocks_the_light() {
    let open = format!(
        "{WHITTED_PLANE}\n[[point_light]]\nposition = [0.0, 2.0, 0.0]\nintensity = [8.0, 8.0, 8.0]\n"
    );
    let text = format!(
        "{open}[[box]]\nmin = [-0.2, 1.4, -0.2]\nmax = [0.2, 1.6, 0.2]\nmaterial = \"matte\"\n"
    );
    let film = render(&text, &temp_dir("whitted-shadow"), 1);
    assert_eq!(film.color[12], Vec3::ZERO);
    // Without the box the same pixel is lit: 8 / 2^2 / pi * 0.5.
    let lit = render(&open, &temp_dir("whitted-shadow-open"), 1).color[12];
    let expected = 8.0 / 4.0 / std::f32::consts::PI * 0.5;
    assert!((lit.x - expected).abs() < 1e-3 * expected, "{lit}");
}

/// Whitted refraction through a glass slab 1 m thick at 45 degrees: with
/// n = 1.5 the ray leaves the slab 0.5345 m along x (tan 28.13 degrees)
/// instead of 1 m, so at 1 m below the slab it lands at x = 1.5345, not 2.
/// A red lamp lies there and a green one at x = 2: the pixel is red with
/// ior 1.5 and green with ior 1.0 (no bending).
#[test]
fn whitted_refraction_through_a_slab_bends_as_snell_says() {
    let scene = |ior: f32| {
        format!(
            r#"
            [render]
            width = 1
            height = 1
            spp = 1
            integrator = "whitted"
            filter = "box"
            [camera]
            position = [-3.0, 3.0, 0.0]
            look_at = [0.0, 0.0, 0.0]
            fov = 0.5
            [[material]]
            name = "glass"
            type = "phong"
            kd = [0.0, 0.0, 0.0]
            kt = [1.0, 1.0, 1.0]
            ior = {ior:.1}
            [[material]]
            name = "red"
            type = "emissive"
            color = [1.0, 0.0, 0.0]
            two_sided = true
            [[material]]
            name = "green"
            type = "emissive"
            color = [0.0, 1.0, 0.0]
            two_sided = true
            [[box]]
            min = [-10.0, -1.0, -10.0]
            max = [10.0, 0.0, 10.0]
            material = "glass"
            [[quad]]
            origin = [1.4845, -2.0, -0.05]
            edge_u = [0.1, 0.0, 0.0]
            edge_v = [0.0, 0.0, 0.1]
            material = "red"
            [[quad]]
            origin = [1.95, -2.0, -0.05]
            edge_u = [0.1, 0.0, 0.0]
            edge_v = [0.0, 0.0, 0.1]
            material = "green"
        "#
        )
    };
    let dir = temp_dir("whitted-slab");
    let bent = render(&scene(1.5), &dir, 1).color[0];
    assert!(bent.x > 0.5 && bent.y == 0.0, "ior 1.5: {bent}");
    let straight = render(&scene(1.0), &dir, 1).color[0];
    assert!(straight.y > 0.5 && straight.x == 0.0, "ior 1.0: {straight}");
}

/// The path tracer's Lambertian plane under a small sun matches E cos / pi
/// times the albedo (next-event estimation through the sun's cone).
#[test]
fn path_traced_plane_under_sun_matches_irradiance() {
    let text = r#"
        [render]
        width = 4
        height = 4
        spp = 64
        max_depth = 1
        [camera]
        position = [0.0, 1.0, 0.0]
        look_at = [0.0, 0.0, 0.0]
        up = [0.0, 0.0, -1.0]
        fov = 1.0
        [sun]
        direction = [0.0, 1.0, 0.0]
        irradiance = 100.0
        angular_diameter = 2.0
        [[material]]
        name = "matte"
        type = "diffuse"
        color = [0.5, 0.5, 0.5]
        [ground]
        size = 10.0
        material = "matte"
    "#;
    let film = render(text, &temp_dir("path-sun"), 2);
    // Irradiance from a 2-degree disc straight above: E * mean cos over the cone.
    let cos_max = (1.0f32).to_radians().cos();
    let mean_cos = 0.5 * (1.0 + cos_max);
    let expected = 100.0 * mean_cos * 0.5 / std::f32::consts::PI;
    for c in &film.color {
        assert!(
            (c.x - expected).abs() < 2e-3 * expected,
            "{c} vs {expected}"
        );
    }
}

const STILL_LIFE: &str = r#"
    [render]
    width = 48
    height = 32
    spp = 4
    seed = 9
    max_depth = 5
    [camera]
    position = [0.0, 1.0, 4.0]
    look_at = [0.0, 0.4, 0.0]
    fov = 40.0
    aperture = 0.02
    [sun]
    direction = [-0.5, 0.7, 0.4]
    irradiance = 3.0
    angular_diameter = 3.0
    [sky]
    color = [0.2, 0.25, 0.35]
    [[material]]
    name = "ground"
    type = "diffuse"
    color = [0.7, 0.7, 0.7]
    [[material]]
    name = "glass"
    type = "dielectric"
    ior = 1.5
    [[material]]
    name = "gold"
    type = "conductor"
    metal = "gold"
    roughness = 0.3
    [ground]
    size = 20.0
    material = "ground"
    [[sphere]]
    center = [-0.5, 0.4, 0.0]
    radius = 0.4
    material = "glass"
    [[sphere]]
    center = [0.5, 0.4, 0.0]
    radius = 0.4
    material = "gold"
"#;

#[test]
fn images_are_bitwise_identical_with_one_and_two_threads() {
    let dir = temp_dir("determinism");
    for integrator in ["path", "whitted"] {
        let text = STILL_LIFE.replace(
            "max_depth = 5",
            &format!("max_depth = 5\nintegrator = \"{integrator}\""),
        );
        let a = render(&text, &dir, 1);
        let b = render(&text, &dir, 2);
        let bits = |f: &Film| {
            f.color
                .iter()
                .flat_map(|c| c.to_array().map(f32::to_bits))
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&a), bits(&b), "{integrator}");
        assert_eq!(a.rays, b.rays);
        assert!(a.color.iter().any(|c| c.x > 0.0));
    }
}

fn build_error(text: &str, dir: &Path) -> String {
    let scene = match sylva::scene::parse(&dir.join("scene.toml"), text.to_string()) {
        Ok(s) => s,
        Err(e) => return e.to_string(),
    };
    match sylva::scene::build(&scene, &Default::default()) {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn malformed_toml_names_file_line_and_column() {
    let dir = temp_dir("bad-toml");
    let e = build_error("[render]\nwidth = 10\nheight = = 3\n", &dir);
    assert!(e.contains("scene.toml:3:"), "{e}");
}

#[test]
fn unknown_field_is_named_with_its_line() {
    let dir = temp_dir("bad-field");
    let text = STILL_LIFE.replace(
        "radius = 0.4\n    material = \"gold\"",
        "radius = 0.4\n    colour = 3\n    material = \"gold\"",
    );
    let e = build_error(&text, &dir);
    assert!(e.contains("unknown field `colour`"), "{e}");
    // The error points at the offending line of the [[sphere]] table.
    let line = text.lines().position(|l| l.contains("colour")).unwrap() + 1;
    assert!(e.contains(&format!("scene.toml:{line}:")), "{e}");
}

#[test]
fn wrong_type_and_unknown_material_are_errors() {
    let dir = temp_dir("bad-type");
    let e = build_error(&STILL_LIFE.replace("spp = 4", "spp = \"four\""), &dir);
    assert!(
        e.contains("scene.toml:5:") && e.contains("[render] field `spp`"),
        "{e}"
    );
    let e = build_error(
        &STILL_LIFE.replace("material = \"gold\"", "material = \"brass\""),
        &dir,
    );
    assert!(e.contains("unknown material \"brass\""), "{e}");
}

fn mesh_scene(file: &str) -> String {
    format!("{STILL_LIFE}\n[[mesh]]\nfile = \"{file}\"\nmaterial = \"gold\"\n")
}

#[test]
fn missing_ply_names_the_file() {
    let dir = temp_dir("missing-ply");
    let e = build_error(&mesh_scene("nowhere.ply"), &dir);
    assert!(e.contains("nowhere.ply"), "{e}");
}

fn write_ply(dir: &Path, name: &str, verts: &str, faces: &str, nv: usize, nf: usize) {
    let text = format!(
        "ply\nformat ascii 1.0\nelement vertex {nv}\nproperty float x\nproperty float y\nproperty float z\n\
         element face {nf}\nproperty list uchar int vertex_indices\nend_header\n{verts}{faces}"
    );
    std::fs::write(dir.join(name), text).unwrap();
}

#[test]
fn ply_with_out_of_range_index_or_nan_is_an_error() {
    let dir = temp_dir("bad-ply");
    write_ply(&dir, "oob.ply", "0 0 0\n1 0 0\n0 1 0\n", "3 0 1 3\n", 3, 1);
    let e = build_error(&mesh_scene("oob.ply"), &dir);
    assert!(e.contains("oob.ply:13") && e.contains("vertex 3"), "{e}");
    write_ply(
        &dir,
        "nan.ply",
        "0 0 0\nnan 0 0\n0 1 0\n",
        "3 0 1 2\n",
        3,
        1,
    );
    let e = build_error(&mesh_scene("nan.ply"), &dir);
    assert!(e.contains("nan.ply:11") && e.contains("non-finite"), "{e}");
}

#[test]
fn zero_area_triangles_are_skipped_with_a_warning() {
    let dir = temp_dir("degenerate-ply");
    write_ply(
        &dir,
        "deg.ply",
        "0 0 0\n1 0 0\n0 1 0\n2 0 0\n",
        "3 0 1 2\n3 0 1 3\n",
        4,
        2,
    );
    let scene = sylva::scene::parse(&dir.join("scene.toml"), mesh_scene("deg.ply")).unwrap();
    let (world, report) = sylva::scene::build(&scene, &Default::default()).unwrap();
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains("skipped 1 zero-area")),
        "{:?}",
        report.warnings
    );
    assert_eq!(world.accel.memory().unique_triangles, 1);
}

#[test]
fn unwritable_output_path_is_an_error_not_a_panic() {
    let pixels = vec![Vec3::ONE; 4];
    let e = sylva::output::png::write_png(Path::new("/nonexistent-dir/x.png"), 2, 2, &pixels, 1.0)
        .unwrap_err();
    assert!(e.to_string().contains("/nonexistent-dir/x.png"), "{e}");
}

#[test]
fn emissive_quad_lights_the_floor_with_the_form_factor() {
    // A 2x2 unit-radiance quad 1 m above the floor point seen by the
    // camera: irradiance 4 x atan(x) with x = 1/sqrt 2, radiance E albedo / pi.
    let text = r#"
        [render]
        width = 2
        height = 2
        spp = 8192
        max_depth = 1
        [camera]
        position = [0.0, 0.5, 0.0]
        look_at = [0.0, 0.0, 0.0]
        up = [0.0, 0.0, -1.0]
        fov = 0.5
        [[material]]
        name = "lamp"
        type = "emissive"
        color = [1.0, 1.0, 1.0]
        [[material]]
        name = "matte"
        type = "diffuse"
        color = [0.5, 0.5, 0.5]
        [[quad]]
        origin = [-1.0, 1.0, -1.0]
        edge_u = [2.0, 0.0, 0.0]
        edge_v = [0.0, 0.0, 2.0]
        material = "lamp"
        [ground]
        size = 10.0
        material = "matte"
    "#;
    let film = render(text, &temp_dir("quad-light"), 2);
    let x = 1.0f32 / 2f32.sqrt();
    let expected = 4.0 * x * x.atan() * 0.5 / std::f32::consts::PI;
    for c in &film.color {
        assert!(
            (c.x - expected).abs() < 0.01 * expected,
            "{c} vs {expected}"
        );
    }
}

/// Two facing slabs with kr = kt = 1 (every reflection and refraction at
/// full weight) and max_depth 1024: the tree of rays would double at every
/// level (2^1024 rays); a camera sample's rays are capped, so the render
/// ends with a ray count within the cap per sample.
#[test]
fn whitted_trees_of_full_reflection_and_refraction_are_bounded() {
    let text = r#"
        [render]
        width = 4
        height = 4
        spp = 1
        integrator = "whitted"
        max_depth = 1024
        filter = "box"
        [camera]
        position = [0.0, 0.0, 0.0]
        look_at = [0.0, 0.0, -1.0]
        fov = 20.0
        [sky]
        color = [0.5, 0.5, 0.5]
        [[material]]
        name = "both"
        type = "phong"
        kd = [0.0, 0.0, 0.0]
        ks = [0.0, 0.0, 0.0]
        kr = [1.0, 1.0, 1.0]
        kt = [1.0, 1.0, 1.0]
        ior = 1.0
        [[box]]
        min = [-5.0, -5.0, -3.0]
        max = [5.0, 5.0, -2.0]
        material = "both"
        [[box]]
        min = [-5.0, -5.0, 2.0]
        max = [5.0, 5.0, 3.0]
        material = "both"
    "#;
    let film = render(text, &temp_dir("whitted-bounded"), 1);
    assert!(film.rays >= 16 * 1000, "{}", film.rays);
    assert!(film.rays <= 16 * ((1 << 14) + 1024), "{}", film.rays);
}
