//! glTF 2.0 (`.gltf` JSON and one `.bin` buffer): each prototype level a
//! mesh (one primitive per material) on a node whose
//! `EXT_mesh_gpu_instancing` accessors hold every instance's TRANSLATION,
//! ROTATION (unit quaternion) and SCALE; an instance with shear (which a
//! glTF node cannot hold) becomes two nested nodes, rotation and scale
//! outside, rotation inside (the map's singular value decomposition). All
//! nodes sit under one root node translated to the camera's position in the
//! file (a JSON number, so f64): the accessors, which are f32, hold
//! positions relative to it. The camera is a perspective camera; the sun
//! and point lights are `KHR_lights_punctual` lights; analytic shapes are
//! meshes. Sylva's units are radiometric (W/m^2, W/sr) and are written as
//! such where glTF expects lux and candela.
//!
//! Materials: `pbrMetallicRoughness`, double-sided: diffuse and leaf (front
//! colour) as a rough dielectric base, conductors metallic with the
//! normal-incidence Fresnel colour and roughness sqrt(alpha), dielectrics
//! with `KHR_materials_transmission` and `KHR_materials_ior`, emissive with
//! `KHR_materials_emissive_strength`. Textures: the colour as
//! `baseColorTexture`, the normal map as `normalTexture`, a cut-out that
//! reads the colour texture's alpha as `alphaMode` `MASK` with its
//! `alphaCutoff`; image files are copied to `textures/` and referenced by
//! URI. Texture coordinates are written with `v` flipped (glTF's image
//! origin is its top left, Sylva's its bottom left).

use super::texture::{self, MaterialMaps, TextureFile};
use super::{
    Affine, Export, ExportError, ExportReport, Format, Progress, Shape, color, metallic_roughness,
    num, num32, triple,
};
use crate::geometry::Mesh;
use crate::render::material::Material;
use crate::render::texture::Wrap;
use glam::{DVec3, Vec2, Vec3};
use std::fmt::Write as _;
use std::io::Write;

const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;

/// The JSON arrays being built and the buffer's running length.
#[derive(Default)]
struct Doc {
    views: Vec<String>,
    accessors: Vec<String>,
    bytes: u64,
}

impl Doc {
    /// A buffer view of `len` bytes at the end of the buffer, with one
    /// accessor over it; returns the accessor's index.
    fn accessor(&mut self, len: u64, target: Option<u32>, body: String) -> usize {
        let target = target
            .map(|t| format!(",\"target\":{t}"))
            .unwrap_or_default();
        self.views.push(format!(
            "{{\"buffer\":0,\"byteOffset\":{},\"byteLength\":{len}{target}}}",
            self.bytes
        ));
        self.bytes += len;
        self.accessors.push(format!(
            "{{\"bufferView\":{},{body}}}",
            self.views.len() - 1
        ));
        self.accessors.len() - 1
    }
}

