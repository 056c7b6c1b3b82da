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
use std::io::{BufRead, BufReader, Read, Write};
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
    #[error("{}:{line}: {message}", path.display())]
    Parse {
        path: PathBuf,
        /// 1-based line for text formats, the element index for binary data.
        line: usize,
        message: String,
    },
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

/// Reads a PLY file.
pub fn read_ply(path: &Path) -> Result<(Mesh, LoadReport), MeshError> {
    let file = std::fs::File::open(path).map_err(|source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_ply_from(BufReader::new(file), path)
}

/// Reads PLY data from `reader`; `path` is only used in messages.
pub fn read_ply_from<R: BufRead>(
    mut reader: R,
    path: &Path,
) -> Result<(Mesh, LoadReport), MeshError> {
    let err = |line: usize, message: String| MeshError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    let io = |source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    };

    // --- Header ---
    let mut line_no = 0usize;
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut buf = String::new();
    loop {
        buf.clear();
        if reader.read_line(&mut buf).map_err(io)? == 0 {
            return Err(err(line_no, "unexpected end of file in the header".into()));
        }
        line_no += 1;
        let line = buf.trim();
        if line_no == 1 {
            if line != "ply" {
                return Err(err(1, format!("not a PLY file (first line is {line:?})")));
            }
            continue;
        }
        let mut words = line.split_whitespace();
        match words.next() {
            Some("format") => {
                format = Some(match words.next() {
                    Some("ascii") => Format::Ascii,
                    Some("binary_little_endian") => Format::BinaryLe,
                    Some("binary_big_endian") => Format::BinaryBe,
                    other => return Err(err(line_no, format!("unknown format {other:?}"))),
                })
            }
            Some("element") => {
                let name = words.next().unwrap_or("").to_string();
                let count = words
                    .next()
                    .and_then(|c| c.parse().ok())
                    .ok_or_else(|| err(line_no, format!("element {name:?} has no valid count")))?;
                elements.push(Element {
                    name,
                    count,
                    props: Vec::new(),
                });
            }
            Some("property") => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| err(line_no, "property before any element".into()))?;
                let w: Vec<&str> = words.collect();
                let prop = if w.first() == Some(&"list") {
                    if w.len() != 4 {
                        return Err(err(line_no, format!("malformed list property {line:?}")));
                    }
                    let count = Scalar::parse(w[1])
                        .ok_or_else(|| err(line_no, format!("unknown type {:?}", w[1])))?;
                    let ty = Scalar::parse(w[2])
                        .ok_or_else(|| err(line_no, format!("unknown type {:?}", w[2])))?;
                    Property {
                        name: w[3].to_string(),
                        list: Some(count),
                        ty,
                    }
                } else {
                    if w.len() != 2 {
                        return Err(err(line_no, format!("malformed property {line:?}")));
                    }
                    let ty = Scalar::parse(w[0])
                        .ok_or_else(|| err(line_no, format!("unknown type {:?}", w[0])))?;
                    Property {
                        name: w[1].to_string(),
                        list: None,
                        ty,
                    }
                };
                el.props.push(prop);
            }
            Some("end_header") => break,
            Some("comment") | Some("obj_info") | None => {}
            Some(other) => return Err(err(line_no, format!("unknown header keyword {other:?}"))),
        }
    }
    let format = format.ok_or_else(|| err(line_no, "header has no format line".into()))?;

    // --- Body ---
    let mut mesh = Mesh::new();
    let mut report = LoadReport::default();
    let mut source = match format {
        Format::Ascii => Source::Ascii {
            reader: Box::new(reader),
            line: String::new(),
            pos: 0,
            line_no,
        },
        _ => Source::Binary {
            reader: Box::new(reader),
            big_endian: format == Format::BinaryBe,
            element: 0,
        },
    };
    let mut polygon: Vec<u32> = Vec::new();
    for el in &elements {
        let is_vertex = el.name == "vertex";
        let is_face = el.name == "face";
        let find = |names: &[&str]| {
            el.props
                .iter()
                .position(|p| names.contains(&p.name.as_str()))
        };
        let (px, py, pz) = (find(&["x"]), find(&["y"]), find(&["z"]));
        let (nx, ny, nz) = (find(&["nx"]), find(&["ny"]), find(&["nz"]));
        let (pu, pv) = (
            find(&["u", "s", "texture_u", "texture_s"]),
            find(&["v", "t", "texture_v", "texture_t"]),
        );
        let pidx = find(&["vertex_indices", "vertex_index"]);
        let pmat = find(&["material", "slot", "material_index"]);
        if is_vertex {
            if px.is_none() || py.is_none() || pz.is_none() {
                return Err(err(line_no, "vertex element lacks x, y or z".into()));
            }
            mesh.positions.reserve(el.count);
        }
        let has_n = is_vertex && nx.is_some() && ny.is_some() && nz.is_some();
        let has_uv = is_vertex && pu.is_some() && pv.is_some();
        if is_face && pidx.is_none() {
            return Err(err(line_no, "face element lacks vertex_indices".into()));
        }
        let mut vals = [0f64; 16];
        for index in 0..el.count {
            source.start_element(index);
            polygon.clear();
            let mut slot = 0u16;
            for (pi, prop) in el.props.iter().enumerate() {
                if let Some(count_ty) = prop.list {
                    let n = source.read(count_ty).map_err(|m| source.error(path, m))?;
                    if !(0.0..=1e6).contains(&n) {
                        return Err(source.error(path, format!("list length {n} out of range")));
                    }
                    for _ in 0..n as usize {
                        let v = source.read(prop.ty).map_err(|m| source.error(path, m))?;
                        if Some(pi) == pidx {
                            polygon.push(v as u32);
                            if v < 0.0 || v as usize >= mesh.positions.len() {
                                return Err(source.error(
                                    path,
                                    format!(
                                        "face {index} uses vertex {v}, but there are {} vertices",
                                        mesh.positions.len()
                                    ),
                                ));
                            }
                        }
                    }
                } else {
                    let v = source.read(prop.ty).map_err(|m| source.error(path, m))?;
                    if pi < vals.len() {
                        vals[pi] = v;
                    }
                    if Some(pi) == pmat {
                        slot = v.clamp(0.0, u16::MAX as f64) as u16;
                    }
                }
            }
            if is_vertex {
                let get = |i: Option<usize>| vals[i.unwrap()] as f32;
                let p = Vec3::new(get(px), get(py), get(pz));
                if !p.is_finite() {
                    return Err(source.error(
                        path,
                        format!("vertex {index} has a non-finite coordinate {p}"),
                    ));
                }
                mesh.positions.push(p);
                if has_n {
                    let n = Vec3::new(get(nx), get(ny), get(nz));
                    mesh.normals.push(if n.is_finite() {
                        n.normalize_or_zero()
                    } else {
                        Vec3::ZERO
                    });
                }
                if has_uv {
                    mesh.uvs.push(Vec2::new(get(pu), get(pv)));
                }
            } else if is_face {
                for k in 1..polygon.len().saturating_sub(1) {
                    let tri = [polygon[0], polygon[k], polygon[k + 1]];
                    if is_degenerate(&mesh.positions, tri) {
                        report.degenerate += 1;
                        continue;
                    }
                    mesh.triangles.push(tri);
                    if pmat.is_some() {
                        mesh.material_slots.push(slot);
                    }
                }
            }
        }
    }
    Ok((mesh, report))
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

