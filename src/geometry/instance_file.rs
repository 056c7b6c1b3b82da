//! Instance files: lists of (prototype, object-to-world transform).
//!
//! **Text** (any extension but `.instb`): one instance a line, the
//! prototype name then the row-major 3x4 object-to-world matrix;
//! `#` starts a comment, blank lines are skipped.
//!
//! ```text
//! # prototype m00 m01 m02 m03 m10 m11 m12 m13 m20 m21 m22 m23
//! oak:2 1 0 0 12.5 0 1 0 3.25 0 0 1 -4
//! grass:0 0.5 0 0 1 0 0.5 0 0 0 0 0.5 2
//! ```
//!
//! A prototype name is one token without whitespace or `#`; for plants it
//! is `species:variant`.
//!
//! **Binary** (`.instb`, detected on reading by its magic), little-endian:
//!
//! ```text
//! b"SYLVINST"  u32 version = 1
//! u32 P        P x (u32 byte length, UTF-8 name)
//! u64 N        N x (u32 prototype index, 12 x f32 row-major 3x4)   52 bytes each
//! ```
//!
//! Both readers reject: unknown prototypes (binary index out of range),
//! malformed numbers, a wrong column count, NaN or infinite entries and
//! singular transforms (the 3x3 part's |determinant| is at most 1e-7 of the
//! cube of its longest column: collapsed or flattened, whatever the overall
//! scale), naming the file and the line or record.
//! A binary file's counts are checked against its length before anything
//! is allocated, so a corrupt header cannot exhaust memory. Writing goes to
//! a temporary file in the same folder, renamed over the target when done.

use std::fs::File;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};

/// The magic opening a binary instance file.
pub const MAGIC: &[u8; 8] = b"SYLVINST";
/// Binary format version.
pub const VERSION: u32 = 1;
const RECORD_BYTES: u64 = 52;

/// One instance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InstanceRecord {
    /// Index into `InstanceList::prototypes`.
    pub prototype: u32,
    /// Row-major 3x4 object-to-world matrix.
    pub world_from_object: [f32; 12],
}

/// Prototype names and the instances referring to them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct InstanceList {
    pub prototypes: Vec<String>,
    pub records: Vec<InstanceRecord>,
}

/// Errors reading or writing instance files.
#[derive(Debug, thiserror::Error)]
pub enum InstanceFileError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}:{line}: {message}", path.display())]
    Text {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{}: record {record}: {message}", path.display())]
    Record {
        path: PathBuf,
        record: u64,
        message: String,
    },
    #[error("{}: {message}", path.display())]
    Header { path: PathBuf, message: String },
    /// A list that cannot be written (names with spaces, bad indices).
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
}

/// Why a transform is unusable, if it is.
fn check_transform(m: &[f32; 12]) -> Option<String> {
    if let Some(k) = m.iter().position(|v| !v.is_finite()) {
        return Some(format!("entry m{}{} is {}", k / 4, k % 4, m[k]));
    }
    let a = |r: usize, c: usize| m[r * 4 + c] as f64;
    let det = a(0, 0) * (a(1, 1) * a(2, 2) - a(1, 2) * a(2, 1))
        - a(0, 1) * (a(1, 0) * a(2, 2) - a(1, 2) * a(2, 0))
        + a(0, 2) * (a(1, 0) * a(2, 1) - a(1, 1) * a(2, 0));
    let col = |c: usize| (a(0, c).powi(2) + a(1, c).powi(2) + a(2, c).powi(2)).sqrt();
    // Relative to the largest axis, so a uniformly tiny (moss) or huge
    // transform is fine while a flattened or collapsed one is not.
    let scale = col(0).max(col(1)).max(col(2)).powi(3);
    if det.abs() <= 1e-7 * scale {
        return Some(format!("the transform is singular (determinant {det:e})"));
    }
    None
}

fn valid_name(name: &str) -> bool {
    !name.is_empty() && !name.contains(|c: char| c.is_whitespace() || c == '#')
}

/// Reads a text or binary instance file (detected by the magic), or a pipe
/// (read to its end, see [`crate::input`]).
pub fn read(path: &Path) -> Result<InstanceList, InstanceFileError> {
    let io = |source| InstanceFileError::Io {
        path: path.to_owned(),
        source,
    };
    let input = crate::input::open(path).map_err(io)?;
    let (len, mut r) = (input.len, BufReader::with_capacity(1 << 20, input.reader));
    let head = r.fill_buf().map_err(io)?;
    if head.starts_with(MAGIC) {
        read_binary(path, r, len)
    } else if path.extension().is_some_and(|e| e == "instb") {
        Err(InstanceFileError::Header {
            path: path.to_owned(),
            message: "not a binary instance file: it does not start with \"SYLVINST\"".into(),
        })
    } else {
        read_text(path, r)
    }
}