pub fn write(ex: &Export, progress: Progress) -> Result<ExportReport, ExportError> {
    let mut report = ExportReport::default();
    let maps = texture::write(ex, &mut report)?;
    // Normal-mapped primitives carry MikkTSpace tangents, as Sylva
    // shades them, rather than leave the tangent space to the reader.
    let tangents = |m: u32| maps[m as usize].normal.is_some();
    let names = ex.prototype_names();
    let protos: Vec<super::Prototype> = names
        .iter()
        .enumerate()
        .map(|(b, n)| ex.prototype(b, n))
        .collect();
    let shapes: Vec<(Mesh, u32)> = ex
        .shapes()
        .map(|(s, m)| (shape_mesh(&s, ex.built.origin), m))
        .collect();
    // --- Instances by prototype level (indices only), shear set apart ---
    let n_blas = protos.len();
    let mut counts = vec![0usize; n_blas + 1];
    let mut sheared: Vec<u32> = Vec::new();
    for (i, inst) in ex.built.instances.iter().enumerate() {
        if relative(inst).trs().is_some() {
            counts[inst.blas() as usize + 1] += 1;
        } else {
            sheared.push(i as u32);
        }
    }
    for b in 0..n_blas {
        counts[b + 1] += counts[b];
    }
    let mut order = vec![0u32; counts[n_blas]];
    let mut next = counts.clone();
    for (i, inst) in ex.built.instances.iter().enumerate() {
        if relative(inst).trs().is_some() {
            let b = inst.blas() as usize;
            order[next[b]] = i as u32;
            next[b] += 1;
        }
    }
    // --- Layout: every view and accessor, before any byte is written ---
    let mut doc = Doc::default();
    let mut meshes = Vec::new();
    // Every primitive's mesh, in the order its bytes go to the buffer.
    let mut parts: Vec<(&Mesh, bool)> = Vec::new();
    for p in &protos {
        let prims: Vec<String> = p
            .parts
            .iter()
            .map(|(m, mesh)| {
                if tangents(*m) && !has_tangents(mesh, true) {
                    ex.unmapped_note(format!(
                        "normal map of \"{}\" on a mesh without vertex normals: glTF tangents need them; the reader derives the tangent space",
                        ex.material_names[*m as usize]
                    ));
                }
                parts.push((mesh, tangents(*m)));
                primitive(&mut doc, mesh, *m, tangents(*m))
            })
            .collect();
        meshes.push(format!(
            "{{\"name\":\"{}\",\"primitives\":[{}]}}",
            p.name,
            prims.join(",")
        ));
    }
    for (k, (mesh, m)) in shapes.iter().enumerate() {
        parts.push((mesh, tangents(*m)));
        let prim = primitive(&mut doc, mesh, *m, tangents(*m));
        meshes.push(format!(
            "{{\"name\":\"shape_{k}\",\"primitives\":[{prim}]}}"
        ));
    }
    let mut nodes: Vec<String> = Vec::new();
    // Nodes that are another's child (the inner half of a sheared instance).
    let mut inner: Vec<usize> = Vec::new();
    for (b, p) in protos.iter().enumerate() {
        let n = (counts[b + 1] - counts[b]) as u64;
        if n == 0 {
            continue;
        }
        let vec = |doc: &mut Doc, kind: &str, size: u64| {
            doc.accessor(
                n * size,
                None,
                format!("\"componentType\":{FLOAT},\"count\":{n},\"type\":\"{kind}\""),
            )
        };
        let (t, r, s) = (
            vec(&mut doc, "VEC3", 12),
            vec(&mut doc, "VEC4", 16),
            vec(&mut doc, "VEC3", 12),
        );
        nodes.push(format!(
            "{{\"name\":\"{}_instances\",\"mesh\":{b},\"extensions\":{{\"EXT_mesh_gpu_instancing\":{{\"attributes\":{{\"TRANSLATION\":{t},\"ROTATION\":{r},\"SCALE\":{s}}}}}}}}}",
            p.name
        ));
    }
    for &i in &sheared {
        let inst = &ex.built.instances[i as usize];
        let a = relative(inst);
        let (u, sigma, v) = a.rotation_scale_rotation();
        let child = nodes.len() + 1;
        inner.push(child);
        nodes.push(format!(
            "{{\"name\":\"instance_{i}\",\"translation\":[{}],\"rotation\":[{}],\"scale\":[{}],\"children\":[{child}]}}",
            vec3(a.translation),
            quat(u),
            vec3(sigma)
        ));
        nodes.push(format!(
            "{{\"rotation\":[{}],\"mesh\":{}}}",
            quat(v),
            inst.blas()
        ));
    }
    for k in 0..shapes.len() {
        nodes.push(format!(
            "{{\"name\":\"shape_{k}\",\"mesh\":{}}}",
            protos.len() + k
        ));
    }
    let (camera, lights) = camera_and_lights(ex, &mut nodes);
    let mut root_children: Vec<String> = Vec::new();
    let mut inner = inner.into_iter().peekable();
    for k in 0..nodes.len() {
        if inner.next_if_eq(&k).is_none() {
            root_children.push(k.to_string());
        }
    }
    nodes.push(format!(
        "{{\"name\":\"sylva_scene\",\"translation\":[{}],\"children\":[{}]}}",
        vec3(ex.built.origin),
        root_children.join(",")
    ));
    let mut images = Images::default();
    let materials: Vec<String> = ex
        .built
        .materials
        .iter()
        .enumerate()
        .map(|(m, mat)| material(ex, &ex.material_names[m], mat, &maps[m], &mut images))
        .collect();
    // --- The JSON ---
    let bin_name = format!("{}.bin", ex.stem);
    let notes = ex.unmapped();
    let mut json = String::new();
    let _ = write!(
        json,
        "{{\"asset\":{{\"version\":\"2.0\",\"generator\":\"sylva {}\"",
        env!("CARGO_PKG_VERSION")
    );
    if !notes.is_empty() {
        let list: Vec<String> = notes.iter().map(|n| json_string(n)).collect();
        let _ = write!(
            json,
            ",\"extras\":{{\"no_gltf_equivalent\":[{}]}}",
            list.join(",")
        );
    }
    let mut used = vec!["\"EXT_mesh_gpu_instancing\""];
    let has = |f: fn(&Material) -> bool| ex.built.materials.iter().any(f);
    if !lights.is_empty() {
        used.push("\"KHR_lights_punctual\"");
    }
    if has(|m| matches!(m, Material::Dielectric(_))) {
        used.extend(["\"KHR_materials_transmission\"", "\"KHR_materials_ior\""]);
    }
    if has(|m| matches!(m, Material::Emissive(_))) {
        used.push("\"KHR_materials_emissive_strength\"");
    }
    let _ = write!(
        json,
        "}},\"extensionsUsed\":[{}],\"extensionsRequired\":[\"EXT_mesh_gpu_instancing\"]",
        used.join(",")
    );
    let _ = write!(
        json,
        ",\"scene\":0,\"scenes\":[{{\"nodes\":[{}]}}]",
        nodes.len() - 1
    );
    for (key, items) in [
        ("nodes", &nodes),
        ("meshes", &meshes),
        ("materials", &materials),
        ("images", &images.images),
        ("samplers", &images.samplers),
        ("textures", &images.textures),
    ] {
        if items.is_empty() && key != "materials" {
            continue;
        }
        let _ = write!(json, ",\"{key}\":[{}]", items.join(",\n"));
    }
    let _ = write!(json, ",\"cameras\":[{camera}]");
    if !lights.is_empty() {
        let _ = write!(
            json,
            ",\"extensions\":{{\"KHR_lights_punctual\":{{\"lights\":[{}]}}}}",
            lights.join(",")
        );
    }
    let _ = write!(
        json,
        ",\"buffers\":[{{\"uri\":\"{bin_name}\",\"byteLength\":{}}}]",
        doc.bytes
    );
    let _ = write!(json, ",\"bufferViews\":[{}]", doc.views.join(",\n"));
    let _ = writeln!(json, ",\"accessors\":[{}]}}", doc.accessors.join(",\n"));
    let main = ex.write_file(&ex.main_path(Format::Gltf), |w| {
        w.write_all(json.as_bytes())
    })?;
    // --- The buffer, in layout order ---
    let bin = ex.write_file(&ex.dir.join(&bin_name), |w| {
        for &(mesh, tangents) in &parts {
            write_part(w, mesh, tangents)?;
        }
        let total = order.len() as u64;
        let mut done = 0u64;
        for b in 0..n_blas {
            let ids = &order[counts[b]..counts[b + 1]];
            for attr in 0..3 {
                for &i in ids {
                    let a = relative(&ex.built.instances[i as usize]);
                    let (t, r, s) = a.trs().unwrap_or_default();
                    match attr {
                        0 => put(w, &t.as_vec3().to_array())?,
                        1 => put(w, &r.as_quat().to_array())?,
                        _ => put(w, &s.as_vec3().to_array())?,
                    }
                }
            }
            done += ids.len() as u64;
            progress(done, total);
        }
        Ok(())
    })?;
    report.files.insert(0, main);
    report.files.insert(1, bin);
    Ok(report)
}

