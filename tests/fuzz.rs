//! A fuzz harness on stable Rust: seeded mutations of the shipped files
//! (ecosystems, grammars, meshes) and of small generated inputs, fed to
//! every reader. Each case must end in a value or a clean error (a
//! non-empty message, naming the file for file readers), never a panic;
//! an allocation above [`MAX_ALLOCATION`] aborts the run with the target
//! and case, so that an unbounded reservation cannot hide behind a large
//! machine.
//!
//! Budget per target: `SYLVA_FUZZ_CASES` cases (default 2000) and at most
//! `SYLVA_FUZZ_SECONDS` seconds (default 2), whichever ends first; the
//! seed is `SYLVA_FUZZ_SEED` (default 22). A longer run:
//!
//! ```text
//! SYLVA_FUZZ_CASES=100000 SYLVA_FUZZ_SECONDS=600 cargo test --test fuzz -- --nocapture
//! ```
//!
//! A failing input is saved as `target/fuzz-failures/TARGET-CASE`.

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Largest single allocation a case may make: far above what the small
/// inputs need, far below what a header's count could ask for.
const MAX_ALLOCATION: usize = 1 << 30;

thread_local! {
    /// The target and case this thread runs, for the allocator's message
    /// (const and without a destructor: reading them does not allocate).
    static RUNNING: Cell<(&'static str, usize)> = const { Cell::new(("another thread", 0)) };
}

struct Capped;

// SAFETY: forwards to the system allocator; only refuses (by aborting)
// sizes above the cap.
unsafe impl GlobalAlloc for Capped {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > MAX_ALLOCATION {
            oversized(layout.size());
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > MAX_ALLOCATION {
            oversized(new_size);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Capped = Capped;

/// Reports without allocating, then aborts.
fn oversized(size: usize) -> ! {
    let mut buf = [0u8; 256];
    let mut n = 0;
    let (target, case) = RUNNING.get();
    let target = target.as_bytes();
    for (text, v) in [
        (&b"fuzz: allocation of "[..], Some(size)),
        (b" bytes, above the cap, in target ", None),
        (target, None),
        (b" case ", Some(case)),
        (b" (its input is in target/fuzz-cases)", None),
    ] {
        let text = &text[..text.len().min(200 - n)];
        buf[n..n + text.len()].copy_from_slice(text);
        n += text.len();
        if let Some(v) = v {
            n += put_digits(&mut buf[n..], v);
        }
    }
    buf[n] = b'\n';
    // SAFETY: writes a stack buffer to stderr.
    unsafe { libc::write(2, buf.as_ptr().cast(), n + 1) };
    std::process::abort()
}

/// Writes `v`'s decimal digits at the start of `out`; returns how many.
fn put_digits(out: &mut [u8], v: usize) -> usize {
    let len = v.checked_ilog10().unwrap_or(0) as usize + 1;
    let mut v = v;
    for i in (0..len).rev() {
        out[i] = b'0' + (v % 10) as u8;
        v /= 10;
    }
    len
}

fn env<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn root(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// The files of a shipped folder with one of `exts`.
fn shipped(dir: &str, exts: &[&str]) -> Vec<Vec<u8>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(root(dir))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| exts.iter().any(|x| e == *x)))
        .collect();
    files.sort();
    files.iter().map(|p| std::fs::read(p).unwrap()).collect()
}

/// Tokens a mutation may insert: numbers at the edges of every type,
/// multi-byte characters, and the target's own keywords.
const NUMBERS: &[&str] = &[
    "4000000000",
    "18446744073709551615",
    "-1",
    "0",
    "1e308",
    "-1e308",
    "nan",
    "inf",
    "1e-45",
    "65536",
    "2147483648",
    "é",
    "🌲",
    "\u{0}",
    "\n",
    " ",
];

/// One random edit of `input`, half the time a few more.
fn mutate(r: &mut Pcg64Mcg, input: &[u8], seeds: &[Vec<u8>], words: &[&str]) -> Vec<u8> {
    let mut b = input.to_vec();
    let edits = if r.random_bool(0.5) {
        1
    } else {
        r.random_range(2..=6)
    };
    for _ in 0..edits {
        let at = if b.is_empty() {
            0
        } else {
            r.random_range(0..=b.len())
        };
        match r.random_range(0..10) {
            0 if !b.is_empty() => {
                let i = at.min(b.len() - 1);
                b[i] ^= 1 << r.random_range(0..8);
            }
            1 => {
                let n = r.random_range(1..8);
                let bytes: Vec<u8> = (0..n).map(|_| r.random::<u8>()).collect();
                b.splice(at..at, bytes);
            }
            2 => {
                let end = (at + r.random_range(1..64)).min(b.len());
                b.drain(at..end);
            }
            3 => b.truncate(at),
            4 => {
                let other = &seeds[r.random_range(0..seeds.len())];
                let from = r.random_range(0..=other.len());
                let end = (from + r.random_range(1..256)).min(other.len());
                b.splice(at..at, other[from..end].iter().copied());
            }
            5 => {
                let w = NUMBERS[r.random_range(0..NUMBERS.len())];
                replace_number(&mut b, at, w.as_bytes());
            }
            6 if !words.is_empty() => {
                let w = words[r.random_range(0..words.len())];
                b.splice(at..at, w.bytes());
            }
            7 if b.len() >= at + 4 => {
                let v: u32 =
                    [u32::MAX, 0x8000_0000, 0xFFFF, 4_000_000_000, 0][r.random_range(0..5)];
                b[at..at + 4].copy_from_slice(&v.to_le_bytes());
            }
            8 => move_line(r, &mut b, at),
            _ => {
                let end = (at + r.random_range(1..32)).min(b.len());
                let chunk = b[at..end].to_vec();
                for _ in 0..r.random_range(1..16) {
                    b.splice(at..at, chunk.iter().copied());
                }
            }
        }
    }
    b
}

/// Deletes the line holding `at`, or copies it elsewhere (once or many
/// times), for the text formats' line structure.
fn move_line(r: &mut Pcg64Mcg, b: &mut Vec<u8>, at: usize) {
    let start = b[..at]
        .iter()
        .rposition(|&c| c == b'\n')
        .map_or(0, |i| i + 1);
    let end = b[at..]
        .iter()
        .position(|&c| c == b'\n')
        .map_or(b.len(), |i| at + i + 1);
    let line = b[start..end].to_vec();
    if r.random_bool(0.3) {
        b.drain(start..end);
        return;
    }
    let to = b[..r.random_range(0..=b.len())]
        .iter()
        .rposition(|&c| c == b'\n')
        .map_or(0, |i| i + 1);
    for _ in 0..[1, 1, 2, 100][r.random_range(0..4)] {
        b.splice(to..to, line.iter().copied());
    }
}

/// Replaces the run of digits at or after `at` by `w` (inserts it when
/// there is none).
fn replace_number(b: &mut Vec<u8>, at: usize, w: &[u8]) {
    let start = (at..b.len()).find(|&i| b[i].is_ascii_digit()).unwrap_or(at);
    let end = (start..b.len())
        .find(|&i| !(b[i].is_ascii_digit() || b[i] == b'.'))
        .unwrap_or(b.len());
    b.splice(start..end, w.iter().copied());
}

/// Runs one target over mutations of `seeds`, at least one case.
/// `run` is the reader under test, given the input's bytes and the path
/// of a file holding them: it returns a value or an error, whose message
/// must name the path when `names_file`.
fn fuzz<T, E: std::fmt::Display>(
    name: &'static str,
    seeds: &[Vec<u8>],
    words: &[&str],
    names_file: bool,
    run: impl Fn(&[u8], &Path) -> Result<T, E>,
) {
    let cases: usize = env("SYLVA_FUZZ_CASES", 2000);
    let budget = Duration::from_secs_f64(env("SYLVA_FUZZ_SECONDS", 2.0));
    let mut r = Pcg64Mcg::seed_from_u64(env("SYLVA_FUZZ_SEED", 22u64) ^ hash(name));
    // Every input is on disk while it runs, for the readers that take a
    // path and so that an abort leaves it behind.
    let dir = root("target/fuzz-cases").join(name);
    std::fs::create_dir_all(&dir).unwrap();
    let start = Instant::now();
    let (mut tried, mut accepted) = (0, 0);
    let mut slowest = (Duration::ZERO, 0);
    while tried < cases && start.elapsed() < budget {
        RUNNING.set((name, tried));
        let seed = &seeds[tried % seeds.len()];
        let input = if tried < seeds.len() {
            seed.clone()
        } else {
            mutate(&mut r, seed, seeds, words)
        };
        let path = dir.join(format!("case-{tried}.{name}"));
        std::fs::write(&path, &input).unwrap();
        let t0 = Instant::now();
        let result = std::panic::catch_unwind(AssertUnwindSafe(|| {
            run(&input, &path).map(drop).map_err(|e| e.to_string())
        }));
        slowest = slowest.max((t0.elapsed(), tried));
        if let Some(problem) = problem(&result, names_file.then_some(&path)) {
            let saved = save(&format!("{name}-{tried}"), &input);
            panic!("{name} case {tried}: {problem} (input saved as {saved})");
        }
        if slowest.1 == tried && slowest.0 > Duration::from_secs(1) {
            save(&format!("{name}-slowest"), &input);
        }
        let _ = std::fs::remove_file(&path);
        accepted += matches!(result, Ok(Ok(()))) as usize;
        tried += 1;
    }
    let _ = std::fs::remove_dir_all(&dir);
    println!(
        "fuzz {name}: {tried} cases ({accepted} accepted, the rest clean errors) in {:.2} s; \
         slowest case {} ({:.3} s{})",
        start.elapsed().as_secs_f64(),
        slowest.1,
        slowest.0.as_secs_f64(),
        if slowest.0 > Duration::from_secs(1) {
            ", saved as target/fuzz-failures/NAME-slowest"
        } else {
            ""
        }
    );
    assert!(tried > 0, "{name}: no case ran");
}

/// What is wrong with a case's outcome, if anything: a panic, an empty
/// message, or (for a file reader) a message not naming `path`.
fn problem(
    result: &std::thread::Result<Result<(), String>>,
    path: Option<&PathBuf>,
) -> Option<String> {
    match result {
        Err(_) => Some("panicked".to_string()),
        Ok(Err(m)) if m.trim().is_empty() => Some("an empty error message".to_string()),
        Ok(Err(m)) if path.is_some_and(|p| !m.contains(&p.display().to_string())) => {
            Some(format!("an error not naming the file: {m}"))
        }
        _ => None,
    }
}

/// Keeps an input as `target/fuzz-failures/NAME`; returns that path.
fn save(name: &str, input: &[u8]) -> String {
    let saved = root("target/fuzz-failures").join(name);
    std::fs::create_dir_all(saved.parent().unwrap()).unwrap();
    std::fs::write(&saved, input).unwrap();
    saved.display().to_string()
}

fn hash(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    })
}

