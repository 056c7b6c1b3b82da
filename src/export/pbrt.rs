//! pbrt-v4 scene text: each prototype level an `ObjectBegin` /
//! `ObjectEnd` block of binary PLY shapes (one per material), each instance
//! an `ObjectInstance` under its `Transform`; `LookAt` and a `perspective`
//! camera (after `Scale -1 1 1`: pbrt's camera space is left-handed,
//! Sylva's world right-handed), a `distant` sun, the sky as a constant
//! `infinite` light or as one with an equal-area (octahedral) EXR that
//! Sylva bakes from its own sky, the analytic shapes as triangle meshes.
//!
//! ```text
//! sylva export forest.toml --to pbrt -o out/
//! pbrt out/forest.pbrt        # writes forest.exr
//! ```
//!
//! Mapping: diffuse -> `diffuse`; leaf -> `diffusetransmission` (front
//! colours); conductor -> `conductor` with RGB `eta` and `k` (or
//! `reflectance` for a Schlick colour), GGX alphas as given
//! (`remaproughness false`); dielectric -> `dielectric`; phong ->
//! `coateddiffuse`; emissive -> `diffuse` black with an `AreaLightSource`
//! on analytic shapes. A textured colour is an `imagemap` texture bound to
//! `reflectance` (pbrt's `(s, t)` and Sylva's `(u, v)` both put `v = 0` at
//! the image's bottom), a normal map the material's `normalmap`, an alpha
//! cut-out the shapes' `alpha` texture over the thresholded mask. Both count `maxdepth` in bounces as Sylva does.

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
    let sky_file = ex.baked_sky(&mut report, "sky_equal_area", true, equal_area_direction)?;
    let maps = texture::write(ex, &mut report)?;
    let mut header = Vec::new();
    let main = ex.main_path(Format::Pbrt);
    let io = |source| ExportError::Io {
        path: main.clone(),
        source,
    };
    write_header(ex, &mut header, sky_file.as_deref(), &maps).map_err(io)?;
    for (b, shapes) in groups.iter().enumerate() {
        writeln!(header, "ObjectBegin \"{}\"", names[b]).map_err(io)?;
        for (m, file) in shapes {
            if ex.material(*m).is_emissive() {
                ex.unmapped_note(format!(
                    "emissive material \"{}\" on instanced meshes: pbrt-v4 object instances do not emit; written black",
                    ex.material_names[*m as usize]
                ));
            }
            let name = &ex.material_names[*m as usize];
            // pbrt-v4's alpha is a shape's parameter, not a material's.
            let alpha = match maps[*m as usize].alpha {
                Some(_) => format!(" \"texture alpha\" \"{name}_alpha\""),
                None => String::new(),
            };
            writeln!(
                header,
                "  NamedMaterial \"{name}\"\n  Shape \"plymesh\" \"string filename\" \"{file}\"{alpha}",
            )
            .map_err(io)?;
        }
        writeln!(header, "ObjectEnd").map_err(io)?;
    }
    let notes = ex.unmapped();
    let main_file = ex.write_file(&main, |w| {
        writeln!(w, "# Exported by sylva from {}", ex.scene.path.display())?;
        for n in &notes {
            writeln!(w, "# No pbrt-v4 equivalent: {n}")?;
        }
        w.write_all(&header)?;
        ex.for_each_instance(progress, |_, inst| {
            let r = ex.world_from_instance(inst).rows();
            // Transform takes the matrix by columns.
            writeln!(
                w,
                "AttributeBegin Transform [{} {} {} 0 {} {} {} 0 {} {} {} 0 {} {} {} 1] ObjectInstance \"{}\" AttributeEnd",
                num32(r[0][0]),
                num32(r[1][0]),
                num32(r[2][0]),
                num32(r[0][1]),
                num32(r[1][1]),
                num32(r[2][1]),
                num32(r[0][2]),
                num32(r[1][2]),
                num32(r[2][2]),
                num(r[0][3]),
                num(r[1][3]),
                num(r[2][3]),
                names[inst.blas() as usize]
            )
        })
    })?;
    report.files.insert(0, main_file);
    Ok(report)
}