/// An instance's object-to-world map relative to the root node (the
/// camera's position).
fn relative(inst: &crate::accel::Instance) -> Affine {
    Affine::from_instance(inst, DVec3::ZERO)
}

fn put(w: &mut impl Write, v: &[f32]) -> std::io::Result<()> {
    for x in v {
        w.write_all(&x.to_le_bytes())?;
    }
    Ok(())
}

/// A primitive's accessors (positions with their bounds, normals, UVs,
/// indices), in the order [`write_part`] writes them.
fn primitive(doc: &mut Doc, mesh: &Mesh, material: u32, tangents: bool) -> String {
    let nv = mesh.positions.len() as u64;
    let (lo, hi) = mesh.bounds().unwrap_or((Vec3::ZERO, Vec3::ZERO));
    let pos = doc.accessor(
        nv * 12,
        Some(ARRAY_BUFFER),
        format!(
            "\"componentType\":{FLOAT},\"count\":{nv},\"type\":\"VEC3\",\"min\":[{}],\"max\":[{}]",
            vec3(lo.as_dvec3()),
            vec3(hi.as_dvec3())
        ),
    );
    let mut attrs = format!("\"POSITION\":{pos}");
    if mesh.has_normals() {
        let n = doc.accessor(
            nv * 12,
            Some(ARRAY_BUFFER),
            format!("\"componentType\":{FLOAT},\"count\":{nv},\"type\":\"VEC3\""),
        );
        let _ = write!(attrs, ",\"NORMAL\":{n}");
    }
    if mesh.has_uvs() {
        let t = doc.accessor(
            nv * 8,
            Some(ARRAY_BUFFER),
            format!("\"componentType\":{FLOAT},\"count\":{nv},\"type\":\"VEC2\""),
        );
        let _ = write!(attrs, ",\"TEXCOORD_0\":{t}");
    }
    if has_tangents(mesh, tangents) {
        let t = doc.accessor(
            nv * 16,
            Some(ARRAY_BUFFER),
            format!("\"componentType\":{FLOAT},\"count\":{nv},\"type\":\"VEC4\""),
        );
        let _ = write!(attrs, ",\"TANGENT\":{t}");
    }
    let ni = mesh.triangles.len() as u64 * 3;
    let idx = doc.accessor(
        ni * 4,
        Some(ELEMENT_ARRAY_BUFFER),
        format!("\"componentType\":{UNSIGNED_INT},\"count\":{ni},\"type\":\"SCALAR\""),
    );
    format!("{{\"attributes\":{{{attrs}}},\"indices\":{idx},\"material\":{material}}}")
}

