//! Mitsuba 3 scene XML (`version="3.0.0"`): each prototype level a
//! `shapegroup` of binary PLY shapes (one per material), each instance an
//! `instance` with its 4x4 `to_world`; a `perspective` (or `thinlens`)
//! sensor, a `directional` sun, the sky as `constant` or as an `envmap`
//! that Sylva bakes from its own sky (Preetham or environment map), the
//! analytic shapes, `path` integrator.
//!
//! ```text
//! sylva export forest.toml --to mitsuba -o out/
//! python -c "import mitsuba as mi; mi.set_variant('scalar_rgb'); \
//!     mi.util.write_bitmap('forest.exr', mi.render(mi.load_file('out/forest.xml')))"
//! ```
//!
//! Mapping: diffuse -> `twosided` `diffuse`; conductor -> `twosided`
//! `roughconductor` (`conductor` when smooth) with the RGB `eta` and `k`,
//! or `principled` (metallic) for a Schlick colour; dielectric ->
//! `dielectric`; phong -> `twosided` `roughplastic` (Beckmann alpha from
//! the exponent); leaf -> `twosided` `diffuse` of its front colour (Mitsuba
//! 3 has no diffuse transmission); emissive -> an `area` emitter on the
//! analytic shapes. A textured colour is a `bitmap` (the file copied
//! to `textures/`; Mitsuba flips PLY texture coordinates on load, to its
//! top-left image origin), a normal map a `normalmap` BSDF, an alpha
//! cut-out a `mask` whose opacity is the cut-out thresholded
//! (`NAME_mask.png`, 0 or 1), traced by `volpath` (whose shadow rays pass
//! a mask; `path`'s do not). Sylva's `max_depth` counts bounces, Mitsuba's path
//! vertices: Mitsuba's is one more.

use super::texture::{self, MaterialMaps, TextureFile};
use super::{
    Export, ExportError, ExportReport, Format, Progress, Shape, color, num, num32, triple,
};
use crate::render::IntegratorKind;
use crate::render::material::{ConductorFresnel, Material};
use crate::render::sky::Sky;
use crate::render::texture::Wrap;
use glam::{DVec3, Vec3};
use std::io::Write;

pub fn write(ex: &Export, progress: Progress) -> Result<ExportReport, ExportError> {
    let mut report = ExportReport::default();
    let names = ex.prototype_names();
    let groups = ex.write_plys(&names, &mut report)?;
    let sky_file = ex.baked_sky(&mut report, "sky", false, envmap_direction)?;
    let maps = texture::write(ex, &mut report)?;
    // --- The scene file, instances streamed ---
    let main = ex.main_path(Format::Mitsuba);
    let mut header = Vec::new();
    write_header(ex, &mut header, sky_file.as_deref(), &maps).map_err(|source| {
        ExportError::Io {
            path: main.clone(),
            source,
        }
    })?;
    for (b, shapes) in groups.iter().enumerate() {
        writeln!(
            header,
            "    <shape type=\"shapegroup\" id=\"sg_{}\">",
            names[b]
        )
        .ok();
        // Without vertex normals Sylva shades with the geometric normal;
        // Mitsuba would interpolate normals it computes.
        let flat = if ex.built.shading[b].mesh.has_normals() {
            ""
        } else {
            "<boolean name=\"face_normals\" value=\"true\"/>"
        };
        for (m, file) in shapes {
            let mat = ex.material(*m);
            if mat.is_emissive() {
                ex.unmapped_note(format!(
                    "emissive material \"{}\" on instanced meshes: Mitsuba 3 instances do not emit; written black",
                    ex.material_names[*m as usize]
                ));
            }
            writeln!(
                header,
                "        <shape type=\"ply\"><string name=\"filename\" value=\"{file}\"/>{flat}<ref id=\"mat_{}\"/></shape>",
                ex.material_names[*m as usize]
            )
            .ok();
        }
        writeln!(header, "    </shape>").ok();
    }
    let notes = ex.unmapped();
    let main_file = ex.write_file(&main, |w| {
        writeln!(w, "<?xml version=\"1.0\" encoding=\"utf-8\"?>")?;
        writeln!(w, "<!-- Exported by sylva from {} -->", ex.scene.path.display())?;
        if !notes.is_empty() {
            writeln!(w, "<!-- No Mitsuba equivalent:")?;
            for n in &notes {
                writeln!(w, "     - {}", n.replace("--", "- -"))?;
            }
            writeln!(w, "-->")?;
        }
        writeln!(w, "<scene version=\"3.0.0\">")?;
        w.write_all(&header)?;
        ex.for_each_instance(progress, |_, inst| {
            let a = ex.world_from_instance(inst);
            let r = a.rows();
            write!(w, "    <shape type=\"instance\"><ref id=\"sg_{}\"/><transform name=\"to_world\"><matrix value=\"", names[inst.blas() as usize])?;
            for row in &r {
                write!(
                    w,
                    "{} {} {} {} ",
                    num32(row[0]),
                    num32(row[1]),
                    num32(row[2]),
                    num(row[3])
                )?;
            }
            writeln!(w, "0 0 0 1\"/></transform></shape>")
        })?;
        writeln!(w, "</scene>")
    })?;
    report.files.insert(0, main_file);
    Ok(report)
}

