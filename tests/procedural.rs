//! Textures Sylva draws itself (`sylva texture`, `[[texture]]`), leaf
//! cards from grammars, and terrain material rules: the drawn texture is
//! the command's bytes, rules pick the documented material in a render,
//! and bad input fails naming the file, line and field.

use glam::Vec2;
use std::path::{Path, PathBuf};
use sylva::texgen::{self, Kind, Params};

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-procedural-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn build(dir: &Path, text: &str) -> Result<sylva::render::World, String> {
    let scene = sylva::scene::parse(&dir.join("scene.toml"), text.to_string())
        .map_err(|e| e.to_string())?;
    sylva::scene::build(&scene, &Default::default())
        .map(|(w, _)| w)
        .map_err(|e| e.to_string())
}

const HEAD: &str = "[render]\nwidth = 8\nheight = 8\nspp = 1\n\
    [camera]\nposition = [0.0, 0.0, 5.0]\nlook_at = [0.0, 0.0, 0.0]\nfov = 30.0\n\
    [sky]\ntype = \"constant\"\ncolor = [1.0, 1.0, 1.0]\n";

fn quad_scene(textures: &str, material: &str) -> String {
    format!(
        "{HEAD}{textures}\n[[material]]\nname = \"m\"\ntype = \"leaf\"\n{material}\n\
         [[quad]]\norigin = [-1.0, -1.0, 0.0]\nedge_u = [2.0, 0.0, 0.0]\nedge_v = [0.0, 2.0, 0.0]\nmaterial = \"m\"\n"
    )
}

#[test]
fn a_texture_table_draws_the_bytes_the_command_writes() {
    let dir = temp_dir("same");
    // The command's PNG.
    let png = dir.join("leaves.png");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_sylva"))
        .args([
            "texture", "leaf", "--size", "64", "--seed", "9", "--cells", "2", "-o",
        ])
        .arg(&png)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let decoded = image::open(&png).unwrap().to_rgba8().into_raw();
    let mut p = Params::new(Kind::Leaf, 64, 9);
    p.cells = Some(2);
    let drawn = texgen::generate(&p).unwrap();
    assert_eq!(decoded, drawn.data);
    // A scene naming the table and one naming the file read the same
    // texels, as colour and as cut-out.
    let table =
        "[[texture]]\nname = \"leaves\"\nprocedural = \"leaf\"\nsize = 64\nseed = 9\ncells = 2\n";
    let by_name = build(
        &dir,
        &quad_scene(table, "color = \"leaves\"\nalpha = \"leaves\""),
    )
    .unwrap();
    let by_file = build(
        &dir,
        &quad_scene("", "color = \"leaves.png\"\nalpha = \"leaves.png\""),
    )
    .unwrap();
    let texture = |w: &sylva::render::World| {
        let t = &w.textures.materials[0];
        (
            w.textures.set.get(t.fields[0].1).clone(),
            w.textures.set.get(t.alpha.unwrap().texture).clone(),
        )
    };
    assert_eq!(texture(&by_name), texture(&by_file));
    assert_eq!(
        by_name.textures.set.file_count(),
        1,
        "colour and alpha share one texture"
    );
}

#[test]
fn bark_and_its_normal_map_come_out_together_from_one_height_field() {
    let dir = temp_dir("bark");
    let (c, n) = (dir.join("bark.png"), dir.join("bark_n.png"));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_sylva"))
        .args(["texture", "bark", "--size", "32", "--seed", "4", "-o"])
        .arg(&c)
        .arg("--normal")
        .arg(&n)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let normal = image::open(&n).unwrap().to_rgb8().into_raw();
    assert_eq!(
        normal,
        texgen::generate(&Params::new(Kind::BarkNormal, 32, 4))
            .unwrap()
            .data
    );
    let colour = image::open(&c).unwrap().to_rgb8().into_raw();
    assert_eq!(
        colour,
        texgen::generate(&Params::new(Kind::Bark, 32, 4))
            .unwrap()
            .data
    );
    // Bad input: an unknown kind, a size beyond the limit (refused before
    // drawing), --normal with a kind other than bark. Nothing is written.
    for (args, want) in [
        (vec!["texture", "marble"], "unknown texture kind \"marble\""),
        (vec!["texture", "rock", "--size", "70000"], "70000"),
        (vec!["texture", "rock", "--normal", "x.png"], "--normal"),
    ] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_sylva"))
            .args(&args)
            .arg("-o")
            .arg(dir.join("never.png"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(want),
            "{args:?}: {err}"
        );
        assert!(!dir.join("never.png").exists());
    }
}

/// The number of the first line of `text` after the `[[texture]]` header
/// that starts with `key`.
fn line_of(text: &str, key: &str) -> usize {
    let lines: Vec<&str> = text.lines().collect();
    let table = lines.iter().position(|l| *l == "[[texture]]").unwrap();
    table
        + lines[table..]
            .iter()
            .position(|l| l.starts_with(key))
            .unwrap()
        + 1
}

