//! glTF 2.0 scenes: `.gltf` (JSON, with external `.bin` buffers or
//! base64 `data:` URIs) and `.glb` (binary container), read through the
//! `gltf` crate's document model; buffers and accessors are read here,
//! bounded by the bytes the file and its buffers hold.
//!
//! What is read:
//! * **meshes**: each glTF mesh is one [`Mesh`], its primitives appended
//!   (`TRIANGLES`, `TRIANGLE_STRIP` and `TRIANGLE_FAN`; points and lines
//!   are skipped and counted): `POSITION` (float VEC3), `NORMAL` (float
//!   VEC3), `TEXCOORD_0` (float, or normalised unsigned byte or short,
//!   VEC2; stored with v up, `(u, 1 - v)`, as OBJ and PLY give them) and
//!   the indices (unsigned byte, short or int; none: `0..n`). A
//!   primitive's material index is its triangles' slot; primitives without
//!   a material share one slot after the file's materials
//!   ([`GltfFile::slot_names`]).
//! * **instances**: the default scene's nodes (else the first scene's,
//!   else every node that is nobody's child), their `matrix` or
//!   `translation` / `rotation` / `scale` composed down the hierarchy in
//!   f64, and for a node with `EXT_mesh_gpu_instancing` one instance per
//!   entry of its `TRANSLATION` / `ROTATION` / `SCALE` accessors (float;
//!   rotations also as normalised signed byte or short), each placed by
//!   the node's transform ([`GltfFile::for_each_instance`]).
//!
//! Bad input is an error naming the file and the glTF field
//! (`meshes[0].primitives[1].attributes.POSITION (accessors[3])`): an
//! index past the file's arrays, an accessor reaching past its buffer view
//! or a view past its buffer, a count the buffer cannot hold (checked
//! before anything is allocated), a wrong component type or element shape,
//! a missing `.bin`, a non-finite value, a singular node or instance
//! transform, a node reached twice (the hierarchy must be a forest).
//! Sparse accessors and accessors without a buffer view are not read.
//!
//! ```no_run
//! let file = sylva::geometry::gltf::GltfFile::open("trees.glb".as_ref()).unwrap();
//! let (mesh, report) = file.mesh(0).unwrap();
//! let mut placed = 0;
//! file.for_each_instance(|_mesh, _world_from_object| {
//!     placed += 1;
//!     Ok(())
//! })
//! .unwrap();
//! ```

use super::Mesh;
use super::ply::is_degenerate;
use glam::{DAffine3, DMat3, DQuat, DVec3, Vec2, Vec3};
use gltf::accessor::{DataType, Dimensions};
use gltf::mesh::Mode;
use std::path::{Path, PathBuf};

/// The GPU instancing extension's name.
pub const GPU_INSTANCING: &str = "EXT_mesh_gpu_instancing";

/// An error reading a glTF file.
#[derive(Debug, thiserror::Error)]
pub enum GltfError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// About one field of the document (`nodes[3].matrix`).
    #[error("{}: {field}: {message}", path.display())]
    Field {
        path: PathBuf,
        field: String,
        message: String,
    },
    /// About the container or the JSON as a whole.
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
}

/// An opened glTF file: its document and every buffer's bytes.
pub struct GltfFile {
    path: PathBuf,
    doc: gltf::Document,
    /// The file itself (a GLB's binary chunk lies in it) and every other
    /// buffer's bytes (external files, decoded data URIs).
    blobs: Vec<Vec<u8>>,
    /// Per glTF buffer: which blob, and the bytes of it.
    buffers: Vec<(usize, std::ops::Range<usize>)>,
}

/// What reading a mesh found beside the mesh itself.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GltfReport {
    /// Zero-area (or repeated-index) triangles dropped.
    pub degenerate: usize,
    /// Primitives of points or lines, skipped.
    pub skipped: usize,
}

/// A typed view of one accessor's elements.
struct Elements<'a> {
    bytes: &'a [u8],
    count: usize,
    stride: usize,
    component: DataType,
    normalized: bool,
}

