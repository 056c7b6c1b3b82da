//! USD text (`.usda`): one `UsdGeomPointInstancer` whose prototypes (one
//! `Xform` per prototype level, a `Mesh` per material, under the instancer
//! so that they are drawn only through it) are placed by `protoIndices`,
//! `positions`, `orientations` (half-precision quaternions, as every USD
//! reader knows them) with `orientationsf` beside them (full precision,
//! preferred by USD 25.5 and later) and `scales`. An instance with shear,
//! which those arrays cannot hold, is an instanceable `Xform` referencing
//! its prototype with a full `xformOp:transform` matrix. Everything sits
//! under `/World`, translated to the camera's position in the file (a
//! double), the arrays (floats) relative to it. `UsdPreviewSurface`
//! materials (a textured colour, normal map or cut-out a `UsdUVTexture`
//! over the `st` primvar, the cut-out as `opacity` with
//! `opacityThreshold`), a `Camera`, a `DistantLight` sun and a `DomeLight` sky (a
//! constant colour, or a lat-long EXR that Sylva bakes from its own sky,
//! image centre toward -z, +y up), spheres as `Sphere`, boxes as `Cube`,
//! quads and the ground as meshes. Stage metadata: `upAxis = "Y"`,
//! `metersPerUnit = 1`.

use super::texture::{self, MaterialMaps, TextureFile};
use super::{
    Affine, Export, ExportError, ExportReport, Format, Progress, Shape, color, metallic_roughness,
    num, num32, triple,
};
use crate::geometry::Mesh;
use crate::render::material::Material;
use crate::render::sky::Sky;
use crate::render::texture::Wrap;
use glam::{DMat3, DVec3, Vec3};
use std::io::Write;

pub fn write(ex: &Export, progress: Progress) -> Result<ExportReport, ExportError> {
    let mut report = ExportReport::default();
    let names = ex.prototype_names();
    let sky_file = ex.baked_sky(&mut report, "sky_latlong", false, |u, v| {
        crate::render::sky::dir_from_uv(glam::Vec2::new(u as f32, v as f32)).as_dvec3()
    })?;
    let maps = texture::write(ex, &mut report)?;
    let origin = ex.built.origin;
    let relative = |inst: &crate::accel::Instance| Affine::from_instance(inst, DVec3::ZERO);
    let main = ex.write_file(&ex.main_path(Format::Usd), |w| {
        let mut head = Vec::new();
        write_looks(ex, &mut head, &maps)?;
        write_camera_and_lights(ex, &mut head, sky_file.as_deref())?;
        write_shapes(ex, &mut head)?;
        let notes = ex.unmapped();
        writeln!(w, "#usda 1.0\n(")?;
        let mut doc = format!("Exported by sylva from {}", ex.scene.path.display());
        for n in &notes {
            doc.push_str(&format!("\nNo USD equivalent: {n}"));
        }
        writeln!(w, "    doc = {}", usd_string(&doc))?;
        writeln!(
            w,
            "    defaultPrim = \"World\"\n    metersPerUnit = 1\n    upAxis = \"Y\"\n)\n"
        )?;
        writeln!(w, "def Xform \"World\"\n{{")?;
        writeln!(
            w,
            "    double3 xformOp:translate = ({})\n    uniform token[] xformOpOrder = [\"xformOp:translate\"]\n",
            tuple(origin)
        )?;
        w.write_all(&head)?;
        // --- The instancer: its arrays in one pass each ---
        writeln!(w, "    def PointInstancer \"Instances\"\n    {{")?;
        let targets: Vec<String> = names
            .iter()
            .map(|n| format!("</World/Instances/Prototypes/{n}>"))
            .collect();
        writeln!(w, "        rel prototypes = [{}]", targets.join(", "))?;
        let total = ex.built.instances.len() as u64;
        let array = |w: &mut std::io::BufWriter<std::fs::File>,
                     decl: &str,
                     item: &dyn Fn(&crate::accel::Instance, &Affine) -> Option<String>|
         -> std::io::Result<()> {
            write!(w, "        {decl} = [")?;
            let mut first = true;
            for inst in &ex.built.instances {
                let a = relative(inst);
                if let Some(s) = item(inst, &a) {
                    if !first {
                        w.write_all(b", ")?;
                    }
                    first = false;
                    w.write_all(s.as_bytes())?;
                }
            }
            writeln!(w, "]")
        };
        array(w, "int[] protoIndices", &|inst, a| {
            a.trs().map(|_| inst.blas().to_string())
        })?;
        progress(total / 5, total);
        array(w, "point3f[] positions", &|_, a| {
            a.trs().map(|(t, _, _)| format!("({})", tuple32(t)))
        })?;
        progress(2 * total / 5, total);
        array(w, "quath[] orientations", &|_, a| {
            a.trs().map(|(_, q, _)| {
                format!("({}, {}, {}, {})", half(q.w), half(q.x), half(q.y), half(q.z))
            })
        })?;
        progress(3 * total / 5, total);
        array(w, "quatf[] orientationsf", &|_, a| {
            a.trs().map(|(_, q, _)| {
                format!(
                    "({}, {}, {}, {})",
                    num32(q.w),
                    num32(q.x),
                    num32(q.y),
                    num32(q.z)
                )
            })
        })?;
        progress(4 * total / 5, total);
        array(w, "float3[] scales", &|_, a| {
            a.trs().map(|(_, _, s)| format!("({})", tuple32(s)))
        })?;
        writeln!(w, "\n        def Scope \"Prototypes\"\n        {{")?;
        for (b, name) in names.iter().enumerate() {
            let proto = ex.prototype(b, name);
            writeln!(w, "            def Xform \"{name}\"\n            {{")?;
            for (m, mesh) in &proto.parts {
                let mname = &ex.material_names[*m as usize];
                write_mesh(w, "                ", mname, mesh, mname)?;
            }
            writeln!(w, "            }}")?;
        }
        writeln!(w, "        }}\n    }}")?;
        // --- Instances with shear: a matrix each ---
        writeln!(w, "\n    def Scope \"ShearedInstances\"\n    {{")?;
        for (i, inst) in ex.built.instances.iter().enumerate() {
            let a = relative(inst);
            if a.trs().is_some() {
                continue;
            }
            writeln!(
                w,
                "        def Xform \"instance_{i}\" (\n            instanceable = true\n            references = </World/Instances/Prototypes/{}>\n        )\n        {{\n            matrix4d xformOp:transform = {}\n            uniform token[] xformOpOrder = [\"xformOp:transform\"]\n        }}",
                names[inst.blas() as usize],
                matrix(a.linear, a.translation)
            )?;
        }
        progress(total, total);
        writeln!(w, "    }}\n}}")
    })?;
    report.files.insert(0, main);
    Ok(report)
}

