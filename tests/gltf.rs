//! glTF 2.0 import: the shipped fixtures (`tests/data/gltf/`, written by
//! `tools/make_gltf.py fixtures`) read back with hand-computed node and GPU
//! instance transforms; the same scene as PLY + `.inst` renders the same
//! image bit for bit; every kind of bad input is a clean error naming the
//! file and the glTF field.

use glam::{DAffine3, Vec2, Vec3};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use sylva::geometry::gltf::GltfFile;
use sylva::render::{Film, render_world};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/gltf")
        .join(name)
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-gltf-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Every placed mesh with its transform as a row-major 3x4.
fn instances(file: &GltfFile) -> Vec<(u32, [f64; 12])> {
    let mut out = Vec::new();
    file.for_each_instance(|mesh, m: DAffine3| {
        let (a, t) = (m.matrix3, m.translation);
        let r = |i: usize| [a.x_axis[i], a.y_axis[i], a.z_axis[i], t[i]];
        let rows = [r(0), r(1), r(2)].concat();
        out.push((mesh, rows.try_into().unwrap()));
        Ok(())
    })
    .unwrap();
    out
}

/// The fixture's scene: root = T(10, 0, 0) R_y(90 deg) S(2), so its 3x3
/// maps x to -2z, y to 2y, z to 2x. Child "matrix" = T(0, 1, 0) S(3, 1, 1)
/// under it: rows [0 0 2 10], [0 2 0 2], [-6 0 0 0]. Child "gpu" =
/// T(0, 0, 5) under it (translation (20, 0, 0)), with instances
/// T(0,0,0); T(1,0,0) R_z(180 deg); T(2,0,0) S(0.5). Then "plain" at the
/// identity.
const EXPECTED: [(u32, [f64; 12]); 5] = [
    (0, [0., 0., 2., 10., 0., 2., 0., 2., -6., 0., 0., 0.]),
    (1, [0., 0., 2., 20., 0., 2., 0., 0., -2., 0., 0., 0.]),
    (1, [0., 0., 2., 20., 0., -2., 0., 0., 2., 0., 0., -2.]),
    (1, [0., 0., 1., 20., 0., 1., 0., 0., -1., 0., 0., -4.]),
    (0, [1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0.]),
];

#[test]
fn fixtures_compose_the_hierarchy_and_gpu_instances_as_computed_by_hand() {
    for name in ["small.glb", "small.gltf"] {
        let file = GltfFile::open(&data(name)).unwrap();
        let got = instances(&file);
        assert_eq!(got.len(), EXPECTED.len(), "{name}");
        for (k, ((m, g), (em, e))) in got.iter().zip(&EXPECTED).enumerate() {
            assert_eq!(m, em, "{name} instance {k}");
            for (a, b) in g.iter().zip(e) {
                assert!((a - b).abs() < 1e-6, "{name} instance {k}: {g:?} vs {e:?}");
            }
        }
    }
}

