//! Textures: lookups (bilinear, mip level from a ray cone, sRGB, wrap and
//! clamp), alpha cut-outs in traversal (closest-hit, shadow and packet
//! rays; any thread count), normal maps and tangent frames, and the
//! errors of bad texture input.

use glam::{DVec3, Vec2, Vec3, Vec4};
use std::path::{Path, PathBuf};
use sylva::geometry::Mesh;
use sylva::geometry::tangent::vertex_tangents;
use sylva::render::texture::{
    Encoding, Footprint, MipMap, Texture, TextureSet, Wrap, srgb_to_linear,
};

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-texture-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A 2 x 2 RGB level: top row a, b; bottom row c, d.
fn two_by_two(wrap: Wrap) -> MipMap {
    let texels = vec![
        1.0, 0.0, 0.0, /* a */ 0.0, 1.0, 0.0, /* b */
        0.0, 0.0, 1.0, /* c */ 1.0, 1.0, 1.0, /* d */
    ];
    MipMap::new(2, 2, 3, texels, wrap)
}

fn close(a: Vec4, b: Vec4, tol: f32) -> bool {
    (a - b).abs().max_element() <= tol
}

#[test]
fn bilinear_values_at_known_texel_positions() {
    let m = two_by_two(Wrap::Clamp);
    let (a, b, c, d) = (
        Vec4::new(1.0, 0.0, 0.0, 1.0),
        Vec4::new(0.0, 1.0, 0.0, 1.0),
        Vec4::new(0.0, 0.0, 1.0, 1.0),
        Vec4::new(1.0, 1.0, 1.0, 1.0),
    );
    // Texel centres: v grows upward, row 0 is the top.
    assert_eq!(m.bilinear(0, Vec2::new(0.25, 0.75)), a);
    assert_eq!(m.bilinear(0, Vec2::new(0.75, 0.75)), b);
    assert_eq!(m.bilinear(0, Vec2::new(0.25, 0.25)), c);
    assert_eq!(m.bilinear(0, Vec2::new(0.75, 0.25)), d);
    // Halfway between all four, and a quarter of the way from a to b.
    assert!(close(
        m.bilinear(0, Vec2::new(0.5, 0.5)),
        (a + b + c + d) / 4.0,
        1e-6
    ));
    assert!(close(
        m.bilinear(0, Vec2::new(0.375, 0.75)),
        a * 0.75 + b * 0.25,
        1e-6
    ));
    // The 1 x 1 level is the mean.
    assert_eq!(m.level_count(), 2);
    assert!(close(
        m.bilinear(1, Vec2::new(0.1, 0.9)),
        (a + b + c + d) / 4.0,
        1e-6
    ));
}

#[test]
fn wrap_repeats_and_clamp_extends_the_edges() {
    let (rep, clamp) = (two_by_two(Wrap::Repeat), two_by_two(Wrap::Clamp));
    let a = Vec4::new(1.0, 0.0, 0.0, 1.0);
    let b = Vec4::new(0.0, 1.0, 0.0, 1.0);
    // On the left edge between texel columns -1 (= 1 when repeating) and 0.
    assert!(close(
        rep.bilinear(0, Vec2::new(0.0, 0.75)),
        (a + b) / 2.0,
        1e-6
    ));
    assert_eq!(clamp.bilinear(0, Vec2::new(0.0, 0.75)), a);
    // A whole period away reads the same texel; clamped it reads the edge.
    for uv in [Vec2::new(0.3, 0.7), Vec2::new(0.61, 0.13)] {
        let shifted = uv + Vec2::new(3.0, -2.0);
        assert!(close(rep.bilinear(0, shifted), rep.bilinear(0, uv), 1e-5));
    }
    assert_eq!(clamp.bilinear(0, Vec2::new(7.0, 0.75)), b);
}