/// pbrt-v4's `EqualAreaSquareToSphere` (Clarberg's octahedral equal-area
/// map): the direction of a point of the unit square, z up in the light's
/// space. The light is placed with the identity, so the image's z is the
/// world's z and its poles lie on the z axis; only the mapping matters,
/// since every pixel holds the sky's radiance in its world direction.
pub fn equal_area_direction(px: f64, py: f64) -> DVec3 {
    let (u, v) = (2.0 * px - 1.0, 2.0 * py - 1.0);
    let (up, vp) = (u.abs(), v.abs());
    let signed = 1.0 - (up + vp);
    let d = signed.abs();
    let r = 1.0 - d;
    let phi = if r == 0.0 { 1.0 } else { (vp - up) / r + 1.0 } * std::f64::consts::FRAC_PI_4;
    let z = (1.0 - r * r).copysign(signed);
    let cos_phi = phi.cos().abs().copysign(u);
    let sin_phi = phi.sin().abs().copysign(v);
    let s = r * (2.0 - r * r).max(0.0).sqrt();
    DVec3::new(cos_phi * s, sin_phi * s, z)
}

fn rgb(c: Vec3) -> String {
    format!("[{}]", color(c, " "))
}

fn p3(p: DVec3) -> String {
    triple(p, " ", false)
}

fn p3_32(p: DVec3) -> String {
    triple(p, " ", true)
}

/// Options, camera, lights, materials and shapes.
fn write_header(
    ex: &Export,
    w: &mut Vec<u8>,
    sky_file: Option<&str>,
    maps: &[MaterialMaps],
) -> std::io::Result<()> {
    let r = ex.render;
    writeln!(
        w,
        "Film \"rgb\" \"integer xresolution\" [{}] \"integer yresolution\" [{}] \"string filename\" \"{}.exr\"",
        ex.width, ex.height, ex.stem
    )?;
    writeln!(
        w,
        "Sampler \"zsobol\" \"integer pixelsamples\" [{}]",
        ex.spp
    )?;
    if r.integrator == IntegratorKind::Whitted {
        ex.unmapped_note("Whitted integrator: pbrt-v4 has none; written as \"path\"".into());
    }
    writeln!(
        w,
        "Integrator \"path\" \"integer maxdepth\" [{}]",
        r.max_depth
    )?;
    let filter = match r.filter.as_str() {
        "gaussian" => {
            "\"gaussian\" \"float sigma\" [0.5] \"float xradius\" [1.5] \"float yradius\" [1.5]"
        }
        "tent" => "\"triangle\" \"float xradius\" [1] \"float yradius\" [1]",
        _ => "\"box\" \"float xradius\" [0.5] \"float yradius\" [0.5]",
    };
    writeln!(w, "PixelFilter {filter}")?;
    let c = ex.camera();
    writeln!(w, "Scale -1 1 1")?;
    writeln!(
        w,
        "LookAt {}  {}  {}",
        p3_32(c.position),
        p3_32(c.look_at),
        p3_32(c.up)
    )?;
    // pbrt's fov spans the shorter image axis.
    let aspect = ex.width as f64 / ex.height as f64;
    let fov = if aspect >= 1.0 {
        c.fov_y
    } else {
        c.fov_x(aspect)
    };
    write!(w, "Camera \"perspective\" \"float fov\" [{}]", num32(fov))?;
    if c.aperture > 0.0 {
        write!(
            w,
            " \"float lensradius\" [{}] \"float focaldistance\" [{}]",
            num32(c.aperture),
            num32(c.focus_distance)
        )?;
    }
    writeln!(w, "\nWorldBegin")?;
    if let Some((dir, e, diameter)) = ex.sun() {
        if diameter > 0.0 {
            ex.unmapped_note(format!(
                "sun angular diameter {diameter} degrees: pbrt's \"distant\" light is a point-like sun (hard shadows)"
            ));
        }
        writeln!(
            w,
            "LightSource \"distant\" \"point3 from\" [{}] \"point3 to\" [0 0 0] \"rgb L\" {}",
            p3_32(dir.as_dvec3()),
            rgb(e)
        )?;
    }
    match (ex.sky(), sky_file) {
        (Some(Sky::Constant(c)), _) => {
            writeln!(w, "LightSource \"infinite\" \"rgb L\" {}", rgb(c.radiance))?
        }
        (Some(_), Some(file)) => {
            writeln!(w, "LightSource \"infinite\" \"string filename\" \"{file}\"")?
        }
        _ => {}
    }
    for (p, i) in ex.point_lights() {
        writeln!(
            w,
            "LightSource \"point\" \"point3 from\" [{}] \"rgb I\" {}",
            p3(p),
            rgb(i)
        )?;
    }
    for (m, mat) in ex.built.materials.iter().enumerate() {
        let name = &ex.material_names[m];
        write_textures(w, name, &maps[m])?;
        writeln!(
            w,
            "MakeNamedMaterial \"{name}\" {}",
            material(ex, name, mat, &maps[m])
        )?;
    }
    for (shape, m) in ex.shapes() {
        write_shape(ex, w, &shape, m)?;
    }
    Ok(())
}