#[test]
fn bad_texture_tables_name_the_line_and_field() {
    let dir = temp_dir("badtex");
    for (table, key, want) in [
        (
            "procedural = \"marble\"",
            "procedural",
            "unknown texture kind \"marble\"",
        ),
        (
            "procedural = \"rock\"\nsize = 70000",
            "size",
            "70000 is outside 16..=8192",
        ),
        (
            "procedural = \"rock\"\ncells = 2",
            "cells",
            "\"cells\" is not used by kind \"rock\"",
        ),
        ("procedural = \"leaf\"\ncells = 40", "cells", "cells 40"),
        (
            "procedural = \"snow\"\ncolor = [2.0, 0.0, 0.0]",
            "color",
            "[0, 1]",
        ),
        (
            "procedural = \"bark-normal\"\ncolor = [0.5, 0.5, 0.5]",
            "color",
            "not used",
        ),
    ] {
        let text = quad_scene(
            &format!("[[texture]]\nname = \"t\"\n{table}\n"),
            "color = \"t\"",
        );
        let e = build(&dir, &text).err().expect("built");
        let at = format!("scene.toml:{}:", line_of(&text, key));
        assert!(
            e.contains(&at) && e.contains(want) && e.contains(&format!("\"{key}\"")),
            "{table}: {e}"
        );
    }
    let twice = "[[texture]]\nname = \"t\"\nprocedural = \"rock\"\nsize = 16\n\
                 [[texture]]\nname = \"t\"\nprocedural = \"snow\"\nsize = 16\n";
    let e = build(&dir, &quad_scene(twice, "color = \"t\""))
        .err()
        .expect("built");
    assert!(e.contains("defined twice"), "{e}");
}

// ---------------------------------------------------------------------------
// Leaf cards

const CARD_GRAMMAR: &str = "#define leaf_cards 2\nderivation length: 1\nAxiom: A\nproduction:\n\
    A --> F(1)[&(45)~(leaf, 0.5)][^(45)~(leaf, 0.5)]F(1)~(leaf, 0.25)\nendlsystem\n";

#[test]
fn grammar_leaves_become_cards_on_one_atlas_cell_each() {
    let lsys = sylva::lsystem::LSystem::parse_str(CARD_GRAMMAR, "cards.lsys").unwrap();
    let (mesh, stats) = lsys.grow(None, 1, &sylva::lsystem::Detail::full()).unwrap();
    assert_eq!(stats.leaves, 3);
    let leaf: Vec<usize> = (0..mesh.triangles.len())
        .filter(|&t| mesh.slot(t) == 1)
        .collect();
    assert_eq!(leaf.len(), 6, "two triangles a card");
    let mut area = 0.0;
    for pair in leaf.chunks(2) {
        let uv: Vec<Vec2> = pair
            .iter()
            .flat_map(|&t| mesh.triangles[t].map(|i| mesh.uvs[i as usize]))
            .collect();
        let (lo, hi) = uv
            .iter()
            .fold((Vec2::splat(9.0), Vec2::splat(-9.0)), |(a, b), &p| {
                (a.min(p), b.max(p))
            });
        // One cell of a 2 x 2 atlas, exactly.
        assert_eq!(hi - lo, Vec2::splat(0.5), "{lo} {hi}");
        assert!(lo.x == 0.0 || lo.x == 0.5);
        assert!(lo.y == 0.0 || lo.y == 0.5);
        for &t in pair {
            let [a, b, c] = mesh.triangles[t].map(|i| mesh.positions[i as usize]);
            area += 0.5 * (b - a).cross(c - a).length();
        }
    }
    // Cards s long and s wide: 0.5^2 + 0.5^2 + 0.25^2.
    assert!((area - 0.5625).abs() < 1e-4, "{area}");
    // Without the define the leaves are polygons again.
    let plain = sylva::lsystem::LSystem::parse_str(
        &CARD_GRAMMAR.replace("#define leaf_cards 2\n", ""),
        "leaves.lsys",
    )
    .unwrap();
    let (mesh, _) = plain
        .grow(None, 1, &sylva::lsystem::Detail::full())
        .unwrap();
    let leaf = (0..mesh.triangles.len())
        .filter(|&t| mesh.slot(t) == 1)
        .count();
    assert!(leaf > 6, "{leaf}");
}

// ---------------------------------------------------------------------------
// Terrain rules

/// A 2 x 2 16-bit heightmap rising along z: 0 at z = -size/2, 1 at +size/2.
fn ramp_heightmap(path: &Path) {
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(2, 2, vec![0, 0, 65535, 65535])
        .unwrap()
        .save(path)
        .unwrap();
}

/// A 100 m terrain rising from 0 to 10 m along z, seen from straight
/// above (image up is +z, the high side), under a constant white sky.
fn terrain_scene(rules: &str) -> String {
    format!(
        "[render]\nwidth = 32\nheight = 32\nspp = 16\nmax_depth = 2\n\
         [camera]\nposition = [0.0, 200.0, 0.0]\nlook_at = [0.0, 0.0, 0.0]\nup = [0.0, 0.0, 1.0]\nfov = 20.0\n\
         [sky]\ntype = \"constant\"\ncolor = [1.0, 1.0, 1.0]\n\
         [[material]]\nname = \"soil\"\ntype = \"diffuse\"\ncolor = [0.2, 0.2, 0.2]\n\
         [[material]]\nname = \"snow\"\ntype = \"diffuse\"\ncolor = [0.9, 0.9, 0.9]\n\
         [terrain]\nsize = [100.0, 100.0]\nresolution = 33\nmaterial = \"soil\"\n\
         [terrain.heightmap]\npath = \"ramp.png\"\nheight = 10.0\n{rules}\n"
    )
}