#[test]
fn mip_level_follows_the_ray_cone_footprint() {
    // Twice the world area 4 m^2 over twice the UV area 1: 0.5 m per UV unit.
    let p = [
        Vec3::ZERO,
        Vec3::new(2.0, 0.0, 0.0),
        Vec3::new(0.0, 2.0, 0.0),
    ];
    let uv = [Vec2::ZERO, Vec2::X, Vec2::Y];
    // lod = 0.5 log2(1/4) + log2(1/64) + log2(1024) = -1 - 6 + 10.
    let fp = Footprint::of_triangle(p, uv, 1.0 / 64.0, 1.0);
    assert!(
        (fp.lod(1024, 1024) - 3.0).abs() < 1e-5,
        "{}",
        fp.lod(1024, 1024)
    );
    // Seen at 60 degrees the footprint doubles: one level up.
    let fp = Footprint::of_triangle(p, uv, 1.0 / 64.0, 0.5);
    assert!((fp.lod(1024, 1024) - 4.0).abs() < 1e-5);
    // A non-square texture counts its texel area: 1024 x 256 is level 2.
    let fp = Footprint::of_triangle(p, uv, 1.0 / 64.0, 1.0);
    assert!((fp.lod(1024, 256) - 2.0).abs() < 1e-5);
    // Finer than a texel: level 0.
    assert_eq!(
        Footprint::of_triangle(p, uv, 1e-6, 1.0).lod(1024, 1024),
        0.0
    );
    // Trilinear between levels: a 4 x 4 checker's levels are 0/1 texels,
    // then 0.5 everywhere; level 1.5 of a texel centre lies halfway.
    let checker: Vec<f32> = (0..16).map(|i| ((i % 4 + i / 4) % 2) as f32).collect();
    let m = MipMap::new(4, 4, 1, checker, Wrap::Repeat);
    assert_eq!(m.level_count(), 3);
    let uv = Vec2::new(0.125, 0.875); // texel (0, 0), value 0
    assert_eq!(m.trilinear(uv, 0.0).x, 0.0);
    assert!((m.trilinear(uv, 1.0).x - 0.5).abs() < 1e-6);
    assert!((m.trilinear(uv, 9.0).x - 0.5).abs() < 1e-6);
}

#[test]
fn png_values_decode_from_srgb_for_colours_and_stay_linear_for_data() {
    let dir = temp_dir("srgb");
    let path = dir.join("grey.png");
    image::GrayImage::from_raw(3, 1, vec![0, 128, 255])
        .unwrap()
        .save(&path)
        .unwrap();
    let mut set = TextureSet::new();
    let srgb = set.load(&path, Encoding::Srgb, Wrap::Clamp).unwrap();
    let linear = set.load(&path, Encoding::Linear, Wrap::Clamp).unwrap();
    // The same file and encoding again is the same texture.
    assert_eq!(set.load(&path, Encoding::Srgb, Wrap::Clamp).unwrap(), srgb);
    assert_eq!(set.file_count(), 2);
    let at = |id, x: f32| set.get(id).eval_sharp(Vec2::new((x + 0.5) / 3.0, 0.5)).x;
    assert_eq!(at(srgb, 0.0), 0.0);
    assert!(
        (at(srgb, 1.0) - 0.215_860_5).abs() < 1e-6,
        "{}",
        at(srgb, 1.0)
    );
    assert!((at(srgb, 1.0) - srgb_to_linear(128.0 / 255.0)).abs() < 1e-7);
    assert!((at(srgb, 2.0) - 1.0).abs() < 1e-6);
    assert!((at(linear, 1.0) - 128.0 / 255.0).abs() < 1e-6);
    // 16 bits per channel.
    let p16 = dir.join("grey16.png");
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(1, 1, vec![32768])
        .unwrap()
        .save(&p16)
        .unwrap();
    let id = set.load(&p16, Encoding::Linear, Wrap::Clamp).unwrap();
    assert!((set.get(id).eval_sharp(Vec2::splat(0.5)).x - 32768.0 / 65535.0).abs() < 1e-6);
    // A 1 x 1 texture reads its one texel anywhere and at any level.
    let tex = set.get(id);
    assert_eq!(
        tex.eval(
            Vec2::new(-3.7, 12.2),
            Footprint::of_triangle(
                [Vec3::ZERO, Vec3::X, Vec3::Y],
                [Vec2::ZERO, Vec2::X, Vec2::Y],
                0.3,
                1.0
            )
        ),
        tex.eval_sharp(Vec2::splat(0.5))
    );
    assert!(matches!(tex, Texture::Image(m) if m.memory_bytes() == 4));
}