/// The direction of lat-long coordinates (u, v) in Mitsuba's `envmap`
/// convention: u = atan2(x, -z) / 2 pi, v = acos(y) / pi, +y up.
pub fn envmap_direction(u: f64, v: f64) -> DVec3 {
    let phi = u * std::f64::consts::TAU;
    let theta = v * std::f64::consts::PI;
    DVec3::new(
        theta.sin() * phi.sin(),
        theta.cos(),
        -theta.sin() * phi.cos(),
    )
}

fn rgb(c: Vec3) -> String {
    color(c, ", ")
}

fn point(p: DVec3) -> String {
    triple(p, ", ", false)
}

/// A point or vector that the file gave in f32.
fn point32(p: DVec3) -> String {
    triple(p, ", ", true)
}

/// Integrator, sensor, materials, lights, sky and shapes.
fn write_header(
    ex: &Export,
    w: &mut Vec<u8>,
    sky_file: Option<&str>,
    maps: &[MaterialMaps],
) -> std::io::Result<()> {
    let r = ex.render;
    if r.integrator == IntegratorKind::Whitted {
        ex.unmapped_note("Whitted integrator: Mitsuba 3 has none; written as \"path\"".into());
    }
    // Mitsuba's `path` tests shadow rays without the BSDFs, so a `mask`
    // would cast a full shadow; `volpath` follows them through its null
    // component.
    let integrator = if maps.iter().any(|m| m.alpha.is_some()) {
        "volpath"
    } else {
        "path"
    };
    writeln!(
        w,
        "    <integrator type=\"{integrator}\"><integer name=\"max_depth\" value=\"{}\"/></integrator>",
        r.max_depth + 1
    )?;
    let c = ex.camera();
    let lens = if c.aperture > 0.0 {
        format!(
            "thinlens\"><float name=\"aperture_radius\" value=\"{}\"/><float name=\"focus_distance\" value=\"{}\"/",
            num(c.aperture),
            num(c.focus_distance)
        )
    } else {
        "perspective\"".into()
    };
    writeln!(w, "    <sensor type=\"{lens}>")?;
    writeln!(
        w,
        "        <float name=\"fov\" value=\"{}\"/><string name=\"fov_axis\" value=\"y\"/>",
        num(c.fov_y)
    )?;
    writeln!(
        w,
        "        <transform name=\"to_world\"><lookat origin=\"{}\" target=\"{}\" up=\"{}\"/></transform>",
        point32(c.position),
        point32(c.look_at),
        point32(c.up)
    )?;
    writeln!(
        w,
        "        <sampler type=\"independent\"><integer name=\"sample_count\" value=\"{}\"/></sampler>",
        ex.spp
    )?;
    let filter = match r.filter.as_str() {
        "gaussian" => "<rfilter type=\"gaussian\"><float name=\"stddev\" value=\"0.5\"/></rfilter>",
        "tent" => "<rfilter type=\"tent\"/>",
        _ => "<rfilter type=\"box\"/>",
    };
    writeln!(
        w,
        "        <film type=\"hdrfilm\"><integer name=\"width\" value=\"{}\"/><integer name=\"height\" value=\"{}\"/>{filter}</film>",
        ex.width, ex.height
    )?;
    writeln!(w, "    </sensor>")?;
    for (m, mat) in ex.built.materials.iter().enumerate() {
        let name = &ex.material_names[m];
        writeln!(w, "    {}", bsdf(ex, name, mat, &maps[m]))?;
    }
    if let Some((dir, e, diameter)) = ex.sun() {
        if diameter > 0.0 {
            ex.unmapped_note(format!(
                "sun angular diameter {diameter} degrees: Mitsuba's \"directional\" is a point-like sun (hard shadows)"
            ));
        }
        writeln!(
            w,
            "    <emitter type=\"directional\"><vector name=\"direction\" value=\"{}\"/><rgb name=\"irradiance\" value=\"{}\"/></emitter>",
            point32(-dir.as_dvec3()),
            rgb(e)
        )?;
    }
    match (ex.sky(), sky_file) {
        (Some(Sky::Constant(c)), _) => writeln!(
            w,
            "    <emitter type=\"constant\"><rgb name=\"radiance\" value=\"{}\"/></emitter>",
            rgb(c.radiance)
        )?,
        (Some(_), Some(file)) => writeln!(
            w,
            "    <emitter type=\"envmap\"><string name=\"filename\" value=\"{file}\"/></emitter>"
        )?,
        _ => {}
    }
    for (p, i) in ex.point_lights() {
        writeln!(
            w,
            "    <emitter type=\"point\"><point name=\"position\" value=\"{}\"/><rgb name=\"intensity\" value=\"{}\"/></emitter>",
            point(p),
            rgb(i)
        )?;
    }
    for (shape, m) in ex.shapes() {
        write_shape(ex, w, &shape, m)?;
    }
    Ok(())
}

