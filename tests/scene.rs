//! Scene assembly: instances declared inline and in instance files, plants
//! grown from species grammars on a simulated terrain, and bad input.

use std::path::{Path, PathBuf};
use sylva::geometry::instance_file::{self, InstanceList, InstanceRecord};

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-scene-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn build(
    text: &str,
    dir: &Path,
) -> Result<(sylva::render::World, sylva::scene::BuildReport), String> {
    let scene = sylva::scene::parse(&dir.join("scene.toml"), text.to_string())
        .map_err(|e| e.to_string())?;
    sylva::scene::build(&scene, &Default::default()).map_err(|e| e.to_string())
}

const HEAD: &str = r#"
[render]
width = 32
height = 24
spp = 1
[camera]
position = [0.0, 2.0, 10.0]
look_at = [0.0, 0.0, 0.0]
fov = 40.0
[[material]]
name = "grey"
type = "diffuse"
color = [0.5, 0.5, 0.5]
"#;

fn write_quad_ply(dir: &Path) {
    let text = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
        element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
    std::fs::write(dir.join("quad.ply"), text).unwrap();
}

#[test]
fn inline_and_file_instances_place_a_prototype() {
    let dir = temp_dir("instances");
    write_quad_ply(&dir);
    let list = InstanceList {
        prototypes: vec!["quad".into()],
        records: (0..5)
            .map(|i| InstanceRecord {
                prototype: 0,
                world_from_object: [
                    1.0,
                    0.0,
                    0.0,
                    i as f32 * 2.0,
                    0.0,
                    1.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    1.0,
                    0.0,
                ],
            })
            .collect(),
    };
    instance_file::write(&dir.join("quads.instb"), &list).unwrap();
    let text = format!(
        "{HEAD}\n[[mesh]]\nfile = \"quad.ply\"\nname = \"quad\"\nplace = false\nmaterial = \"grey\"\n\
         [[instances]]\nfile = \"quads.instb\"\n\
         [[instances]]\nprototype = \"quad\"\ntransforms = [[2, 0, 0, 0, 0, 2, 0, 3, 0, 0, 2, 0]]\n"
    );
    let (world, _) = build(&text, &dir).unwrap();
    let m = world.accel.memory();
    assert_eq!(m.instances, 6);
    assert_eq!(m.unique_triangles, 2);
    assert_eq!(m.effective_triangles, 12);
    // A ray down -z at x = 4.5, y = 0.5 hits the third file instance (x in [4, 5]).
    let ray = world.scene_ray(
        glam::DVec3::new(4.5, 0.5, 5.0),
        glam::Vec3::NEG_Z,
        0.0,
        f32::INFINITY,
    );
    let hit = world.intersect(&ray);
    assert!(hit.is_hit() && (hit.t - 5.0).abs() < 1e-5);
    assert_eq!(hit.instance, 2);
    // The inline instance is scaled by 2 and lifted by 3: covers y in [3, 5].
    let ray = world.scene_ray(
        glam::DVec3::new(1.0, 4.0, 5.0),
        glam::Vec3::NEG_Z,
        0.0,
        f32::INFINITY,
    );
    assert_eq!(world.intersect(&ray).instance, 5);
}

