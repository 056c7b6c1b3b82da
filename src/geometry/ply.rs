//! PLY meshes: reading ASCII, binary little- and big-endian files, writing
//! binary little-endian.
//!
//! Recognised vertex properties: `x y z`, `nx ny nz`, and texture
//! coordinates as `u v`, `s t` or `texture_u texture_v`; others are skipped.
//! Faces come from the `vertex_indices` (or `vertex_index`) list; polygons
//! are split into fans. An optional per-face `material` (or `slot`) integer
//! becomes the triangle's material slot.
//!
//! Bad input is an error naming the file and the element, never a panic:
//! a face index out of range, a NaN or infinite coordinate. Zero-area
//! triangles are dropped and counted in [`LoadReport::degenerate`].

use super::Mesh;
use glam::{Vec2, Vec3};
use std::io::{BufRead, Read, Write};
use std::path::{Path, PathBuf};

/// An error reading or writing a mesh file.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}{}: {message}", path.display(), at_line(*line))]
    Parse {
        path: PathBuf,
        /// 1-based line of a text format or of the header; 0 in binary
        /// data (the message then names the element).
        line: usize,
        message: String,
    },
}

/// `:LINE` for a line number, nothing for 0 (binary data).
fn at_line(line: usize) -> String {
    if line == 0 {
        String::new()
    } else {
        format!(":{line}")
    }
}