/// A USD matrix (row vectors: the linear map's columns as rows, the
/// translation last).
fn matrix(m: DMat3, t: DVec3) -> String {
    let c = [m.x_axis, m.y_axis, m.z_axis];
    format!(
        "( ({}, 0), ({}, 0), ({}, 0), ({}, 1) )",
        tuple(c[0]),
        tuple(c[1]),
        tuple(c[2]),
        tuple(t)
    )
}

fn tuple(v: DVec3) -> String {
    triple(v, ", ", false)
}

fn tuple32(v: DVec3) -> String {
    triple(v, ", ", true)
}

fn rgb(c: Vec3) -> String {
    format!("({})", color(c, ", "))
}

/// A quaternion component rounded as USD's `half` holds it (11 bits of
/// mantissa), printed short.
fn half(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return "0".into();
    }
    let e = x.abs().log2().floor();
    let step = (e - 10.0).exp2();
    let r = (x / step).round() * step;
    format!("{}", r as f32)
}

/// A USD string literal (triple-quoted when it spans lines).
fn usd_string(s: &str) -> String {
    let escaped = s.replace('\\', "\\\\").replace('"', "\\\"");
    if escaped.contains('\n') {
        format!("\"\"\"{escaped}\"\"\"")
    } else {
        format!("\"{escaped}\"")
    }
}