/// Where `list` (read from `path`) first uses prototype `index`:
/// `"PATH:LINE"` for a text file, `"PATH: record K"` for a binary one;
/// `None` when no record uses it. For error messages: a text file is read
/// again to find the line (a pipe, which cannot be, gets the record).
pub fn first_use(path: &Path, list: &InstanceList, index: usize) -> Option<String> {
    let k = list
        .records
        .iter()
        .position(|r| r.prototype as usize == index)?;
    // A pipe cannot be read again (and opening a FIFO with no writer left
    // would wait forever): name the record.
    if !std::fs::metadata(path).is_ok_and(|m| m.is_file()) {
        return Some(format!("{}: record {k}", path.display()));
    }
    let binary = File::open(path).ok().and_then(|mut f| {
        let mut head = [0u8; 8];
        f.read_exact(&mut head).ok().map(|_| &head == MAGIC)
    });
    if binary != Some(false) {
        return Some(format!("{}: record {k}", path.display()));
    }
    let file = File::open(path).ok()?;
    // The k-th line that holds a record (not blank, not only a comment).
    BufReader::new(file)
        .lines()
        .enumerate()
        .filter(|(_, l)| {
            l.as_ref()
                .is_ok_and(|l| l.split('#').next().is_some_and(|b| !b.trim().is_empty()))
        })
        .nth(k)
        .map(|(n, _)| format!("{}:{}", path.display(), n + 1))
}

fn read_text(path: &Path, r: impl BufRead) -> Result<InstanceList, InstanceFileError> {
    let mut list = InstanceList::default();
    let mut index = std::collections::HashMap::<String, u32>::new();
    let err = |line: usize, message: String| InstanceFileError::Text {
        path: path.to_owned(),
        line,
        message,
    };
    for (n, line) in r.lines().enumerate() {
        let line_no = n + 1;
        let line = line.map_err(|e| err(line_no, e.to_string()))?;
        let body = line.split('#').next().unwrap_or("");
        let mut fields = body.split_whitespace();
        let Some(name) = fields.next() else { continue };
        let mut m = [0.0f32; 12];
        let mut count = 0;
        for (k, f) in fields.enumerate() {
            if k < 12 {
                m[k] = f.parse().map_err(|_| {
                    err(
                        line_no,
                        format!("m{}{} = '{f}' is not a number", k / 4, k % 4),
                    )
                })?;
            }
            count += 1;
        }
        if count != 12 {
            return Err(err(
                line_no,
                format!(
                    "expected a prototype and 12 matrix entries, found {} columns",
                    count + 1
                ),
            ));
        }
        if let Some(why) = check_transform(&m) {
            return Err(err(line_no, why));
        }
        let next = list.prototypes.len() as u32;
        let prototype = *index.entry(name.to_owned()).or_insert_with(|| {
            list.prototypes.push(name.to_owned());
            next
        });
        list.records.push(InstanceRecord {
            prototype,
            world_from_object: m,
        });
    }
    Ok(list)
}

fn read_binary(path: &Path, mut r: impl Read, len: u64) -> Result<InstanceList, InstanceFileError> {
    let header = |message: String| InstanceFileError::Header {
        path: path.to_owned(),
        message,
    };
    let mut pos = 0u64;
    let mut read_exact = |buf: &mut [u8], what: &str| -> Result<(), InstanceFileError> {
        r.read_exact(buf).map_err(|e| {
            if e.kind() == std::io::ErrorKind::UnexpectedEof {
                header(format!("truncated in the {what}"))
            } else {
                InstanceFileError::Io {
                    path: path.to_owned(),
                    source: e,
                }
            }
        })?;
        pos += buf.len() as u64;
        Ok(())
    };
    let mut magic = [0u8; 8];
    read_exact(&mut magic, "magic")?;
    let mut b4 = [0u8; 4];
    read_exact(&mut b4, "version")?;
    let version = u32::from_le_bytes(b4);
    if version != VERSION {
        return Err(header(format!(
            "version {version} is not supported (expected {VERSION})"
        )));
    }
    read_exact(&mut b4, "prototype count")?;
    let np = u32::from_le_bytes(b4) as u64;
    // Each name takes at least its 4-byte length.
    if np * 4 > len {
        return Err(header(format!(
            "claims {np} prototypes, more than the file can hold"
        )));
    }
    // A name takes more memory than file: reserve no more than a few.
    let mut prototypes = Vec::with_capacity(np.min(1024) as usize);
    for i in 0..np {
        read_exact(&mut b4, "prototype names")?;
        let n = u32::from_le_bytes(b4) as u64;
        if n > len {
            return Err(header(format!(
                "prototype {i}: name length {n} exceeds the file"
            )));
        }
        let mut name = vec![0u8; n as usize];
        read_exact(&mut name, "prototype names")?;
        let name = String::from_utf8(name)
            .map_err(|_| header(format!("prototype {i}: name is not UTF-8")))?;
        if !valid_name(&name) {
            return Err(header(format!("prototype {i}: invalid name '{name}'")));
        }
        prototypes.push(name);
    }
    let mut b8 = [0u8; 8];
    read_exact(&mut b8, "instance count")?;
    let count = u64::from_le_bytes(b8);
    let rest = len.saturating_sub(pos);
    let whole = rest / RECORD_BYTES;
    if rest > count.saturating_mul(RECORD_BYTES) {
        return Err(header(format!(
            "{} bytes after the {count} records the header announces",
            rest - count * RECORD_BYTES
        )));
    }
    if whole < count {
        return Err(InstanceFileError::Record {
            path: path.to_owned(),
            record: whole,
            message: format!(
                "truncated: the header announces {count} records, the file holds {whole}"
            ),
        });
    }
    let mut records = Vec::with_capacity(count as usize);
    let mut buf = [0u8; RECORD_BYTES as usize];
    for i in 0..count {
        r.read_exact(&mut buf)
            .map_err(|e| InstanceFileError::Record {
                path: path.to_owned(),
                record: i,
                message: e.to_string(),
            })?;
        let prototype = u32::from_le_bytes(buf[0..4].try_into().unwrap());
        if prototype as u64 >= np {
            return Err(InstanceFileError::Record {
                path: path.to_owned(),
                record: i,
                message: format!("prototype index {prototype} but only {np} prototypes"),
            });
        }
        let mut m = [0.0f32; 12];
        for (k, v) in m.iter_mut().enumerate() {
            *v = f32::from_le_bytes(buf[4 + 4 * k..8 + 4 * k].try_into().unwrap());
        }
        if let Some(why) = check_transform(&m) {
            return Err(InstanceFileError::Record {
                path: path.to_owned(),
                record: i,
                message: why,
            });
        }
        records.push(InstanceRecord {
            prototype,
            world_from_object: m,
        });
    }
    Ok(InstanceList {
        prototypes,
        records,
    })
}