/// The path-traced 32 x 32 film of `world` (depth 2).
fn render_32(world: &sylva::render::World, spp: u32, seed: u64) -> sylva::render::Film {
    let settings = sylva::render::FilmSettings {
        width: 32,
        height: 32,
        spp,
        seed,
        filter: Default::default(),
    };
    sylva::render::render_world(
        world,
        sylva::render::IntegratorKind::Path,
        2,
        &settings,
        &|_, _| {},
    )
}

const SNOW_ABOVE_5M: &str = "[terrain.blend]\naltitude = 0.5\nnoise = 0.0\n\
    [[terrain.rule]]\nmaterial = \"snow\"\nmin_altitude = 5.0\n";

#[test]
fn a_terrain_whose_upper_half_is_snow_has_the_snow_albedo_there() {
    let dir = temp_dir("snow");
    ramp_heightmap(&dir.join("ramp.png"));
    let world = build(&dir, &terrain_scene(SNOW_ABOVE_5M)).unwrap();
    assert!(world.terrain_rules.is_some());
    let film = render_32(&world, 16, 1);
    // Rows 0..12 see z > 0 (snow), rows 20..32 z < 0 (soil); the middle
    // rows hold the 0.5 m band at z = 0.
    let mean = |rows: std::ops::Range<usize>| {
        let px: Vec<f32> = rows
            .flat_map(|y| (0..32).map(move |x| y * 32 + x))
            .map(|i| film.color[i].y)
            .collect();
        px.iter().sum::<f32>() / px.len() as f32
    };
    let (top, bottom) = (mean(0..12), mean(20..32));
    // A diffuse surface under a uniform unit sky returns its albedo.
    assert!((top - 0.9).abs() < 0.02, "snow half: {top}");
    assert!((bottom - 0.2).abs() < 0.01, "soil half: {bottom}");
    for y in 0..12 {
        assert_eq!(film.albedo[y * 32 + 16].y, 0.9);
    }
    for y in 20..32 {
        assert_eq!(film.albedo[y * 32 + 16].y, 0.2);
    }
}

#[test]
fn terrain_rules_with_bad_input_name_the_line_and_field() {
    let dir = temp_dir("badrules");
    ramp_heightmap(&dir.join("ramp.png"));
    for (rules, key, want) in [
        (
            "[[terrain.rule]]\nmaterial = \"ice\"\nmin_altitude = 5.0",
            "material = \"ice\"",
            "unknown material \"ice\"",
        ),
        (
            "[[terrain.rule]]\nmaterial = \"snow\"\nmax_slope = 95.0",
            "max_slope",
            "[0, 90]",
        ),
        (
            "[[terrain.rule]]\nmaterial = \"snow\"\nmin_slope = -5.0",
            "min_slope",
            "[0, 90]",
        ),
        (
            "[[terrain.rule]]\nmaterial = \"snow\"\nmin_moisture = 1.5",
            "min_moisture",
            "[0, 1]",
        ),
        (
            "[[terrain.rule]]\nmaterial = \"snow\"\nmin_altitude = 8.0\nmax_altitude = 2.0",
            "max_altitude",
            "empty",
        ),
        (
            "[[terrain.rule]]\nmaterial = \"snow\"\n[[terrain.rule]]\nmaterial = \"soil\"\nmax_slope = 10.0",
            "material = \"soil\"",
            "never apply",
        ),
        (
            "[terrain.blend]\nnoise_scale = 0.0",
            "noise_scale",
            "noise_scale",
        ),
    ] {
        let text = terrain_scene(rules);
        let e = build(&dir, &text).err().expect("built");
        let lines: Vec<&str> = text.lines().collect();
        let line = lines
            .iter()
            .rposition(|l| l.trim_start().starts_with(key))
            .unwrap()
            + 1;
        assert!(
            e.contains(&format!("scene.toml:{line}:")) && e.contains(want),
            "{rules}:\n{e}"
        );
    }
}

#[test]
fn terrain_rules_draw_the_same_image_on_one_and_two_threads() {
    let dir = temp_dir("rulethreads");
    ramp_heightmap(&dir.join("ramp.png"));
    let noisy = SNOW_ABOVE_5M.replace("altitude = 0.5\nnoise = 0.0", "altitude = 3.0\nnoise = 1.5");
    let text = terrain_scene(&noisy);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let film = render_32(&build(&dir, &text).unwrap(), 2, 3);
                film.color
                    .iter()
                    .flat_map(|c| c.to_array())
                    .map(f32::to_bits)
                    .collect::<Vec<u32>>()
            })
    };
    assert_eq!(run(1), run(2));
}
