//! Output: atomic file writes, tone-mapped PNG and linear EXR with AOVs.
//!
//! Every file is written to a temporary sibling (`.NAME.tmp-PID`) and
//! renamed into place, so a crash or a full disk never leaves a truncated
//! image under the final name. The files of one command's output (a PNG
//! and its EXR, `simulate`'s instances, statistics and plots) are written
//! as a set by [`write_together`]: every file to its temporary first, the
//! renames last, so that a failure leaves the previous set whole. Live
//! temporaries are known to [`temp`], which removes them on SIGINT and
//! SIGTERM.

pub mod checkpoint;
pub mod draw;
pub mod exr;
pub mod partial;
pub mod png;
pub mod temp;

use std::cell::RefCell;
use std::io::Write;
use std::path::{Path, PathBuf};
use temp::TempFile;

/// Writes `bytes` to `path` atomically: temp file in the same folder,
/// flushed and synced, then renamed over the destination.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic_with(path, |f| f.write_all(bytes))
}

/// Like [`write_atomic`], with a writer callback for encoders that stream.
///
/// A symbolic link is followed (the file it names is replaced, the link
/// stays). A destination that exists and is not a regular file (a device
/// such as `/dev/null`, a pipe) cannot be renamed over: it is written in
/// place. Inside [`write_together`] the rename waits for the set's end.
pub fn write_atomic_with(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let path = match destination(path)? {
        Destination::Device(file) => {
            let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
            write(&mut w)?;
            return w.flush();
        }
        Destination::File(path) => path,
    };
    let tmp = TempFile::new(temp_path(&path));
    let file = std::fs::File::create(tmp.path())?;
    let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
    write(&mut w)?;
    let file = w.into_inner().map_err(|e| e.into_error())?;
    file.sync_all()?;
    STAGED.with_borrow_mut(|staged| match staged {
        Some(set) => {
            set.push((tmp, path));
            Ok(())
        }
        None => tmp.persist(&path),
    })
}

thread_local! {
    /// The temporaries [`write_together`] renames at its end, when active.
    static STAGED: RefCell<Option<Vec<(TempFile, PathBuf)>>> = const { RefCell::new(None) };
}

/// Runs `f`, whose atomic writes ([`write_atomic`], [`write_atomic_with`]
/// and the image writers) form one set: each file goes to its temporary,
/// and only when `f` succeeds are they all renamed into place. When `f`
/// fails, the temporaries are removed and every destination is as it was.
/// A nested call joins the outer set.
pub fn write_together<T, E: From<std::io::Error>>(
    f: impl FnOnce() -> Result<T, E>,
) -> Result<T, E> {
    if STAGED.with_borrow(Option::is_some) {
        return f();
    }
    STAGED.set(Some(Vec::new()));
    let unwinding = EndSet;
    let result = f();
    let staged = STAGED.take().unwrap_or_default();
    drop(unwinding);
    let value = result?;
    for (tmp, path) in staged {
        tmp.persist(&path)?;
    }
    Ok(value)
}

/// Ends the set if `f` panics (its temporaries are then removed).
struct EndSet;

impl Drop for EndSet {
    fn drop(&mut self) {
        drop(STAGED.take());
    }
}

/// Fails when `path` cannot be written by [`write_atomic`]: its folder is
/// missing or read-only, it is a folder, or the temporary name cannot be
/// made there. Creates nothing (a probe file is removed at once). For
/// checking outputs before long work.
pub fn check_writable(path: &Path) -> std::io::Result<()> {
    match destination(path)? {
        Destination::Device(_) => Ok(()),
        Destination::File(path) => {
            // Registered and removed on drop, like any temporary.
            let probe = TempFile::new(temp_path(&path));
            std::fs::File::create(probe.path()).map(drop)
        }
    }
}

/// Where a write to a path lands.
enum Destination {
    /// An existing file that is not a regular one (a device such as
    /// `/dev/null`, a pipe), opened for writing in place: it cannot be
    /// renamed over.
    Device(std::fs::File),
    /// A regular file, existing or not, after following symbolic links.
    File(PathBuf),
}