#[test]
fn meshes_keep_indices_normals_uvs_and_material_slots() {
    let file = GltfFile::open(&data("small.glb")).unwrap();
    assert_eq!(file.mesh_count(), 2);
    assert_eq!(file.slot_names(), vec!["bark".to_string()]);
    let (quad, r) = file.mesh(0).unwrap();
    assert_eq!((r.degenerate, r.skipped), (0, 0));
    assert_eq!(quad.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(quad.normals, vec![Vec3::Z; 4]);
    // glTF's v runs down the texture; Sylva's (OBJ's, PLY's) up.
    assert_eq!(
        quad.uvs,
        vec![Vec2::ZERO, Vec2::X, Vec2::ONE, Vec2::Y],
        "uvs (u, 1 - v)"
    );
    assert_eq!(quad.material_slots, vec![0, 0]);
    let (tri, _) = file.mesh(1).unwrap();
    assert_eq!(tri.triangles, vec![[0, 1, 2]]);
    assert_eq!(tri.positions[2], Vec3::new(0.0, 0.5, 0.25));
    assert!(tri.normals.is_empty() && tri.uvs.is_empty());
}

/// An external `.bin` buffer next to the `.gltf` reads the same as the
/// embedded one.
#[test]
fn external_bin_buffers_are_read_beside_the_file() {
    let dir = temp_dir("external");
    let (doc, bin) = fixture();
    let mut doc = doc;
    doc["buffers"][0]["uri"] = json!("my%20trees.bin");
    std::fs::write(dir.join("my trees.bin"), &bin).unwrap();
    let path = dir.join("scene.gltf");
    std::fs::write(&path, doc.to_string()).unwrap();
    let file = GltfFile::open(&path).unwrap();
    assert_eq!(instances(&file).len(), 5);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The fixture's JSON (buffer URI removed) and its buffer's bytes.
fn fixture() -> (Value, Vec<u8>) {
    let mut doc: Value =
        serde_json::from_str(&std::fs::read_to_string(data("small.gltf")).unwrap()).unwrap();
    let bytes = std::fs::read(data("small.glb")).unwrap();
    let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let bin_at = 20 + json_len;
    let bin_len = u32::from_le_bytes(bytes[bin_at..bin_at + 4].try_into().unwrap()) as usize;
    let bin = bytes[bin_at + 8..bin_at + 8 + bin_len].to_vec();
    doc["buffers"][0]["uri"] = json!("small.bin");
    (doc, bin)
}

/// The error of opening and placing the fixture changed by `edit`.
fn error_of(name: &str, edit: impl FnOnce(&mut Value)) -> (String, PathBuf) {
    let dir = temp_dir(name);
    let (mut doc, bin) = fixture();
    std::fs::write(dir.join("small.bin"), &bin).unwrap();
    edit(&mut doc);
    let path = dir.join(format!("{name}.gltf"));
    std::fs::write(&path, doc.to_string()).unwrap();
    let result = GltfFile::open(&path).and_then(|f| {
        for k in 0..f.mesh_count() {
            f.mesh(k)?;
        }
        f.for_each_instance(|_, _| Ok(())).map(drop)
    });
    let e = result.expect_err(name).to_string();
    assert!(e.contains(&path.display().to_string()), "{name}: {e}");
    (e, dir)
}

fn assert_error(name: &str, edit: impl FnOnce(&mut Value), expected: &[&str]) {
    let (e, dir) = error_of(name, edit);
    for part in expected {
        assert!(e.contains(part), "{name}: `{e}` lacks `{part}`");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_input_is_an_error_naming_the_file_and_the_field() {
    // An accessor reaching past its view, and a count no buffer can hold
    // (refused before anything is allocated).
    for (name, count) in [("past-view", 5u64), ("huge-count", 4_000_000_000)] {
        assert_error(
            name,
            |d| d["accessors"][0]["count"] = json!(count),
            &[
                "meshes[0].primitives[0].attributes.POSITION (accessors[0])",
                "out of range",
            ],
        );
    }
    assert_error(
        "version-1",
        |d| d["asset"]["version"] = json!("1.0"),
        &["asset.version", "\"1.0\": only glTF 2.x is read"],
    );
    assert_error(
        "view-past-buffer",
        |d| d["bufferViews"][1]["byteLength"] = json!(1 << 20),
        &["bufferViews[1]", "outside buffers[0]"],
    );
    assert_error(
        "accessor-index",
        |d| d["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = json!(99),
        &["meshes[0].primitives[0].attributes", "out of bounds"],
    );
    assert_error(
        "gpu-accessor-index",
        |d| {
            d["nodes"][2]["extensions"]["EXT_mesh_gpu_instancing"]["attributes"]["SCALE"] =
                json!(42)
        },
        &[
            "nodes[2].extensions.EXT_mesh_gpu_instancing.attributes.SCALE",
            "accessor 42 does not exist",
        ],
    );
    assert_error(
        "missing-bin",
        |d| d["buffers"][0]["uri"] = json!("gone.bin"),
        &["buffers[0].uri", "gone.bin", "No such file"],
    );
    assert_error(
        "short-bin",
        |d| d["buffers"][0]["byteLength"] = json!(100_000),
        &["buffers[0].byteLength", "100000 bytes, more than"],
    );
    assert_error(
        "singular-matrix",
        |d| d["nodes"][1]["matrix"] = json!([1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]),
        &["nodes[1].matrix", "singular", "not invertible"],
    );
    assert_error(
        "singular-trs",
        |d| d["nodes"][0]["scale"] = json!([2, 0, 2]),
        &["nodes[0]", "singular"],
    );
    assert_error(
        "projective-matrix",
        |d| d["nodes"][1]["matrix"][3] = json!(0.5),
        &["nodes[1].matrix", "not affine"],
    );
    // The triangle's positions as scales: the first is (0, 0, 0).
    assert_error(
        "singular-gpu-instance",
        |d| {
            d["nodes"][2]["extensions"]["EXT_mesh_gpu_instancing"]["attributes"]["SCALE"] = json!(4)
        },
        &[
            "nodes[2].extensions.EXT_mesh_gpu_instancing: instance 0",
            "singular",
        ],
    );
    assert_error(
        "wrong-component",
        |d| d["accessors"][0]["componentType"] = json!(5123),
        &[
            "attributes.POSITION (accessors[0])",
            "component type U16",
            "expected FLOAT",
        ],
    );
    assert_error(
        "wrong-index-type",
        |d| d["accessors"][3]["componentType"] = json!(5126),
        &[
            "meshes[0].primitives[0].indices (accessors[3])",
            "component type F32",
        ],
    );
    assert_error(
        "wrong-shape",
        |d| d["accessors"][0]["type"] = json!("VEC2"),
        &["attributes.POSITION (accessors[0])", "expected Vec3"],
    );
    assert_error(
        "cycle",
        |d| d["nodes"][1]["children"] = json!([0]),
        &["nodes[0]", "reached twice"],
    );
    assert_error(
        "not-json",
        |d| *d = json!("just a string"),
        &["not glTF 2.0 JSON"],
    );
}

#[test]
fn a_cut_or_corrupt_glb_is_a_clean_error() {
    let dir = temp_dir("glb");
    let bytes = std::fs::read(data("small.glb")).unwrap();
    let mut cases: Vec<(&str, Vec<u8>)> = vec![
        ("header only", bytes[..8].to_vec()),
        ("cut", bytes[..bytes.len() / 2].to_vec()),
    ];
    let mut short = bytes.clone();
    short[8..12].copy_from_slice(&4u32.to_le_bytes());
    cases.push(("length below the header", short));
    let mut chunk = bytes.clone();
    chunk[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
    cases.push(("huge chunk", chunk));
    for (what, b) in cases {
        let path = dir.join("bad.glb");
        std::fs::write(&path, &b).unwrap();
        let e = GltfFile::open(&path)
            .err()
            .unwrap_or_else(|| panic!("{what}"))
            .to_string();
        assert!(e.contains("bad.glb") && e.contains("GLB"), "{what}: {e}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn render(path: &Path) -> (Film, usize) {
    let scene = sylva::scene::load(path).unwrap();
    let r = scene.render().unwrap().get_ref();
    let settings = r.film_settings();
    let (world, _) = sylva::scene::build(&scene, &Default::default()).unwrap();
    let film = render_world(&world, r.integrator, r.max_depth, &settings, &|_, _| {});
    (film, world.accel.instance_count())
}

const HEADER: &str = r#"
[render]
width = 48
height = 32
spp = 4
max_depth = 3
[camera]
position = [8.0, 12.0, 14.0]
look_at = [12.0, 0.5, -1.0]
fov = 60.0
[sun]
direction = [0.3, 1.0, 0.4]
irradiance = 1000.0
[sky]
type = "constant"
color = [0.2, 0.3, 0.5]
[[material]]
name = "bark"
type = "diffuse"
color = [0.6, 0.4, 0.3]
[ground]
height = -1.0
size = 100.0
material = "bark"
"#;

/// The fixture imported as `[[mesh]]` (placed by its nodes), as `[[mesh]]`
/// prototypes plus `[[instances]]`, and the same meshes and transforms as
/// PLY files and a text instance file: one image, bit for bit.
#[test]
fn gltf_import_renders_as_the_same_scene_in_ply_and_inst() {
    let dir = temp_dir("render");
    std::fs::copy(data("small.glb"), dir.join("small.glb")).unwrap();
    let file = GltfFile::open(&data("small.glb")).unwrap();
    let mut inst = String::from("# the fixture's instances\n");
    file.for_each_instance(|mesh, m| {
        let (a, t) = (m.matrix3.as_mat3(), m.translation.as_vec3());
        let r = |i: usize| format!("{} {} {} {}", a.x_axis[i], a.y_axis[i], a.z_axis[i], t[i]);
        inst += &format!("s:{mesh} {} {} {}\n", r(0), r(1), r(2));
        Ok(())
    })
    .unwrap();
    std::fs::write(dir.join("s.inst"), inst).unwrap();
    for k in 0..2 {
        let (mesh, _) = file.mesh(k).unwrap();
        sylva::geometry::ply::write_ply(&dir.join(format!("m{k}.ply")), &mesh).unwrap();
    }
    let scenes = [
        (
            "placed.toml",
            "[[mesh]]\nfile = \"small.glb\"\nname = \"s\"\nmaterial = \"bark\"\n",
        ),
        (
            "instances.toml",
            "[[mesh]]\nfile = \"small.glb\"\nname = \"s\"\nmaterial = \"bark\"\nplace = false\n\
             [[instances]]\nfile = \"small.glb\"\n",
        ),
        (
            "ply.toml",
            "[[mesh]]\nfile = \"m0.ply\"\nname = \"s:0\"\nmaterial = \"bark\"\nplace = false\n\
             [[mesh]]\nfile = \"m1.ply\"\nname = \"s:1\"\nmaterial = \"bark\"\nplace = false\n\
             [[instances]]\nfile = \"s.inst\"\n",
        ),
    ];
    let films: Vec<(Film, usize)> = scenes
        .iter()
        .map(|(name, body)| {
            let path = dir.join(name);
            std::fs::write(&path, format!("{HEADER}{body}")).unwrap();
            render(&path)
        })
        .collect();
    let bits = |f: &Film| -> Vec<u32> {
        f.color
            .iter()
            .flat_map(|c| c.to_array())
            .map(f32::to_bits)
            .collect()
    };
    assert_eq!(films[0].1, 5);
    let lit = films[0].0.color.iter().filter(|c| c.x > 0.0).count();
    assert!(lit > 100, "the fixture is in view: {lit} lit pixels");
    for (k, (f, n)) in films.iter().enumerate().skip(1) {
        assert_eq!(*n, 5, "{}", scenes[k].0);
        assert!(
            bits(f) == bits(&films[0].0),
            "{} differs from placed.toml",
            scenes[k].0
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// An `[[instances]]` glTF without a `[[mesh]]` entry reading it is an
/// error saying what to add.
#[test]
fn gltf_instances_need_their_prototypes() {
    let dir = temp_dir("orphan");
    std::fs::copy(data("small.glb"), dir.join("small.glb")).unwrap();
    let path = dir.join("scene.toml");
    std::fs::write(
        &path,
        format!("{HEADER}[[instances]]\nfile = \"small.glb\"\n"),
    )
    .unwrap();
    let scene = sylva::scene::load(&path).unwrap();
    let e = sylva::scene::build(&scene, &Default::default())
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("scene.toml:") && e.contains("no [[mesh]] entry reads this glTF file"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
