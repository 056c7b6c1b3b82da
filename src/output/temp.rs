//! Temporary files that do not outlive an interrupted run.
//!
//! Every temporary an output is written to is a [`TempFile`]: registered
//! while it lives, removed when dropped unless it was renamed into place.
//! [`remove_on_signals`] installs handlers for SIGINT and SIGTERM that
//! remove the registered files and exit with 128 + the signal's number
//! (130, 143), as a shell reports a process killed by it. A signal the
//! process inherited as ignored stays ignored.
//!
//! A signal handler may only do async-signal-safe work, so the handler
//! writes the signal's number to a pipe, and a thread waiting on that pipe
//! takes the registry's lock, removes the files and exits.

use std::os::fd::{FromRawFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicI32, Ordering};

/// The temporaries alive now, for the signal thread.
static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
/// Folders this run created for its outputs, removed on a signal if they
/// are empty by then.
static CREATED_DIRS: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Registers a folder the run just created: a signal removes it if it is
/// empty once the temporaries are gone (register parents first).
pub fn created_dir(path: PathBuf) {
    CREATED_DIRS
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .push(path);
}
/// The pipe's writing end, for the handler (-1 until installed).
static PIPE: AtomicI32 = AtomicI32::new(-1);

/// A temporary file's path, registered from before the file is created
/// until it is renamed or removed.
#[derive(Debug)]
pub struct TempFile {
    path: PathBuf,
}

impl TempFile {
    /// Registers `path`; the caller creates the file.
    pub fn new(path: PathBuf) -> TempFile {
        lock().push(path.clone());
        TempFile { path }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Renames the file over `dest` (on failure it is removed).
    pub fn persist(self, dest: &Path) -> std::io::Result<()> {
        std::fs::rename(&self.path, dest)?;
        unregister(&self.path);
        std::mem::forget(self);
        Ok(())
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
        unregister(&self.path);
    }
}

/// The registry, usable even after a panic while it was held.
fn lock() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    LIVE.lock().unwrap_or_else(|e| e.into_inner())
}

fn unregister(path: &Path) {
    let mut live = lock();
    if let Some(k) = live.iter().rposition(|p| p == path) {
        live.swap_remove(k);
    }
}

/// The temporaries alive now (for tests and messages).
pub fn live() -> Vec<PathBuf> {
    lock().clone()
}

/// Installs the SIGINT and SIGTERM handlers (once per process; later calls
/// do nothing).
pub fn remove_on_signals() -> std::io::Result<()> {
    let mut fds = [0; 2];
    // Closed in child processes; the handler's end never blocks (a signal
    // arriving with the pipe full changes nothing: one is enough).
    // SAFETY: `fds` has room for the two descriptors pipe2() writes, and
    // fcntl() sets a flag on one of them.
    let ok = unsafe {
        libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) == 0
            && libc::fcntl(fds[1], libc::F_SETFL, libc::O_NONBLOCK) == 0
    };
    if !ok {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: pipe() just returned both descriptors, owned by nobody else.
    let (read, write) = unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
    if PIPE
        .compare_exchange(-1, fds[1], Ordering::SeqCst, Ordering::SeqCst)
        .is_err()
    {
        return Ok(());
    }
    std::mem::forget(write);
    std::thread::Builder::new()
        .name("signal cleanup".into())
        .spawn(move || wait_and_clean(read))?;
    for sig in [libc::SIGINT, libc::SIGTERM] {
        catch(sig)?;
    }
    Ok(())
}

/// Sends `sig` to [`on_signal`], unless it is ignored: a command started
/// in the background (`&` in a script, `nohup`) inherits SIGINT ignored,
/// and keeps it so.
fn catch(sig: libc::c_int) -> std::io::Result<()> {
    // SAFETY: zeroed sigactions are valid; sigaction(2) with a null new
    // action only reads the current one; the handler only calls write(2),
    // which is async-signal-safe.
    let rc = unsafe {
        let mut old: libc::sigaction = std::mem::zeroed();
        if libc::sigaction(sig, std::ptr::null(), &mut old) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        if old.sa_sigaction == libc::SIG_IGN {
            return Ok(());
        }
        let mut action: libc::sigaction = std::mem::zeroed();
        action.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
        action.sa_flags = libc::SA_RESTART;
        libc::sigemptyset(&mut action.sa_mask);
        libc::sigaction(sig, &action, std::ptr::null_mut())
    };
    if rc != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

extern "C" fn on_signal(sig: libc::c_int) {
    let byte = sig as u8;
    // SAFETY: write(2) on a descriptor this module owns, from a buffer on
    // the stack.
    unsafe {
        libc::write(PIPE.load(Ordering::Relaxed), (&byte as *const u8).cast(), 1);
    }
}

/// The signal thread: waits for a signal's number, removes the live
/// temporaries and exits. The lock stays held, so no new temporary starts.
fn wait_and_clean(read: OwnedFd) {
    use std::io::Read;
    let mut pipe = std::fs::File::from(read);
    let mut byte = [0u8];
    if pipe.read_exact(&mut byte).is_err() {
        return;
    }
    let live = lock();
    for p in live.iter() {
        let _ = std::fs::remove_file(p);
    }
    let dirs = CREATED_DIRS.lock().unwrap_or_else(|e| e.into_inner());
    for d in dirs.iter().rev() {
        // Fails, as it should, on a folder that holds anything.
        let _ = std::fs::remove_dir(d);
    }
    std::process::exit(128 + byte[0] as i32);
}