impl Elements<'_> {
    /// Component `k` of element `i`, as f32 (normalised integers mapped to
    /// [0, 1] or [-1, 1] as the glTF specification defines).
    #[inline]
    fn component(&self, i: usize, k: usize) -> f32 {
        let at = i * self.stride + k * self.component.size();
        let b = &self.bytes[at..at + self.component.size()];
        let n = self.normalized;
        match self.component {
            DataType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            DataType::U8 if n => b[0] as f32 / 255.0,
            DataType::U16 if n => u16::from_le_bytes([b[0], b[1]]) as f32 / 65535.0,
            DataType::I8 if n => (b[0] as i8 as f32 / 127.0).max(-1.0),
            DataType::I16 if n => (i16::from_le_bytes([b[0], b[1]]) as f32 / 32767.0).max(-1.0),
            DataType::U8 => b[0] as f32,
            DataType::U16 => u16::from_le_bytes([b[0], b[1]]) as f32,
            DataType::I8 => b[0] as i8 as f32,
            DataType::I16 => i16::from_le_bytes([b[0], b[1]]) as f32,
            DataType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
        }
    }

    #[inline]
    fn get<const N: usize>(&self, i: usize) -> [f32; N] {
        std::array::from_fn(|k| self.component(i, k))
    }

    #[inline]
    fn index(&self, i: usize) -> u32 {
        let at = i * self.stride;
        let b = &self.bytes[at..];
        match self.component {
            DataType::U8 => b[0] as u32,
            DataType::U16 => u16::from_le_bytes([b[0], b[1]]) as u32,
            _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
        }
    }
}

/// Which component types an attribute accepts besides float.
#[derive(Clone, Copy, PartialEq)]
enum Normalized {
    No,
    Unsigned,
    Signed,
}