/// One analytic shape, with an area emitter when its material emits.
fn write_shape(ex: &Export, w: &mut Vec<u8>, shape: &Shape, m: u32) -> std::io::Result<()> {
    let (kind, transform) = match *shape {
        Shape::Sphere { center, radius } => (
            "sphere",
            format!(
                "<point name=\"center\" value=\"{}\"/><float name=\"radius\" value=\"{}\"/>",
                point(center),
                num(radius)
            ),
        ),
        Shape::Box { min, max } => {
            let (c, h) = ((min + max) * 0.5, (max - min) * 0.5);
            (
                "cube",
                matrix([DVec3::X * h.x, DVec3::Y * h.y, DVec3::Z * h.z], c),
            )
        }
        Shape::Quad {
            origin,
            edge_u,
            edge_v,
        } => {
            // Mitsuba's rectangle spans [-1, 1]^2 at z = 0, normal +z.
            let n = edge_u.cross(edge_v).normalize();
            (
                "rectangle",
                matrix(
                    [edge_u * 0.5, edge_v * 0.5, n],
                    origin + (edge_u + edge_v) * 0.5,
                ),
            )
        }
    };
    let mat = ex.material(m);
    let emitter = match mat {
        Material::Emissive(e) => {
            if e.two_sided {
                ex.unmapped_note(format!(
                    "two-sided emissive \"{}\": Mitsuba's area emitter is one-sided",
                    ex.material_names[m as usize]
                ));
            }
            format!(
                "<emitter type=\"area\"><rgb name=\"radiance\" value=\"{}\"/></emitter>",
                rgb(e.radiance)
            )
        }
        _ => String::new(),
    };
    writeln!(
        w,
        "    <shape type=\"{kind}\">{transform}<ref id=\"mat_{}\"/>{emitter}</shape>",
        ex.material_names[m as usize]
    )
}

fn matrix(cols: [DVec3; 3], t: DVec3) -> String {
    let mut s = String::from("<transform name=\"to_world\"><matrix value=\"");
    for r in 0..3 {
        for c in cols {
            s.push_str(&num(c[r]));
            s.push(' ');
        }
        s.push_str(&num(t[r]));
        s.push(' ');
    }
    s.push_str("0 0 0 1\"/></transform>");
    s
}

/// A material as a Mitsuba BSDF with `id="mat_NAME"`: the BSDF (its
/// colour a `bitmap` when textured), inside a `normalmap` when it has a
/// normal map, `twosided` (Sylva's surfaces have no back), inside a `mask`
/// when it cuts out.
fn bsdf(ex: &Export, name: &str, m: &Material, maps: &MaterialMaps) -> String {
    for f in &maps.others {
        note_texture(ex, name, &format!("{f:?}"));
    }
    let (inner, twosided) = base_bsdf(ex, name, m, maps.color.as_ref());
    let mut b = inner;
    if let Some(n) = &maps.normal {
        b = format!(
            "<bsdf type=\"normalmap\">{}{b}</bsdf>",
            bitmap("normalmap", n, true)
        );
    }
    if twosided {
        b = format!("<bsdf type=\"twosided\">{b}</bsdf>");
    }
    if let Some(a) = &maps.alpha {
        b = format!(
            "<bsdf type=\"mask\">{}{b}</bsdf>",
            bitmap("opacity", &a.mask, true)
        );
    }
    b.replacen("<bsdf ", &format!("<bsdf id=\"mat_{name}\" "), 1)
}