#[test]
fn fuzz_grammars() {
    let seeds = shipped("ecosystems/plants", &["lsys"]);
    let words: Vec<&str> = "-->|->|<|>|:|(|)|[|]|#define x |#ignore |axiom:|\
        derivation length:|maximum depth:|productions:|interpretation:|endlsystem|\
        /*|*/|^|*|/|%|F(|~("
        .split('|')
        .collect();
    fuzz("lsys", &seeds, &words, true, |bytes, path| {
        let text = String::from_utf8_lossy(bytes);
        let mut l = sylva::lsystem::LSystem::parse_str(&text, path)?;
        l.module_limit = 20_000;
        let s = l.derive(Some(4), 1)?;
        l.mesh(&s, &sylva::lsystem::Detail::preset("low").unwrap())
    });
}

#[test]
fn fuzz_scene_files() {
    let seeds = shipped("ecosystems", &["toml"]);
    let words: Vec<&str> = "[|]|[[species]]|[render]|=|\"|1e9|-0|true|{|}|,"
        .split('|')
        .collect();
    fuzz("toml", &seeds, &words, true, |bytes, path| {
        let text = String::from_utf8_lossy(bytes).into_owned();
        let scene = sylva::scene::parse(path, text).map_err(|e| e.to_string())?;
        let _ = scene.input_files();
        let _ = scene.render();
        scene.ecosystem_params().map_err(|e| e.to_string())
    });
}