impl GltfFile {
    /// Reads a `.gltf` or `.glb` file (by its content: a GLB starts with
    /// `glTF`) and every buffer it refers to.
    pub fn open(path: &Path) -> Result<GltfFile, GltfError> {
        let bytes = crate::input::read(path).map_err(|source| GltfError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let (json, bin) = if bytes.starts_with(b"glTF") {
            split_glb(path, &bytes)?
        } else {
            (0..bytes.len(), None)
        };
        let invalid = |message: String| GltfError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        let mut root: gltf::json::Root = gltf::json::deserialize::from_slice(&bytes[json])
            .map_err(|e| invalid(format!("not glTF 2.0 JSON: {e}")))?;
        // glTF 2.x only: a 1.0 document (different schema) would parse as
        // an empty 2.0 one.
        let major = root.asset.version.split('.').next().unwrap_or("");
        if major != "2" {
            return Err(GltfError::Field {
                path: path.to_path_buf(),
                field: "asset.version".into(),
                message: format!("\"{}\": only glTF 2.x is read", root.asset.version),
            });
        }
        // The crate validates required extensions against those it knows;
        // GPU instancing is read here.
        root.extensions_required.retain(|e| e != GPU_INSTANCING);
        check_positions(path, &root)?;
        let doc = gltf::Document::from_json(root).map_err(|e| match e {
            gltf::Error::Validation(ref list) => match list.first() {
                Some((field, error)) => GltfError::Field {
                    path: path.to_path_buf(),
                    field: field.to_string(),
                    message: format!(
                        "{error}{}",
                        if list.len() > 1 {
                            format!(" (and {} more problems)", list.len() - 1)
                        } else {
                            String::new()
                        }
                    ),
                },
                None => invalid(e.to_string()),
            },
            e => invalid(e.to_string()),
        })?;
        let mut file = GltfFile {
            path: path.to_path_buf(),
            doc,
            blobs: vec![bytes],
            buffers: Vec::new(),
        };
        file.load_buffers(bin)?;
        Ok(file)
    }

    fn field(&self, field: impl Into<String>, message: impl Into<String>) -> GltfError {
        GltfError::Field {
            path: self.path.clone(),
            field: field.into(),
            message: message.into(),
        }
    }

    /// Finds every buffer's bytes: the GLB chunk, a data URI or a file
    /// beside this one; each must hold its declared `byteLength`.
    fn load_buffers(&mut self, bin: Option<std::ops::Range<usize>>) -> Result<(), GltfError> {
        let base = self.path.parent().unwrap_or(Path::new(".")).to_path_buf();
        let mut buffers = Vec::new();
        for b in self.doc.buffers() {
            let field = format!("buffers[{}]", b.index());
            let (blob, range) = match b.source() {
                gltf::buffer::Source::Bin => match &bin {
                    Some(r) => (0, r.clone()),
                    None => {
                        return Err(self.field(
                            field,
                            "has no uri, so it is a GLB's binary chunk, and the file has none",
                        ));
                    }
                },
                gltf::buffer::Source::Uri(uri) => {
                    let bytes = self.uri_bytes(&base, uri, &field)?;
                    self.blobs.push(bytes);
                    let n = self.blobs.len() - 1;
                    (n, 0..self.blobs[n].len())
                }
            };
            let declared = b.length();
            if declared > range.len() {
                return Err(self.field(
                    format!("{field}.byteLength"),
                    format!(
                        "{declared} bytes, more than the {} the buffer holds",
                        range.len()
                    ),
                ));
            }
            buffers.push((blob, range.start..range.start + declared));
        }
        self.buffers = buffers;
        Ok(())
    }

    /// A buffer's bytes from its URI: a base64 data URI or a relative path.
    fn uri_bytes(&self, base: &Path, uri: &str, field: &str) -> Result<Vec<u8>, GltfError> {
        if let Some(data) = uri.strip_prefix("data:") {
            let Some((_, encoded)) = data.split_once(";base64,") else {
                return Err(self.field(format!("{field}.uri"), "a data URI that is not base64"));
            };
            return decode_base64(encoded.as_bytes())
                .ok_or_else(|| self.field(format!("{field}.uri"), "invalid base64 data"));
        }
        let rel = percent_decode(uri);
        let file = base.join(&rel);
        crate::input::read(&file).map_err(|e| {
            self.field(
                format!("{field}.uri"),
                format!("\"{uri}\": {}: {e}", file.display()),
            )
        })
    }

    fn buffer(&self, index: usize) -> &[u8] {
        let (blob, range) = &self.buffers[index];
        &self.blobs[*blob][range.clone()]
    }

    /// The accessor `index`, checked against its view and buffer, for the
    /// field `field` that refers to it; `dims` is the element shape.
    fn elements(
        &self,
        index: usize,
        field: &str,
        dims: Dimensions,
    ) -> Result<Elements<'_>, GltfError> {
        let Some(acc) = self.doc.accessors().nth(index) else {
            return Err(self.field(
                field,
                format!(
                    "accessor {index} does not exist (the file has {})",
                    self.doc.accessors().len()
                ),
            ));
        };
        let field = format!("{field} (accessors[{index}])");
        if acc.sparse().is_some() {
            return Err(self.field(field, "sparse accessors are not supported"));
        }
        if acc.dimensions() != dims {
            return Err(self.field(
                field,
                format!("type {:?}, expected {dims:?}", acc.dimensions()),
            ));
        }
        let Some(view) = acc.view() else {
            return Err(self.field(
                field,
                "has no bufferView (an all-zero accessor), which is not supported",
            ));
        };
        let buffer = self.buffer(view.buffer().index());
        let elem = acc.size() as u64;
        let stride = view.stride().map_or(elem, |s| s as u64);
        let vfield = format!("bufferViews[{}]", view.index());
        if stride < elem {
            return Err(self.field(
                vfield,
                format!("byteStride {stride} is less than the {elem}-byte elements of accessors[{index}]"),
            ));
        }
        let (start, len) = (view.offset() as u64, view.length() as u64);
        if start
            .checked_add(len)
            .is_none_or(|end| end > buffer.len() as u64)
        {
            return Err(self.field(
                vfield,
                format!(
                    "bytes {start}..{} lie outside buffers[{}] ({} bytes)",
                    start.saturating_add(len),
                    view.buffer().index(),
                    buffer.len()
                ),
            ));
        }
        let count = acc.count() as u64;
        let offset = acc.offset() as u64;
        let need = match count {
            0 => Some(offset),
            n => (n - 1)
                .checked_mul(stride)
                .and_then(|b| b.checked_add(offset))
                .and_then(|b| b.checked_add(elem)),
        };
        if need.is_none_or(|need| need > len) {
            return Err(self.field(
                field,
                format!(
                    "{count} elements of {elem} bytes every {stride} from byte {offset} do not fit \
                     in bufferViews[{}] ({len} bytes): out of range",
                    view.index()
                ),
            ));
        }
        let from = (start + offset) as usize;
        let to = (start + need.unwrap_or(0)) as usize;
        Ok(Elements {
            bytes: &buffer[from..to],
            count: count as usize,
            stride: stride as usize,
            component: acc.data_type(),
            normalized: acc.normalized(),
        })
    }