// ---------------------------------------------------------------------------
// Scenes with textured materials

const CARD_OBJ: &str = "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n\
vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n";

/// An RGBA PNG of `n x n` texels, opaque inside the disc of radius
/// `radius` (UV units) about the centre, clear outside.
fn disc_png(path: &Path, n: u32, radius: f32) {
    image::RgbaImage::from_fn(n, n, |x, y| {
        let u = (x as f32 + 0.5) / n as f32 - 0.5;
        let v = (y as f32 + 0.5) / n as f32 - 0.5;
        let a = if u * u + v * v < radius * radius {
            255
        } else {
            0
        };
        image::Rgba([60, 140, 40, a])
    })
    .save(path)
    .unwrap();
}

fn card_scene(dir: &Path, material_extra: &str) -> String {
    std::fs::write(dir.join("card.obj"), CARD_OBJ).unwrap();
    format!(
        "[render]\nwidth = 8\nheight = 8\nspp = 1\n\
         [camera]\nposition = [0.0, 0.0, 5.0]\nlook_at = [0.0, 0.0, 0.0]\nfov = 30.0\n\
         [sky]\ntype = \"constant\"\ncolor = [1.0, 1.0, 1.0]\n\
         [sun]\ndirection = [0.3, 0.4, 1.0]\nirradiance = 500.0\n\
         [[material]]\nname = \"card\"\ntype = \"leaf\"\ncolor = [0.2, 0.5, 0.1]\n{material_extra}\n\
         [[mesh]]\nfile = \"card.obj\"\nmaterial = \"card\"\n"
    )
}

fn build(dir: &Path, text: &str) -> Result<sylva::render::World, String> {
    let scene = sylva::scene::parse(&dir.join("scene.toml"), text.to_string())
        .map_err(|e| e.to_string())?;
    sylva::scene::build(&scene, &Default::default())
        .map(|(w, _)| w)
        .map_err(|e| e.to_string())
}

/// Fractions of `n` rays straight through uniform points of the card that
/// a closest-hit query and a shadow query find blocked, and the number
/// of rays on which the two (or the 8-ray packets) disagree.
fn blocked_fraction(world: &sylva::render::World, n: usize) -> (f64, f64, usize) {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_pcg::Pcg32::seed_from_u64(7);
    let (mut hits, mut shadowed, mut disagree) = (0usize, 0usize, 0usize);
    let mut rays = Vec::with_capacity(8);
    for i in 0..n {
        let (x, y) = (
            rng.random::<f64>() * 2.0 - 1.0,
            rng.random::<f64>() * 2.0 - 1.0,
        );
        let ray = world.scene_ray(DVec3::new(x, y, 3.0), -Vec3::Z, 0.0, 10.0);
        let hit = world.intersect(&ray).is_hit();
        let occluded = world.occluded(&ray);
        hits += hit as usize;
        shadowed += occluded as usize;
        disagree += (hit != occluded) as usize;
        rays.push(ray);
        if rays.len() == 8 || i + 1 == n {
            let mut packet = vec![sylva::accel::Hit::none(10.0); rays.len()];
            world.intersect_packet(&rays, &mut packet);
            for (r, h) in rays.iter().zip(&packet) {
                disagree += (world.intersect(r) != *h) as usize;
            }
            rays.clear();
        }
    }
    (hits as f64 / n as f64, shadowed as f64 / n as f64, disagree)
}

