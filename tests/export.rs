//! `sylva export` checked by the real tools: Mitsuba 3 renders the exported
//! forest as Sylva does; usd-core opens the USD stage, validates it and
//! reads back the instances; the Khronos glTF validator finds no error in
//! the glTF and pygltflib reads the instances back; a pbrt-v4 tokenizer
//! reads the pbrt file. The peer tools come from `.ci/peer_tools.sh`
//! (`SYLVA_PYTHON`, `SYLVA_NODE_MODULES`); a test whose tool is missing
//! prints why and passes.

use glam::{DVec3, Vec3};
use std::path::{Path, PathBuf};
use std::process::Command;
use sylva::export::{Affine, Format};
use sylva::render::render_world;

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/peers_forest_1e3")
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-export-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The peer tools' Python (`SYLVA_PYTHON`, else /work/venv/bin/python),
/// when it imports `module`.
fn python_with(module: &str) -> Option<PathBuf> {
    let py = std::env::var_os("SYLVA_PYTHON")
        .map(PathBuf::from)
        .or_else(|| Some(PathBuf::from("/work/venv/bin/python")).filter(|p| p.exists()));
    let Some(py) = py else {
        println!("skipped: no SYLVA_PYTHON (run .ci/peer_tools.sh)");
        return None;
    };
    let ok = Command::new(&py)
        .args(["-c", &format!("import {module}")])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        println!("skipped: {} cannot import {module}", py.display());
        return None;
    }
    Some(py)
}

/// Runs a Python script with arguments; its stdout.
fn run_python(py: &Path, script: &str, args: &[&Path]) -> String {
    let out = Command::new(py)
        .arg("-c")
        .arg(script)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// The peers' forest (or a variant of its text), loaded from the data
/// folder so that its meshes and instance file resolve.
fn forest(text: Option<String>) -> sylva::scene::LoadedScene {
    let path = data_dir().join("forest_1000.toml");
    let text = text.unwrap_or_else(|| std::fs::read_to_string(&path).unwrap());
    sylva::scene::parse(&path, text).unwrap()
}

fn lod_off() -> sylva::scene::Overrides {
    sylva::scene::Overrides {
        lod: Some(false),
        ..Default::default()
    }
}

/// Exports the peers' forest `scene` (level of detail off) to a fresh
/// folder.
fn export(scene: &sylva::scene::LoadedScene, format: Format, name: &str) -> PathBuf {
    export_n(scene, format, name, 1000)
}

/// Exports `scene` (level of detail off, `instances` of them) to a fresh
/// folder; the main file's path.
fn export_n(
    scene: &sylva::scene::LoadedScene,
    format: Format,
    name: &str,
    instances: u64,
) -> PathBuf {
    let dir = temp_dir(name);
    let (built, _) = sylva::scene::build_parts(scene, &lod_off(), false).unwrap();
    let report =
        sylva::export::export(scene, &built, &lod_off(), format, &dir, &|_, _| {}).unwrap();
    assert_eq!(report.instances, instances);
    report.files[0].0.clone()
}

/// Every instance's object-to-world map, from the forest's instance file.
fn instance_file_transforms() -> Vec<(String, [f64; 12])> {
    std::fs::read_to_string(data_dir().join("instances_1000.inst"))
        .unwrap()
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| {
            let mut f = l.split_whitespace();
            let name = f.next().unwrap().to_string();
            let v: Vec<f64> = f.map(|x| x.parse().unwrap()).collect();
            (name, v.try_into().unwrap())
        })
        .collect()
}

/// The exported prototypes' names and their meshes' triangle counts.
fn prototype_triangles() -> Vec<(String, usize)> {
    ["broadleaf", "conifer", "birch"]
        .iter()
        .map(|file| {
            let path = data_dir().join(format!("protos/{file}.ply"));
            let (mesh, _) = sylva::geometry::ply::read_ply(&path).unwrap();
            (format!("{file}_lod0"), mesh.triangles.len())
        })
        .collect()
}

/// Asserts that row-major 3x4 maps agree to float precision (the file's
/// values are rounded to 6 digits).
fn assert_same_map(what: &str, got: &[f64], want: &[f64; 12]) {
    for k in 0..12 {
        let tol = 2e-5 * (1.0 + want[k].abs());
        assert!(
            (got[k] - want[k]).abs() <= tol,
            "{what}: entry {k} is {} instead of {}",
            got[k],
            want[k]
        );
    }
}

// --- Mitsuba 3 ---

const MITSUBA_RENDER: &str = r#"
import sys, mitsuba as mi
mi.set_variant('scalar_rgb')
scene = mi.load_file(sys.argv[1])
mi.util.write_bitmap(sys.argv[2], mi.render(scene))
"#;

/// The luminance means of 8-row bands of a width*height image (full
/// blocks of 8 columns), and the whole image's.
fn band_means(width: usize, height: usize, color: &[Vec3]) -> (Vec<f64>, f64) {
    let luma = |c: &Vec3| (c.x + c.y + c.z) as f64 / 3.0;
    let cols = width / 8 * 8;
    let bands = (0..height / 8)
        .map(|b| {
            let rows = &color[b * 8 * width..(b * 8 + 8) * width];
            let sum: f64 = rows.chunks(width).flat_map(|r| &r[..cols]).map(luma).sum();
            sum / (8 * cols) as f64
        })
        .collect();
    (
        bands,
        color.iter().map(luma).sum::<f64>() / color.len() as f64,
    )
}