fn destination(path: &Path) -> std::io::Result<Destination> {
    let path = resolve_links(path)?;
    match std::fs::metadata(&path) {
        Ok(m) if m.is_dir() => Err(std::io::Error::new(
            std::io::ErrorKind::IsADirectory,
            "is a directory",
        )),
        Ok(m) if !m.is_file() => Ok(Destination::Device(
            std::fs::OpenOptions::new().write(true).open(&path)?,
        )),
        _ => Ok(Destination::File(path)),
    }
}

/// Whether `a` and `b` name the same file (after following links, and
/// relative to the current folder), whether or not it exists yet.
pub fn same_file(a: &Path, b: &Path) -> bool {
    let full = |p: &Path| -> Option<PathBuf> {
        let p = resolve_links(p).ok()?;
        if let Ok(c) = std::fs::canonicalize(&p) {
            return Some(c);
        }
        let dir = match p.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        Some(std::fs::canonicalize(dir).ok()?.join(p.file_name()?))
    };
    match (full(a), full(b)) {
        (Some(x), Some(y)) => x == y,
        _ => a == b,
    }
}

/// `path`, or the file its chain of symbolic links names (which may not
/// exist yet).
fn resolve_links(path: &Path) -> std::io::Result<PathBuf> {
    let mut p = path.to_path_buf();
    for _ in 0..40 {
        match std::fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let target = std::fs::read_link(&p)?;
                p = match p.parent() {
                    Some(dir) if target.is_relative() => dir.join(target),
                    _ => target,
                };
            }
            _ => return Ok(p),
        }
    }
    Err(std::io::Error::other("too many levels of symbolic links"))
}

/// The temporary sibling: `.NAME.tmp-PID`, with NAME cut to 100 characters
/// so that a long but valid file name still leaves room (255 bytes).
fn temp_path(path: &Path) -> PathBuf {
    let name: String = path
        .file_name()
        .map(|n| n.to_string_lossy().chars().take(100).collect())
        .unwrap_or_default();
    let tmp = format!(".{name}.tmp-{}", std::process::id());
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir.join(tmp),
        _ => PathBuf::from(tmp),
    }
}

/// An error writing an image.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("cannot write {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot encode {}: {message}", path.display())]
    Encode { path: PathBuf, message: String },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_leaves_no_temp() {
        let dir = std::env::temp_dir().join(format!("sylva-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.txt");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
        assert!(write_atomic(&dir.join("missing/x.txt"), b"x").is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A link stays a link (its target is replaced), a device is written in
    /// place (not replaced by a file), a long valid name works, a folder
    /// is refused.
    #[test]
    fn atomic_write_follows_links_and_keeps_devices() {
        let dir = std::env::temp_dir().join(format!("sylva-atomic-link-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("real")).unwrap();
        let link = dir.join("link.txt");
        std::os::unix::fs::symlink("real/target.txt", &link).unwrap();
        check_writable(&link).unwrap();
        write_atomic(&link, b"via link").unwrap();
        assert!(
            std::fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(
            std::fs::read(dir.join("real/target.txt")).unwrap(),
            b"via link"
        );
        assert!(same_file(&link, &dir.join("real/target.txt")));
        assert!(same_file(
            &dir.join("new.png"),
            &dir.join("real/../new.png")
        ));
        assert!(!same_file(&dir.join("a.png"), &dir.join("b.png")));
        check_writable(Path::new("/dev/null")).unwrap();
        write_atomic(Path::new("/dev/null"), b"gone").unwrap();
        let m = std::fs::metadata("/dev/null").unwrap();
        assert!(!m.is_file(), "/dev/null must stay a device");
        let long = dir.join(format!("{}.png", "a".repeat(250)));
        check_writable(&long).unwrap();
        write_atomic(&long, b"long").unwrap();
        assert_eq!(std::fs::read(&long).unwrap(), b"long");
        assert!(check_writable(&dir).is_err());
        assert!(write_atomic(&dir, b"x").is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