#[test]
fn an_alpha_disc_blocks_its_area_for_closest_hit_and_shadow_rays() {
    let dir = temp_dir("disc");
    disc_png(&dir.join("disc.png"), 256, 0.4);
    let world = build(
        &dir,
        &card_scene(&dir, "alpha = \"disc.png\"\nalpha_threshold = 0.5"),
    )
    .unwrap();
    assert!(world.accel.has_cutouts());
    let n = 40_000;
    let (hit, shadow, disagree) = blocked_fraction(&world, n);
    let expected = std::f64::consts::PI * 0.4 * 0.4 / 1.0; // disc over the unit UV square
    let sigma = (expected * (1.0 - expected) / n as f64).sqrt();
    // Sampling error plus the texel-wide edge (one texel of the rim).
    let tol = 4.0 * sigma + 2.0 * std::f64::consts::PI * 0.4 / 256.0 * 0.5;
    assert!(
        (hit - expected).abs() < tol,
        "closest hit {hit} vs {expected} (+-{tol})"
    );
    assert!(
        (shadow - expected).abs() < tol,
        "shadow {shadow} vs {expected}"
    );
    assert_eq!(
        disagree, 0,
        "closest-hit, shadow and packet rays must agree ray by ray"
    );
    // The same card without its alpha blocks every ray.
    let opaque = build(&dir, &card_scene(&dir, "")).unwrap();
    assert!(!opaque.accel.has_cutouts());
    let (hit, shadow, _) = blocked_fraction(&opaque, 2000);
    assert_eq!((hit, shadow), (1.0, 1.0));
}

#[test]
fn alpha_cut_images_are_the_same_on_one_and_two_threads() {
    let dir = temp_dir("threads");
    disc_png(&dir.join("disc.png"), 64, 0.3);
    let text = card_scene(&dir, "alpha = \"disc.png\"")
        .replace("width = 8\nheight = 8", "width = 24\nheight = 24");
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let world = build(&dir, &text).unwrap();
                let settings = sylva::render::FilmSettings {
                    width: 24,
                    height: 24,
                    spp: 4,
                    seed: 3,
                    filter: Default::default(),
                };
                let film = sylva::render::render_world(
                    &world,
                    sylva::render::IntegratorKind::Path,
                    4,
                    &settings,
                    &|_, _| {},
                );
                film.color
                    .iter()
                    .flat_map(|c| c.to_array())
                    .map(f32::to_bits)
                    .collect::<Vec<u32>>()
            })
    };
    let one = run(1);
    let two = run(2);
    // Some pixels see the sky through the cut-out, some see the leaf.
    let distinct: std::collections::HashSet<u32> = one.iter().copied().collect();
    assert!(distinct.len() > 4);
    assert_eq!(one, two);
}

/// A 16-bit RGB normal map holding one tangent-space normal everywhere.
fn constant_normal_png(path: &Path, n: Vec3) {
    let enc = |c: f32| ((c * 0.5 + 0.5) * 65535.0).round() as u16;
    let px = [enc(n.x), enc(n.y), enc(n.z)];
    let data: Vec<u16> = (0..16).flat_map(|_| px).collect();
    image::ImageBuffer::<image::Rgb<u16>, Vec<u16>>::from_raw(4, 4, data)
        .unwrap()
        .save(path)
        .unwrap();
}

fn plane_scene(dir: &Path, extra_material: &str, rotate_y: f32) -> String {
    std::fs::write(dir.join("card.obj"), CARD_OBJ).unwrap();
    format!(
        "[render]\nwidth = 9\nheight = 9\nspp = 1\nintegrator = \"whitted\"\n\
         [camera]\nposition = [0.0, 0.0, 5.0]\nlook_at = [0.0, 0.0, 0.0]\nfov = 10.0\n\
         [sun]\ndirection = [-0.2, 0.3, 1.0]\nirradiance = 1000.0\nangular_diameter = 0.5\n\
         [[material]]\nname = \"m\"\ntype = \"diffuse\"\ncolor = [0.7, 0.7, 0.7]\n{extra_material}\n\
         [[mesh]]\nfile = \"card.obj\"\nmaterial = \"m\"\nrotate = [0.0, {rotate_y}, 0.0]\n"
    )
}

fn centre_shading(world: &sylva::render::World) -> (Vec3, Vec3) {
    let ray = world.scene_ray(DVec3::new(0.0, 0.0, 5.0), -Vec3::Z, 0.0, 100.0);
    let hit = world.intersect(&ray);
    assert!(hit.is_hit());
    let mut s = world.surface(&ray, &hit);
    let m = world
        .textured_material(&ray, &hit, &mut s, 1e-3)
        .unwrap_or_else(|| world.materials[s.material as usize].clone());
    (s.ns, m.albedo())
}

