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
    let err = |line: usize, message: String| MeshError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    let (mut v, mut vt, mut vn) = (Vec::<Vec3>::new(), Vec::<Vec2>::new(), Vec::<Vec3>::new());
    let mut mesh = Mesh::new();
    let mut report = LoadReport::default();
    let mut slots: Vec<String> = Vec::new();
    let mut slot_of: HashMap<String, u16> = HashMap::new();
    let mut slot = 0u16;
    let mut uses_slots = false;
    let mut map: HashMap<(u32, u32, u32), u32> = HashMap::new();
    let mut uses_uv = false;
    let mut uses_n = false;
    let mut corners: Vec<(u32, u32, u32)> = Vec::new();
    let mut face: Vec<u32> = Vec::new();
    for (i, line) in reader.lines().enumerate() {
        let line_no = i + 1;
        let line = line.map_err(|source| MeshError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let line = line.split('#').next().unwrap_or("");
        let mut words = line.split_whitespace();
        let Some(kw) = words.next() else { continue };
        let floats = |words: std::str::SplitWhitespace, n: usize| -> Result<Vec<f32>, MeshError> {
            let vals: Vec<f32> = words
                .take(n)
                .map(|w| {
                    w.parse::<f32>()
                        .map_err(|_| err(line_no, format!("{w:?} is not a number")))
                })
                .collect::<Result<_, _>>()?;
            if vals.len() < n.min(2) {
                return Err(err(line_no, format!("{kw} needs {n} numbers")));
            }
            if vals.iter().any(|x| !x.is_finite()) {
                return Err(err(line_no, format!("{kw} has a non-finite value")));
            }
            Ok(vals)
        };
        match kw {
            "v" => {
                let f = floats(words, 3)?;
                if f.len() < 3 {
                    return Err(err(line_no, "v needs 3 numbers".into()));
                }
                v.push(Vec3::new(f[0], f[1], f[2]));
            }
            "vt" => {
                let f = floats(words, 2)?;
                vt.push(Vec2::new(f[0], f.get(1).copied().unwrap_or(0.0)));
            }
            "vn" => {
                let f = floats(words, 3)?;
                if f.len() < 3 {
                    return Err(err(line_no, "vn needs 3 numbers".into()));
                }
                vn.push(Vec3::new(f[0], f[1], f[2]).normalize_or_zero());
            }
            "usemtl" => {
                let name = words.next().unwrap_or("").to_string();
                slot = match slot_of.get(&name) {
                    Some(&p) => p,
                    None if slots.len() > u16::MAX as usize => {
                        return Err(err(
                            line_no,
                            format!(
                                "more than {} materials (usemtl names)",
                                u16::MAX as usize + 1
                            ),
                        ));
                    }
                    None => {
                        let p = slots.len() as u16;
                        slot_of.insert(name.clone(), p);
                        slots.push(name);
                        p
                    }
                };
                uses_slots = true;
            }
            "f" => {
                corners.clear();
                for w in words {
                    let mut parts = w.split('/');
                    let resolve =
                        |s: Option<&str>, len: usize, what: &str| -> Result<u32, MeshError> {
                            match s {
                                None | Some("") => Ok(u32::MAX),
                                Some(s) => {
                                    let k: i64 = s
                                        .parse()
                                        .map_err(|_| err(line_no, format!("bad index {s:?}")))?;
                                    let idx = if k < 0 { len as i64 + k } else { k - 1 };
                                    if idx < 0 || idx >= len as i64 {
                                        return Err(err(
                                            line_no,
                                            format!("{what} index {k} out of range (have {len})"),
                                        ));
                                    }
                                    Ok(idx as u32)
                                }
                            }
                        };
                    let pi = resolve(parts.next(), v.len(), "vertex")?;
                    if pi == u32::MAX {
                        return Err(err(
                            line_no,
                            format!("face corner {w:?} has no vertex index"),
                        ));
                    }
                    let ti = resolve(parts.next(), vt.len(), "texture")?;
                    let ni = resolve(parts.next(), vn.len(), "normal")?;
                    uses_uv |= ti != u32::MAX;
                    uses_n |= ni != u32::MAX;
                    corners.push((pi, ti, ni));
                }
                if corners.len() < 3 {
                    return Err(err(line_no, "a face needs at least 3 corners".into()));
                }
                face.clear();
                for &c in &corners {
                    let next = mesh.positions.len() as u32;
                    let id = *map.entry(c).or_insert_with(|| {
                        mesh.positions.push(v[c.0 as usize]);
                        mesh.uvs.push(if c.1 == u32::MAX {
                            Vec2::ZERO
                        } else {
                            vt[c.1 as usize]
                        });
                        mesh.normals.push(if c.2 == u32::MAX {
                            Vec3::ZERO
                        } else {
                            vn[c.2 as usize]
                        });
                        next
                    });
                    face.push(id);
                }
                for k in 1..face.len() - 1 {
                    let tri = [face[0], face[k], face[k + 1]];
                    if is_degenerate(&mesh.positions, tri) {
                        report.degenerate += 1;
                        continue;
                    }
                    mesh.triangles.push(tri);
                    mesh.material_slots.push(slot);
                }
            }
            _ => {}
        }
    }
    if !uses_uv {
        mesh.uvs.clear();
    }
    if !uses_n {
        mesh.normals.clear();
    }
    if !uses_slots {
        mesh.material_slots.clear();
    }
    Ok((mesh, report, slots))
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