/// A `Mesh` prim of triangles (vertex normals and `st` when present),
/// bound to material `material`.
fn write_mesh(
    w: &mut impl Write,
    indent: &str,
    name: &str,
    mesh: &Mesh,
    material: &str,
) -> std::io::Result<()> {
    writeln!(
        w,
        "{indent}def Mesh \"{name}\" (\n{indent}    prepend apiSchemas = [\"MaterialBindingAPI\"]\n{indent})\n{indent}{{"
    )?;
    let i = format!("{indent}    ");
    let (lo, hi) = mesh.bounds().unwrap_or((Vec3::ZERO, Vec3::ZERO));
    writeln!(
        w,
        "{i}float3[] extent = [({}), ({})]",
        tuple32(lo.as_dvec3()),
        tuple32(hi.as_dvec3())
    )?;
    write!(w, "{i}int[] faceVertexCounts = [")?;
    for k in 0..mesh.triangles.len() {
        w.write_all(if k == 0 { b"3" } else { b", 3" })?;
    }
    writeln!(w, "]")?;
    write!(w, "{i}int[] faceVertexIndices = [")?;
    for (k, t) in mesh.triangles.iter().enumerate() {
        if k > 0 {
            w.write_all(b", ")?;
        }
        write!(w, "{}, {}, {}", t[0], t[1], t[2])?;
    }
    writeln!(w, "]")?;
    let vec3s = |w: &mut dyn Write, decl: &str, v: &[Vec3], extra: &str| -> std::io::Result<()> {
        write!(w, "{i}{decl} = [")?;
        for (k, p) in v.iter().enumerate() {
            if k > 0 {
                w.write_all(b", ")?;
            }
            write!(w, "({})", tuple32(p.as_dvec3()))?;
        }
        writeln!(w, "]{extra}")
    };
    vec3s(w, "point3f[] points", &mesh.positions, "")?;
    if mesh.has_normals() {
        vec3s(
            w,
            "normal3f[] normals",
            &mesh.normals,
            &format!(" (\n{i}    interpolation = \"vertex\"\n{i})"),
        )?;
    }
    if mesh.has_uvs() {
        write!(w, "{i}texCoord2f[] primvars:st = [")?;
        for (k, t) in mesh.uvs.iter().enumerate() {
            if k > 0 {
                w.write_all(b", ")?;
            }
            write!(w, "({}, {})", num32(t.x as f64), num32(t.y as f64))?;
        }
        writeln!(w, "] (\n{i}    interpolation = \"vertex\"\n{i})")?;
    }
    writeln!(
        w,
        "{i}uniform bool doubleSided = 1\n{i}uniform token subdivisionScheme = \"none\"\n{i}rel material:binding = </World/Looks/{material}>\n{indent}}}"
    )
}

/// Every material as a `Material` with a `UsdPreviewSurface`, its
/// textures `UsdUVTexture` shaders reading the `st` primvar.
fn write_looks(ex: &Export, w: &mut Vec<u8>, maps: &[MaterialMaps]) -> std::io::Result<()> {
    writeln!(w, "    def Scope \"Looks\"\n    {{")?;
    for (m, mat) in ex.built.materials.iter().enumerate() {
        let name = &ex.material_names[m];
        let look = format!("/World/Looks/{name}");
        writeln!(
            w,
            "        def Material \"{name}\"\n        {{\n            token outputs:surface.connect = <{look}/Surface.outputs:surface>\n            def Shader \"Surface\"\n            {{\n                uniform token info:id = \"UsdPreviewSurface\""
        )?;
        let maps = &maps[m];
        for f in &maps.others {
            ex.unmapped_note(format!(
                "material \"{name}\": texture on {f:?} has no UsdPreviewSurface slot here; written as 0"
            ));
        }
        for (input, value) in inputs(ex, name, mat) {
            if maps.color.is_some() && input == "color3f inputs:diffuseColor" {
                continue;
            }
            writeln!(w, "                {input} = {value}")?;
        }
        let connect = |w: &mut Vec<u8>, input: &str, output: &str| {
            writeln!(w, "                {input}.connect = <{look}/{output}>")
        };
        if maps.color.is_some() {
            connect(w, "color3f inputs:diffuseColor", "Color.outputs:rgb")?;
        }
        if maps.normal.is_some() {
            connect(w, "normal3f inputs:normal", "Normal.outputs:rgb")?;
        }
        if let Some(a) = &maps.alpha {
            let channel = if a.source.has_alpha { "a" } else { "r" };
            connect(
                w,
                "float inputs:opacity",
                &format!("Alpha.outputs:{channel}"),
            )?;
            writeln!(
                w,
                "                float inputs:opacityThreshold = {}",
                num32(a.threshold as f64)
            )?;
        }
        writeln!(w, "                token outputs:surface\n            }}")?;
        if !maps.is_empty() {
            writeln!(
                w,
                "            def Shader \"St\"\n            {{\n                uniform token info:id = \"UsdPrimvarReader_float2\"\n                string inputs:varname = \"st\"\n                float2 outputs:result\n            }}"
            )?;
        }
        let st = format!("{look}/St.outputs:result");
        if let Some(t) = &maps.color {
            uv_texture(w, "Color", t, &st, "float3 outputs:rgb", "")?;
        }
        if let Some(t) = &maps.normal {
            // Normals are stored as (n + 1) / 2.
            let remap = "                float4 inputs:scale = (2, 2, 2, 1)\n                float4 inputs:bias = (-1, -1, -1, 0)\n";
            uv_texture(w, "Normal", t, &st, "float3 outputs:rgb", remap)?;
        }
        if let Some(a) = &maps.alpha {
            let out = if a.source.has_alpha {
                "float outputs:a"
            } else {
                "float outputs:r"
            };
            uv_texture(w, "Alpha", &a.source, &st, out, "")?;
        }
        writeln!(w, "        }}")?;
    }
    writeln!(w, "    }}\n")
}