/// The body of a PLY file, as ASCII tokens or binary scalars.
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
    fn start_element(&mut self, index: usize) {
        if let Source::Binary { element, .. } = self {
            *element = index;
        }
    }

    fn error(&self, path: &Path, message: String) -> MeshError {
        let line = match self {
            Source::Ascii { line_no, .. } => *line_no,
            Source::Binary { element, .. } => *element,
        };
        let message = match self {
            Source::Ascii { .. } => message,
            Source::Binary { .. } => format!("binary element {line}: {message}"),
        };
        MeshError::Parse {
            path: path.to_path_buf(),
            line,
            message,
        }
    }

    fn read(&mut self, ty: Scalar) -> Result<f64, String> {
        match self {
            Source::Ascii {
                reader,
                line,
                pos,
                line_no,
            } => loop {
                let rest = &line[*pos..];
                let trimmed = rest.trim_start();
                if !trimmed.is_empty() {
                    let start = *pos + (rest.len() - trimmed.len());
                    let end = trimmed
                        .find(char::is_whitespace)
                        .map_or(line.len(), |e| start + e);
                    let tok = &line[start..end];
                    *pos = end;
                    return tok
                        .parse::<f64>()
                        .map_err(|_| format!("{tok:?} is not a number"));
                }
                line.clear();
                *pos = 0;
                if reader.read_line(line).map_err(|e| e.to_string())? == 0 {
                    return Err("unexpected end of file".into());
                }
                *line_no += 1;
            },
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
                Ok(match ty {
                    Scalar::I8 => b[0] as i8 as f64,
                    Scalar::U8 => b[0] as f64,
                    Scalar::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
                    Scalar::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
                    Scalar::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
                    Scalar::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
                    Scalar::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
                    Scalar::F64 => f64::from_le_bytes(b),
                })
            }
        }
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
        read_ply_from(
            std::io::Cursor::new(text.as_bytes().to_vec()),
            Path::new("test.ply"),
        )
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
        let (back, _) = read_ply_from(std::io::Cursor::new(bytes), Path::new("x.ply")).unwrap();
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
        let e = read_ply_from(std::io::Cursor::new(bytes), Path::new("x.ply")).unwrap_err();
        assert!(e.to_string().contains("truncated"), "{e}");
    }
}
