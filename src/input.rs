//! Reading input files with bounded memory.
//!
//! A reader may only allocate what its input can hold: the counts a header
//! declares are checked against the input's length ([`check_count`]) before
//! anything is reserved. A regular file's length is its size. A pipe or a
//! device (`/dev/stdin`, a FIFO) has none, so it is read to its end into
//! memory, at most [`STREAM_LIMIT`] bytes, and then parsed like a file of
//! that length ([`open`]).
//!
//! ```
//! let input = sylva::input::open(std::path::Path::new("Cargo.toml")).unwrap();
//! assert!(input.len > 0);
//! assert!(sylva::input::check_count(10, 24, 239).is_err());
//! ```

use std::fs::File;
use std::io::{BufRead, BufReader, Cursor, Read};
use std::path::Path;

/// Most bytes read from a pipe or a device (1 GiB).
pub const STREAM_LIMIT: u64 = 1 << 30;

/// An opened input: a buffered reader and the number of bytes it holds.
pub struct Input {
    pub reader: Box<dyn BufRead + Send>,
    /// The file's size, or the bytes a stream held.
    pub len: u64,
    /// Whether it was a pipe or a device, read into memory.
    pub stream: bool,
}

/// Opens `path` for reading: a regular file as it is, a pipe or device read
/// to its end (at most [`STREAM_LIMIT`] bytes); a folder is an error.
pub fn open(path: &Path) -> std::io::Result<Input> {
    let file = File::open(path)?;
    let meta = file.metadata()?;
    if meta.is_dir() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::IsADirectory,
            "is a directory",
        ));
    }
    if meta.is_file() {
        return Ok(Input {
            reader: Box::new(BufReader::with_capacity(1 << 16, file.take(meta.len()))),
            len: meta.len(),
            stream: false,
        });
    }
    let bytes = read_stream(file, STREAM_LIMIT)?;
    Ok(Input {
        len: bytes.len() as u64,
        reader: Box::new(Cursor::new(bytes)),
        stream: true,
    })
}

/// All of `path` (file or stream) as bytes, within the same bounds as
/// [`open`].
pub fn read(path: &Path) -> std::io::Result<Vec<u8>> {
    let mut input = open(path)?;
    let mut bytes = Vec::with_capacity(input.len as usize);
    input.reader.read_to_end(&mut bytes)?;
    Ok(bytes)
}

/// All of `path` as UTF-8 text, within the same bounds as [`open`].
pub fn read_to_string(path: &Path) -> std::io::Result<String> {
    String::from_utf8(read(path)?).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("not UTF-8 text (at byte {})", e.utf8_error().valid_up_to()),
        )
    })
}

/// Reads `r` to its end, failing when it holds more than `limit` bytes.
pub fn read_stream(r: impl Read, limit: u64) -> std::io::Result<Vec<u8>> {
    let mut bytes = Vec::new();
    r.take(limit.saturating_add(1)).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(std::io::Error::new(
            std::io::ErrorKind::FileTooLarge,
            format!("more than {limit} bytes, the limit for a pipe or a device"),
        ));
    }
    Ok(bytes)
}

/// Fails unless `count` items of at least `min_bytes` each fit in
/// `available` bytes: for checking a declared count before reserving it.
pub fn check_count(count: u64, min_bytes: u64, available: u64) -> Result<(), String> {
    let need = count.checked_mul(min_bytes.max(1));
    match need {
        Some(n) if n <= available => Ok(()),
        _ => Err(format!(
            "declares {count} items of at least {} bytes, more than the {available} bytes left can hold",
            min_bytes.max(1)
        )),
    }
}

/// A fixed-length array field of a text format (`#[serde(deserialize_with
/// = "crate::input::exact")]`): exactly `N` values. TOML's deserializer
/// hands an array to a fixed-length visitor without checking that the
/// visitor took all of it, so `position = [0, 1, 2, 3]` would otherwise
/// pass as `[0, 1, 2]`.
pub fn exact<'de, D, T, const N: usize>(d: D) -> Result<[T; N], D::Error>
where
    D: serde::Deserializer<'de>,
    T: serde::Deserialize<'de>,
{
    use serde::de::Error;
    let values = <Vec<T> as serde::Deserialize>::deserialize(d)?;
    let n = values.len();
    values
        .try_into()
        .map_err(|_| D::Error::invalid_length(n, &format!("an array of {N} values").as_str()))
}

/// [`exact`] for an optional field (with `#[serde(default)]`).
pub fn exact_opt<'de, D, T, const N: usize>(d: D) -> Result<Option<[T; N]>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: serde::Deserialize<'de>,
{
    exact(d).map(Some)
}

/// An element of a list of fixed-length arrays (`transforms = [[...12
/// values...], ...]`), checked by [`exact`]; reads as the array.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Exact<T, const N: usize>(pub [T; N]);

impl<'de, T: serde::Deserialize<'de>, const N: usize> serde::Deserialize<'de> for Exact<T, N> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        exact(d).map(Exact)
    }
}

impl<T, const N: usize> std::ops::Deref for Exact<T, N> {
    type Target = [T; N];
    fn deref(&self) -> &[T; N] {
        &self.0
    }
}