/// What loading a mesh found beside the mesh itself.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LoadReport {
    /// Zero-area (or repeated-index) triangles dropped.
    pub degenerate: usize,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Format {
    Ascii,
    BinaryLe,
    BinaryBe,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

#[derive(Clone, Debug)]
struct Property {
    name: String,
    /// `Some(count type)` for a list property.
    list: Option<Scalar>,
    ty: Scalar,
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

impl Element {
    /// The fewest bytes one row can take (at least 1): a binary row's
    /// scalars and list counts (lists may be empty), an ASCII row's values
    /// with one separator each.
    fn min_bytes(&self, format: Format) -> u64 {
        let bytes: usize = match format {
            Format::Ascii => (2 * self.props.len()).saturating_sub(1),
            _ => self
                .props
                .iter()
                .map(|p| p.list.unwrap_or(p.ty).size())
                .sum(),
        };
        bytes.max(1) as u64
    }
}

/// The header: format, elements, and where it ends.
struct Header {
    format: Format,
    elements: Vec<Element>,
    /// Lines, up to and including `end_header`.
    lines: usize,
    /// Bytes, up to and including `end_header`'s line break.
    bytes: u64,
}

/// Reads a PLY file (or a pipe, see [`crate::input`]).
pub fn read_ply(path: &Path) -> Result<(Mesh, LoadReport), MeshError> {
    let input = crate::input::open(path).map_err(|source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_ply_from(input.reader, input.len, path)
}

/// Reads `len` bytes of PLY data from `reader`; `path` is only used in
/// messages. The header's element counts are checked against `len` before
/// anything is reserved.
pub fn read_ply_from<R: BufRead>(
    mut reader: R,
    len: u64,
    path: &Path,
) -> Result<(Mesh, LoadReport), MeshError> {
    let header = read_header(&mut reader, path)?;
    let mut left = len.saturating_sub(header.bytes);
    for el in &header.elements {
        let each = el.min_bytes(header.format);
        crate::input::check_count(el.count as u64, each, left).map_err(|m| MeshError::Parse {
            path: path.to_path_buf(),
            line: header.lines,
            message: format!("element {:?} {m}", el.name),
        })?;
        left -= el.count as u64 * each;
    }
    let mut source = match header.format {
        Format::Ascii => Source::Ascii {
            reader: Box::new(reader),
            line: String::new(),
            pos: 0,
            line_no: header.lines,
        },
        _ => Source::Binary {
            reader: Box::new(reader),
            big_endian: header.format == Format::BinaryBe,
            element: 0,
        },
    };
    let mut mesh = Mesh::new();
    let mut report = LoadReport::default();
    for el in &header.elements {
        read_element(&mut source, el, &mut mesh, &mut report).map_err(|m| source.error(path, m))?;
    }
    Ok((mesh, report))
}

fn read_header(reader: &mut impl BufRead, path: &Path) -> Result<Header, MeshError> {
    let err = |line: usize, message: String| MeshError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    let (mut lines, mut bytes) = (0usize, 0u64);
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut buf = Vec::new();
    loop {
        buf.clear();
        let n = reader
            .read_until(b'\n', &mut buf)
            .map_err(|source| MeshError::Io {
                path: path.to_path_buf(),
                source,
            })?;
        if n == 0 {
            return Err(err(lines, "unexpected end of file in the header".into()));
        }
        lines += 1;
        bytes += n as u64;
        let text = String::from_utf8_lossy(&buf);
        let line = text.trim();
        if lines == 1 {
            if line != "ply" {
                return Err(err(1, format!("not a PLY file (first line is {line:?})")));
            }
            continue;
        }
        match header_line(line, &mut format, &mut elements) {
            Ok(true) => break,
            Ok(false) => {}
            Err(m) => return Err(err(lines, m)),
        }
    }
    let format = format.ok_or_else(|| err(lines, "header has no format line".into()))?;
    Ok(Header {
        format,
        elements,
        lines,
        bytes,
    })
}

/// One header line; true at `end_header`.
fn header_line(
    line: &str,
    format: &mut Option<Format>,
    elements: &mut Vec<Element>,
) -> Result<bool, String> {
    let mut words = line.split_whitespace();
    match words.next() {
        Some("format") => {
            *format = Some(match words.next() {
                Some("ascii") => Format::Ascii,
                Some("binary_little_endian") => Format::BinaryLe,
                Some("binary_big_endian") => Format::BinaryBe,
                other => return Err(format!("unknown format {other:?}")),
            })
        }
        Some("element") => {
            let name = words.next().unwrap_or("").to_string();
            let count = words
                .next()
                .and_then(|c| c.parse().ok())
                .ok_or_else(|| format!("element {name:?} has no valid count"))?;
            elements.push(Element {
                name,
                count,
                props: Vec::new(),
            });
        }
        Some("property") => {
            let el = elements
                .last_mut()
                .ok_or_else(|| "property before any element".to_string())?;
            el.props.push(property(&words.collect::<Vec<_>>(), line)?);
        }
        Some("end_header") => return Ok(true),
        Some("comment") | Some("obj_info") | None => {}
        Some(other) => return Err(format!("unknown header keyword {other:?}")),
    }
    Ok(false)
}

/// A `property` line's words after the keyword.
fn property(w: &[&str], line: &str) -> Result<Property, String> {
    let ty = |s: &str| Scalar::parse(s).ok_or_else(|| format!("unknown type {s:?}"));
    match w {
        ["list", count, t, name] => Ok(Property {
            name: name.to_string(),
            list: Some(ty(count)?),
            ty: ty(t)?,
        }),
        ["list", ..] => Err(format!("malformed list property {line:?}")),
        [t, name] => Ok(Property {
            name: name.to_string(),
            list: None,
            ty: ty(t)?,
        }),
        _ => Err(format!("malformed property {line:?}")),
    }
}

/// Where an element's recognised properties are.
struct Layout {
    position: Option<[usize; 3]>,
    normal: Option<[usize; 3]>,
    uv: Option<[usize; 2]>,
    indices: Option<usize>,
    material: Option<usize>,
}

impl Layout {
    fn of(el: &Element) -> Layout {
        let find = |names: &[&str]| {
            el.props
                .iter()
                .position(|p| p.list.is_none() && names.contains(&p.name.as_str()))
        };
        let three = |a, b, c| Some([find(a)?, find(b)?, find(c)?]);
        Layout {
            position: three(&["x"], &["y"], &["z"]),
            normal: three(&["nx"], &["ny"], &["nz"]),
            uv: find(&["u", "s", "texture_u", "texture_s"])
                .zip(find(&["v", "t", "texture_v", "texture_t"]))
                .map(|(u, v)| [u, v]),
            indices: el.props.iter().position(|p| {
                p.list.is_some() && ["vertex_indices", "vertex_index"].contains(&p.name.as_str())
            }),
            material: find(&["material", "slot", "material_index"]),
        }
    }
}

/// Reads every row of `el` into `mesh`.
fn read_element(
    source: &mut Source,
    el: &Element,
    mesh: &mut Mesh,
    report: &mut LoadReport,
) -> Result<(), String> {
    let layout = Layout::of(el);
    let (is_vertex, is_face) = (el.name == "vertex", el.name == "face");
    if is_vertex {
        if layout.position.is_none() {
            return Err("vertex element lacks x, y or z".into());
        }
        mesh.positions.reserve(el.count);
    }
    if is_face && layout.indices.is_none() {
        return Err("face element lacks vertex_indices".into());
    }
    let mut vals = vec![0f64; el.props.len()];
    let mut polygon: Vec<u32> = Vec::new();
    for index in 0..el.count {
        source.start_element(index, &el.name)?;
        read_row(source, el, &layout, &mut vals, &mut polygon)?;
        source.end_element(&el.name)?;
        if is_vertex {
            push_vertex(mesh, &layout, &vals, index)?;
        } else if is_face {
            let slot = match layout.material.map(|m| vals[m]) {
                Some(v) if !(0.0..=u16::MAX as f64).contains(&v) || v.fract() != 0.0 => {
                    return Err(format!(
                        "face {index}: material slot {v} is not an integer in 0..={}",
                        u16::MAX
                    ));
                }
                v => v.map(|v| v as u16),
            };
            push_face(mesh, report, &polygon, slot, index)?;
        }
    }
    Ok(())
}

/// One row: scalars into `vals`, the index list into `polygon`.
fn read_row(
    source: &mut Source,
    el: &Element,
    layout: &Layout,
    vals: &mut [f64],
    polygon: &mut Vec<u32>,
) -> Result<(), String> {
    polygon.clear();
    for (pi, prop) in el.props.iter().enumerate() {
        let Some(count_ty) = prop.list else {
            vals[pi] = source.read(prop.ty)?;
            continue;
        };
        let n = source.read(count_ty)?;
        if !(0.0..=1e6).contains(&n) || n.fract() != 0.0 {
            return Err(format!("list length {n} out of range"));
        }
        for _ in 0..n as usize {
            let v = source.read(prop.ty)?;
            if Some(pi) == layout.indices {
                if !(v >= 0.0 && v.fract() == 0.0 && v <= u32::MAX as f64) {
                    return Err(format!("vertex index {v} is not a whole number >= 0"));
                }
                polygon.push(v as u32);
            }
        }
    }
    Ok(())
}

fn push_vertex(mesh: &mut Mesh, layout: &Layout, vals: &[f64], index: usize) -> Result<(), String> {
    let v3 = |[a, b, c]: [usize; 3]| Vec3::new(vals[a] as f32, vals[b] as f32, vals[c] as f32);
    let p = v3(layout.position.expect("checked in read_element"));
    if !p.is_finite() {
        return Err(format!("vertex {index} has a non-finite coordinate {p}"));
    }
    mesh.positions.push(p);
    if let Some(n) = layout.normal {
        let n = v3(n);
        mesh.normals.push(if n.is_finite() {
            n.normalize_or_zero()
        } else {
            Vec3::ZERO
        });
    }
    if let Some([u, v]) = layout.uv {
        mesh.uvs.push(Vec2::new(vals[u] as f32, vals[v] as f32));
    }
    Ok(())
}

/// A polygon as a fan of triangles; zero-area ones are counted, not kept.
fn push_face(
    mesh: &mut Mesh,
    report: &mut LoadReport,
    polygon: &[u32],
    slot: Option<u16>,
    index: usize,
) -> Result<(), String> {
    let n = mesh.positions.len();
    if let Some(&v) = polygon.iter().find(|&&v| v as usize >= n) {
        return Err(format!(
            "face {index} uses vertex {v}, but there are {n} vertices"
        ));
    }
    for k in 1..polygon.len().saturating_sub(1) {
        let tri = [polygon[0], polygon[k], polygon[k + 1]];
        if is_degenerate(&mesh.positions, tri) {
            report.degenerate += 1;
            continue;
        }
        mesh.triangles.push(tri);
        if let Some(s) = slot {
            mesh.material_slots.push(s);
        }
    }
    Ok(())
}

/// True for a triangle with repeated indices or zero area.
pub fn is_degenerate(positions: &[Vec3], [a, b, c]: [u32; 3]) -> bool {
    if a == b || b == c || a == c {
        return true;
    }
    let (pa, pb, pc) = (
        positions[a as usize],
        positions[b as usize],
        positions[c as usize],
    );
    (pb - pa).cross(pc - pa).length_squared() == 0.0
}

/// The body of a PLY file, as ASCII rows of tokens or binary scalars.
enum Source<'a> {
    Ascii {
        reader: Box<dyn BufRead + 'a>,
        line: String,
        pos: usize,
        line_no: usize,
    },
    Binary {
        reader: Box<dyn Read + 'a>,
        big_endian: bool,
        element: usize,
    },
}

impl Source<'_> {
    /// Starts row `index`: an ASCII row is the next line that is not blank.
    fn start_element(&mut self, index: usize, name: &str) -> Result<(), String> {
        match self {
            Source::Binary { element, .. } => *element = index,
            Source::Ascii {
                reader,
                line,
                pos,
                line_no,
            } => loop {
                line.clear();
                *pos = 0;
                if reader.read_line(line).map_err(|e| e.to_string())? == 0 {
                    return Err(format!(
                        "unexpected end of file: {name} row {index} is missing"
                    ));
                }
                *line_no += 1;
                if !line.trim().is_empty() {
                    return Ok(());
                }
            },
        }
        Ok(())
    }

    /// Ends a row: an ASCII line must hold no more values.
    fn end_element(&mut self, name: &str) -> Result<(), String> {
        match self {
            Source::Ascii { line, pos, .. } if !line[*pos..].trim().is_empty() => Err(format!(
                "more values on the line than the header declares for a {name} row"
            )),
            _ => Ok(()),
        }
    }

    fn error(&self, path: &Path, message: String) -> MeshError {
        let (line, message) = match self {
            Source::Ascii { line_no, .. } => (*line_no, message),
            Source::Binary { element, .. } => (0, format!("binary element {element}: {message}")),
        };
        MeshError::Parse {
            path: path.to_path_buf(),
            line,
            message,
        }
    }

    fn read(&mut self, ty: Scalar) -> Result<f64, String> {
        match self {
            Source::Ascii { line, pos, .. } => {
                let rest = &line[*pos..];
                let trimmed = rest.trim_start();
                if trimmed.is_empty() {
                    return Err("fewer values on the line than the header declares".into());
                }
                let start = *pos + (rest.len() - trimmed.len());
                let end = trimmed
                    .find(char::is_whitespace)
                    .map_or(line.len(), |e| start + e);
                let tok = &line[start..end];
                *pos = end;
                tok.parse::<f64>()
                    .map_err(|_| format!("{tok:?} is not a number"))
            }
            Source::Binary {
                reader, big_endian, ..
            } => {
                let mut b = [0u8; 8];
                let n = ty.size();
                reader
                    .read_exact(&mut b[..n])
                    .map_err(|_| "unexpected end of file (truncated binary data)".to_string())?;
                if *big_endian {
                    b[..n].reverse();
                }
                Ok(decode(ty, b))
            }
        }
    }
}

/// A little-endian scalar's value.
fn decode(ty: Scalar, b: [u8; 8]) -> f64 {
    match ty {
        Scalar::I8 => b[0] as i8 as f64,
        Scalar::U8 => b[0] as f64,
        Scalar::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
        Scalar::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
        Scalar::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        Scalar::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        Scalar::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        Scalar::F64 => f64::from_le_bytes(b),
    }
}

/// Writes `mesh` as binary little-endian PLY, atomically (temp file, then
/// rename).
pub fn write_ply(path: &Path, mesh: &Mesh) -> Result<(), MeshError> {
    let mut out = Vec::with_capacity(64 + mesh.positions.len() * 32 + mesh.triangles.len() * 15);
    let _ = write_ply_to(&mut out, mesh);
    crate::output::write_atomic(path, &out).map_err(|source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes binary little-endian PLY to `w`.
pub fn write_ply_to<W: Write>(w: &mut W, mesh: &Mesh) -> std::io::Result<()> {
    let has_n = mesh.has_normals();
    let has_uv = mesh.has_uvs();
    let has_slot = !mesh.material_slots.is_empty();
    writeln!(
        w,
        "ply\nformat binary_little_endian 1.0\ncomment written by sylva"
    )?;
    writeln!(w, "element vertex {}", mesh.positions.len())?;
    writeln!(w, "property float x\nproperty float y\nproperty float z")?;
    if has_n {
        writeln!(w, "property float nx\nproperty float ny\nproperty float nz")?;
    }
    if has_uv {
        writeln!(w, "property float u\nproperty float v")?;
    }
    writeln!(w, "element face {}", mesh.triangles.len())?;
    writeln!(w, "property list uchar uint vertex_indices")?;
    if has_slot {
        writeln!(w, "property ushort material")?;
    }
    writeln!(w, "end_header")?;
    for i in 0..mesh.positions.len() {
        let mut put = |v: f32| w.write_all(&v.to_le_bytes());
        let p = mesh.positions[i];
        put(p.x)?;
        put(p.y)?;
        put(p.z)?;
        if has_n {
            let n = mesh.normals[i];
            put(n.x)?;
            put(n.y)?;
            put(n.z)?;
        }
        if has_uv {
            put(mesh.uvs[i].x)?;
            put(mesh.uvs[i].y)?;
        }
    }
    for (t, tri) in mesh.triangles.iter().enumerate() {
        w.write_all(&[3u8])?;
        for i in tri {
            w.write_all(&i.to_le_bytes())?;
        }
        if has_slot {
            w.write_all(&mesh.slot(t).to_le_bytes())?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<(Mesh, LoadReport), MeshError> {
        read_ply_from(text.as_bytes(), text.len() as u64, Path::new("test.ply"))
    }

    const QUAD: &str = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
        element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";

    #[test]
    fn ascii_quad_is_two_triangles() {
        let (m, r) = parse(QUAD).unwrap();
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(r.degenerate, 0);
    }

    #[test]
    fn binary_round_trip() {
        let (mut m, _) = parse(QUAD).unwrap();
        m.compute_vertex_normals();
        m.uvs = vec![Vec2::ZERO, Vec2::X, Vec2::ONE, Vec2::Y];
        m.material_slots = vec![1, 2];
        let mut bytes = Vec::new();
        write_ply_to(&mut bytes, &m).unwrap();
        let (back, _) = read_ply_from(&bytes[..], bytes.len() as u64, Path::new("x.ply")).unwrap();
        assert_eq!(back, m);
    }

    #[test]
    fn out_of_range_index_names_the_face() {
        let bad = QUAD.replace("4 0 1 2 3", "3 0 1 7");
        let e = parse(&bad).unwrap_err().to_string();
        assert!(e.contains("test.ply:14") && e.contains("vertex 7"), "{e}");
    }

    #[test]
    fn nan_vertex_is_an_error() {
        let bad = QUAD.replace("1 1 0", "1 nan 0");
        let e = parse(&bad).unwrap_err().to_string();
        assert!(e.contains("test.ply:12") && e.contains("non-finite"), "{e}");
    }

    #[test]
    fn zero_area_triangles_are_counted_and_dropped() {
        let bad = QUAD.replace("1 1 0\n", "2 0 0\n");
        let (m, r) = parse(&bad).unwrap();
        assert_eq!(r.degenerate, 1);
        assert_eq!(m.triangles.len(), 1);
    }

    #[test]
    fn truncated_binary_is_an_error() {
        let (m, _) = parse(QUAD).unwrap();
        let mut bytes = Vec::new();
        write_ply_to(&mut bytes, &m).unwrap();
        bytes.truncate(bytes.len() - 3);
        let e = read_ply_from(&bytes[..], bytes.len() as u64, Path::new("x.ply")).unwrap_err();
        assert!(e.to_string().contains("truncated"), "{e}");
    }
}