#[test]
fn a_constant_tilted_normal_map_shades_as_the_tilted_plane() {
    let dir = temp_dir("normal-map");
    let tilt = 30f32.to_radians();
    // Tilted toward the tangent (+u = +x): the plane turned about y.
    constant_normal_png(&dir.join("n.png"), Vec3::new(tilt.sin(), 0.0, tilt.cos()));
    let mapped = build(&dir, &plane_scene(&dir, "normal_map = \"n.png\"", 0.0)).unwrap();
    let tilted = build(&dir, &plane_scene(&dir, "", 30.0)).unwrap();
    let (n_mapped, _) = centre_shading(&mapped);
    let (n_tilted, _) = centre_shading(&tilted);
    let expected = Vec3::new(tilt.sin(), 0.0, tilt.cos());
    assert!((n_tilted - expected).length() < 1e-5, "{n_tilted}");
    assert!(
        (n_mapped - expected).length() < 1e-4,
        "{n_mapped} vs {expected}"
    );
    // The Whitted tracer's image of both: the same radiance at the centre.
    let render = |world: &sylva::render::World| {
        let settings = sylva::render::FilmSettings {
            width: 9,
            height: 9,
            spp: 1,
            seed: 1,
            filter: Default::default(),
        };
        let film = sylva::render::render_world(
            world,
            sylva::render::IntegratorKind::Whitted,
            1,
            &settings,
            &|_, _| {},
        );
        film.color[4 * 9 + 4]
    };
    let (a, b) = (render(&mapped), render(&tilted));
    assert!(a.max_element() > 0.0);
    assert!(((a - b).abs() / b).max_element() < 1e-3, "{a} vs {b}");
    // Without the map the flat plane shades differently: the test can fail.
    let flat = build(&dir, &plane_scene(&dir, "", 0.0)).unwrap();
    assert!(((render(&flat) - b).abs() / b).max_element() > 0.05);
}

#[test]
fn tangent_frames_are_orthonormal_with_their_handedness() {
    // A UV sphere: tangents along increasing u (longitude).
    let (nu, nv) = (24, 12);
    let mut m = Mesh::new();
    for j in 0..=nv {
        for i in 0..=nu {
            let (u, v) = (i as f32 / nu as f32, j as f32 / nv as f32);
            let (phi, theta) = (u * std::f32::consts::TAU, v * std::f32::consts::PI);
            let p = Vec3::new(
                theta.sin() * phi.cos(),
                theta.cos(),
                -theta.sin() * phi.sin(),
            );
            m.positions.push(p);
            m.normals.push(p);
            m.uvs.push(Vec2::new(u, 1.0 - v));
        }
    }
    let row = nu + 1;
    for j in 0..nv {
        for i in 0..nu {
            let a = (j * row + i) as u32;
            let (b, c, d) = (a + 1, a + row as u32, a + row as u32 + 1);
            m.triangles.push([a, c, b]);
            m.triangles.push([b, c, d]);
        }
    }
    let t = vertex_tangents(&m);
    assert_eq!(t.len(), m.positions.len());
    for (k, tan) in t.iter().enumerate() {
        let n = m.normals[k];
        assert!(
            (tan.truncate().length() - 1.0).abs() < 1e-5,
            "vertex {k}: {tan}"
        );
        assert!(
            tan.truncate().dot(n).abs() < 1e-5,
            "vertex {k}: not orthogonal"
        );
        assert_eq!(tan.w.abs(), 1.0);
    }
    // Away from the poles the tangent follows increasing longitude.
    let k = 6 * row + 3;
    let (phi, theta) = (
        3.0 / nu as f32 * std::f32::consts::TAU,
        0.5 * std::f32::consts::PI,
    );
    let along_u = Vec3::new(-phi.sin(), 0.0, -phi.cos()) * theta.sin();
    assert!(t[k].truncate().dot(along_u.normalize()) > 0.99, "{}", t[k]);
    // A quad, then the same quad with mirrored u: the tangent turns round
    // and the handedness flips (the bitangent still follows +v).
    let mut quad = Mesh::new();
    quad.positions = vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y];
    quad.uvs = vec![Vec2::ZERO, Vec2::X, Vec2::ONE, Vec2::Y];
    quad.triangles = vec![[0, 1, 2], [0, 2, 3]];
    let t = vertex_tangents(&quad);
    assert!(
        t.iter()
            .all(|v| (v.truncate() - Vec3::X).length() < 1e-6 && v.w == 1.0)
    );
    quad.uvs = vec![Vec2::X, Vec2::ZERO, Vec2::Y, Vec2::ONE];
    let t = vertex_tangents(&quad);
    assert!(
        t.iter()
            .all(|v| (v.truncate() + Vec3::X).length() < 1e-6 && v.w == -1.0)
    );
}