/// A `UsdUVTexture` shader prim named `name` reading `t` at `st`.
fn uv_texture(
    w: &mut Vec<u8>,
    name: &str,
    t: &TextureFile,
    st: &str,
    output: &str,
    extra: &str,
) -> std::io::Result<()> {
    let wrap = match t.wrap {
        Wrap::Repeat => "repeat",
        Wrap::Clamp => "clamp",
    };
    // A cut-out reads data (its alpha, or its first channel as stored).
    let space = if t.linear() || name == "Alpha" {
        "raw"
    } else {
        "sRGB"
    };
    writeln!(
        w,
        "            def Shader \"{name}\"\n            {{\n                uniform token info:id = \"UsdUVTexture\"\n                asset inputs:file = @./{}@\n                float2 inputs:st.connect = <{st}>\n                token inputs:wrapS = \"{wrap}\"\n                token inputs:wrapT = \"{wrap}\"\n                token inputs:sourceColorSpace = \"{space}\"\n{extra}                {output}\n            }}",
        t.path
    )
}

/// A material's UsdPreviewSurface inputs.
fn inputs(ex: &Export, name: &str, m: &Material) -> Vec<(&'static str, String)> {
    let f = |x: f32| num32(x as f64);
    let (base, metallic, roughness) = metallic_roughness(ex, name, m, "UsdPreviewSurface");
    let mut v = vec![
        ("color3f inputs:diffuseColor", rgb(base)),
        ("float inputs:roughness", f(roughness.clamp(0.0, 1.0))),
        ("float inputs:metallic", f(metallic)),
    ];
    match m {
        Material::Phong(p) => {
            v.push(("int inputs:useSpecularWorkflow", "1".into()));
            v.push((
                "color3f inputs:specularColor",
                rgb(p.coeffs().ks * p.scale()),
            ));
        }
        Material::Dielectric(d) => {
            v.push(("float inputs:opacity", "0".into()));
            v.push(("float inputs:ior", f(d.ior)));
        }
        Material::Emissive(e) => v.push(("color3f inputs:emissiveColor", rgb(e.radiance))),
        _ => {}
    }
    v
}