/// One analytic shape (a sphere, or triangles), with an area light when
/// its material emits.
fn write_shape(ex: &Export, w: &mut Vec<u8>, shape: &Shape, m: u32) -> std::io::Result<()> {
    writeln!(
        w,
        "AttributeBegin\n  NamedMaterial \"{}\"",
        ex.material_names[m as usize]
    )?;
    if let Material::Emissive(e) = ex.material(m) {
        writeln!(
            w,
            "  AreaLightSource \"diffuse\" \"rgb L\" {} \"bool twosided\" {}",
            rgb(e.radiance),
            e.two_sided
        )?;
    }
    match (*shape, shape.triangles()) {
        (Shape::Sphere { center, radius }, _) => writeln!(
            w,
            "  Translate {}\n  Shape \"sphere\" \"float radius\" [{}]",
            p3(center),
            num(radius)
        )?,
        (_, Some((points, tris))) => {
            let p: Vec<String> = points.iter().map(|&q| p3(q)).collect();
            let i: Vec<String> = tris
                .iter()
                .map(|t| format!("{} {} {}", t[0], t[1], t[2]))
                .collect();
            writeln!(
                w,
                "  Shape \"trianglemesh\" \"point3 P\" [{}] \"integer indices\" [{}]",
                p.join("  "),
                i.join("  ")
            )?
        }
        _ => {}
    }
    writeln!(w, "AttributeEnd")
}

/// The `imagemap` textures of a material: its colour (`NAME_color`,
/// spectrum) and its cut-out (`NAME_alpha`, float, the thresholded mask).
fn write_textures(w: &mut Vec<u8>, name: &str, maps: &MaterialMaps) -> std::io::Result<()> {
    if let Some(t) = &maps.color {
        writeln!(
            w,
            "Texture \"{name}_color\" \"spectrum\" \"imagemap\" {}",
            imagemap(t)
        )?;
    }
    if let Some(a) = &maps.alpha {
        writeln!(
            w,
            "Texture \"{name}_alpha\" \"float\" \"imagemap\" {}",
            imagemap(&a.mask)
        )?;
    }
    Ok(())
}

/// An `imagemap`'s file, wrap and encoding parameters.
fn imagemap(t: &TextureFile) -> String {
    let wrap = match t.wrap {
        Wrap::Repeat => "repeat",
        Wrap::Clamp => "clamp",
    };
    let encoding = if t.linear() { "linear" } else { "sRGB" };
    format!(
        "\"string filename\" \"{}\" \"string wrap\" \"{wrap}\" \"string encoding\" \"{encoding}\"",
        t.path
    )
}

/// A material's pbrt-v4 parameters after its name: [`base_material`],
/// its colour from `NAME_color` when textured, its normal map.
fn material(ex: &Export, name: &str, m: &Material, maps: &MaterialMaps) -> String {
    for f in &maps.others {
        ex.unmapped_note(format!(
            "material \"{name}\": texture on {f:?} has no pbrt-v4 slot here; written as 0"
        ));
    }
    let mut s = base_material(ex, name, m);
    if maps.color.is_some() {
        match s.find("\"rgb reflectance\" [") {
            Some(at) => {
                let end = at + s[at..].find(']').expect("an rgb list") + 1;
                s.replace_range(
                    at..end,
                    &format!("\"texture reflectance\" \"{name}_color\""),
                );
            }
            None => ex.unmapped_note(format!(
                "material \"{name}\": its colour texture has no pbrt-v4 slot; dropped"
            )),
        }
    }
    if let Some(n) = &maps.normal {
        s.push_str(&format!(" \"string normalmap\" \"{}\"", n.path));
    }
    s
}

