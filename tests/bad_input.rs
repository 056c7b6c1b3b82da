//! Bad and hostile input (issue 22), by class: text parsers work on
//! characters, readers bound what they allocate by what the input holds,
//! pipes are read as streams, an output set is written all-or-nothing and
//! temporaries do not outlive a signal.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use sylva::geometry::instance_file::{self, InstanceList, InstanceRecord};
use sylva::geometry::ply;
use sylva::lsystem::LSystem;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-bad-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn names_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// A multi-byte character anywhere near the arrow is parsed or refused,
/// never sliced through.
#[test]
fn r22_non_ascii_before_the_arrow_is_no_panic() {
    for rule in [
        "é --> F",
        "Fé --> F",
        "F é--> F",
        "F(x) : x < é --> F",
        "F --> é",
        "日本 -> F",
        "F < 🌲 > F --> F",
        "F(é) --> F",
        "F --> F : é",
    ] {
        let text = format!("axiom: F\nproductions:\n{rule}\n");
        let parsed = std::panic::catch_unwind(|| LSystem::parse_str(&text, "u.lsys"));
        let parsed = parsed.unwrap_or_else(|_| panic!("{rule:?} panicked"));
        if let Err(e) = parsed {
            assert!(e.to_string().contains("u.lsys"), "{rule:?}: {e}");
        }
    }
    let l = LSystem::parse_str("axiom: é\nproductions:\né --> éF\n", "u.lsys").unwrap();
    assert_eq!(l.derive(Some(2), 1).unwrap().len(), 3);
}

fn ply_header(format: &str, vertices: u64, faces: u64) -> String {
    format!(
        "ply\nformat {format} 1.0\nelement vertex {vertices}\nproperty float x\nproperty float y\n\
         property float z\nelement face {faces}\nproperty list uchar int vertex_indices\nend_header\n"
    )
}

/// A header declaring billions of vertices is refused before anything is
/// reserved, in every format.
#[test]
fn r22_ply_counts_are_checked_against_the_file_size() {
    let dir = temp_dir("ply-count");
    for format in ["ascii", "binary_little_endian", "binary_big_endian"] {
        let p = dir.join(format!("{format}.ply"));
        std::fs::write(&p, ply_header(format, 4_000_000_000, 1)).unwrap();
        let e = ply::read_ply(&p).unwrap_err().to_string();
        assert!(
            e.contains(&format!("{format}.ply")) && e.contains("4000000000"),
            "{e}"
        );
        std::fs::write(&p, ply_header(format, 0, u32::MAX as u64)).unwrap();
        let e = ply::read_ply(&p).unwrap_err().to_string();
        assert!(e.contains("element \"face\""), "{e}");
    }
}