/// Small PLY files of every format beside the shipped meshes.
fn ply_seeds() -> Vec<Vec<u8>> {
    let mut seeds = shipped("ecosystems/meshes", &["ply"]);
    let quad = "ply\nformat ascii 1.0\ncomment q\nelement vertex 4\nproperty float x\nproperty float y\n\
        property float z\nproperty float nx\nproperty float ny\nproperty float nz\nproperty float u\n\
        property float v\nelement face 2\nproperty list uchar int vertex_indices\nproperty ushort material\n\
        end_header\n0 0 0 0 0 1 0 0\n1 0 0 0 0 1 1 0\n1 1 0 0 0 1 1 1\n0 1 0 0 0 1 0 1\n3 0 1 2 0\n4 0 1 2 3 1\n";
    let (mesh, _) =
        sylva::geometry::ply::read_ply_from(quad.as_bytes(), quad.len() as u64, "q.ply".as_ref())
            .unwrap();
    let mut le = Vec::new();
    sylva::geometry::ply::write_ply_to(&mut le, &mesh).unwrap();
    let be = String::from_utf8_lossy(&le).replace("binary_little_endian", "binary_big_endian");
    seeds.extend([quad.as_bytes().to_vec(), le, be.into_bytes()]);
    seeds
}

#[test]
fn fuzz_ply() {
    let words: Vec<&str> = "element vertex |element face |\
        property list uint int vertex_indices\n|property double x\n|property char material\n|\
        end_header\n|format ascii 1.0\n|format binary_big_endian 1.0\n"
        .split('|')
        .collect();
    let seeds = ply_seeds();
    fuzz("ply", &seeds, &words, true, |bytes, path| {
        sylva::geometry::ply::read_ply_from(bytes, bytes.len() as u64, path)
    });
    fuzz("ply-file", &seeds, &words, true, |_, path| {
        sylva::geometry::ply::read_ply(path)
    });
}

