//! The scene file's `[[material]]` table and its validation.
//!
//! A `[[material]]` table is a flat [`MaterialDesc`]: a `name`, a `type`,
//! and the fields that type uses. A field another type uses is an error
//! (`material "glass": field "exponent" is not used by type "dielectric"`).
//! Colours are linear RGB triples; reflectances must lie in [0, 1].
//!
//! ```toml
//! [[material]]            # Lambertian
//! name = "clay"
//! type = "diffuse"
//! color = [0.8, 0.6, 0.4]          # reflectance, default 0.8 grey
//!
//! [[material]]            # Phong: Whitted uses the coefficients as-is;
//! name = "plastic"        # the path tracer uses the normalized modified
//! type = "phong"          # Phong BRDF kd/pi + ks (n+2)/(2 pi) cos^n(alpha)
//! ka = [0.1, 0.1, 0.1]             # ambient (Whitted only), default 0
//! kd = [0.5, 0.1, 0.1]             # diffuse, default 0.5
//! ks = [0.3, 0.3, 0.3]             # glossy, default 0
//! exponent = 64.0                  # Phong exponent n >= 0, default 32
//! kr = [0.0, 0.0, 0.0]             # perfect mirror, default 0
//! kt = [0.0, 0.0, 0.0]             # perfect refraction, default 0
//! ior = 1.5                        # used by kt, >= 1, default 1.5
//!
//! [[material]]            # rough conductor (GGX, visible-normal sampling)
//! name = "gold"
//! type = "conductor"
//! metal = "gold"                   # gold | silver | copper | aluminium
//! # or eta = [..], k = [..]        # complex IOR per RGB channel
//! # or color = [0.9, 0.6, 0.3]     # F0 colour, Schlick's Fresnel
//! roughness = 0.2                  # GGX alpha in [0, 1]; 0 = perfect mirror
//! roughness_v = 0.05               # optional: alpha along v (anisotropic)
//!
//! [[material]]            # smooth dielectric
//! name = "glass"
//! type = "dielectric"
//! ior = 1.5                        # > 1, default 1.5
//! color = [1.0, 1.0, 1.0]          # transmission tint, default white
//!
//! [[material]]            # two-sided leaf: diffuse reflection + transmission
//! name = "leaf"
//! type = "leaf"
//! color = [0.10, 0.30, 0.05]       # front reflectance
//! transmittance = [0.10, 0.35, 0.05] # front transmittance
//! back_color = [0.15, 0.30, 0.10]  # default: color
//! back_transmittance = [0.1, 0.35, 0.05] # default: transmittance
//!
//! [[material]]            # area light
//! name = "lamp"
//! type = "emissive"
//! color = [1.0, 0.9, 0.8]          # radiance colour, default white
//! strength = 10.0                  # multiplier, W/(m^2 sr), default 1
//! two_sided = false                # default false: emits toward +normal only
//! ```
//!
//! The leaf's colours are chosen by the side `wo` lies on (the viewer's
//! side). Its BSDF is reciprocal when the front and back transmittances are
//! equal; distinct ones are an artistic control. `build` rejects a side whose
//! reflectance + transmittance exceeds 1 in any channel.

use super::textured::{Cutout, MaterialTextures, TexturedField};
use super::{
    Conductor, ConductorFresnel, Dielectric, Leaf, METALS, Material, Phong, WhittedCoeffs,
};
use crate::render::texture::{Encoding, TextureError, TextureId, TextureSet, Wrap};
use glam::Vec3;
use serde::Deserialize;
use std::path::Path;