/// An ASCII row holds exactly the values its element declares.
#[test]
fn r22_ascii_ply_rows_have_the_declared_number_of_values() {
    let head = ply_header("ascii", 3, 1);
    let good = format!("{head}0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
    let read =
        |text: &str| ply::read_ply_from(text.as_bytes(), text.len() as u64, "r.ply".as_ref());
    assert_eq!(read(&good).unwrap().0.triangles.len(), 1);
    for (bad, line, want) in [
        ("0 0 0\n1 0\n0 1 0\n3 0 1 2\n", 11, "fewer values"),
        ("0 0 0\n1 0 0 7\n0 1 0\n3 0 1 2\n", 11, "more values"),
        ("0 0 0\n1 0 0\n0 1 0\n3 0 1 2 2\n", 13, "more values"),
        ("0 0 0\n1 0 0\n0 1 0\n3 0 1\n", 13, "fewer values"),
        ("0 0 0 1 0 0 0 1 0\n3 0 1 2\n", 10, "more values"),
    ] {
        let e = read(&format!("{head}{bad}")).unwrap_err().to_string();
        assert!(
            e.contains(&format!("r.ply:{line}:")) && e.contains(want),
            "{e}"
        );
    }
}

/// Writes `bytes` to a new FIFO at `path` from a thread (a pipe, as
/// `/dev/stdin` is when data are piped in).
fn fifo(path: &Path, bytes: Vec<u8>) -> std::thread::JoinHandle<()> {
    let c = std::ffi::CString::new(path.to_str().unwrap()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let path = path.to_path_buf();
    std::thread::spawn(move || {
        let _ = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .and_then(|mut f| f.write_all(&bytes));
    })
}

/// Instance files and meshes read from a pipe are read to its end (the
/// binary reader used to see a length of 0 and refuse every prototype).
#[test]
fn r22_pipes_are_read_as_streams() {
    let dir = temp_dir("pipes");
    let list = InstanceList {
        prototypes: vec!["oak:0".into(), "fir:1".into()],
        records: (0..1000)
            .map(|i| InstanceRecord {
                prototype: i % 2,
                world_from_object: [
                    1.0, 0.0, 0.0, i as f32, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0,
                ],
            })
            .collect(),
    };
    for name in ["list.instb", "list.inst"] {
        let file = dir.join(name);
        instance_file::write(&file, &list).unwrap();
        let pipe = dir.join(format!("pipe-{name}"));
        let writer = fifo(&pipe, std::fs::read(&file).unwrap());
        assert_eq!(instance_file::read(&pipe).unwrap(), list, "{name}");
        writer.join().unwrap();
        // Not opened again (with its writer gone, that would wait forever).
        let at = instance_file::first_use(&pipe, &list, 1).unwrap();
        assert!(at.ends_with(": record 1"), "{at}");
    }
    let pipe = dir.join("mesh.ply");
    let text = format!(
        "{}0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
        ply_header("ascii", 3, 1)
    );
    let writer = fifo(&pipe, text.into_bytes());
    assert_eq!(ply::read_ply(&pipe).unwrap().0.triangles.len(), 1);
    writer.join().unwrap();
}

/// A binary instance file whose header announces more than it holds.
#[test]
fn r22_instance_counts_are_checked_against_the_file_size() {
    let dir = temp_dir("instb");
    let p = dir.join("huge.instb");
    let mut b = b"SYLVINST".to_vec();
    b.extend(1u32.to_le_bytes());
    b.extend(u32::MAX.to_le_bytes());
    std::fs::write(&p, &b).unwrap();
    let e = instance_file::read(&p).unwrap_err().to_string();
    assert!(e.contains("huge.instb") && e.contains("prototypes"), "{e}");
}

/// The dataWindow of a small EXR patched to 100000 x 100000 pixels.
fn huge_exr(dir: &Path) -> PathBuf {
    let p = dir.join("huge.exr");
    let color = vec![glam::Vec3::ONE; 4];
    let layers = sylva::output::exr::ExrLayers {
        width: 2,
        height: 2,
        color: &color,
        albedo: None,
        normal: None,
        depth: None,
    };
    sylva::output::exr::write_exr(&p, &layers).unwrap();
    let mut bytes = std::fs::read(&p).unwrap();
    let key = b"dataWindow\0box2i\0";
    let at = bytes.windows(key.len()).position(|w| w == key).unwrap() + key.len() + 4;
    bytes[at + 8..at + 12].copy_from_slice(&99_999i32.to_le_bytes());
    bytes[at + 12..at + 16].copy_from_slice(&99_999i32.to_le_bytes());
    std::fs::write(&p, bytes).unwrap();
    p
}

/// An EXR's pixel count is checked before its pixels are allocated.
#[test]
fn r22_exr_size_is_checked_before_allocating() {
    let dir = temp_dir("exr");
    let p = huge_exr(&dir);
    let e = sylva::output::exr::read_exr_rgb(&p).unwrap_err();
    assert!(e.contains("huge.exr") && e.contains("100000x100000"), "{e}");
}

/// A failure in the middle of a set leaves every destination as it was,
/// and no temporary.
#[test]
fn r22_an_output_set_is_written_all_or_nothing() {
    use sylva::output::{temp, write_atomic, write_together};
    let dir = temp_dir("set");
    let (a, b) = (dir.join("a.png"), dir.join("b.exr"));
    write_atomic(&a, b"old a").unwrap();
    let failed = write_together(|| -> std::io::Result<()> {
        write_atomic(&a, b"new a")?;
        write_atomic(&dir.join("missing/b.exr"), b"new b")
    });
    assert!(failed.is_err());
    assert_eq!(std::fs::read(&a).unwrap(), b"old a");
    assert_eq!(names_in(&dir), ["a.png"]);
    // (Other tests write in parallel: only this folder's count.)
    let live = temp::live();
    assert!(live.iter().all(|p| !p.starts_with(&dir)), "{live:?}");
    write_together(|| -> std::io::Result<()> {
        write_atomic(&a, b"new a")?;
        assert_eq!(
            std::fs::read(&a).unwrap(),
            b"old a",
            "renamed only at the end"
        );
        write_atomic(&b, b"new b")
    })
    .unwrap();
    assert_eq!(std::fs::read(&a).unwrap(), b"new a");
    assert_eq!(std::fs::read(&b).unwrap(), b"new b");
    assert_eq!(names_in(&dir), ["a.png", "b.exr"]);
    // A panic inside ends the set too: its temporaries go, and later
    // writes are not held back.
    let panicked = std::panic::catch_unwind(|| {
        write_together(|| -> std::io::Result<()> {
            write_atomic(&a, b"lost")?;
            panic!("inside the set")
        })
    });
    assert!(panicked.is_err());
    assert_eq!(names_in(&dir), ["a.png", "b.exr"]);
    write_atomic(&a, b"after").unwrap();
    assert_eq!(std::fs::read(&a).unwrap(), b"after");
}

/// Re-run by [`r22_signals_remove_temporaries`]: starts a write and waits
/// in it for the signal. Does nothing in a normal run.
#[test]
fn r22_signal_child() {
    let Ok(dir) = std::env::var("SYLVA_SIGNAL_CHILD") else {
        return;
    };
    sylva::output::temp::remove_on_signals().unwrap();
    let _ = sylva::output::write_atomic_with(&Path::new(&dir).join("big.bin"), |w| {
        w.write_all(&[7u8; 1 << 16])?;
        w.flush()?;
        println!("temporary written");
        std::thread::sleep(std::time::Duration::from_secs(60));
        Ok(())
    });
    panic!("the signal should have ended the process");
}

/// Runs [`r22_signal_child`] writing into `dir` and waits until its
/// temporary exists; with `ignore_sigint` it starts with SIGINT ignored,
/// as a command started in the background does.
fn signal_child(dir: &Path, ignore_sigint: bool) -> std::process::Child {
    use std::os::unix::process::CommandExt;
    let mut cmd = Command::new(std::env::current_exe().unwrap());
    cmd.args(["r22_signal_child", "--exact", "--nocapture"])
        .env("SYLVA_SIGNAL_CHILD", dir)
        .stdout(Stdio::piped());
    if ignore_sigint {
        // SAFETY: signal(2) is async-signal-safe, as pre_exec requires.
        unsafe {
            cmd.pre_exec(|| {
                libc::signal(libc::SIGINT, libc::SIG_IGN);
                Ok(())
            })
        };
    }
    let mut child = cmd.spawn().unwrap();
    let mut lines = std::io::BufReader::new(child.stdout.take().unwrap()).lines();
    let ready = lines.any(|l| l.is_ok_and(|l| l.contains("temporary written")));
    assert!(ready, "the child did not start its write");
    // Keep reading: a closed pipe would fail the child's next write
    // (exit 101) before the signal arrives.
    std::thread::spawn(move || lines.for_each(drop));
    assert_eq!(names_in(dir).len(), 1, "{:?}", names_in(dir));
    child
}

fn kill(child: &std::process::Child, signal: libc::c_int) {
    // SAFETY: signals a child of this process.
    assert_eq!(unsafe { libc::kill(child.id() as i32, signal) }, 0);
}

/// SIGINT and SIGTERM during a write remove the temporary and exit with
/// 130 and 143; a SIGINT ignored from the start stays ignored.
#[test]
fn r22_signals_remove_temporaries() {
    for (signal, status) in [(libc::SIGINT, 130), (libc::SIGTERM, 143)] {
        let dir = temp_dir(&format!("signal-{signal}"));
        let mut child = signal_child(&dir, false);
        kill(&child, signal);
        assert_eq!(child.wait().unwrap().code(), Some(status));
        assert!(names_in(&dir).is_empty(), "{:?}", names_in(&dir));
    }
    let dir = temp_dir("signal-ignored");
    let mut child = signal_child(&dir, true);
    kill(&child, libc::SIGINT);
    std::thread::sleep(std::time::Duration::from_millis(300));
    assert!(child.try_wait().unwrap().is_none(), "SIGINT was ignored");
    kill(&child, libc::SIGTERM);
    assert_eq!(child.wait().unwrap().code(), Some(143));
    assert!(names_in(&dir).is_empty(), "{:?}", names_in(&dir));
}

/// `simulate` reads its ecosystem once: an invalid one piped in is
/// reported with its line (the error path used to read the file again,
/// found the pipe empty and lost the line; a FIFO would have made it wait
/// for a writer that was gone).
#[test]
fn r22_an_ecosystem_from_a_pipe_is_read_once() {
    let dir = temp_dir("eco-pipe");
    let eco = "[terrain]\nsize = [20.0, 20.0]\nresolution = 1\n[simulation]\nmode = \"poisson\"\n";
    let mut child = Command::new(env!("CARGO_BIN_EXE_sylva"))
        .args([
            "simulate",
            "/dev/stdin",
            "-o",
            dir.join("p.inst").to_str().unwrap(),
        ])
        .stdin(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(eco.as_bytes())
        .unwrap();
    let start = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed().as_secs() > 60 {
            child.kill().unwrap();
            panic!("simulate hung on its error path");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("/dev/stdin:3:"),
        "{err}"
    );
}

fn sylva(args: &[&str], dir: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sylva"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

fn stderr_of(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A derivation limit past what memory can hold is refused up front (it
/// aborted in an allocation of 2 GB).
#[test]
fn derive_limit_is_bounded() {
    let dir = temp_dir("limit");
    std::fs::write(
        dir.join("g.lsys"),
        "axiom: F\nproductions:\nF --> FFFFFFFFFF\n",
    )
    .unwrap();
    let out = sylva(
        &["derive", "g.lsys", "-n", "12", "--limit", "1000000000"],
        &dir,
    );
    let err = stderr_of(&out);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("--limit 1000000000: must be in 1..=200000000"),
        "{err}"
    );
}

/// `trace --hits` may not overwrite its own answer key.
#[test]
fn trace_hits_may_not_be_the_answer_key() {
    let dir = temp_dir("key");
    let scene = "[camera]\nposition = [0.0, 0.0, 5.0]\nlook_at = [0.0, 0.0, 0.0]\nfov = 40.0\n\
                 [[material]]\nname = \"m\"\ntype = \"diffuse\"\n\
                 [[sphere]]\ncenter = [0.0, 0.0, 0.0]\nradius = 1.0\nmaterial = \"m\"\n";
    std::fs::write(dir.join("s.toml"), scene).unwrap();
    let ray: Vec<u8> = [0.0f32, 0.0, 5.0, 0.0, 0.0, -1.0]
        .iter()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    std::fs::write(dir.join("r.f32"), &ray).unwrap();
    std::fs::write(dir.join("h.f32"), [0u8; 4]).unwrap();
    let args = [
        "trace", "s.toml", "--rays", "r.f32", "--expect", "h.f32", "--hits", "h.f32",
    ];
    let out = sylva(&args, &dir);
    let err = stderr_of(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("would overwrite the input h.f32"), "{err}");
    assert_eq!(std::fs::read(dir.join("h.f32")).unwrap(), [0u8; 4]);
    let out = sylva(&["info", "s.toml", "--rebraid", "9"], &dir);
    let err = stderr_of(&out);
    assert!(
        !out.status.success() && err.contains("--rebraid 9: must be in 1..=8"),
        "{err}"
    );
}

fn scene_error(name: &str, body: &str) -> String {
    let dir = temp_dir(name);
    let path = dir.join("s.toml");
    let text = format!(
        "[render]\nwidth = 16\nheight = 9\n\
         [camera]\nposition = [0.0, 1.0, 5.0]\nlook_at = [0.0, 0.0, 0.0]\nfov = 40.0\n\
         [[material]]\nname = \"m\"\ntype = \"diffuse\"\n{body}"
    );
    std::fs::write(&path, &text).unwrap();
    let built = sylva::scene::parse(&path, text)
        .map_err(|e| e.to_string())
        .and_then(|s| {
            sylva::scene::build(&s, &Default::default())
                .map(|_| ())
                .map_err(|e| e.to_string())
        });
    built.expect_err(name)
}

/// Values the checks once let through, or blamed on another field.
#[test]
fn scene_fields_are_checked_by_name() {
    let ground = scene_error("ground", "[ground]\nsize = -4000.0\nmaterial = \"m\"\n");
    assert!(
        ground.contains("ground: \"size\" = -4000 must be finite and > 0"),
        "{ground}"
    );
    let sun = scene_error(
        "sun",
        "[sun]\ndirection = [0.0, 1.0, 0.0]\nirradiance = inf\ncolor = [1.0, 1.0, 1.0]\n",
    );
    assert!(
        sun.contains("sun: \"irradiance\" = inf must be finite"),
        "{sun}"
    );
    // TOML hands a fixed-length array over without its tail: extra values
    // are refused, not dropped.
    let sphere = scene_error(
        "sphere",
        "[[sphere]]\ncenter = [0.0, 0.0, 0.0, 1.0]\nradius = 1.0\nmaterial = \"m\"\n",
    );
    assert!(
        sphere.contains("invalid length 4, expected an array of 3 values"),
        "{sphere}"
    );
    let matrix = scene_error(
        "matrix",
        "[[mesh]]\nfile = \"x.ply\"\nmaterial = \"m\"\nmatrix = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 9]\n",
    );
    assert!(
        matrix.contains("invalid length 13, expected an array of 12 values"),
        "{matrix}"
    );
    // A face's material slot past the mesh's `materials` list.
    let dir = temp_dir("slot-mesh");
    let mut ply = String::from(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
         property float z\nelement face 1\nproperty list uchar int vertex_indices\n\
         property int material\nend_header\n0 0 0\n1 0 0\n0 1 0\n",
    );
    ply += "3 0 1 2 7\n";
    std::fs::write(dir.join("m.ply"), &ply).unwrap();
    let mesh = format!(
        "[[mesh]]\nfile = \"{}\"\nmaterials = [\"m\"]\n",
        dir.join("m.ply").display()
    );
    let slot = scene_error("slot", &mesh);
    assert!(
        slot.contains("material slot 7") && slot.contains("m.ply"),
        "{slot}"
    );
    let negative = ply.replace("3 0 1 2 7\n", "3 0 1 2 -5\n");
    let err = ply::read_ply_from(negative.as_bytes(), negative.len() as u64, "n.ply".as_ref())
        .expect_err("slot -5");
    assert!(err.to_string().contains("material slot -5"), "{err}");
}