#[test]
fn fuzz_obj() {
    let cube = "# cube\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nvt 0 0\nvt 1 0\nvt 1 1\n\
        vn 0 0 1\nvn 0 1 0\nusemtl bark\nf 1 2 3\nf 1/1 3/2 4/3\nusemtl leaf\nf 1//1 2//1 6//2 5//2\n\
        f -1 -2 -3\nf 1/1/1 2/2/1 3/3/1\n";
    let seeds = vec![cube.as_bytes().to_vec()];
    let words: Vec<&str> = "v |vt |vn |f |/|//|-|usemtl |\nf 1 2 3\n"
        .split('|')
        .collect();
    fuzz("obj", &seeds, &words, true, |bytes, path| {
        sylva::geometry::obj::read_obj_from(bytes, path)
    });
}

#[test]
fn fuzz_instance_files() {
    use sylva::geometry::instance_file;
    let dir = std::env::temp_dir().join(format!("sylva-fuzz-inst-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // The text seed as written by hand, the binary one converted from it.
    let text = "# prototype m00 .. m23\noak:0 2 0 0 0 0 2 0 1.5 0 0 2 -3\n\
        grass:2 0.5 0 0 1 0 0.5 0 0 0 0 0.5 2   # a comment\n\noak:0 1 0 0 9 0 1 0 0 0 0 1 0\n";
    std::fs::write(dir.join("a.inst"), text).unwrap();
    let list = instance_file::read(&dir.join("a.inst")).unwrap();
    instance_file::write(&dir.join("a.instb"), &list).unwrap();
    let seeds = vec![
        text.as_bytes().to_vec(),
        std::fs::read(dir.join("a.instb")).unwrap(),
    ];
    let _ = std::fs::remove_dir_all(&dir);
    let words: Vec<&str> = "SYLVINST|#| |oak:0|1e-30".split('|').collect();
    for ext in ["inst", "instb"] {
        fuzz(ext, &seeds, &words, true, |_, path| {
            let list = instance_file::read(path)?;
            if !list.prototypes.is_empty() {
                let _ = instance_file::first_use(path, &list, 0);
            }
            Ok::<_, instance_file::InstanceFileError>(())
        });
    }
}

/// Small EXR files: the beauty image alone and with every layer.
fn exr_seeds() -> Vec<Vec<u8>> {
    use sylva::output::exr::{ExrLayers, write_exr};
    let dir = std::env::temp_dir().join(format!("sylva-fuzz-exr-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (w, h) = (5, 3);
    let color: Vec<glam::Vec3> = (0..w * h)
        .map(|i| glam::Vec3::splat(i as f32 * 0.1))
        .collect();
    let depth = vec![1.5f32; w * h];
    let mut seeds = Vec::new();
    for (k, aovs) in [false, true].into_iter().enumerate() {
        let layers = ExrLayers {
            width: w,
            height: h,
            color: &color,
            albedo: aovs.then_some(&color[..]),
            normal: aovs.then_some(&color[..]),
            depth: aovs.then_some(&depth[..]),
        };
        let p = dir.join(format!("{k}.exr"));
        write_exr(&p, &layers).unwrap();
        seeds.push(std::fs::read(&p).unwrap());
    }
    let _ = std::fs::remove_dir_all(&dir);
    seeds
}

#[test]
fn fuzz_exr() {
    let seeds = exr_seeds();
    let words: Vec<&str> = "dataWindow\0box2i\0|channels\0chlist\0|compression\0"
        .split('|')
        .collect();
    fuzz("exr", &seeds, &words, true, |_, path| {
        sylva::output::exr::read_exr_rgb(path)
    });
    fuzz("envmap", &seeds, &words, true, |_, path| {
        // The environment map reader lets the exr crate allocate from the
        // header (8 GB for a fuzzed one): checked first, as it should do.
        sylva::output::exr::check_exr_file(path)?;
        sylva::render::sky::load_exr(path).map_err(|e| e.to_string())
    });
}

#[test]
fn fuzz_rays() {
    use sylva::bench::replay::{Mode, Order, trace_file};
    let scene = sylva::accel::TwoLevelBvh::build(
        vec![],
        vec![],
        vec![sylva::geometry::Analytic::Sphere {
            center: glam::Vec3::new(0.0, 0.0, -5.0),
            radius: 1.0,
        }],
    );
    let rays: Vec<u8> = [
        0.0f32, 0.0, 0.0, 0.0, 0.0, -1.0, 0.5, 0.2, 0.0, 0.0, 0.1, -1.0,
    ]
    .iter()
    .flat_map(|x| x.to_le_bytes())
    .collect();
    fuzz("rays", &[rays], &[], true, |bytes, path| {
        let out = trace_file(
            &scene,
            glam::DVec3::ZERO,
            path,
            Mode::Closest,
            Order::Sorted,
        )?;
        assert_eq!(out.t.len(), bytes.len() / 24);
        Ok::<_, sylva::bench::BenchError>(())
    });
}

#[test]
fn fuzz_gltf() {
    use sylva::geometry::gltf::GltfFile;
    let seeds = shipped("tests/data/gltf", &["glb", "gltf"]);
    assert_eq!(seeds.len(), 2, "small.glb and small.gltf");
    let words: Vec<&str> = "glTF|\"count\":|\"byteOffset\":|\"byteLength\":|\"matrix\":|\
        \"children\":[0]|\"componentType\":5121|\"EXT_mesh_gpu_instancing\"|\"uri\":\"x.bin\""
        .split('|')
        .collect();
    fuzz("gltf", &seeds, &words, true, |_, path| {
        let file = GltfFile::open(path)?;
        for k in 0..file.mesh_count() {
            file.mesh(k)?;
        }
        file.for_each_instance(|_, _| Ok(()))
    });
}