/// Whether a primitive of `mesh` carries tangents (glTF's need normals
/// and texture coordinates).
fn has_tangents(mesh: &Mesh, wanted: bool) -> bool {
    wanted && mesh.has_normals() && mesh.has_uvs()
}

/// A mesh's bytes: positions, normals (unit length, as glTF requires),
/// UVs (v flipped: glTF's origin is the image's top left), tangents
/// (MikkTSpace over the flipped UVs) when asked, indices.
fn write_part(w: &mut impl Write, mesh: &Mesh, tangents: bool) -> std::io::Result<()> {
    for p in &mesh.positions {
        put(w, &p.to_array())?;
    }
    if mesh.has_normals() {
        for n in &mesh.normals {
            put(w, &n.normalize_or(Vec3::Y).to_array())?;
        }
    }
    if mesh.has_uvs() {
        for t in &mesh.uvs {
            put(w, &Vec2::new(t.x, 1.0 - t.y).to_array())?;
        }
    }
    if has_tangents(mesh, tangents) {
        let mut flipped = mesh.clone();
        for t in &mut flipped.uvs {
            t.y = 1.0 - t.y;
        }
        for t in crate::geometry::tangent::vertex_tangents(&flipped) {
            put(w, &t.to_array())?;
        }
    }
    for t in &mesh.triangles {
        for i in t {
            w.write_all(&i.to_le_bytes())?;
        }
    }
    Ok(())
}

/// An analytic shape as a mesh relative to the root node at `origin`
/// (spheres as 64 x 32 latitude-longitude triangles).
fn shape_mesh(shape: &Shape, origin: DVec3) -> Mesh {
    let rel = |p: DVec3| (p - origin).as_vec3();
    if let Shape::Sphere { center, radius } = *shape {
        let (nu, nv) = (64u32, 32u32);
        let mut m = Mesh::default();
        for j in 0..=nv {
            for i in 0..=nu {
                let (theta, phi) = (
                    std::f64::consts::PI * j as f64 / nv as f64,
                    std::f64::consts::TAU * i as f64 / nu as f64,
                );
                let n = DVec3::new(
                    theta.sin() * phi.cos(),
                    theta.cos(),
                    -theta.sin() * phi.sin(),
                );
                m.positions.push(rel(center + n * radius));
                m.normals.push(n.as_vec3());
            }
        }
        let at = |i: u32, j: u32| j * (nu + 1) + i;
        for j in 0..nv {
            for i in 0..nu {
                let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                if j > 0 {
                    m.triangles.push([a, d, b]);
                }
                if j + 1 < nv {
                    m.triangles.push([b, d, c]);
                }
            }
        }
        return m;
    }
    let (points, triangles) = shape.triangles().unwrap_or_default();
    Mesh {
        positions: points.into_iter().map(rel).collect(),
        triangles,
        ..Mesh::default()
    }
}