/// A `[[material]]` table (see the module docs for each type's fields).
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MaterialDesc {
    pub name: String,
    #[serde(rename = "type")]
    pub kind: String,
    pub color: Option<Param<[f32; 3]>>,
    // phong
    pub ka: Option<Param<[f32; 3]>>,
    pub kd: Option<Param<[f32; 3]>>,
    pub ks: Option<Param<[f32; 3]>>,
    pub exponent: Option<f32>,
    pub kr: Option<Param<[f32; 3]>>,
    pub kt: Option<Param<[f32; 3]>>,
    pub ior: Option<f32>,
    // conductor
    pub metal: Option<String>,
    #[serde(default, deserialize_with = "crate::input::exact_opt")]
    pub eta: Option<[f32; 3]>,
    #[serde(default, deserialize_with = "crate::input::exact_opt")]
    pub k: Option<[f32; 3]>,
    pub roughness: Option<Param<f32>>,
    pub roughness_v: Option<Param<f32>>,
    // leaf
    pub transmittance: Option<Param<[f32; 3]>>,
    pub back_color: Option<Param<[f32; 3]>>,
    pub back_transmittance: Option<Param<[f32; 3]>>,
    // emissive
    pub strength: Option<f32>,
    pub two_sided: Option<bool>,
    // every type but emissive
    pub alpha: Option<TextureParam>,
    pub alpha_threshold: Option<f32>,
    pub normal_map: Option<TextureParam>,
}

/// A colour or a number, or a texture in its place: a file name or a
/// [`TextureRef`] table.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(
    untagged,
    expecting = "expected a number ([r, g, b] for a colour) or a texture (a file name or a table)"
)]
pub enum Param<T> {
    Value(T),
    File(String),
    Texture(TextureRef),
}

impl<T> From<T> for Param<T> {
    fn from(v: T) -> Self {
        Param::Value(v)
    }
}

/// A texture field's value: a file name or a [`TextureRef`] table.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum TextureParam {
    File(String),
    Texture(TextureRef),
}

/// `{ file = "bark.png", wrap = "repeat" | "clamp", encoding = "srgb" | "linear" }`;
/// `file` may name a `[[texture]]` table instead of a file.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TextureRef {
    pub file: String,
    pub wrap: Option<Wrap>,
    pub encoding: Option<Encoding>,
}

impl<T> Param<T> {
    /// The texture this parameter names, if it is one.
    fn texture(&self) -> Option<TextureParam> {
        match self {
            Param::Value(_) => None,
            Param::File(f) => Some(TextureParam::File(f.clone())),
            Param::Texture(t) => Some(TextureParam::Texture(t.clone())),
        }
    }
}

impl TextureParam {
    fn parts(&self) -> (&str, Option<Wrap>, Option<Encoding>) {
        match self {
            TextureParam::File(f) => (f, None, None),
            TextureParam::Texture(t) => (&t.file, t.wrap, t.encoding),
        }
    }
}

/// Why a [`MaterialDesc`] does not build; names the material and field.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MaterialError {
    #[error(
        "material \"{material}\": unknown type \"{kind}\" (expected diffuse, phong, conductor, dielectric, leaf or emissive)"
    )]
    UnknownType { material: String, kind: String },
    #[error("material \"{material}\": field \"{field}\" is not used by type \"{kind}\"")]
    UnusedField {
        material: String,
        field: &'static str,
        kind: String,
    },
    #[error("material \"{material}\": field \"{field}\" {reason}")]
    InvalidField {
        material: String,
        field: &'static str,
        reason: String,
    },
    #[error("material \"{material}\": field \"{field}\": {source}")]
    Texture {
        material: String,
        field: &'static str,
        source: TextureError,
    },
}

impl MaterialError {
    /// The offending field (`"type"` for an unknown type), so the scene
    /// loader can point at its line.
    pub fn field(&self) -> &'static str {
        match self {
            MaterialError::UnknownType { .. } => "type",
            MaterialError::UnusedField { field, .. }
            | MaterialError::InvalidField { field, .. }
            | MaterialError::Texture { field, .. } => field,
        }
    }
}

const TYPES: [(&str, &[&str]); 6] = [
    (
        "diffuse",
        &["color", "alpha", "alpha_threshold", "normal_map"],
    ),
    (
        "phong",
        &[
            "ka",
            "kd",
            "ks",
            "exponent",
            "kr",
            "kt",
            "ior",
            "alpha",
            "alpha_threshold",
            "normal_map",
        ],
    ),
    (
        "conductor",
        &[
            "metal",
            "eta",
            "k",
            "color",
            "roughness",
            "roughness_v",
            "alpha",
            "alpha_threshold",
            "normal_map",
        ],
    ),
    (
        "dielectric",
        &["ior", "color", "alpha", "alpha_threshold", "normal_map"],
    ),
    (
        "leaf",
        &[
            "color",
            "transmittance",
            "back_color",
            "back_transmittance",
            "alpha",
            "alpha_threshold",
            "normal_map",
        ],
    ),
    ("emissive", &["color", "strength", "two_sided"]),
];