/// The camera, the sun, point lights and the sky.
fn write_camera_and_lights(
    ex: &Export,
    w: &mut Vec<u8>,
    sky_file: Option<&str>,
) -> std::io::Result<()> {
    let origin = ex.built.origin;
    let c = ex.camera();
    let aspect = ex.width as f64 / ex.height as f64;
    let vertical = 24.0;
    let focal = vertical / (2.0 * (c.fov_y.to_radians() * 0.5).tan());
    writeln!(
        w,
        "    def Camera \"Camera\"\n    {{\n        matrix4d xformOp:transform = {}\n        uniform token[] xformOpOrder = [\"xformOp:transform\"]",
        matrix(c.rotation_looking_down_neg_z(), c.position - origin)
    )?;
    writeln!(
        w,
        "        float focalLength = {}\n        float horizontalAperture = {}\n        float verticalAperture = {}\n        float2 clippingRange = (0.01, 10000000)",
        num32(focal),
        num32(vertical * aspect),
        num32(vertical)
    )?;
    if c.aperture > 0.0 {
        // f-number = focal length / lens diameter, both in the camera's units.
        let f_stop = focal / (2.0 * c.aperture * 10.0);
        writeln!(
            w,
            "        float fStop = {}\n        float focusDistance = {}",
            num32(f_stop),
            num32(c.focus_distance)
        )?;
    }
    writeln!(w, "    }}\n")?;
    if let Some((dir, e, diameter)) = ex.sun() {
        // A DistantLight shines along its -z.
        let back = dir.as_dvec3();
        let up = if back.y.abs() < 0.99 {
            DVec3::Y
        } else {
            DVec3::X
        };
        let right = up.cross(back).normalize();
        let m = DMat3::from_cols(right, back.cross(right), back);
        let k = e.max_element().max(1e-30);
        writeln!(
            w,
            "    def DistantLight \"Sun\"\n    {{\n        matrix4d xformOp:transform = {}\n        uniform token[] xformOpOrder = [\"xformOp:transform\"]\n        float inputs:angle = {}\n        color3f inputs:color = {}\n        float inputs:intensity = {}\n    }}\n",
            matrix(m, DVec3::ZERO),
            num32(diameter as f64),
            rgb(e / k),
            num32(k as f64)
        )?;
        ex.unmapped_note(
            "light units: UsdLux intensities hold Sylva's W/m^2, W/sr and radiance values".into(),
        );
    }
    for (k, (p, i)) in ex.point_lights().into_iter().enumerate() {
        let s = i.max_element().max(1e-30);
        writeln!(
            w,
            "    def SphereLight \"PointLight_{k}\"\n    {{\n        double3 xformOp:translate = ({})\n        uniform token[] xformOpOrder = [\"xformOp:translate\"]\n        float inputs:radius = 0\n        bool treatAsPoint = 1\n        color3f inputs:color = {}\n        float inputs:intensity = {}\n    }}\n",
            tuple(p - origin),
            rgb(i / s),
            num32(s as f64)
        )?;
    }
    match (ex.sky(), sky_file) {
        (Some(Sky::Constant(s)), _) => {
            let k = s.radiance.max_element().max(1e-30);
            writeln!(
                w,
                "    def DomeLight \"Sky\"\n    {{\n        color3f inputs:color = {}\n        float inputs:intensity = {}\n    }}\n",
                rgb(s.radiance / k),
                num32(k as f64)
            )?
        }
        (Some(_), Some(file)) => writeln!(
            w,
            "    def DomeLight \"Sky\"\n    {{\n        asset inputs:texture:file = @{file}@\n        token inputs:texture:format = \"latlong\"\n    }}\n"
        )?,
        _ => {}
    }
    Ok(())
}

/// Spheres, boxes, quads and the ground.
fn write_shapes(ex: &Export, w: &mut Vec<u8>) -> std::io::Result<()> {
    let origin = ex.built.origin;
    writeln!(w, "    def Scope \"Shapes\"\n    {{")?;
    for (k, (shape, m)) in ex.shapes().enumerate() {
        let mat = &ex.material_names[m as usize];
        let binding = "(\n            prepend apiSchemas = [\"MaterialBindingAPI\"]\n        )";
        match shape {
            Shape::Sphere { center, radius } => writeln!(
                w,
                "        def Sphere \"shape_{k}\" {binding}\n        {{\n            double radius = {}\n            double3 xformOp:translate = ({})\n            uniform token[] xformOpOrder = [\"xformOp:translate\"]\n            rel material:binding = </World/Looks/{mat}>\n        }}",
                num(radius),
                tuple(center - origin)
            )?,
            Shape::Box { min, max } => writeln!(
                w,
                "        def Cube \"shape_{k}\" {binding}\n        {{\n            double size = 1\n            double3 xformOp:translate = ({})\n            float3 xformOp:scale = ({})\n            uniform token[] xformOpOrder = [\"xformOp:translate\", \"xformOp:scale\"]\n            rel material:binding = </World/Looks/{mat}>\n        }}",
                tuple((min + max) * 0.5 - origin),
                tuple32(max - min)
            )?,
            Shape::Quad { .. } => {
                let (points, triangles) = shape.triangles().unwrap_or_default();
                let mesh = Mesh {
                    positions: points.iter().map(|&p| (p - origin).as_vec3()).collect(),
                    triangles,
                    ..Mesh::default()
                };
                write_mesh(w, "        ", &format!("shape_{k}"), &mesh, mat)?;
            }
        }
    }
    writeln!(w, "    }}\n")
}
