//! Wavefront OBJ meshes (`v`, `vt`, `vn`, `f` with `v`, `v/vt`, `v//vn`,
//! `v/vt/vn` corners and negative indices; `usemtl` groups become material
//! slots numbered in order of first use). Other statements are ignored.
//!
//! Corners sharing the same (position, uv, normal) triple share a vertex.

use super::Mesh;
use super::ply::{LoadReport, MeshError, is_degenerate};
use glam::{Vec2, Vec3};
use std::collections::HashMap;
use std::io::BufRead;
use std::path::Path;

/// Reads an OBJ file; also returns the `usemtl` names by slot.
pub fn read_obj(path: &Path) -> Result<(Mesh, LoadReport, Vec<String>), MeshError> {
    let input = crate::input::open(path).map_err(|source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_obj_from(input.reader, path)
}

pub fn read_obj_from<R: BufRead>(
    reader: R,
    path: &Path,
) -> Result<(Mesh, LoadReport, Vec<String>), MeshError> {
    let mut obj = ObjReader::default();
    for (i, line) in reader.lines().enumerate() {
        let line = line.map_err(|source| match source.kind() {
            std::io::ErrorKind::InvalidData => MeshError::Parse {
                path: path.to_path_buf(),
                line: i + 1,
                message: "not UTF-8 text".into(),
            },
            _ => MeshError::Io {
                path: path.to_path_buf(),
                source,
            },
        })?;
        obj.statement(&line).map_err(|message| MeshError::Parse {
            path: path.to_path_buf(),
            line: i + 1,
            message,
        })?;
    }
    Ok(obj.finish())
}

/// The state of an OBJ file being read: its vertex attributes as
/// declared, the mesh of unique corners built so far and the material
/// slots.
#[derive(Default)]
struct ObjReader {
    v: Vec<Vec3>,
    vt: Vec<Vec2>,
    vn: Vec<Vec3>,
    mesh: Mesh,
    report: LoadReport,
    slots: Vec<String>,
    slot_of: HashMap<String, u16>,
    slot: u16,
    uses_slots: bool,
    /// The mesh vertex of each (position, uv, normal) corner triple.
    map: HashMap<(u32, u32, u32), u32>,
    uses_uv: bool,
    uses_n: bool,
    corners: Vec<(u32, u32, u32)>,
    face: Vec<u32>,
}

impl ObjReader {
    /// One line; an error is a message about it.
    fn statement(&mut self, line: &str) -> Result<(), String> {
        let line = line.split('#').next().unwrap_or("");
        let mut words = line.split_whitespace();
        let Some(kw) = words.next() else {
            return Ok(());
        };
        match kw {
            "v" => {
                let f = floats(kw, words, 3)?;
                if f.len() < 3 {
                    return Err("v needs 3 numbers".into());
                }
                self.v.push(Vec3::new(f[0], f[1], f[2]));
            }
            "vt" => {
                let f = floats(kw, words, 2)?;
                self.vt
                    .push(Vec2::new(f[0], f.get(1).copied().unwrap_or(0.0)));
            }
            "vn" => {
                let f = floats(kw, words, 3)?;
                if f.len() < 3 {
                    return Err("vn needs 3 numbers".into());
                }
                self.vn
                    .push(Vec3::new(f[0], f[1], f[2]).normalize_or_zero());
            }
            "usemtl" => self.usemtl(words.next().unwrap_or(""))?,
            "f" => self.face(words)?,
            _ => {}
        }
        Ok(())
    }

    /// `usemtl name`: later faces use the slot of `name`, numbered in order
    /// of first use.
    fn usemtl(&mut self, name: &str) -> Result<(), String> {
        self.slot = match self.slot_of.get(name) {
            Some(&p) => p,
            None if self.slots.len() > u16::MAX as usize => {
                return Err(format!(
                    "more than {} materials (usemtl names)",
                    u16::MAX as usize + 1
                ));
            }
            None => {
                let p = self.slots.len() as u16;
                self.slot_of.insert(name.to_string(), p);
                self.slots.push(name.to_string());
                p
            }
        };
        self.uses_slots = true;
        Ok(())
    }

    /// `f` with its corners: a fan of triangles, zero-area ones counted and
    /// dropped.
    fn face(&mut self, words: std::str::SplitWhitespace) -> Result<(), String> {
        self.corners.clear();
        for w in words {
            let mut parts = w.split('/');
            let pi = corner_index(parts.next(), self.v.len(), "vertex")?;
            if pi == u32::MAX {
                return Err(format!("face corner {w:?} has no vertex index"));
            }
            let ti = corner_index(parts.next(), self.vt.len(), "texture")?;
            let ni = corner_index(parts.next(), self.vn.len(), "normal")?;
            self.uses_uv |= ti != u32::MAX;
            self.uses_n |= ni != u32::MAX;
            self.corners.push((pi, ti, ni));
        }
        if self.corners.len() < 3 {
            return Err("a face needs at least 3 corners".into());
        }
        self.face.clear();
        let mesh = &mut self.mesh;
        for &c in &self.corners {
            let next = mesh.positions.len() as u32;
            let id = *self.map.entry(c).or_insert_with(|| {
                mesh.positions.push(self.v[c.0 as usize]);
                mesh.uvs.push(if c.1 == u32::MAX {
                    Vec2::ZERO
                } else {
                    self.vt[c.1 as usize]
                });
                mesh.normals.push(if c.2 == u32::MAX {
                    Vec3::ZERO
                } else {
                    self.vn[c.2 as usize]
                });
                next
            });
            self.face.push(id);
        }
        let face = &self.face;
        for k in 1..face.len() - 1 {
            let tri = [face[0], face[k], face[k + 1]];
            if is_degenerate(&mesh.positions, tri) {
                self.report.degenerate += 1;
                continue;
            }
            mesh.triangles.push(tri);
            mesh.material_slots.push(self.slot);
        }
        Ok(())
    }

    /// The mesh without the attributes no face used, the report and the
    /// slot names.
    fn finish(mut self) -> (Mesh, LoadReport, Vec<String>) {
        if !self.uses_uv {
            self.mesh.uvs.clear();
        }
        if !self.uses_n {
            self.mesh.normals.clear();
        }
        if !self.uses_slots {
            self.mesh.material_slots.clear();
        }
        (self.mesh, self.report, self.slots)
    }
}

/// Up to `n` finite numbers after keyword `kw` (at least `min(n, 2)`).
fn floats(kw: &str, words: std::str::SplitWhitespace, n: usize) -> Result<Vec<f32>, String> {
    let vals: Vec<f32> = words
        .take(n)
        .map(|w| {
            w.parse::<f32>()
                .map_err(|_| format!("{w:?} is not a number"))
        })
        .collect::<Result<_, _>>()?;
    if vals.len() < n.min(2) {
        return Err(format!("{kw} needs {n} numbers"));
    }
    if vals.iter().any(|x| !x.is_finite()) {
        return Err(format!("{kw} has a non-finite value"));
    }
    Ok(vals)
}

/// A corner's 1-based (or negative, from the end) index into `len`
/// declared values, 0-based; `u32::MAX` when absent.
fn corner_index(s: Option<&str>, len: usize, what: &str) -> Result<u32, String> {
    match s {
        None | Some("") => Ok(u32::MAX),
        Some(s) => {
            let k: i64 = s.parse().map_err(|_| format!("bad index {s:?}"))?;
            let idx = if k < 0 { len as i64 + k } else { k - 1 };
            if idx < 0 || idx >= len as i64 {
                return Err(format!("{what} index {k} out of range (have {len})"));
            }
            Ok(idx as u32)
        }
    }
}

/// Writes `mesh` as OBJ, atomically: `v`, `vt`, `vn` per vertex and
/// `f v/vt/vn` per triangle, a `usemtl` line wherever the material slot
/// changes, named `slot_names[slot]` (or `slotN`).
pub fn write_obj(path: &Path, mesh: &Mesh, slot_names: &[&str]) -> Result<(), MeshError> {
    let mut out = Vec::with_capacity(mesh.positions.len() * 96 + mesh.triangles.len() * 40);
    let _ = write_obj_to(&mut out, mesh, slot_names);
    crate::output::write_atomic(path, &out).map_err(|source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes OBJ text to `w` (see [`write_obj`]).
pub fn write_obj_to<W: std::io::Write>(
    w: &mut W,
    mesh: &Mesh,
    slot_names: &[&str],
) -> std::io::Result<()> {
    let (has_uv, has_n) = (mesh.has_uvs(), mesh.has_normals());
    writeln!(
        w,
        "# {} vertices, {} triangles",
        mesh.positions.len(),
        mesh.triangles.len()
    )?;
    for p in &mesh.positions {
        writeln!(w, "v {} {} {}", p.x, p.y, p.z)?;
    }
    for t in mesh.uvs.iter().filter(|_| has_uv) {
        writeln!(w, "vt {} {}", t.x, t.y)?;
    }
    for n in mesh.normals.iter().filter(|_| has_n) {
        writeln!(w, "vn {} {} {}", n.x, n.y, n.z)?;
    }
    let mut slot = None;
    for (i, tri) in mesh.triangles.iter().enumerate() {
        let s = mesh.slot(i);
        if slot != Some(s) {
            match slot_names.get(s as usize) {
                Some(name) => writeln!(w, "usemtl {name}")?,
                None => writeln!(w, "usemtl slot{s}")?,
            }
            slot = Some(s);
        }
        write!(w, "f")?;
        for &v in tri {
            let v = v + 1;
            match (has_uv, has_n) {
                (true, true) => write!(w, " {v}/{v}/{v}")?,
                (true, false) => write!(w, " {v}/{v}")?,
                (false, true) => write!(w, " {v}//{v}")?,
                (false, false) => write!(w, " {v}")?,
            }
        }
        writeln!(w)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<(Mesh, LoadReport, Vec<String>), MeshError> {
        read_obj_from(
            std::io::Cursor::new(s.as_bytes().to_vec()),
            Path::new("t.obj"),
        )
    }

    #[test]
    fn quad_with_normals_and_materials() {
        let (m, r, slots) = parse(
            "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nusemtl red\nf 1//1 2//1 3//1\nusemtl blue\nf -4//1 -2//1 -1//1\n",
        )
        .unwrap();
        assert_eq!(m.triangles.len(), 2);
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.normals, vec![Vec3::Z; 4]);
        assert!(m.uvs.is_empty());
        assert_eq!(m.material_slots, vec![0, 1]);
        assert_eq!(slots, vec!["red", "blue"]);
        assert_eq!(r.degenerate, 0);
    }

    #[test]
    fn bad_index_names_the_line() {
        let e = parse("v 0 0 0\nv 1 0 0\nf 1 2 3\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.obj:3") && e.contains("out of range"), "{e}");
        let e = parse("v 0 nan 0\n").unwrap_err().to_string();
        assert!(e.contains("t.obj:1"), "{e}");
    }
}