/// A material's constant pbrt-v4 parameters.
fn base_material(ex: &Export, name: &str, m: &Material) -> String {
    match m {
        Material::Diffuse(d) => format!(
            "\"string type\" \"diffuse\" \"rgb reflectance\" {}",
            rgb(d.reflectance)
        ),
        Material::Leaf(l) => {
            if l.reflectance[0] != l.reflectance[1] || l.transmittance[0] != l.transmittance[1] {
                ex.unmapped_note(format!(
                    "leaf \"{name}\": pbrt's diffusetransmission has one colour for both sides; the front's written"
                ));
            }
            format!(
                "\"string type\" \"diffusetransmission\" \"rgb reflectance\" {} \"rgb transmittance\" {}",
                rgb(l.reflectance[0]),
                rgb(l.transmittance[0])
            )
        }
        Material::Phong(p) => {
            let k = p.coeffs();
            ex.unmapped_note(format!(
                "phong \"{name}\": as coateddiffuse (kd, roughness from the exponent); ks, ka, kr, kt dropped"
            ));
            let alpha = (2.0 / (k.exponent + 2.0)).sqrt();
            format!(
                "\"string type\" \"coateddiffuse\" \"rgb reflectance\" {} \"float roughness\" [{}] \"bool remaproughness\" false",
                rgb(k.kd * p.scale()),
                num32(alpha as f64)
            )
        }
        Material::Conductor(c) => {
            let (ax, ay) = c.ggx.map_or((0.0, 0.0), |g| (g.alpha_x, g.alpha_y));
            let fresnel = match c.fresnel {
                ConductorFresnel::Complex { eta, k } => {
                    format!("\"rgb eta\" {} \"rgb k\" {}", rgb(eta), rgb(k))
                }
                ConductorFresnel::Schlick { f0 } => format!("\"rgb reflectance\" {}", rgb(f0)),
            };
            format!(
                "\"string type\" \"conductor\" {fresnel} \"float uroughness\" [{}] \"float vroughness\" [{}] \"bool remaproughness\" false",
                num32(ax as f64),
                num32(ay as f64)
            )
        }
        Material::Dielectric(d) => {
            if d.tint != Vec3::ONE {
                ex.unmapped_note(format!(
                    "dielectric \"{name}\": pbrt's dielectric has no transmission tint"
                ));
            }
            format!(
                "\"string type\" \"dielectric\" \"float eta\" [{}]",
                num32(d.ior as f64)
            )
        }
        Material::Emissive(_) => "\"string type\" \"diffuse\" \"rgb reflectance\" [0 0 0]".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// pbrt-v4's octahedral map: the square's centre is +z, its corners
    /// -z, its edges' midpoints the equator; every point a unit vector,
    /// and equal areas of the square cover equal solid angles (the mean
    /// of z over a fine grid is that of a uniform sphere, 0, and so is the
    /// mean of z^2 - 1/3).
    #[test]
    fn equal_area_map_matches_pbrt() {
        let close = |a: DVec3, b: DVec3| (a - b).length() < 1e-12;
        assert!(close(equal_area_direction(0.5, 0.5), DVec3::Z));
        assert!(close(equal_area_direction(0.0, 0.0), -DVec3::Z));
        assert!(close(equal_area_direction(1.0, 1.0), -DVec3::Z));
        assert!(close(equal_area_direction(0.5, 0.0), -DVec3::Y));
        assert!(close(equal_area_direction(1.0, 0.5), DVec3::X));
        let n = 400;
        let (mut z, mut z2) = (0.0, 0.0);
        for j in 0..n {
            for i in 0..n {
                let d =
                    equal_area_direction((i as f64 + 0.5) / n as f64, (j as f64 + 0.5) / n as f64);
                assert!((d.length() - 1.0).abs() < 1e-12);
                z += d.z;
                z2 += d.z * d.z - 1.0 / 3.0;
            }
        }
        let cells = (n * n) as f64;
        assert!(
            (z / cells).abs() < 1e-4 && (z2 / cells).abs() < 1e-4,
            "{z} {z2}"
        );
    }
}