fn note_texture(ex: &Export, name: &str, field: &str) {
    ex.unmapped_note(format!(
        "material \"{name}\": texture on {field} has no Mitsuba slot here; written as 0"
    ));
}

/// A `bitmap` texture named `name` reading `file` (`raw`: values as
/// stored, not sRGB-decoded).
fn bitmap(name: &str, file: &TextureFile, raw: bool) -> String {
    let wrap = match file.wrap {
        Wrap::Repeat => "repeat",
        Wrap::Clamp => "clamp",
    };
    format!(
        "<texture type=\"bitmap\" name=\"{name}\"><string name=\"filename\" value=\"{}\"/><string name=\"wrap_mode\" value=\"{wrap}\"/><boolean name=\"raw\" value=\"{}\"/></texture>",
        file.path,
        raw || file.linear()
    )
}

/// The material's own BSDF, without an id, and whether it is to be made
/// two-sided; `color` a texture in place of its colour.
fn base_bsdf(ex: &Export, name: &str, m: &Material, color: Option<&TextureFile>) -> (String, bool) {
    let colour = |field: &str, c: Vec3| match color {
        Some(t) => bitmap(field, t, false),
        None => format!("<rgb name=\"{field}\" value=\"{}\"/>", rgb(c)),
    };
    let diffuse = |c: Vec3| format!("<bsdf type=\"diffuse\">{}</bsdf>", colour("reflectance", c));
    match m {
        Material::Diffuse(d) => (diffuse(d.reflectance), true),
        Material::Leaf(l) => {
            ex.unmapped_note(format!(
                "leaf \"{name}\": Mitsuba 3 has no diffuse transmission; two-sided diffuse of the front colour, transmittance and back colour dropped"
            ));
            (diffuse(l.reflectance[0]), true)
        }
        Material::Phong(p) => {
            let k = p.coeffs();
            let s = p.scale();
            ex.unmapped_note(format!(
                "phong \"{name}\": as roughplastic (kd, ks, Beckmann alpha from the exponent); ka, kr, kt dropped"
            ));
            let alpha = (2.0 / (k.exponent + 2.0)).sqrt();
            (
                format!(
                    "<bsdf type=\"roughplastic\"><string name=\"distribution\" value=\"beckmann\"/><float name=\"alpha\" value=\"{}\"/>{}<rgb name=\"specular_reflectance\" value=\"{}\"/></bsdf>",
                    num32(alpha as f64),
                    colour("diffuse_reflectance", k.kd * s),
                    rgb(k.ks * s)
                ),
                true,
            )
        }
        Material::Conductor(c) => {
            let rough = c
                .ggx
                .map(|g| {
                    format!(
                        "<string name=\"distribution\" value=\"ggx\"/><float name=\"alpha_u\" value=\"{}\"/><float name=\"alpha_v\" value=\"{}\"/>",
                        num32(g.alpha_x as f64),
                        num32(g.alpha_y as f64)
                    )
                })
                .unwrap_or_default();
            let kind = if c.ggx.is_some() {
                "roughconductor"
            } else {
                "conductor"
            };
            match c.fresnel {
                ConductorFresnel::Complex { eta, k } => (
                    format!(
                        "<bsdf type=\"{kind}\">{rough}<rgb name=\"eta\" value=\"{}\"/><rgb name=\"k\" value=\"{}\"/></bsdf>",
                        rgb(eta),
                        rgb(k)
                    ),
                    true,
                ),
                ConductorFresnel::Schlick { f0 } => {
                    ex.unmapped_note(format!(
                        "conductor \"{name}\" (Schlick colour): as a metallic \"principled\" BSDF"
                    ));
                    let roughness = c.ggx.map_or(0.0, |g| (g.alpha_x * g.alpha_y).sqrt().sqrt());
                    (
                        format!(
                            "<bsdf type=\"principled\">{}<float name=\"metallic\" value=\"1\"/><float name=\"roughness\" value=\"{}\"/></bsdf>",
                            colour("base_color", f0),
                            num32(roughness as f64)
                        ),
                        false,
                    )
                }
            }
        }
        Material::Dielectric(d) => (
            format!(
                "<bsdf type=\"dielectric\"><float name=\"int_ior\" value=\"{}\"/><float name=\"ext_ior\" value=\"1\"/>{}</bsdf>",
                num32(d.ior as f64),
                colour("specular_transmittance", d.tint)
            ),
            false,
        ),
        Material::Emissive(_) => (diffuse(Vec3::ZERO), true),
    }
}