    /// An attribute accessor of floats (or of the normalised integers
    /// `normalized` allows), every value finite.
    fn attribute(
        &self,
        index: usize,
        field: &str,
        dims: Dimensions,
        normalized: Normalized,
    ) -> Result<Elements<'_>, GltfError> {
        let e = self.elements(index, field, dims)?;
        let ok = match e.component {
            DataType::F32 => true,
            DataType::U8 | DataType::U16 => e.normalized && normalized == Normalized::Unsigned,
            DataType::I8 | DataType::I16 => e.normalized && normalized == Normalized::Signed,
            DataType::U32 => false,
        };
        if !ok {
            let expected = match normalized {
                Normalized::No => "FLOAT",
                Normalized::Unsigned => "FLOAT or normalized UNSIGNED_BYTE / UNSIGNED_SHORT",
                Normalized::Signed => "FLOAT or normalized BYTE / SHORT",
            };
            return Err(self.field(
                format!("{field} (accessors[{index}])"),
                format!(
                    "component type {:?}{}, expected {expected}",
                    e.component,
                    if e.normalized { " normalized" } else { "" }
                ),
            ));
        }
        if e.component == DataType::F32 {
            let n = dims.multiplicity();
            if let Some(i) = (0..e.count).find(|&i| (0..n).any(|k| !e.component(i, k).is_finite()))
            {
                return Err(self.field(
                    format!("{field} (accessors[{index}])"),
                    format!("element {i} is not finite"),
                ));
            }
        }
        Ok(e)
    }

    /// Number of meshes in the file.
    pub fn mesh_count(&self) -> usize {
        self.doc.meshes().len()
    }

    /// The material slot names: the file's materials by index (their
    /// names, or `material{i}` when unnamed), then `default` when a
    /// primitive has no material.
    pub fn slot_names(&self) -> Vec<String> {
        let mut names: Vec<String> = self
            .doc
            .materials()
            .enumerate()
            .map(|(i, m)| m.name().map_or(format!("material{i}"), str::to_string))
            .collect();
        let unassigned = self
            .doc
            .meshes()
            .flat_map(|m| m.primitives())
            .any(|p| p.material().index().is_none());
        if unassigned {
            names.push("default".into());
        }
        names
    }

    /// Mesh `k`, its primitives appended; the report counts dropped
    /// zero-area triangles.
    pub fn mesh(&self, k: usize) -> Result<(Mesh, GltfReport), GltfError> {
        let mut mesh = Mesh::default();
        let mut report = GltfReport::default();
        let Some(m) = self.doc.meshes().nth(k) else {
            return Err(self.field(format!("meshes[{k}]"), "no such mesh"));
        };
        let materials = self.doc.materials().len();
        if materials >= u16::MAX as usize {
            return Err(self.field(
                "materials",
                format!("{materials} materials; at most {} fit", u16::MAX - 1),
            ));
        }
        for p in m.primitives() {
            let field = format!("meshes[{k}].primitives[{}]", p.index());
            let slot = p.material().index().unwrap_or(materials) as u16;
            let part = self.primitive(&p, &field, slot, &mut report)?;
            mesh.append(&part);
        }
        Ok((mesh, report))
    }

    fn primitive(
        &self,
        p: &gltf::Primitive<'_>,
        field: &str,
        slot: u16,
        report: &mut GltfReport,
    ) -> Result<Mesh, GltfError> {
        use gltf::Semantic;
        if !matches!(
            p.mode(),
            Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
        ) {
            report.skipped += 1;
            return Ok(Mesh::default());
        }
        let attr =
            |s: &Semantic, name: &str, dims, norm| -> Result<Option<Elements<'_>>, GltfError> {
                p.get(s)
                    .map(|a| {
                        self.attribute(a.index(), &format!("{field}.attributes.{name}"), dims, norm)
                    })
                    .transpose()
            };
        let Some(pos) = attr(
            &Semantic::Positions,
            "POSITION",
            Dimensions::Vec3,
            Normalized::No,
        )?
        else {
            return Err(self.field(field, "has no POSITION attribute"));
        };
        let normals = attr(
            &Semantic::Normals,
            "NORMAL",
            Dimensions::Vec3,
            Normalized::No,
        )?;
        let uvs = attr(
            &Semantic::TexCoords(0),
            "TEXCOORD_0",
            Dimensions::Vec2,
            Normalized::Unsigned,
        )?;
        let n = pos.count;
        for (e, name) in [(&normals, "NORMAL"), (&uvs, "TEXCOORD_0")] {
            if let Some(e) = e
                && e.count != n
            {
                return Err(self.field(
                    format!("{field}.attributes.{name}"),
                    format!("{} elements, but POSITION has {n}", e.count),
                ));
            }
        }
        let mut mesh = Mesh {
            positions: (0..n).map(|i| Vec3::from(pos.get::<3>(i))).collect(),
            normals: normals.map_or(Vec::new(), |e| {
                (0..n).map(|i| Vec3::from(e.get::<3>(i))).collect()
            }),
            uvs: uvs.map_or(Vec::new(), |e| {
                (0..n)
                    .map(|i| {
                        let [u, v] = e.get::<2>(i);
                        Vec2::new(u, 1.0 - v)
                    })
                    .collect()
            }),
            ..Mesh::default()
        };
        let indices = self.indices(p, field, n)?;
        let corners = |i: usize| indices.as_ref().map_or(i as u32, |x| x[i]);
        let count = indices.as_ref().map_or(n, Vec::len);
        let mut push = |t: [u32; 3]| {
            if is_degenerate(&mesh.positions, t) {
                report.degenerate += 1;
            } else {
                mesh.triangles.push(t);
            }
        };
        match p.mode() {
            Mode::Triangles => {
                for i in (0..count / 3 * 3).step_by(3) {
                    push([corners(i), corners(i + 1), corners(i + 2)]);
                }
            }
            Mode::TriangleStrip => {
                for i in 2..count {
                    let (a, b, c) = (corners(i - 2), corners(i - 1), corners(i));
                    push(if i % 2 == 0 { [a, b, c] } else { [b, a, c] });
                }
            }
            _ => {
                for i in 2..count {
                    push([corners(0), corners(i - 1), corners(i)]);
                }
            }
        }
        mesh.material_slots = vec![slot; mesh.triangles.len()];
        Ok(mesh)
    }

    /// A primitive's indices, each checked against its `n` vertices; `None`
    /// when it has none (vertices in order).
    fn indices(
        &self,
        p: &gltf::Primitive<'_>,
        field: &str,
        n: usize,
    ) -> Result<Option<Vec<u32>>, GltfError> {
        let Some(acc) = p.indices() else {
            return Ok(None);
        };
        let field = format!("{field}.indices");
        if !matches!(
            acc.data_type(),
            DataType::U8 | DataType::U16 | DataType::U32
        ) {
            return Err(self.field(
                format!("{field} (accessors[{}])", acc.index()),
                format!(
                    "component type {:?}, expected UNSIGNED_BYTE, UNSIGNED_SHORT or UNSIGNED_INT",
                    acc.data_type()
                ),
            ));
        }
        let e = self.elements(acc.index(), &field, Dimensions::Scalar)?;
        let indices: Vec<u32> = (0..e.count).map(|i| e.index(i)).collect();
        if let Some(i) = indices.iter().position(|&v| v as usize >= n) {
            return Err(self.field(
                format!("{field} (accessors[{}])", acc.index()),
                format!(
                    "index {} at {i} is out of range (the primitive has {n} vertices)",
                    indices[i]
                ),
            ));
        }
        Ok(Some(indices))
    }

    /// Calls `visit(mesh, world_from_object)` for every placed mesh, in
    /// document order (a node, then its children; a node's GPU instances
    /// in order). An error from `visit` is reported at the node.
    pub fn for_each_instance(
        &self,
        mut visit: impl FnMut(u32, DAffine3) -> Result<(), String>,
    ) -> Result<u64, GltfError> {
        let roots: Vec<usize> = match self
            .doc
            .default_scene()
            .or_else(|| self.doc.scenes().next())
        {
            Some(s) => s.nodes().map(|n| n.index()).collect(),
            None => {
                let mut child = vec![false; self.doc.nodes().len()];
                for n in self.doc.nodes() {
                    for c in n.children() {
                        child[c.index()] = true;
                    }
                }
                (0..child.len()).filter(|&i| !child[i]).collect()
            }
        };
        let nodes: Vec<gltf::Node<'_>> = self.doc.nodes().collect();
        let mut seen = vec![false; nodes.len()];
        let mut stack: Vec<(usize, DAffine3)> = roots
            .iter()
            .rev()
            .map(|&r| (r, DAffine3::IDENTITY))
            .collect();
        let mut placed = 0u64;
        while let Some((n, parent)) = stack.pop() {
            let field = format!("nodes[{n}]");
            if std::mem::replace(&mut seen[n], true) {
                return Err(self.field(
                    field,
                    "is reached twice: a node has at most one parent and is not its own ancestor",
                ));
            }
            let node = &nodes[n];
            let world = parent * self.node_transform(node, &field)?;
            if let Some(mesh) = node.mesh() {
                let mesh = mesh.index() as u32;
                match node.extension_value(GPU_INSTANCING) {
                    Some(ext) => {
                        placed +=
                            self.gpu_instances(ext, &world, &field, &mut |m| visit(mesh, m))?;
                    }
                    None => {
                        visit(mesh, world).map_err(|e| self.field(field.clone(), e))?;
                        placed += 1;
                    }
                }
            }
            let first = stack.len();
            stack.extend(node.children().map(|c| (c.index(), world)));
            stack[first..].reverse();
        }
        Ok(placed)
    }

    /// A node's local transform, checked: finite, affine, not singular.
    fn node_transform(&self, node: &gltf::Node<'_>, field: &str) -> Result<DAffine3, GltfError> {
        match node.transform() {
            gltf::scene::Transform::Matrix { matrix } => {
                let field = format!("{field}.matrix");
                if matrix.iter().flatten().any(|v| !v.is_finite()) {
                    return Err(self.field(field, "has a value that is not finite"));
                }
                if [matrix[0][3], matrix[1][3], matrix[2][3], matrix[3][3]] != [0.0, 0.0, 0.0, 1.0]
                {
                    return Err(
                        self.field(field, "is not affine (its last row must be 0, 0, 0, 1)")
                    );
                }
                let col = |c: usize| {
                    DVec3::new(
                        matrix[c][0] as f64,
                        matrix[c][1] as f64,
                        matrix[c][2] as f64,
                    )
                };
                let m = DAffine3::from_mat3_translation(
                    DMat3::from_cols(col(0), col(1), col(2)),
                    col(3),
                );
                self.nonsingular(m, &field)
            }
            gltf::scene::Transform::Decomposed {
                translation,
                rotation,
                scale,
            } => {
                let m = self.trs(translation, rotation, scale, field)?;
                self.nonsingular(m, field)
            }
        }
    }

    /// `T * R * S` from glTF's arrays (the rotation an `[x, y, z, w]`
    /// quaternion, normalised here).
    fn trs(
        &self,
        t: [f32; 3],
        r: [f32; 4],
        s: [f32; 3],
        field: &str,
    ) -> Result<DAffine3, GltfError> {
        if t.iter().chain(&r).chain(&s).any(|v| !v.is_finite()) {
            return Err(self.field(field, "translation, rotation or scale is not finite"));
        }
        let q = DQuat::from_xyzw(r[0] as f64, r[1] as f64, r[2] as f64, r[3] as f64);
        if q.length_squared() < 1e-12 {
            return Err(self.field(field, format!("rotation {r:?} is not a unit quaternion")));
        }
        Ok(DAffine3::from_scale_rotation_translation(
            Vec3::from(s).as_dvec3(),
            q.normalize(),
            Vec3::from(t).as_dvec3(),
        ))
    }

    /// `m`, unless its 3x3 part is singular (the instance files' test).
    fn nonsingular(&self, m: DAffine3, field: &str) -> Result<DAffine3, GltfError> {
        let c = [m.matrix3.x_axis, m.matrix3.y_axis, m.matrix3.z_axis];
        let longest = c.iter().map(|v| v.length()).fold(0.0, f64::max);
        let det = m.matrix3.determinant();
        // NaN fails too.
        if det.abs().partial_cmp(&(1e-7 * longest.powi(3))) != Some(std::cmp::Ordering::Greater) {
            return Err(self.field(
                field,
                format!("the transform is singular (determinant {det:e}), not invertible"),
            ));
        }
        Ok(m)
    }

    /// The instances of a node's `EXT_mesh_gpu_instancing`, each placed by
    /// `world`; returns how many.
    fn gpu_instances(
        &self,
        ext: &gltf::json::Value,
        world: &DAffine3,
        node: &str,
        visit: &mut dyn FnMut(DAffine3) -> Result<(), String>,
    ) -> Result<u64, GltfError> {
        let field = format!("{node}.extensions.{GPU_INSTANCING}");
        let Some(attributes) = ext.get("attributes").and_then(|a| a.as_object()) else {
            return Err(self.field(field, "has no \"attributes\" object"));
        };
        let accessor = |name: &str, dims, norm| -> Result<Option<Elements<'_>>, GltfError> {
            let Some(v) = attributes.get(name) else {
                return Ok(None);
            };
            let f = format!("{field}.attributes.{name}");
            let Some(index) = v.as_u64() else {
                return Err(self.field(f, format!("{v} is not an accessor index")));
            };
            self.attribute(index.min(usize::MAX as u64) as usize, &f, dims, norm)
                .map(Some)
        };
        let t = accessor("TRANSLATION", Dimensions::Vec3, Normalized::No)?;
        let r = accessor("ROTATION", Dimensions::Vec4, Normalized::Signed)?;
        let s = accessor("SCALE", Dimensions::Vec3, Normalized::No)?;
        let counts: Vec<usize> = [&t, &r, &s]
            .iter()
            .filter_map(|e| e.as_ref().map(|e| e.count))
            .collect();
        let Some(&count) = counts.first() else {
            return Err(self.field(field, "has none of TRANSLATION, ROTATION and SCALE"));
        };
        if counts.iter().any(|&c| c != count) {
            return Err(self.field(
                format!("{field}.attributes"),
                format!("the accessors' counts differ ({counts:?})"),
            ));
        }
        for i in 0..count {
            let tt = t.as_ref().map_or([0.0; 3], |e| e.get::<3>(i));
            let rr = r.as_ref().map_or([0.0, 0.0, 0.0, 1.0], |e| e.get::<4>(i));
            let ss = s.as_ref().map_or([1.0; 3], |e| e.get::<3>(i));
            let at = format!("{field}: instance {i}");
            let local = self
                .trs(tt, rr, ss, &at)
                .and_then(|m| self.nonsingular(m, &at))?;
            visit(*world * local).map_err(|e| self.field(at, e))?;
        }
        Ok(count as u64)
    }
}