impl MaterialDesc {
    fn set_fields(&self) -> [(&'static str, bool); 21] {
        [
            ("color", self.color.is_some()),
            ("ka", self.ka.is_some()),
            ("kd", self.kd.is_some()),
            ("ks", self.ks.is_some()),
            ("exponent", self.exponent.is_some()),
            ("kr", self.kr.is_some()),
            ("kt", self.kt.is_some()),
            ("ior", self.ior.is_some()),
            ("metal", self.metal.is_some()),
            ("eta", self.eta.is_some()),
            ("k", self.k.is_some()),
            ("roughness", self.roughness.is_some()),
            ("roughness_v", self.roughness_v.is_some()),
            ("transmittance", self.transmittance.is_some()),
            ("back_color", self.back_color.is_some()),
            ("back_transmittance", self.back_transmittance.is_some()),
            ("strength", self.strength.is_some()),
            ("two_sided", self.two_sided.is_some()),
            ("alpha", self.alpha.is_some()),
            ("alpha_threshold", self.alpha_threshold.is_some()),
            ("normal_map", self.normal_map.is_some()),
        ]
    }

    fn invalid(&self, field: &'static str, reason: impl Into<String>) -> MaterialError {
        MaterialError::InvalidField {
            material: self.name.clone(),
            field,
            reason: reason.into(),
        }
    }

    /// A parameter's constant value; a texture here is an error (only
    /// [`MaterialDesc::build_textured`] loads textures).
    fn constant<T: Copy>(
        &self,
        field: &'static str,
        v: &Option<Param<T>>,
    ) -> Result<Option<T>, MaterialError> {
        match v {
            None => Ok(None),
            Some(Param::Value(x)) => Ok(Some(*x)),
            Some(_) => {
                Err(self.invalid(field, "names a texture, which needs a scene file's folder"))
            }
        }
    }

    /// A reflectance-like colour: finite, each channel in [0, 1].
    fn unit_color(
        &self,
        field: &'static str,
        v: &Option<Param<[f32; 3]>>,
        default: [f32; 3],
    ) -> Result<Vec3, MaterialError> {
        let c = self.constant(field, v)?.unwrap_or(default);
        if c.iter().all(|x| x.is_finite() && (0.0..=1.0).contains(x)) {
            Ok(Vec3::from(c))
        } else {
            Err(self.invalid(field, format!("must have components in [0, 1], got {c:?}")))
        }
    }

    fn unit_scalar(
        &self,
        field: &'static str,
        v: &Option<Param<f32>>,
        default: f32,
    ) -> Result<f32, MaterialError> {
        let x = self.constant(field, v)?.unwrap_or(default);
        if x.is_finite() && (0.0..=1.0).contains(&x) {
            Ok(x)
        } else {
            Err(self.invalid(field, format!("must be in [0, 1], got {x}")))
        }
    }

    /// Validates the description and builds the render-time material (a
    /// material without textures: see [`MaterialDesc::build_textured`]).
    pub fn build(&self) -> Result<Material, MaterialError> {
        self.check_fields()?;
        for (field, set) in [
            ("alpha", self.alpha.is_some()),
            ("normal_map", self.normal_map.is_some()),
        ] {
            if set {
                return Err(
                    self.invalid(field, "names a texture, which needs a scene file's folder")
                );
            }
        }
        match self.kind.as_str() {
            "diffuse" => Ok(Material::diffuse(self.unit_color(
                "color",
                &self.color,
                [0.8; 3],
            )?)),
            "phong" => self.build_phong(),
            "conductor" => self.build_conductor(),
            "dielectric" => self.build_dielectric(),
            "leaf" => self.build_leaf(),
            "emissive" => self.build_emissive(),
            _ => unreachable!("TYPES and this match list the same names"),
        }
    }

    fn build_phong(&self) -> Result<Material, MaterialError> {
        let exponent = self.exponent.unwrap_or(32.0);
        if !(exponent.is_finite() && (0.0..=1e6).contains(&exponent)) {
            return Err(self.invalid("exponent", format!("must be in [0, 1e6], got {exponent}")));
        }
        let ior = self.ior.unwrap_or(1.5);
        if !(ior.is_finite() && ior >= 1.0) {
            return Err(self.invalid("ior", format!("must be >= 1.0, got {ior}")));
        }
        Ok(Material::Phong(Phong::new(WhittedCoeffs {
            ka: self.unit_color("ka", &self.ka, [0.0; 3])?,
            kd: self.unit_color("kd", &self.kd, [0.5; 3])?,
            ks: self.unit_color("ks", &self.ks, [0.0; 3])?,
            exponent,
            kr: self.unit_color("kr", &self.kr, [0.0; 3])?,
            kt: self.unit_color("kt", &self.kt, [0.0; 3])?,
            ior,
        })))
    }

    fn build_dielectric(&self) -> Result<Material, MaterialError> {
        let ior = self.ior.unwrap_or(1.5);
        if !(ior.is_finite() && ior > 1.0) {
            return Err(self.invalid("ior", format!("must be > 1.0, got {ior}")));
        }
        Ok(Material::Dielectric(Dielectric {
            ior,
            tint: self.unit_color("color", &self.color, [1.0; 3])?,
        }))
    }

    fn build_leaf(&self) -> Result<Material, MaterialError> {
        let r0 = self.unit_color("color", &self.color, [0.10, 0.30, 0.05])?;
        let t0 = self.unit_color("transmittance", &self.transmittance, [0.10, 0.35, 0.05])?;
        let r1 = self.unit_color("back_color", &self.back_color, r0.to_array())?;
        let t1 = self.unit_color(
            "back_transmittance",
            &self.back_transmittance,
            t0.to_array(),
        )?;
        let back_field = if self.back_transmittance.is_some() {
            "back_transmittance"
        } else {
            "back_color"
        };
        for (field, side, r, t) in [
            ("transmittance", "front", r0, t0),
            (back_field, "back", r1, t1),
        ] {
            if (r + t).max_element() > 1.0 + 1e-6 {
                return Err(self.invalid(
                    field,
                    format!(
                        "makes the {side} reflectance + transmittance exceed 1 (got {:?})",
                        (r + t).to_array()
                    ),
                ));
            }
        }
        Ok(Material::Leaf(Leaf {
            reflectance: [r0, r1],
            transmittance: [t0, t1],
        }))
    }

    fn build_emissive(&self) -> Result<Material, MaterialError> {
        let c = self.constant("color", &self.color)?.unwrap_or([1.0; 3]);
        if !c.iter().all(|x| x.is_finite() && *x >= 0.0) {
            return Err(self.invalid("color", format!("must be finite and >= 0, got {c:?}")));
        }
        let s = self.strength.unwrap_or(1.0);
        if !(s.is_finite() && s >= 0.0) {
            return Err(self.invalid("strength", format!("must be finite and >= 0, got {s}")));
        }
        Ok(Material::emissive(
            Vec3::from(c) * s,
            self.two_sided.unwrap_or(false),
        ))
    }

    fn build_conductor(&self) -> Result<Material, MaterialError> {
        let alpha_u = self.unit_scalar("roughness", &self.roughness, 0.0)?;
        let alpha_v = self.unit_scalar("roughness_v", &self.roughness_v, alpha_u)?;
        let sources = [
            self.metal.is_some(),
            self.eta.is_some() || self.k.is_some(),
            self.color.is_some(),
        ];
        match sources.iter().filter(|s| **s).count() {
            0 => {
                return Err(self.invalid(
                    "metal",
                    "is required: give metal = \"gold\" | \"silver\" | \"copper\" | \"aluminium\", or eta and k, or an F0 color",
                ));
            }
            1 => {}
            _ => {
                let field = if self.metal.is_some() && sources[1] {
                    if self.eta.is_some() { "eta" } else { "k" }
                } else {
                    "color"
                };
                return Err(self.invalid(
                    field,
                    "conflicts with another Fresnel source: use only one of metal, eta + k, color",
                ));
            }
        }
        let fresnel = if let Some(name) = &self.metal {
            let key = match name.to_ascii_lowercase().as_str() {
                "aluminum" => "aluminium".to_string(),
                n => n.to_string(),
            };
            let Some((_, eta, k)) = METALS.iter().find(|m| m.0 == key) else {
                return Err(self.invalid(
                    "metal",
                    format!(
                        "names unknown metal \"{name}\" (known: gold, silver, copper, aluminium)"
                    ),
                ));
            };
            ConductorFresnel::Complex {
                eta: Vec3::from(*eta),
                k: Vec3::from(*k),
            }
        } else if sources[1] {
            let Some(eta) = self.eta else {
                return Err(self.invalid("eta", "is required together with \"k\""));
            };
            let Some(k) = self.k else {
                return Err(self.invalid("k", "is required together with \"eta\""));
            };
            if !eta.iter().all(|x| x.is_finite() && *x > 0.0) {
                return Err(self.invalid("eta", format!("must have components > 0, got {eta:?}")));
            }
            if !k.iter().all(|x| x.is_finite() && *x >= 0.0) {
                return Err(self.invalid("k", format!("must have components >= 0, got {k:?}")));
            }
            ConductorFresnel::Complex {
                eta: Vec3::from(eta),
                k: Vec3::from(k),
            }
        } else {
            ConductorFresnel::Schlick {
                f0: self.unit_color("color", &self.color, [1.0; 3])?,
            }
        };
        Ok(Material::Conductor(Conductor::new(
            fresnel, alpha_u, alpha_v,
        )))
    }
}

// ---------------------------------------------------------------------------
// Textured fields

impl MaterialDesc {
    /// Builds the material with its textures: each texture-valued field is
    /// loaded into `set` (file names relative to `base_dir`; a file already
    /// in the set is not loaded again) and bound to the field, and the
    /// material is built with that field at zero. A textured `color` (or
    /// `transmittance`, `roughness`) also drives `back_color`
    /// (`back_transmittance`, `roughness_v`) when that is not given, as
    /// their constant defaults do.
    pub fn build_textured(
        &self,
        set: &mut TextureSet,
        base_dir: &Path,
    ) -> Result<(Material, MaterialTextures), MaterialError> {
        self.check_fields()?;
        let mut plain = self.clone();
        let mut tex = MaterialTextures::default();
        let emissive = self.kind == "emissive";
        let colours = [
            ("color", TexturedField::Color, &mut plain.color),
            ("ka", TexturedField::Ka, &mut plain.ka),
            ("kd", TexturedField::Kd, &mut plain.kd),
            ("ks", TexturedField::Ks, &mut plain.ks),
            ("kr", TexturedField::Kr, &mut plain.kr),
            ("kt", TexturedField::Kt, &mut plain.kt),
            (
                "transmittance",
                TexturedField::Transmittance,
                &mut plain.transmittance,
            ),
            (
                "back_color",
                TexturedField::BackColor,
                &mut plain.back_color,
            ),
            (
                "back_transmittance",
                TexturedField::BackTransmittance,
                &mut plain.back_transmittance,
            ),
        ];
        for (name, field, slot) in colours {
            let Some(t) = slot.as_ref().and_then(Param::texture) else {
                continue;
            };
            if emissive {
                return Err(self.invalid(
                    name,
                    "of an emissive material must be a colour, not a texture",
                ));
            }
            tex.fields
                .push((field, self.load(set, base_dir, name, &t, Encoding::Srgb)?));
            *slot = Some(Param::Value([0.0; 3]));
        }
        let scalars = [
            ("roughness", TexturedField::Roughness, &mut plain.roughness),
            (
                "roughness_v",
                TexturedField::RoughnessV,
                &mut plain.roughness_v,
            ),
        ];
        for (name, field, slot) in scalars {
            let Some(t) = slot.as_ref().and_then(Param::texture) else {
                continue;
            };
            tex.fields
                .push((field, self.load(set, base_dir, name, &t, Encoding::Linear)?));
            *slot = Some(Param::Value(0.0));
        }
        for (front, back, given) in [
            (
                TexturedField::Color,
                TexturedField::BackColor,
                self.back_color.is_some(),
            ),
            (
                TexturedField::Transmittance,
                TexturedField::BackTransmittance,
                self.back_transmittance.is_some(),
            ),
            (
                TexturedField::Roughness,
                TexturedField::RoughnessV,
                self.roughness_v.is_some(),
            ),
        ] {
            let follows = matches!(self.kind.as_str(), "leaf" | "conductor") && !given;
            if let Some(&(_, id)) = tex.fields.iter().find(|(f, _)| *f == front)
                && follows
            {
                tex.fields.push((back, id));
            }
        }
        tex.alpha = self.cutout(set, base_dir)?;
        if let Some(t) = &self.normal_map {
            tex.normal_map = Some(self.load(set, base_dir, "normal_map", t, Encoding::Linear)?);
        }
        plain.alpha = None;
        plain.alpha_threshold = None;
        plain.normal_map = None;
        Ok((plain.build()?, tex))
    }