/// The camera node and the lights' nodes (appended to `nodes`); returns
/// the camera object and the light objects.
fn camera_and_lights(ex: &Export, nodes: &mut Vec<String>) -> (String, Vec<String>) {
    let c = ex.camera();
    let aspect = ex.width as f64 / ex.height as f64;
    let camera = format!(
        "{{\"type\":\"perspective\",\"perspective\":{{\"yfov\":{},\"aspectRatio\":{},\"znear\":0.01}}}}",
        num(c.fov_y.to_radians()),
        num(aspect)
    );
    let rot = glam::DQuat::from_mat3(&c.rotation_looking_down_neg_z());
    nodes.push(format!(
        "{{\"name\":\"camera\",\"camera\":0,\"translation\":[{}],\"rotation\":[{}]}}",
        vec3(c.position - ex.built.origin),
        quat(rot)
    ));
    if c.aperture > 0.0 {
        ex.unmapped_note("camera aperture (depth of field): glTF cameras are pinholes".into());
    }
    let mut lights = Vec::new();
    if let Some((dir, e, _)) = ex.sun() {
        // A directional light shines along its node's -z.
        let to = dir.as_dvec3();
        let back = to;
        let up = if back.y.abs() < 0.99 {
            DVec3::Y
        } else {
            DVec3::X
        };
        let right = up.cross(back).normalize();
        let r = glam::DQuat::from_mat3(&glam::DMat3::from_cols(right, back.cross(right), back));
        let (color, intensity) = color_intensity(e);
        lights.push(format!(
            "{{\"name\":\"sun\",\"type\":\"directional\",\"color\":[{color}],\"intensity\":{intensity}}}"
        ));
        nodes.push(format!(
            "{{\"name\":\"sun\",\"rotation\":[{}],\"extensions\":{{\"KHR_lights_punctual\":{{\"light\":{}}}}}}}",
            quat(r),
            lights.len() - 1
        ));
        ex.unmapped_note(
            "light units: glTF's lux and candela hold Sylva's W/m^2 and W/sr values".into(),
        );
    }
    for (p, i) in ex.point_lights() {
        let (color, intensity) = color_intensity(i);
        lights.push(format!(
            "{{\"type\":\"point\",\"color\":[{color}],\"intensity\":{intensity}}}"
        ));
        nodes.push(format!(
            "{{\"translation\":[{}],\"extensions\":{{\"KHR_lights_punctual\":{{\"light\":{}}}}}}}",
            vec3(p - ex.built.origin),
            lights.len() - 1
        ));
    }
    if ex.sky().is_some() {
        ex.unmapped_note("sky: glTF has no environment light".into());
    }
    (camera, lights)
}

/// An RGB power as a colour with a largest channel of 1 and an intensity.
fn color_intensity(c: Vec3) -> (String, String) {
    let m = c.max_element();
    if m <= 0.0 {
        return ("1,1,1".into(), "0".into());
    }
    let k = c / m;
    (
        format!(
            "{},{},{}",
            num32(k.x as f64),
            num32(k.y as f64),
            num32(k.z as f64)
        ),
        num32(m as f64),
    )
}

fn vec3(v: DVec3) -> String {
    triple(v, ",", false)
}

fn quat(q: glam::DQuat) -> String {
    format!("{},{},{},{}", num(q.x), num(q.y), num(q.z), num(q.w))
}

/// The `images`, `samplers` and `textures` arrays, each entry once.
#[derive(Default)]
struct Images {
    images: Vec<String>,
    samplers: Vec<String>,
    textures: Vec<String>,
    uris: Vec<String>,
}