#[test]
fn unknown_prototype_in_an_instance_file_is_named() {
    let dir = temp_dir("unknown-proto");
    write_quad_ply(&dir);
    // The unknown name is first used on line 4 (after a comment, a known
    // name and a blank line).
    std::fs::write(
        dir.join("bad.inst"),
        "# two instances\nquad 1 0 0 0 0 1 0 0 0 0 1 0\n\noak:0 1 0 0 0 0 1 0 0 0 0 1 0\n",
    )
    .unwrap();
    let text = format!(
        "{HEAD}\n[[mesh]]\nfile = \"quad.ply\"\nname = \"quad\"\nmaterial = \"grey\"\n[[instances]]\nfile = \"bad.inst\"\n"
    );
    let e = build(&text, &dir).err().unwrap();
    assert!(
        e.contains("bad.inst:4: unknown prototype \"oak:0\" (known: quad)"),
        "{e}"
    );
    // The scene file's location once, not twice.
    assert_eq!(e.matches("scene.toml").count(), 1, "{e}");
    // A binary file names the record; a name no record uses is no error.
    let list = instance_file::InstanceList {
        prototypes: vec!["quad".into(), "unused".into(), "oak:0".into()],
        records: [0u32, 0, 2]
            .iter()
            .map(|&prototype| instance_file::InstanceRecord {
                prototype,
                world_from_object: [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
            })
            .collect(),
    };
    instance_file::write(&dir.join("bad.instb"), &list).unwrap();
    let e = build(&text.replace("bad.inst", "bad.instb"), &dir)
        .err()
        .unwrap();
    assert!(
        e.contains("bad.instb: record 2: unknown prototype \"oak:0\""),
        "{e}"
    );
}

#[test]
fn singular_inline_transform_is_an_error_naming_it() {
    let dir = temp_dir("singular");
    write_quad_ply(&dir);
    let text = format!(
        "{HEAD}\n[[mesh]]\nfile = \"quad.ply\"\nname = \"quad\"\nmaterial = \"grey\"\n\
         [[instances]]\nprototype = \"quad\"\ntransforms = [[0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0]]\n"
    );
    let e = build(&text, &dir).err().unwrap();
    assert!(e.contains("transform 0") && e.contains("singular"), "{e}");
}

fn ecosystem_scene(steps: u32) -> String {
    let plants = Path::new(env!("CARGO_MANIFEST_DIR")).join("ecosystems/plants");
    format!(
        r#"{HEAD}
[[material]]
name = "bark"
type = "diffuse"
color = [0.3, 0.2, 0.1]
[[material]]
name = "leaf"
type = "leaf"
color = [0.1, 0.3, 0.1]
transmittance = [0.1, 0.2, 0.05]
[terrain]
size = [30.0, 30.0]
resolution = 17
material = "grey"
[[species]]
name = "shrub"
grammar = "{shrub}"
variants = 2
[species.ecology]
max_radius = 1.0
max_height = 2.0
growth_rate = 0.5
seedling_radius = 0.1
lifespan = 40.0
maturity_age = 3.0
seeds_per_year = 1.0
dispersal = 3.0
shade_tolerance = 0.5
mortality = 0.01
[simulation]
steps = {steps}
seed = 4
initial_plants = 60
"#,
        shrub = plants.join("shrub.lsys").display()
    )
}

#[test]
fn species_grow_into_height_normalised_prototypes_on_the_terrain() {
    let dir = temp_dir("ecosystem");
    let (world, report) = build(&ecosystem_scene(10), &dir).unwrap();
    let m = world.accel.memory();
    // The terrain plus the plants.
    assert!(m.instances > 10, "{}", m.instances);
    assert!(report.lod.effective_triangles_full > m.unique_triangles);
    // Plant prototypes (BLAS 1..) are scaled so the finest level is 2 m
    // tall; coarser levels (pruned tips, enlarged leaves) stay close.
    let heights: Vec<f32> = world.shading[1..]
        .iter()
        .map(|sm| {
            let (lo, hi) = sm.mesh.bounds().unwrap();
            hi.y - lo.y
        })
        .collect();
    assert!(
        heights.iter().any(|&h| (h - 2.0).abs() < 1e-3),
        "{heights:?}"
    );
    assert!(heights.iter().all(|&h| h > 1.5 && h < 2.5), "{heights:?}");
    // Plants stand inside the terrain's extent.
    let b = world.accel.bounds();
    assert!(b.min.x >= -16.5 && b.max.x <= 16.5, "{b:?}");
}

/// The whole pipeline (grammars, simulation, LOD, BLAS and TLAS builds,
/// the path-traced render) gives the same instances and the same image,
/// bit for bit, on 1 and on 3 threads (explicit pools: the default pool
/// may have one thread on a small runner).
#[test]
fn ecosystem_scenes_build_and_render_identically_on_any_thread_count() {
    let dir = temp_dir("ecosystem-determinism");
    // A sky, so that the image is not black.
    let text = format!(
        "{}\n[sky]\ntype = \"constant\"\ncolor = [1.0, 1.0, 1.0]\n",
        ecosystem_scene(8)
    );
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let scene = sylva::scene::parse(&dir.join("scene.toml"), text.clone()).unwrap();
                let world = sylva::scene::build(&scene, &Default::default()).unwrap().0;
                let settings = sylva::render::FilmSettings {
                    width: 32,
                    height: 24,
                    spp: 2,
                    seed: 5,
                    filter: Default::default(),
                };
                let film = sylva::render::render_world(
                    &world,
                    sylva::render::IntegratorKind::Path,
                    5,
                    &settings,
                    &|_, _| {},
                );
                let rows: Vec<[f32; 12]> = world.accel.instances().map(|i| *i.rows()).collect();
                let bits: Vec<u32> = film
                    .color
                    .iter()
                    .flat_map(|c| c.to_array())
                    .map(f32::to_bits)
                    .collect();
                (rows, bits)
            })
    };
    let (rows1, image1) = run(1);
    let (rows3, image3) = run(3);
    assert!(rows1.len() > 10);
    assert_eq!(rows1, rows3);
    assert!(image1.iter().any(|&b| b != 0));
    assert_eq!(image1, image3);
}