/// Renders `scene` with Sylva and its Mitsuba export with Mitsuba 3, both
/// at 64 spp; returns (mean ratio, worst band ratio) of Mitsuba to Sylva.
fn mitsuba_against_sylva(
    py: &Path,
    scene: &sylva::scene::LoadedScene,
    name: &str,
    instances: u64,
) -> (f64, f64) {
    let xml = export_n(scene, Format::Mitsuba, name, instances);
    let exr = xml.with_extension("exr");
    run_python(py, MITSUBA_RENDER, &[&xml, &exr]);
    let (w, h, mitsuba) = sylva::output::exr::read_exr_rgb(&exr).unwrap();
    let world = sylva::scene::build(scene, &lod_off()).unwrap().0;
    let r = scene.render().unwrap().get_ref();
    let settings = r.film_settings();
    let film = render_world(&world, r.integrator, r.max_depth, &settings, &|_, _| {});
    assert_eq!((w, h), (film.width as usize, film.height as usize));
    let (bm, mm) = band_means(w, h, &mitsuba);
    let (bs, ms) = band_means(w, h, &film.color);
    let worst = bm
        .iter()
        .zip(&bs)
        .map(|(m, s)| m / s)
        .max_by(|a, b| (a - 1.0).abs().total_cmp(&(b - 1.0).abs()))
        .unwrap();
    std::fs::remove_dir_all(xml.parent().unwrap()).unwrap();
    (mm / ms, worst)
}

/// The peers' 10^3 forest at 160x90, exported and rendered by Mitsuba 3 at
/// 64 spp, against Sylva's own render at 64 spp: mean within 1%, every
/// 8-row band within 3%. Twice: with its constant sky (Mitsuba's
/// `constant`), and under a Preetham sky with a wider view (the sky baked
/// to Mitsuba's `envmap`), which fails if the bake's orientation is wrong.
#[test]
fn mitsuba_renders_the_exported_forest_as_sylva_does() {
    let Some(py) = python_with("mitsuba") else {
        return;
    };
    let constant = forest(None);
    let text = std::fs::read_to_string(data_dir().join("forest_1000.toml")).unwrap();
    let preetham = text
        .replace(
            "type = \"constant\"\ncolor = [0.3, 0.38, 0.5]",
            "type = \"preetham\"\nturbidity = 3.0",
        )
        .replace("fov = 35.983398", "fov = 70.0");
    assert_ne!(preetham, text);
    for (name, scene) in [("constant", constant), ("preetham", forest(Some(preetham)))] {
        let (mean, worst) = mitsuba_against_sylva(&py, &scene, name, 1000);
        println!("{name} sky: Mitsuba / Sylva mean x{mean:.4}, worst band x{worst:.4}");
        assert!((mean - 1.0).abs() < 0.01, "{name}: mean x{mean}");
        assert!((worst - 1.0).abs() < 0.03, "{name}: worst band x{worst}");
    }
}

// --- USD ---

const USD_READ: &str = r#"
import sys, json
from pxr import Usd, UsdGeom, UsdValidation
stage = Usd.Stage.Open(sys.argv[1])
reg = UsdValidation.ValidationRegistry()
ctx = UsdValidation.ValidationContext([reg.GetOrLoadValidatorByName(m.name) for m in reg.GetAllValidatorMetadata()])
errors = [e.GetMessage() for e in ctx.Validate(stage)]
pi = UsdGeom.PointInstancer(stage.GetPrimAtPath('/World/Instances'))
root = UsdGeom.Xformable(pi.GetPrim()).ComputeLocalToWorldTransform(Usd.TimeCode.Default())
xf = pi.ComputeInstanceTransformsAtTime(Usd.TimeCode.Default(), Usd.TimeCode.Default())
protos = []
for path in pi.GetPrototypesRel().GetTargets():
    tris = 0
    for p in Usd.PrimRange(stage.GetPrimAtPath(path)):
        if p.IsA(UsdGeom.Mesh):
            counts = UsdGeom.Mesh(p).GetFaceVertexCountsAttr().Get()
            assert all(c == 3 for c in counts)
            tris += len(counts)
    protos.append([path.name, tris])
maps = []
for m in xf:
    w = m * root
    maps.append([w[c][r] for r in range(3) for c in range(4)])
print(json.dumps({"errors": errors, "protos": protos,
                  "indices": list(pi.GetProtoIndicesAttr().Get()), "maps": maps}))
"#;

/// Minimal JSON reading for the scripts' answers: the numbers of a key's
/// array, flattened.
fn json_numbers(json: &str, key: &str) -> Vec<f64> {
    let start = json.find(&format!("\"{key}\": ")).unwrap() + key.len() + 4;
    let mut depth = 0;
    let mut end = start;
    for (k, c) in json[start..].char_indices() {
        match c {
            '[' => depth += 1,
            ']' => depth -= 1,
            _ => {}
        }
        if depth == 0 {
            end = start + k + 1;
            break;
        }
    }
    json[start..end]
        .split(|c: char| !(c.is_ascii_digit() || "-+.eE".contains(c)))
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().unwrap())
        .collect()
}

/// usd-core opens the exported stage, finds no validation error, and
/// reads 1000 instances of prototypes whose triangle counts are the
/// meshes', each at its instance file transform.
#[test]
fn usd_stage_is_valid_and_holds_the_instances() {
    let Some(py) = python_with("pxr.UsdValidation") else {
        return;
    };
    let scene = forest(None);
    let usda = export(&scene, Format::Usd, "usd");
    let out = run_python(&py, USD_READ, &[&usda]);
    assert!(out.contains("\"errors\": []"), "{out}");
    for (name, triangles) in prototype_triangles() {
        assert!(
            out.contains(&format!("[\"{name}\", {triangles}]")),
            "{name}: {out}"
        );
    }
    let indices = json_numbers(&out, "indices");
    let maps = json_numbers(&out, "maps");
    let want = instance_file_transforms();
    assert_eq!(indices.len(), want.len());
    assert_eq!(maps.len(), 12 * want.len());
    let names = ["broadleaf", "conifer", "birch"];
    for (i, (proto, m)) in want.iter().enumerate() {
        assert_eq!(names[indices[i] as usize], proto, "instance {i}");
        assert_same_map(&format!("instance {i}"), &maps[12 * i..12 * i + 12], m);
    }
}