impl Images {
    /// The index of the texture reading `t`.
    fn texture(&mut self, t: &TextureFile) -> usize {
        let wrap = match t.wrap {
            Wrap::Repeat => 10497,
            Wrap::Clamp => 33071,
        };
        let image = index_of(&mut self.images, &mut self.uris, &t.path, || {
            format!("{{\"uri\":{}}}", json_string(&t.path))
        });
        let sampler =
            format!("{{\"magFilter\":9729,\"minFilter\":9987,\"wrapS\":{wrap},\"wrapT\":{wrap}}}");
        let sampler = match self.samplers.iter().position(|s| *s == sampler) {
            Some(k) => k,
            None => {
                self.samplers.push(sampler);
                self.samplers.len() - 1
            }
        };
        let texture = format!("{{\"source\":{image},\"sampler\":{sampler}}}");
        match self.textures.iter().position(|s| *s == texture) {
            Some(k) => k,
            None => {
                self.textures.push(texture);
                self.textures.len() - 1
            }
        }
    }
}

/// The index of `key` in `keys` (its entry in `items` made when new).
fn index_of(
    items: &mut Vec<String>,
    keys: &mut Vec<String>,
    key: &str,
    make: impl FnOnce() -> String,
) -> usize {
    match keys.iter().position(|k| k == key) {
        Some(k) => k,
        None => {
            keys.push(key.to_string());
            items.push(make());
            items.len() - 1
        }
    }
}

/// A material as a glTF material object: a textured colour is the
/// `baseColorTexture` (factor 1), a normal map the `normalTexture`, a
/// cut-out reading the colour texture's alpha `alphaMode` `MASK`.
fn material(
    ex: &Export,
    name: &str,
    m: &Material,
    maps: &MaterialMaps,
    images: &mut Images,
) -> String {
    let (base, metallic, roughness) = metallic_roughness(ex, name, m, "core glTF");
    for f in &maps.others {
        ex.unmapped_note(format!(
            "material \"{name}\": texture on {f:?} has no glTF slot here; written as 0"
        ));
    }
    let (factor, texture) = match &maps.color {
        Some(t) => {
            if t.linear() {
                ex.unmapped_note(format!(
                    "material \"{name}\": linear colour texture: glTF base colours are sRGB; written as is"
                ));
            }
            (
                Vec3::ONE,
                format!(",\"baseColorTexture\":{{\"index\":{}}}", images.texture(t)),
            )
        }
        None => (base.clamp(Vec3::ZERO, Vec3::ONE), String::new()),
    };
    let mut body = format!(
        "\"pbrMetallicRoughness\":{{\"baseColorFactor\":[{},1]{texture},\"metallicFactor\":{},\"roughnessFactor\":{}}}",
        color(factor, ","),
        num32(metallic as f64),
        num32(roughness.clamp(0.0, 1.0) as f64)
    );
    if let Some(n) = &maps.normal {
        let _ = write!(
            body,
            ",\"normalTexture\":{{\"index\":{}}}",
            images.texture(n)
        );
    }
    match &maps.alpha {
        Some(a) if a.in_color => {
            let _ = write!(
                body,
                ",\"alphaMode\":\"MASK\",\"alphaCutoff\":{}",
                num32(a.threshold as f64)
            );
        }
        Some(_) => ex.unmapped_note(format!(
            "material \"{name}\": alpha cut-out from a file other than the colour texture's alpha: glTF reads alpha from the base colour only; dropped"
        )),
        None => {}
    }
    match m {
        Material::Dielectric(d) => {
            let _ = write!(
                body,
                ",\"extensions\":{{\"KHR_materials_transmission\":{{\"transmissionFactor\":1}},\"KHR_materials_ior\":{{\"ior\":{}}}}}",
                num32(d.ior as f64)
            );
        }
        Material::Emissive(e) => {
            let s = e.radiance.max_element().max(0.0);
            let k = if s > 0.0 { e.radiance / s } else { Vec3::ZERO };
            let _ = write!(
                body,
                ",\"emissiveFactor\":[{}],\"extensions\":{{\"KHR_materials_emissive_strength\":{{\"emissiveStrength\":{}}}}}",
                color(k, ","),
                num32(s as f64)
            );
        }
        _ => {}
    }
    format!("{{\"name\":\"{name}\",\"doubleSided\":true,{body}}}")
}

/// A JSON string literal.
fn json_string(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 => {
                let _ = write!(out, "\\u{:04x}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}