/// Fails on a `POSITION` that names no accessor: the crate's validation
/// indexes the accessors with it unchecked (a panic, not an error).
fn check_positions(path: &Path, root: &gltf::json::Root) -> Result<(), GltfError> {
    use gltf::json::validation::Checked;
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            let position = prim
                .attributes
                .get(&Checked::Valid(gltf::Semantic::Positions));
            if let Some(i) = position
                && i.value() >= root.accessors.len()
            {
                return Err(GltfError::Field {
                    path: path.to_path_buf(),
                    field: format!("meshes[{m}].primitives[{p}].attributes.POSITION"),
                    message: format!(
                        "accessor {} does not exist (the file has {}): index out of bounds",
                        i.value(),
                        root.accessors.len()
                    ),
                });
            }
        }
    }
    Ok(())
}

/// The JSON and binary chunks of a GLB container, as byte ranges of it.
type GlbChunks = (std::ops::Range<usize>, Option<std::ops::Range<usize>>);

fn split_glb(path: &Path, b: &[u8]) -> Result<GlbChunks, GltfError> {
    let err = |message: String| GltfError::Invalid {
        path: path.to_path_buf(),
        message: format!("GLB: {message}"),
    };
    let u32_at = |at: usize| u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]]) as usize;
    if b.len() < 12 {
        return Err(err(format!(
            "{} bytes, shorter than the 12-byte header",
            b.len()
        )));
    }
    if u32_at(4) != 2 {
        return Err(err(format!("version {}, expected 2", u32_at(4))));
    }
    let length = u32_at(8);
    if length > b.len() || length < 12 {
        return Err(err(format!(
            "the header declares {length} bytes; the file has {}",
            b.len()
        )));
    }
    let (mut at, mut json, mut bin) = (12usize, None, None);
    while at < length {
        if length - at < 8 {
            return Err(err(format!("a chunk header at byte {at} is cut short")));
        }
        let (len, kind) = (u32_at(at), u32_at(at + 4));
        let start = at + 8;
        if len > length - start {
            return Err(err(format!(
                "the chunk at byte {at} declares {len} bytes; {} are left",
                length - start
            )));
        }
        match kind {
            0x4E4F_534A if json.is_none() => json = Some(start..start + len),
            0x004E_4942 if bin.is_none() && json.is_some() => bin = Some(start..start + len),
            _ => {}
        }
        at = start + len;
    }
    let json = json.ok_or_else(|| err("no JSON chunk".into()))?;
    Ok((json, bin))
}