// --- glTF ---

const GLTF_VALIDATE: &str = r#"
const fs = require('fs'), path = require('path');
const validator = require(path.join(process.env.SYLVA_NODE_MODULES, 'gltf-validator'));
const file = process.argv[process.argv.length - 1];
validator.validateBytes(new Uint8Array(fs.readFileSync(file)), {
  uri: file,
  externalResourceFunction: (uri) => new Promise((ok, fail) =>
    fs.readFile(path.join(path.dirname(file), decodeURIComponent(uri)),
      (e, d) => e ? fail(e.toString()) : ok(new Uint8Array(d)))),
}).then((r) => console.log(JSON.stringify(r.issues)),
        (e) => { console.error(e); process.exit(2); });
"#;

const GLTF_READ: &str = r#"
import sys, json, numpy as np
from pygltflib import GLTF2
g = GLTF2().load(sys.argv[1])
data = open(sys.argv[1][:-5] + '.bin', 'rb').read()
def accessor(k, width):
    a = g.accessors[k]; v = g.bufferViews[a.bufferView]
    start = v.byteOffset + (a.byteOffset or 0)
    return np.frombuffer(data, np.float32, a.count * width, start).reshape(a.count, width).astype(np.float64)
def local(n):
    m = np.eye(4)
    if n.matrix: return np.array(n.matrix).reshape(4, 4).T
    if n.scale: m = np.diag(list(n.scale) + [1.0]) @ m
    if n.rotation: m = rot(n.rotation) @ m
    if n.translation: m[:3, 3] += n.translation
    return m
def rot(q):
    x, y, z, w = q
    r = np.eye(4)
    r[:3, :3] = [[1-2*(y*y+z*z), 2*(x*y-z*w), 2*(x*z+y*w)],
                 [2*(x*y+z*w), 1-2*(x*x+z*z), 2*(y*z-x*w)],
                 [2*(x*z-y*w), 2*(y*z+x*w), 1-2*(x*x+y*y)]]
    return r
out = {}
def walk(k, parent):
    n = g.nodes[k]; m = parent @ local(n)
    ext = (n.extensions or {}).get('EXT_mesh_gpu_instancing')
    if ext:
        a = ext['attributes']
        t, r, s = accessor(a['TRANSLATION'], 3), accessor(a['ROTATION'], 4), accessor(a['SCALE'], 3)
        maps = []
        for i in range(len(t)):
            e = np.diag(list(s[i]) + [1.0]); e = rot(r[i]) @ e; e[:3, 3] += t[i]
            maps.append(list((m @ e)[:3].flatten()))
        out[g.meshes[n.mesh].name] = maps
    for c in n.children or []:
        walk(c, m)
for k in g.scenes[g.scene].nodes:
    walk(k, np.eye(4))
print(json.dumps(out))
"#;

/// The Khronos glTF validator reports no error (nor warning) on the
/// exported forest, and pygltflib reads back, per prototype, the instances
/// of the instance file in order at their transforms (root node and
/// EXT_mesh_gpu_instancing TRS composed).
#[test]
fn gltf_passes_the_khronos_validator_and_reads_back() {
    let scene = forest(None);
    let gltf = export(&scene, Format::Gltf, "gltf");
    match std::env::var_os("SYLVA_NODE_MODULES") {
        Some(m) if Path::new(&m).join("gltf-validator").is_dir() => {
            let out = Command::new("node")
                .args(["-e", GLTF_VALIDATE])
                .arg(&gltf)
                .output()
                .unwrap();
            let text = String::from_utf8_lossy(&out.stdout);
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            assert!(
                text.contains("\"numErrors\":0,\"numWarnings\":0"),
                "validator: {text}"
            );
        }
        _ => println!("skipped the validator: no SYLVA_NODE_MODULES with gltf-validator"),
    }
    let Some(py) = python_with("pygltflib") else {
        return;
    };
    let out = run_python(&py, GLTF_READ, &[&gltf]);
    let want = instance_file_transforms();
    for name in ["broadleaf", "conifer", "birch"] {
        let key = format!("{name}_lod0");
        let maps = json_numbers(&out, &key);
        let mine: Vec<&[f64; 12]> = want.iter().filter(|w| w.0 == name).map(|w| &w.1).collect();
        assert_eq!(maps.len(), 12 * mine.len(), "{name}");
        for (k, m) in mine.iter().enumerate() {
            assert_same_map(&format!("{name} {k}"), &maps[12 * k..12 * k + 12], m);
        }
    }
}

// --- pbrt-v4 ---

/// A pbrt-v4 token: a quoted string, a bracket, or a bare word or number.
#[derive(Debug, PartialEq)]
enum Token {
    Str(String),
    Open,
    Close,
    Word(String),
}

/// pbrt-v4's lexical rules: `#` comments to the end of the line, quoted
/// strings, `[` and `]`, everything else split on whitespace.
fn tokenize(text: &str) -> Vec<Token> {
    let mut out = Vec::new();
    let mut chars = text.chars().peekable();
    while let Some(&c) = chars.peek() {
        match c {
            '#' => while chars.next().is_some_and(|c| c != '\n') {},
            '"' => {
                chars.next();
                let s: String = chars.by_ref().take_while(|&c| c != '"').collect();
                out.push(Token::Str(s));
            }
            '[' | ']' => {
                chars.next();
                out.push(if c == '[' { Token::Open } else { Token::Close });
            }
            c if c.is_whitespace() => {
                chars.next();
            }
            _ => {
                let mut w = String::new();
                while let Some(&c) = chars.peek() {
                    if c.is_whitespace() || "[]\"#".contains(c) {
                        break;
                    }
                    w.push(c);
                    chars.next();
                }
                out.push(Token::Word(w));
            }
        }
    }
    out
}