#[test]
fn species_without_terrain_and_bad_slot_names_are_errors() {
    let dir = temp_dir("eco-bad");
    let text = ecosystem_scene(5).replace(
        "[terrain]\nsize = [30.0, 30.0]\nresolution = 17\nmaterial = \"grey\"\n",
        "",
    );
    let e = build(&text, &dir).err().unwrap();
    assert!(e.contains("need a [terrain]"), "{e}");
    let text = ecosystem_scene(5).replace(
        "variants = 2\n",
        "variants = 2\nmaterials = { trunk = \"bark\" }\n",
    );
    let e = build(&text, &dir).err().unwrap();
    assert!(e.contains("unknown slot \"trunk\""), "{e}");
    let text = ecosystem_scene(5).replace("max_radius = 1.0", "max_radius = -1.0");
    let e = build(&text, &dir).err().unwrap();
    assert!(e.contains("scene.toml:") && e.contains("max_radius"), "{e}");
}

/// Light and camera values a renderer cannot use are errors naming the
/// file, the table and the field (they used to render: negative light,
/// a whole frame blurred by focus_distance = 0).
#[test]
fn negative_lights_and_bad_lens_values_are_errors() {
    let dir = temp_dir("bad-lights");
    let sphere = "[[sphere]]\ncenter = [0.0, 0.0, 0.0]\nradius = 1.0\nmaterial = \"grey\"\n";
    let cases = [
        (
            "[sun]\ndirection = [0.0, 1.0, 0.0]\nirradiance = 1000.0\ncolor = [-1.0, 1.0, 1.0]\n",
            "sun: \"color\"",
        ),
        (
            "[[point_light]]\nposition = [0.0, 4.0, 0.0]\nintensity = [-20.0, 20.0, 20.0]\n",
            "point_light: \"intensity\"",
        ),
        ("[lod]\npixel_error = -1.0\n", "lod: \"pixel_error\" = -1"),
        ("[lod]\npixel_error = nan\n", "lod: \"pixel_error\" = NaN"),
        (
            "[sky]\ntype = \"envmap\"\nfile = \"sky.png\"\n",
            "must be a linear EXR",
        ),
    ];
    for (extra, want) in cases {
        let e = build(&format!("{HEAD}{sphere}{extra}"), &dir)
            .err()
            .unwrap();
        assert!(e.contains("scene.toml:") && e.contains(want), "{want}: {e}");
    }
    for (lens, want) in [
        ("aperture = -0.1\n", "\"aperture\" = -0.1"),
        (
            "aperture = 0.1\nfocus_distance = 0.0\n",
            "\"focus_distance\" = 0",
        ),
        (
            "aperture = 0.1\nfocus_distance = -3.0\n",
            "\"focus_distance\" = -3",
        ),
    ] {
        let text = HEAD.replace("fov = 40.0\n", &format!("fov = 40.0\n{lens}"));
        let e = build(&format!("{text}{sphere}"), &dir).err().unwrap();
        assert!(e.contains("scene.toml:") && e.contains(want), "{want}: {e}");
    }
    // In range, it renders.
    assert!(build(&format!("{HEAD}{sphere}[lod]\npixel_error = 0.5\n"), &dir).is_ok());
}

/// A value out of range is located at its own line, not at its table's.
#[test]
fn range_errors_point_at_the_field_line() {
    let dir = temp_dir("field-line");
    let sphere = "[[sphere]]\ncenter = [0.0, 0.0, 0.0]\nradius = 1.0\nmaterial = \"grey\"\n";
    let line_of = |text: &str, key: &str| {
        text.lines()
            .position(|l| l.trim_start().starts_with(key))
            .unwrap()
            + 1
    };
    for (from, to, key) in [
        ("fov = 40.0", "fov = 200.0", "fov"),
        ("height = 24", "height = 0", "height"),
    ] {
        let text = format!("{}{sphere}", HEAD.replace(from, to));
        let e = build(&text, &dir).err().unwrap();
        let want = format!("scene.toml:{}:", line_of(&text, key));
        assert!(e.contains(&want), "{key}: {e} (want {want})");
    }
}

/// Every file under `ecosystems/` is a scene the README's render command
/// takes: it loads, validates (a `[render]` and a `[camera]` among the
/// rest) and, but for the 10^7-instance stress scene and the default
/// landscape (built by tests/zoning.rs), builds at 8x8 with
/// every input it names present. Benchmark inputs that are not scenes
/// live in `benches/inputs/`.
#[test]
fn every_ecosystem_file_is_a_complete_scene() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("ecosystems");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        seen += 1;
        let scene = sylva::scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
        // The stress scene's 10^7 instances are too many here; the default
        // landscape is built once, by tests/zoning.rs, which counts it.
        if matches!(
            path.file_name().and_then(|n| n.to_str()),
            Some("stress.toml" | "default.toml")
        ) {
            continue;
        }
        let overrides = sylva::scene::Overrides {
            width: Some(8),
            height: Some(8),
            ..Default::default()
        };
        if let Err(e) = sylva::scene::build(&scene, &overrides) {
            panic!("{}: {e}", path.display());
        }
    }
    assert!(seen >= 4, "{seen}");
}