/// Decodes standard base64 (padding optional); `None` on a bad character.
fn decode_base64(text: &[u8]) -> Option<Vec<u8>> {
    let value = |c: u8| -> Option<u32> {
        Some(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' | b'-' => 62,
            b'/' | b'_' => 63,
            _ => return None,
        } as u32)
    };
    let text = text
        .strip_suffix(b"==")
        .or(text.strip_suffix(b"="))
        .unwrap_or(text);
    let mut out = Vec::with_capacity(text.len() / 4 * 3 + 3);
    for chunk in text.chunks(4) {
        let mut acc = 0u32;
        for (k, &c) in chunk.iter().enumerate() {
            acc |= value(c)? << (18 - 6 * k);
        }
        let bytes = acc.to_be_bytes();
        match chunk.len() {
            4 => out.extend_from_slice(&bytes[1..4]),
            3 => out.extend_from_slice(&bytes[1..3]),
            2 => out.push(bytes[1]),
            _ => return None,
        }
    }
    Some(out)
}

/// `%XX` escapes of a URI path decoded (a bad escape is kept as written).
fn percent_decode(uri: &str) -> String {
    let b = uri.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = b
            .get(i + 1..i + 3)
            .and_then(|h| std::str::from_utf8(h).ok());
        match (b[i], hex.and_then(|h| u8::from_str_radix(h, 16).ok())) {
            (b'%', Some(v)) => {
                out.push(v);
                i += 3;
            }
            (c, _) => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_and_percent_escapes_decode() {
        assert_eq!(decode_base64(b"aGVsbG8=").unwrap(), b"hello");
        assert_eq!(decode_base64(b"aGVsbG8h").unwrap(), b"hello!");
        assert_eq!(decode_base64(b"aGk").unwrap(), b"hi");
        assert!(decode_base64(b"a").is_none());
        assert!(decode_base64(b"a$==").is_none());
        assert_eq!(percent_decode("my%20trees.bin"), "my trees.bin");
        assert_eq!(percent_decode("100%"), "100%");
    }
}