/// The exported pbrt-v4 file tokenizes into known directives; its objects
/// are the three prototypes, their PLY shapes hold the meshes' triangles,
/// and 1000 `ObjectInstance`s of them follow `Transform`s equal to the
/// instance file's (pbrt's `Transform` lists the matrix by columns).
#[test]
fn pbrt_file_tokenizes_into_its_objects_and_instances() {
    let scene = forest(None);
    let file = export(&scene, Format::Pbrt, "pbrt");
    let dir = file.parent().unwrap();
    let tokens = tokenize(&std::fs::read_to_string(&file).unwrap());
    let directives = [
        "Film",
        "Sampler",
        "Integrator",
        "PixelFilter",
        "Scale",
        "LookAt",
        "Camera",
        "WorldBegin",
        "LightSource",
        "MakeNamedMaterial",
        "NamedMaterial",
        "AttributeBegin",
        "AttributeEnd",
        "Shape",
        "ObjectBegin",
        "ObjectEnd",
        "ObjectInstance",
        "Transform",
        "Translate",
        "AreaLightSource",
    ];
    let mut objects: Vec<(String, usize)> = Vec::new();
    let mut instances: Vec<(String, Vec<f64>)> = Vec::new();
    let mut transform: Vec<f64> = Vec::new();
    let mut k = 0;
    while k < tokens.len() {
        let Token::Word(d) = &tokens[k] else {
            panic!("token {k}: {:?} where a directive belongs", tokens[k]);
        };
        assert!(directives.contains(&d.as_str()), "unknown directive {d}");
        // The directive's arguments: everything up to the next bare word
        // that is not a number.
        let mut args = Vec::new();
        k += 1;
        while k < tokens.len() {
            if let Token::Word(w) = &tokens[k]
                && w.parse::<f64>().is_err()
                && w != "true"
                && w != "false"
            {
                break;
            }
            args.push(&tokens[k]);
            k += 1;
        }
        let numbers = || -> Vec<f64> {
            args.iter()
                .filter_map(|t| match t {
                    Token::Word(w) => w.parse().ok(),
                    _ => None,
                })
                .collect()
        };
        match d.as_str() {
            "ObjectBegin" => {
                let Token::Str(name) = args[0] else { panic!() };
                objects.push((name.clone(), 0));
            }
            "Shape" if args[0] == &Token::Str("plymesh".into()) => {
                let Token::Str(ply) = args[2] else { panic!() };
                let (mesh, _) = sylva::geometry::ply::read_ply(&dir.join(ply)).unwrap();
                objects.last_mut().unwrap().1 += mesh.triangles.len();
            }
            "Transform" => {
                transform = numbers();
                assert_eq!(transform.len(), 16);
            }
            "ObjectInstance" => {
                let Token::Str(name) = args[0] else { panic!() };
                instances.push((name.clone(), std::mem::take(&mut transform)));
            }
            _ => {}
        }
    }
    for proto in prototype_triangles() {
        assert!(objects.contains(&proto), "{proto:?}: {objects:?}");
    }
    let want = instance_file_transforms();
    assert_eq!(instances.len(), want.len());
    for (i, ((name, t), (proto, m))) in instances.iter().zip(&want).enumerate() {
        assert_eq!(name, &format!("{proto}_lod0"));
        let rows: Vec<f64> = (0..3)
            .flat_map(|r| (0..4).map(move |c| (r, c)))
            .map(|(r, c)| t[c * 4 + r])
            .collect();
        assert_same_map(&format!("instance {i}"), &rows, m);
    }
}

// --- Transforms and bad input ---

/// A sheared instance (which glTF nodes and USD's instancer arrays cannot
/// hold) is exported through the fallbacks: the glTF validator still finds
/// no error and the nested nodes compose to the map; USD places it as a
/// matrix.
#[test]
fn sheared_instances_take_the_fallback_paths() {
    let text = format!(
        "{}\n[[instances]]\nprototype = \"birch\"\ntransforms = [[1.0, 0.8, 0.1, 5.0,  0.0, 1.0, -0.4, 0.0,  0.0, 0.0, 2.0, 3.0]]\n",
        std::fs::read_to_string(data_dir().join("forest_1000.toml")).unwrap()
    );
    let scene = forest(Some(text));
    let (built, _) = sylva::scene::build_parts(&scene, &lod_off(), false).unwrap();
    let last = built.instances.last().unwrap();
    let a = Affine::from_instance(last, built.origin);
    assert!(a.trs().is_none());
    let dir = temp_dir("shear");
    for format in [Format::Gltf, Format::Usd] {
        sylva::export::export(&scene, &built, &lod_off(), format, &dir, &|_, _| {}).unwrap();
    }
    let usda = std::fs::read_to_string(dir.join("forest_1000.usda")).unwrap();
    assert!(
        usda.contains("def Xform \"instance_1000\""),
        "no matrix fallback"
    );
    if let Some(py) = python_with("pygltflib") {
        let script = GLTF_READ.replace(
            "    for c in n.children or []:",
            "    if n.mesh is not None and not ext:\n        out.setdefault('sheared', []).append(list(m[:3].flatten()))\n    for c in n.children or []:",
        );
        let out = run_python(&py, &script, &[&dir.join("forest_1000.gltf")]);
        let got = json_numbers(&out, "sheared");
        // The ground quad is a plain mesh node too; the instance comes first.
        let want = [1.0, 0.8, 0.1, 5.0, 0.0, 1.0, -0.4, 0.0, 0.0, 0.0, 2.0, 3.0];
        assert_same_map("sheared instance", &got[..12], &want);
    }
    let (t, _, _) = Affine::from_instance(&built.instances[0], DVec3::ZERO)
        .trs()
        .unwrap();
    assert!(t.is_finite());
    std::fs::remove_dir_all(&dir).unwrap();
}