// ---------------------------------------------------------------------------
// Bad input

fn build_err(dir: &Path, extra: &str) -> String {
    match build(dir, &card_scene(dir, extra)) {
        Ok(_) => panic!("{extra}: built"),
        Err(e) => e,
    }
}

#[test]
fn bad_texture_input_fails_naming_the_file_and_the_field() {
    let dir = temp_dir("bad");
    // Missing.
    let e = build_err(&dir, "alpha = \"missing.png\"");
    assert!(
        e.contains("missing.png") && e.contains("\"alpha\"") && e.contains("no such file"),
        "{e}"
    );
    // Not a PNG.
    std::fs::write(
        dir.join("corrupt.png"),
        b"this is not an image at all, just text",
    )
    .unwrap();
    let e = build_err(&dir, "transmittance = \"corrupt.png\"");
    assert!(
        e.contains("corrupt.png") && e.contains("\"transmittance\""),
        "{e}"
    );
    // A valid header whose data is cut short.
    let mut png = Vec::new();
    image::RgbImage::from_pixel(16, 16, image::Rgb([1, 2, 3]))
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    std::fs::write(dir.join("short.png"), &png[..png.len() / 2]).unwrap();
    let e = build_err(&dir, "back_color = \"short.png\"");
    assert!(
        e.contains("short.png") && e.contains("\"back_color\""),
        "{e}"
    );
    // 70,000 texels wide: refused from the header, before any decoding
    // (the file holds nothing after its IHDR chunk).
    let mut wide = b"\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR".to_vec();
    wide.extend_from_slice(&70_000u32.to_be_bytes());
    wide.extend_from_slice(&1u32.to_be_bytes());
    wide.extend_from_slice(&[8, 6, 0, 0, 0, 0, 0, 0, 0]);
    std::fs::write(dir.join("wide.png"), &wide).unwrap();
    let e = build_err(&dir, "alpha = \"wide.png\"");
    assert!(
        e.contains("wide.png") && e.contains("70000x1") && e.contains("\"alpha\""),
        "{e}"
    );
    // Thresholds outside [0, 1], and one without an alpha texture.
    disc_png(&dir.join("disc.png"), 8, 0.3);
    for t in ["1.5", "-0.1"] {
        let e = build_err(
            &dir,
            &format!("alpha = \"disc.png\"\nalpha_threshold = {t}"),
        );
        assert!(
            e.contains("\"alpha_threshold\"") && e.contains("[0, 1]"),
            "{e}"
        );
    }
    let e = build_err(&dir, "alpha_threshold = 0.5");
    assert!(
        e.contains("\"alpha_threshold\"") && e.contains("alpha"),
        "{e}"
    );
    // Not an image format Sylva reads.
    std::fs::write(dir.join("leaf.jpg"), b"jpeg").unwrap();
    let e = build_err(&dir, "alpha = \"leaf.jpg\"");
    assert!(e.contains("leaf.jpg") && e.contains(".png or .exr"), "{e}");
    // A 1 x 1 colour texture is fine, as a colour and as a normal map.
    image::RgbImage::from_pixel(1, 1, image::Rgb([128, 128, 255]))
        .save(dir.join("one.png"))
        .unwrap();
    let text = card_scene(&dir, "").replace(
        "color = [0.2, 0.5, 0.1]",
        "color = \"one.png\"\nnormal_map = \"one.png\"",
    );
    let world = build(&dir, &text).unwrap();
    assert_eq!(world.textures.set.file_count(), 2); // sRGB and linear readings
}