    /// The unknown-type and unused-field checks of [`MaterialDesc::build`].
    fn check_fields(&self) -> Result<(), MaterialError> {
        let Some((kind, allowed)) = TYPES.iter().find(|(t, _)| *t == self.kind) else {
            return Err(MaterialError::UnknownType {
                material: self.name.clone(),
                kind: self.kind.clone(),
            });
        };
        match self
            .set_fields()
            .into_iter()
            .find(|(f, set)| *set && !allowed.contains(f))
        {
            Some((field, _)) => Err(MaterialError::UnusedField {
                material: self.name.clone(),
                field,
                kind: kind.to_string(),
            }),
            None => Ok(()),
        }
    }

    /// The `alpha` cut-out and its `alpha_threshold` (default 0.5, in [0, 1]).
    fn cutout(
        &self,
        set: &mut TextureSet,
        base_dir: &Path,
    ) -> Result<Option<Cutout>, MaterialError> {
        let threshold = self.alpha_threshold.unwrap_or(0.5);
        if !(0.0..=1.0).contains(&threshold) {
            return Err(self.invalid(
                "alpha_threshold",
                format!("must be in [0, 1], got {threshold}"),
            ));
        }
        let Some(t) = &self.alpha else {
            if self.alpha_threshold.is_some() {
                return Err(self.invalid("alpha_threshold", "needs an \"alpha\" texture"));
            }
            return Ok(None);
        };
        // A PNG with an alpha channel is read as colour (its alpha is
        // linear either way), so that `color` and `alpha` naming the same
        // file share one texture; a grey or RGB mask is data.
        let (file, _, _) = t.parts();
        let path = base_dir.join(file);
        let has_alpha = match set.drawn(file) {
            Some(img) => img.channels % 2 == 0,
            None => crate::render::texture::image::png_header(&path)
                .is_ok_and(|(_, _, colour_type)| colour_type == 4 || colour_type == 6),
        };
        let encoding = if has_alpha {
            Encoding::Srgb
        } else {
            Encoding::Linear
        };
        let texture = self.load(set, base_dir, "alpha", t, encoding)?;
        Ok(Some(Cutout { texture, threshold }))
    }

    fn load(
        &self,
        set: &mut TextureSet,
        base_dir: &Path,
        field: &'static str,
        t: &TextureParam,
        default_encoding: Encoding,
    ) -> Result<TextureId, MaterialError> {
        let (file, wrap, encoding) = t.parts();
        let (encoding, wrap) = (
            encoding.unwrap_or(default_encoding),
            wrap.unwrap_or_default(),
        );
        // A `[[texture]]` name takes the place of a file.
        if let Some(id) = set.load_drawn(file, encoding, wrap) {
            return Ok(id);
        }
        set.load(&base_dir.join(file), encoding, wrap)
            .map_err(|source| MaterialError::Texture {
                material: self.name.clone(),
                field,
                source,
            })
    }
}