fn sylva(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sylva"))
        .args(args)
        .output()
        .unwrap()
}

/// An unknown `--to`, a folder that cannot be made and a file that cannot
/// be written are clear errors, and nothing of the export is left behind.
#[test]
fn bad_export_arguments_are_clear_errors_and_leave_nothing() {
    let file = data_dir().join("forest_1000.toml");
    let file = file.to_str().unwrap();
    let dir = temp_dir("bad");
    let out_dir = dir.join("out");
    let o = out_dir.to_str().unwrap();
    let e = sylva(&["export", file, "--to", "obj", "-o", o]);
    let msg = String::from_utf8_lossy(&e.stderr);
    assert!(!e.status.success());
    assert!(
        msg.contains("--to obj: unknown format (expected one of mitsuba, pbrt, usd, gltf)"),
        "{msg}"
    );
    assert!(!out_dir.exists());
    let e = sylva(&["export", file, "--to", "usd", "-o", "/proc/sylva-export"]);
    let msg = String::from_utf8_lossy(&e.stderr);
    assert!(!e.status.success());
    assert!(
        msg.contains("-o /proc/sylva-export: cannot create the folder"),
        "{msg}"
    );
    // The main file's name taken by a folder: the meshes already written
    // to their temporaries are removed, no file appears.
    std::fs::create_dir_all(out_dir.join("forest_1000.xml")).unwrap();
    let e = sylva(&["export", file, "--to", "mitsuba", "-o", o, "-q"]);
    let msg = String::from_utf8_lossy(&e.stderr);
    assert!(!e.status.success());
    assert!(
        msg.contains("forest_1000.xml") && msg.contains("is a directory"),
        "{msg}"
    );
    let left: Vec<_> = walk(&out_dir);
    assert!(left.is_empty(), "left behind: {left:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Every file under `dir` (folders excluded).
fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

// --- Textures ---

/// Three card trees (ecosystems/meshes/card_tree.obj, its `usemtl` names
/// the materials): bark reading a colour texture (and, with `normal_map`,
/// a tangent-space normal map), twig cards reading the atlas's colour and
/// cut out by its alpha at 0.5; a ground, a sun and a constant sky.
fn textured_scene(normal_map: bool, name: &str) -> sylva::scene::LoadedScene {
    let dir = textured_sources(name);
    let path = dir.join("export_textured.toml");
    let normal = if normal_map {
        "normal_map = \"textures/bark_normal.png\"\n"
    } else {
        ""
    };
    let text = format!(
        r#"[render]
width = 160
height = 96
spp = 64
seed = 2
integrator = "path"
max_depth = 4
filter = "box"

[camera]
position = [0.0, 2.6, -8.5]
look_at = [0.0, 2.3, 0.0]
fov = 42.0

[sun]
direction = [-0.5, 0.6, -0.4]
irradiance = 3.0
angular_diameter = 0.0

[sky]
type = "constant"
color = [0.3, 0.38, 0.5]

[[material]]
name = "ground"
type = "diffuse"
color = [0.16, 0.13, 0.09]

[[material]]
name = "bark"
type = "diffuse"
color = "textures/bark.png"
{normal}
[[material]]
name = "leaf"
type = "diffuse"
color = "textures/twig.png"
alpha = "textures/twig.png"
alpha_threshold = 0.5

[ground]
height = 0.0
size = 60.0
material = "ground"

[[mesh]]
file = "meshes/card_tree.obj"
name = "card_tree"

[[mesh]]
file = "meshes/card_tree.obj"
translate = [2.6, 0.0, 1.5]
rotate = [0.0, 70.0, 0.0]

[[mesh]]
file = "meshes/card_tree.obj"
translate = [-2.4, 0.0, 2.0]
rotate = [0.0, -35.0, 0.0]
scale = 1.2
"#
    );
    sylva::scene::parse(&path, text).unwrap()
}

/// A folder with the card tree mesh and its textures as PNG files, drawn
/// by `sylva texture` (bark with its normal map, the twig atlas).
fn textured_sources(name: &str) -> PathBuf {
    let dir = temp_dir(&format!("{name}-src"));
    std::fs::create_dir_all(dir.join("meshes")).unwrap();
    std::fs::create_dir_all(dir.join("textures")).unwrap();
    let eco = Path::new(env!("CARGO_MANIFEST_DIR")).join("ecosystems");
    std::fs::copy(
        eco.join("meshes/card_tree.obj"),
        dir.join("meshes/card_tree.obj"),
    )
    .unwrap();
    let t = |f: &str| dir.join("textures").join(f).to_str().unwrap().to_string();
    for args in [
        vec![
            "bark",
            "-o",
            &t("bark.png"),
            "--size",
            "256",
            "--seed",
            "2",
            "--normal",
            &t("bark_normal.png"),
        ],
        vec!["twig", "-o", &t("twig.png"), "--size", "256", "--seed", "3"],
    ] {
        let mut a = vec!["texture"];
        a.extend(args.iter().copied());
        let out = sylva(&a);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    dir
}

/// The textured card trees, exported and rendered by Mitsuba 3 (`bitmap`
/// colours, the cut-out as a `mask`, with and without the bark's
/// `normalmap`) at 64 spp, against Sylva's render: mean within 1%, every
/// 8-row band within 3%. Fails if the texture coordinates were flipped
/// (the atlas's leaves would land on its empty parts) or the mask lost.
#[test]
fn mitsuba_renders_the_textured_export_as_sylva_does() {
    let Some(py) = python_with("mitsuba") else {
        return;
    };
    for normal_map in [false, true] {
        let name = format!("textured-{normal_map}");
        let scene = textured_scene(normal_map, &name);
        let (mean, worst) = mitsuba_against_sylva(&py, &scene, &name, 3);
        println!(
            "normal map {normal_map}: Mitsuba / Sylva mean x{mean:.4}, worst band x{worst:.4}"
        );
        assert!(
            (mean - 1.0).abs() < 0.01,
            "normal map {normal_map}: mean x{mean}"
        );
        assert!(
            (worst - 1.0).abs() < 0.03,
            "normal map {normal_map}: worst band x{worst}"
        );
    }
}

/// The copied texture files equal their sources byte for byte, and the
/// cut-out's mask is 0 or 1 and is 1 exactly where the atlas's alpha is
/// at least the threshold.
fn assert_textures_copied(dir: &Path, scene: &sylva::scene::LoadedScene) {
    let eco = scene.path.parent().unwrap().join("textures");
    for f in ["bark.png", "bark_normal.png", "twig.png"] {
        assert_eq!(
            std::fs::read(dir.join("textures").join(f)).unwrap(),
            std::fs::read(eco.join(f)).unwrap(),
            "{f}"
        );
    }
    let mask = image::open(dir.join("textures/twig_mask.png"))
        .unwrap()
        .to_luma8();
    let twig = image::open(eco.join("twig.png")).unwrap().to_rgba8();
    assert_eq!(mask.dimensions(), twig.dimensions());
    let mut covered = 0;
    for (m, t) in mask.pixels().zip(twig.pixels()) {
        let want = if t.0[3] as f32 / 255.0 >= 0.5 { 255 } else { 0 };
        assert_eq!(m.0[0], want);
        covered += (want == 255) as usize;
    }
    assert!(
        covered > 0 && covered < mask.len(),
        "{covered} covered texels"
    );
}

/// Every format references the copied textures where its readers look
/// for them: Mitsuba `bitmap`, `mask` and `normalmap`; pbrt-v4 `imagemap`
/// textures bound to `reflectance` and the shapes' `alpha`, and the
/// material's `normalmap`; and the texture coordinates go with the
/// meshes (PLY `u`, `v`).
#[test]
fn textured_mitsuba_and_pbrt_exports_reference_their_textures() {
    let scene = textured_scene(true, "tex-mp");
    let xml = export_n(&scene, Format::Mitsuba, "tex-mitsuba", 3);
    let dir = xml.parent().unwrap();
    assert_textures_copied(dir, &scene);
    let text = std::fs::read_to_string(&xml).unwrap();
    for want in [
        "<bsdf id=\"mat_leaf\" type=\"mask\"><texture type=\"bitmap\" name=\"opacity\"><string name=\"filename\" value=\"textures/twig_mask.png\"/>",
        "<bsdf type=\"diffuse\"><texture type=\"bitmap\" name=\"reflectance\"><string name=\"filename\" value=\"textures/twig.png\"/>",
        "<bsdf id=\"mat_bark\" type=\"twosided\"><bsdf type=\"normalmap\"><texture type=\"bitmap\" name=\"normalmap\"><string name=\"filename\" value=\"textures/bark_normal.png\"/><string name=\"wrap_mode\" value=\"repeat\"/><boolean name=\"raw\" value=\"true\"/>",
    ] {
        assert!(text.contains(want), "no {want} in\n{text}");
    }
    let ply = std::fs::read(dir.join("meshes/card_tree_lod0_leaf.ply")).unwrap();
    let head = String::from_utf8_lossy(&ply[..300]);
    assert!(
        head.contains("property float u\nproperty float v"),
        "{head}"
    );
    std::fs::remove_dir_all(dir).unwrap();

    let file = export_n(&scene, Format::Pbrt, "tex-pbrt", 3);
    let dir = file.parent().unwrap();
    assert_textures_copied(dir, &scene);
    let text = std::fs::read_to_string(&file).unwrap();
    let tokens = tokenize(&text);
    let strings: Vec<&str> = tokens
        .iter()
        .filter_map(|t| match t {
            Token::Str(s) => Some(s.as_str()),
            _ => None,
        })
        .collect();
    let find = |seq: &[&str]| strings.windows(seq.len()).any(|w| w == seq);
    for seq in [
        &[
            "leaf_color",
            "spectrum",
            "imagemap",
            "string filename",
            "textures/twig.png",
        ][..],
        &[
            "leaf_alpha",
            "float",
            "imagemap",
            "string filename",
            "textures/twig_mask.png",
        ],
        &["texture reflectance", "leaf_color"],
        &["texture reflectance", "bark_color"],
        &["string normalmap", "textures/bark_normal.png"],
        &[
            "string filename",
            "meshes/card_tree_lod0_leaf.ply",
            "texture alpha",
            "leaf_alpha",
        ],
    ] {
        assert!(find(seq), "no {seq:?} in\n{text}");
    }
    // Only the leaf shapes (one per tree prototype) cut out.
    assert_eq!(text.matches("\"texture alpha\"").count(), 3, "{text}");
    assert_eq!(text.matches("_leaf.ply\"").count(), 3, "{text}");
    std::fs::remove_dir_all(dir).unwrap();
}

const USD_TEXTURES: &str = r#"
import sys, os, json
from pxr import Usd, UsdShade, UsdValidation
stage = Usd.Stage.Open(sys.argv[1])
reg = UsdValidation.ValidationRegistry()
ctx = UsdValidation.ValidationContext([reg.GetOrLoadValidatorByName(m.name) for m in reg.GetAllValidatorMetadata()])
errors = [e.GetMessage() for e in ctx.Validate(stage)]
out = {"errors": errors}
for name in ["bark", "leaf"]:
    surface = UsdShade.Shader(stage.GetPrimAtPath('/World/Looks/%s/Surface' % name))
    got = {}
    for inp in surface.GetInputs():
        src = inp.GetConnectedSource()
        if src:
            tex = UsdShade.Shader(src[0].GetPrim())
            f = tex.GetInput('file').Get()
            st = tex.GetInput('st').GetConnectedSource()[0].GetPrim()
            got[inp.GetBaseName()] = [tex.GetIdAttr().Get(), src[1], os.path.exists(f.resolvedPath),
                                      os.path.basename(f.resolvedPath),
                                      tex.GetInput('sourceColorSpace').Get(),
                                      UsdShade.Shader(st).GetInput('varname').Get()]
        elif inp.GetBaseName() == 'opacityThreshold':
            got['opacityThreshold'] = inp.Get()
    out[name] = got
meshes = [p for p in stage.Traverse() if p.GetTypeName() == 'Mesh' and p.GetName().endswith('leaf')]
out["st"] = [len(p.GetAttribute('primvars:st').Get()) for p in meshes]
print(json.dumps(out, sort_keys=True))
"#;

/// usd-core opens the textured stage without a validation error; the
/// bark's diffuse colour and normal and the leaf's colour and opacity
/// are `UsdUVTexture`s over the `st` primvar whose files resolve to the
/// copied textures, the opacity read from the atlas's alpha with the
/// threshold 0.5.
#[test]
fn usd_textured_stage_binds_uv_textures() {
    let Some(py) = python_with("pxr.UsdValidation") else {
        return;
    };
    let scene = textured_scene(true, "tex-usd");
    let usda = export_n(&scene, Format::Usd, "tex-usd", 3);
    let dir = usda.parent().unwrap();
    assert_textures_copied(dir, &scene);
    let out = run_python(&py, USD_TEXTURES, &[&usda]);
    for want in [
        "\"errors\": []",
        "\"diffuseColor\": [\"UsdUVTexture\", \"rgb\", true, \"bark.png\", \"sRGB\", \"st\"]",
        "\"normal\": [\"UsdUVTexture\", \"rgb\", true, \"bark_normal.png\", \"raw\", \"st\"]",
        "\"diffuseColor\": [\"UsdUVTexture\", \"rgb\", true, \"twig.png\", \"sRGB\", \"st\"]",
        "\"opacity\": [\"UsdUVTexture\", \"a\", true, \"twig.png\", \"raw\", \"st\"]",
        "\"opacityThreshold\": 0.5",
    ] {
        assert!(out.contains(want), "no {want} in {out}");
    }
    let st = json_numbers(&out, "st");
    assert!(!st.is_empty() && st.iter().all(|&n| n > 0.0), "{out}");
    std::fs::remove_dir_all(dir).unwrap();
}

const GLTF_TEXTURES: &str = r#"
import sys, json
from pygltflib import GLTF2
g = GLTF2().load(sys.argv[1])
out = {"images": [i.uri for i in g.images]}
for m in g.materials:
    pbr = m.pbrMetallicRoughness
    out[m.name] = {
        "base": g.images[g.textures[pbr.baseColorTexture.index].source].uri if pbr.baseColorTexture else None,
        "factor": pbr.baseColorFactor,
        "normal": g.images[g.textures[m.normalTexture.index].source].uri if m.normalTexture else None,
        "alphaMode": m.alphaMode, "alphaCutoff": m.alphaCutoff}
out["uv"] = all('TEXCOORD_0' in p.attributes.to_json() for mesh in g.meshes if mesh.name.startswith('card') for p in mesh.primitives)
print(json.dumps(out, sort_keys=True))
"#;

/// The textured glTF passes the Khronos validator (no error, the images
/// exist and decode; the only warnings are for the normal-mapped trunk,
/// which has no vertex normals for glTF tangents); the leaf material reads the atlas as its
/// base colour with `alphaMode` `MASK` at 0.5, the bark its colour and
/// `normalTexture`, and every card-tree primitive carries `TEXCOORD_0`.
#[test]
fn gltf_textured_export_validates_and_binds_textures() {
    let scene = textured_scene(true, "tex-gltf");
    let gltf = export_n(&scene, Format::Gltf, "tex-gltf", 3);
    let dir = gltf.parent().unwrap();
    assert_textures_copied(dir, &scene);
    match std::env::var_os("SYLVA_NODE_MODULES") {
        Some(m) if Path::new(&m).join("gltf-validator").is_dir() => {
            let out = Command::new("node")
                .args(["-e", GLTF_VALIDATE])
                .arg(&gltf)
                .output()
                .unwrap();
            let text = String::from_utf8_lossy(&out.stdout);
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            // The card tree's trunk has no vertex normals, which glTF
            // tangents need: the one warning is that its reader derives them.
            assert!(text.contains("\"numErrors\":0"), "validator: {text}");
            let warnings = text.matches("\"severity\":1").count();
            let tangent = text
                .matches("MESH_PRIMITIVE_GENERATED_TANGENT_SPACE")
                .count();
            assert_eq!(warnings, tangent, "validator: {text}");
        }
        _ => println!("skipped the validator: no SYLVA_NODE_MODULES with gltf-validator"),
    }
    if let Some(py) = python_with("pygltflib") {
        let out = run_python(&py, GLTF_TEXTURES, &[&gltf]);
        for want in [
            "\"bark\": {\"alphaCutoff\": null, \"alphaMode\": \"OPAQUE\", \"base\": \"textures/bark.png\", \"factor\": [1.0, 1.0, 1.0, 1.0], \"normal\": \"textures/bark_normal.png\"}",
            "\"leaf\": {\"alphaCutoff\": 0.5, \"alphaMode\": \"MASK\", \"base\": \"textures/twig.png\", \"factor\": [1.0, 1.0, 1.0, 1.0], \"normal\": null}",
            "\"uv\": true",
        ] {
            assert!(out.contains(want), "no {want} in {out}");
        }
    }
    std::fs::remove_dir_all(dir).unwrap();
}

// --- glTF round trip ---

/// The peers' forest meshes (no vertex normals, so nothing is normalised
/// on the way) on a ground quad, at instance transforms that glTF's
/// translation, rotation and scale hold exactly (dyadic translations,
/// power-of-two scales, half turns), seen from a dyadic camera position.
fn round_trip_scene(dir: &Path) -> PathBuf {
    let mut quad = sylva::geometry::Mesh::new();
    quad.positions = vec![
        Vec3::new(-64.0, 0.0, -64.0),
        Vec3::new(64.0, 0.0, -64.0),
        Vec3::new(64.0, 0.0, 64.0),
        Vec3::new(-64.0, 0.0, 64.0),
    ];
    quad.triangles = vec![[0, 2, 1], [0, 3, 2]];
    quad.material_slots = vec![0, 0];
    sylva::geometry::ply::write_ply(&dir.join("quad.ply"), &quad).unwrap();
    for f in ["broadleaf", "conifer", "birch"] {
        let from = data_dir().join(format!("protos/{f}.ply"));
        std::fs::copy(from, dir.join(format!("{f}.ply"))).unwrap();
    }
    let mut text = String::from(
        r#"[render]
width = 96
height = 64
spp = 4
seed = 5
integrator = "path"
max_depth = 3
filter = "box"

[camera]
position = [-24.5, 9.25, 30.75]
look_at = [2.0, 2.0, 0.0]
fov = 50.0

[sun]
direction = [-0.55, 0.77, 0.32]
irradiance = 3.0

[sky]
type = "constant"
color = [0.3, 0.38, 0.5]

[[material]]
name = "ground"
type = "diffuse"
color = [0.16, 0.13, 0.09]

[[material]]
name = "bark"
type = "diffuse"
color = [0.25, 0.18, 0.12]

[[material]]
name = "leaf"
type = "diffuse"
color = [0.08, 0.25, 0.05]

[[mesh]]
file = "quad.ply"
name = "quad"
material = "ground"
"#,
    );
    let mut transforms = Vec::new();
    for (k, f) in ["broadleaf", "conifer", "birch"].iter().enumerate() {
        text += &format!(
            "\n[[mesh]]\nfile = \"{f}.ply\"\nname = \"{f}\"\nmaterials = [\"bark\", \"leaf\"]\nplace = false\n"
        );
        transforms.clear();
        for i in 0..5 {
            let x = -12.0 + 6.0 * i as f64 + 0.25 * k as f64;
            let z = -8.0 + 7.5 * k as f64 - 1.5 * i as f64;
            let s = [0.5, 1.0, 2.0][(i + k) % 3];
            // A half turn about y every other instance: (-s, s, -s) on the diagonal.
            let h = if i % 2 == 0 { s } else { -s };
            transforms.push(format!(
                "[{h}, 0.0, 0.0, {x}, 0.0, {s}, 0.0, 0.0, 0.0, 0.0, {h}, {z}]"
            ));
        }
        text += &format!(
            "\n[[instances]]\nprototype = \"{f}\"\ntransforms = [{}]\n",
            transforms.join(", ")
        );
    }
    let path = dir.join("round_trip.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Renders a scene file's own view with Sylva; the colour bits and the
/// instance count.
fn render_bits(path: &Path) -> (Vec<u32>, usize) {
    let scene = sylva::scene::load(path).unwrap();
    let (world, _) = sylva::scene::build(&scene, &lod_off()).unwrap();
    let r = scene.render().unwrap().get_ref();
    let settings = r.film_settings();
    let film = render_world(&world, r.integrator, r.max_depth, &settings, &|_, _| {});
    let bits = film
        .color
        .iter()
        .flat_map(|c| c.to_array())
        .map(f32::to_bits)
        .collect();
    (bits, world.accel.instance_count())
}

/// A forest exported to glTF and imported back (its meshes as `[[mesh]]`
/// prototypes, its nodes and GPU instances as `[[instances]]`, the same
/// materials by name) renders the same image as the original, bit for
/// bit.
#[test]
fn gltf_exported_then_imported_renders_the_same_image_bit_for_bit() {
    let dir = temp_dir("round-trip");
    let original = round_trip_scene(&dir);
    let scene = sylva::scene::load(&original).unwrap();
    let out = dir.join("gltf");
    std::fs::create_dir_all(&out).unwrap();
    let (built, _) = sylva::scene::build_parts(&scene, &lod_off(), false).unwrap();
    sylva::export::export(&scene, &built, &lod_off(), Format::Gltf, &out, &|_, _| {}).unwrap();
    let text = std::fs::read_to_string(&original).unwrap();
    let header = &text[..text.find("[[mesh]]").unwrap()];
    let imported = dir.join("imported.toml");
    std::fs::write(
        &imported,
        format!(
            "{header}[[mesh]]\nfile = \"gltf/round_trip.gltf\"\nname = \"forest\"\nplace = false\n\n[[instances]]\nfile = \"gltf/round_trip.gltf\"\n"
        ),
    )
    .unwrap();
    let (want, n) = render_bits(&original);
    let (got, m) = render_bits(&imported);
    assert_eq!(n, 16);
    assert_eq!(m, n);
    let lit = want
        .chunks(3)
        .filter(|c| f32::from_bits(c[1]) > 0.0)
        .count();
    assert!(lit > 1000, "{lit} lit pixels");
    let differ = want.iter().zip(&got).filter(|(a, b)| a != b).count();
    assert_eq!(differ, 0, "{differ} of {} channels differ", want.len());
    std::fs::remove_dir_all(&dir).unwrap();
}