/// Writes `list`: binary for the extension `.instb`, text otherwise;
/// atomically (temporary file, then rename).
pub fn write(path: &Path, list: &InstanceList) -> Result<(), InstanceFileError> {
    write_records(
        path,
        &list.prototypes,
        list.records.len() as u64,
        list.records.iter().copied(),
    )
}

/// Like [`write`], streaming `count` records from an iterator, so callers
/// with millions of instances need not build an [`InstanceList`].
pub fn write_records(
    path: &Path,
    prototypes: &[String],
    count: u64,
    records: impl IntoIterator<Item = InstanceRecord>,
) -> Result<(), InstanceFileError> {
    let invalid = |message: String| InstanceFileError::Invalid {
        path: path.to_owned(),
        message,
    };
    if let Some(n) = prototypes.iter().find(|n| !valid_name(n)) {
        return Err(invalid(format!(
            "prototype name '{n}' is empty or has spaces or '#'"
        )));
    }
    let binary = path.extension().is_some_and(|e| e == "instb");
    let io = |source| InstanceFileError::Io {
        path: path.to_owned(),
        source,
    };
    // Through the shared atomic writer (links followed, devices written in
    // place); a record error aborts it and is returned as itself.
    let mut failure = None;
    let written = crate::output::write_atomic_with(path, |w| {
        let inner = (|| -> Result<(), InstanceFileError> {
            let mut written = 0u64;
            if binary {
                let mut head = Vec::new();
                head.extend_from_slice(MAGIC);
                head.extend_from_slice(&VERSION.to_le_bytes());
                head.extend_from_slice(&(prototypes.len() as u32).to_le_bytes());
                for n in prototypes {
                    head.extend_from_slice(&(n.len() as u32).to_le_bytes());
                    head.extend_from_slice(n.as_bytes());
                }
                head.extend_from_slice(&count.to_le_bytes());
                w.write_all(&head).map_err(io)?;
            } else {
                writeln!(
                    w,
                    "# sylva instances: prototype m00 m01 m02 m03 m10 m11 m12 m13 m20 m21 m22 m23"
                )
                .map_err(io)?;
            }
            for r in records {
                if r.prototype as usize >= prototypes.len() {
                    return Err(invalid(format!(
                        "record {written} refers to prototype {} of {}",
                        r.prototype,
                        prototypes.len()
                    )));
                }
                if binary {
                    let mut buf = [0u8; RECORD_BYTES as usize];
                    buf[0..4].copy_from_slice(&r.prototype.to_le_bytes());
                    for (k, v) in r.world_from_object.iter().enumerate() {
                        buf[4 + 4 * k..8 + 4 * k].copy_from_slice(&v.to_le_bytes());
                    }
                    w.write_all(&buf).map_err(io)?;
                } else {
                    w.write_all(prototypes[r.prototype as usize].as_bytes())
                        .map_err(io)?;
                    for v in &r.world_from_object {
                        // `{}` prints the shortest string that parses back to the same f32.
                        write!(w, " {v}").map_err(io)?;
                    }
                    w.write_all(b"\n").map_err(io)?;
                }
                written += 1;
            }
            if written != count {
                return Err(invalid(format!(
                    "{written} records given, {count} announced"
                )));
            }
            Ok(())
        })();
        inner.map_err(|e| {
            failure = Some(e);
            std::io::Error::other("instance file not written")
        })
    });
    match (written, failure) {
        (_, Some(e)) => Err(e),
        (Err(e), None) => Err(io(e)),
        (Ok(()), None) => Ok(()),
    }
}
