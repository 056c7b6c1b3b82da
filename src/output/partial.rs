//! Partial EXRs: one part of a render (a rectangle of the image, a range
//! of each pixel's samples), as `sylva render --region`, `--tile` and
//! `--spp-range` write them and `sylva merge` reads them.
//!
//! A part is an ordinary OpenEXR file: its display window is the whole
//! image and its data window the part's rectangle, so any EXR viewer shows
//! it in place. The header's `sylva.*` attributes (text) say what it
//! belongs to:
//!
//! | attribute | value |
//! |---|---|
//! | `sylva.part` | format version, `1` |
//! | `sylva.scene` | FNV-1a 64 hash of the scene file's bytes, 16 hex digits |
//! | `sylva.options` | the command-line options that change the image (`lod=on,tlas=balanced`) |
//! | `sylva.seed` | the sampling seed |
//! | `sylva.frame` | the animation frame |
//! | `sylva.spp` | samples per pixel of the whole render |
//! | `sylva.samples` | this part's samples of each pixel, `a..b` |
//! | `sylva.region` | this part's rectangle, `x0,y0,x1,y1` (half-open) |
//! | `sylva.exposure` | the PNG exposure of the scene |
//!
//! A part holding every sample of its pixels stores the finished pixels,
//! the channels of the final EXR (`R G B`, `albedo.*`, `normal.*`,
//! `depth.Z`, f32). A part holding a sample range stores each pixel's exact
//! sums (see `render::film::PixelSum`): every channel's 128-bit
//! fixed-point sum as four u32 channels `sum.C.0` (least significant) to
//! `sum.C.3`, with C one of `R G B aR aG aB nX nY nZ` (radiance, albedo,
//! normal), and `depth.Z` when the range starts at sample 0.

use super::OutputError;
use exr::prelude::*;
use glam::Vec3;
use std::path::{Path, PathBuf};
use std::result::Result;

/// The format version this module writes and reads.
pub const VERSION: u32 = 1;

/// What a part belongs to and which part it is.
#[derive(Clone, Debug, PartialEq)]
pub struct PartHeader {
    /// FNV-1a 64 of the scene file's bytes.
    pub scene: u64,
    /// The options besides size, samples and seed that change the image.
    pub options: String,
    pub seed: u64,
    pub frame: u32,
    pub width: u32,
    pub height: u32,
    pub spp: u32,
    /// `[start, end)` of each pixel's samples.
    pub samples: [u32; 2],
    /// `[x0, y0, x1, y1]`, half-open.
    pub region: [u32; 4],
    pub exposure: f32,
}

/// Finished pixels, row-major over a rectangle.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Finished {
    pub color: Vec<Vec3>,
    pub albedo: Vec<Vec3>,
    pub normal: Vec<Vec3>,
    pub depth: Vec<f32>,
}

/// The exact sums of a pixel's samples: each channel in 128-bit fixed
/// point with 64 fractional bits.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PixelSum {
    pub color: [i128; 3],
    pub albedo: [i128; 3],
    pub normal: [i128; 3],
}

impl PixelSum {
    /// The nine channels in the order of [`SUM_CHANNELS`].
    pub fn channels(&self) -> [i128; 9] {
        let [r, g, b] = self.color;
        let [ar, ag, ab] = self.albedo;
        let [nx, ny, nz] = self.normal;
        [r, g, b, ar, ag, ab, nx, ny, nz]
    }

    pub fn from_channels(c: [i128; 9]) -> PixelSum {
        PixelSum {
            color: [c[0], c[1], c[2]],
            albedo: [c[3], c[4], c[5]],
            normal: [c[6], c[7], c[8]],
        }
    }
}

/// The sum channels' names, in [`PixelSum::channels`] order.
pub const SUM_CHANNELS: [&str; 9] = ["R", "G", "B", "aR", "aG", "aB", "nX", "nY", "nZ"];

/// A part's pixels: finished (every sample) or sums (a sample range).
#[derive(Clone, Debug, PartialEq)]
pub enum Pixels {
    Finished(Finished),
    /// Sums, and the first sample's depth when the range starts at 0
    /// (empty otherwise).
    Sums {
        sums: Vec<PixelSum>,
        depth: Vec<f32>,
    },
}

impl Pixels {
    pub fn len(&self) -> usize {
        match self {
            Pixels::Finished(f) => f.color.len(),
            Pixels::Sums { sums, .. } => sums.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One part: its header and its pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct Part {
    pub header: PartHeader,
    pub pixels: Pixels,
}

/// An error reading a part.
#[derive(Debug, thiserror::Error)]
pub enum PartError {
    #[error("{}: {message}", path.display())]
    Read { path: PathBuf, message: String },
    #[error("{}: not a Sylva partial EXR (no `sylva.part` attribute): render it with --region, --tile or --spp-range", path.display())]
    NotAPart { path: PathBuf },
    #[error("{}: header attribute `{name}`: {message}", path.display())]
    Header {
        path: PathBuf,
        name: String,
        message: String,
    },
}

/// FNV-1a, 64 bits: the scene hash of the header.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

fn f32_channel(name: &str, data: Vec<f32>) -> AnyChannel<FlatSamples> {
    AnyChannel::new(name, FlatSamples::F32(data))
}

fn vec3_channels(out: &mut Vec<AnyChannel<FlatSamples>>, names: [&str; 3], data: &[Vec3]) {
    for (c, name) in names.iter().enumerate() {
        out.push(f32_channel(name, data.iter().map(|v| v[c]).collect()));
    }
}

/// The channels of finished pixels, named as the final EXR names them.
fn finished_channels(f: &Finished) -> Vec<AnyChannel<FlatSamples>> {
    let mut ch = Vec::new();
    vec3_channels(&mut ch, ["R", "G", "B"], &f.color);
    vec3_channels(&mut ch, ["albedo.R", "albedo.G", "albedo.B"], &f.albedo);
    vec3_channels(&mut ch, ["normal.X", "normal.Y", "normal.Z"], &f.normal);
    ch.push(f32_channel("depth.Z", f.depth.clone()));
    ch
}

fn sum_channels(sums: &[PixelSum], depth: &[f32]) -> Vec<AnyChannel<FlatSamples>> {
    let mut ch = Vec::new();
    for (c, name) in SUM_CHANNELS.iter().enumerate() {
        for word in 0..4 {
            let data = sums
                .iter()
                .map(|s| (s.channels()[c] as u128 >> (32 * word)) as u32)
                .collect();
            ch.push(AnyChannel::new(
                format!("sum.{name}.{word}").as_str(),
                FlatSamples::U32(data),
            ));
        }
    }
    if !depth.is_empty() {
        ch.push(f32_channel("depth.Z", depth.to_vec()));
    }
    ch
}

fn header_attributes(h: &PartHeader) -> Vec<(String, String)> {
    let [x0, y0, x1, y1] = h.region;
    vec![
        ("sylva.part".into(), VERSION.to_string()),
        ("sylva.scene".into(), format!("{:016x}", h.scene)),
        ("sylva.options".into(), h.options.clone()),
        ("sylva.seed".into(), h.seed.to_string()),
        ("sylva.frame".into(), h.frame.to_string()),
        ("sylva.spp".into(), h.spp.to_string()),
        (
            "sylva.samples".into(),
            format!("{}..{}", h.samples[0], h.samples[1]),
        ),
        ("sylva.region".into(), format!("{x0},{y0},{x1},{y1}")),
        ("sylva.exposure".into(), format!("{:?}", h.exposure)),
    ]
}

/// Writes a part atomically.
pub fn write_part(path: &Path, part: &Part) -> Result<(), OutputError> {
    let h = &part.header;
    let [x0, y0, x1, y1] = h.region;
    let (w, ht) = ((x1 - x0) as usize, (y1 - y0) as usize);
    let channels = match &part.pixels {
        Pixels::Finished(f) => finished_channels(f),
        Pixels::Sums { sums, depth } => sum_channels(sums, depth),
    };
    let mut attributes = LayerAttributes::named("sylva");
    attributes.layer_position = Vec2(x0 as i32, y0 as i32);
    for (k, v) in header_attributes(h) {
        attributes.other.insert(
            Text::from(k.as_str()),
            AttributeValue::Text(Text::from(v.as_str())),
        );
    }
    let layer = Layer::new(
        (w, ht),
        attributes,
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(channels.into_iter().collect()),
    );
    let mut image = Image::from_layer(layer);
    image.attributes.display_window =
        IntegerBounds::new((0, 0), (h.width as usize, h.height as usize));
    super::exr::write_image(path, &image)
}

/// Reads a part, checking its header's size against the file's first.
pub fn read_part(path: &Path) -> Result<Part, PartError> {
    let fail = |message: String| PartError::Read {
        path: path.to_path_buf(),
        message,
    };
    let bytes = crate::input::read(path).map_err(|e| fail(e.to_string()))?;
    super::exr::check_header(&bytes).map_err(fail)?;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .from_buffered(std::io::Cursor::new(bytes))
        .map_err(|e| fail(e.to_string()))?;
    let layer = image
        .layer_data
        .first()
        .ok_or_else(|| fail("the file has no layer".into()))?;
    let header = parse_header(path, &layer.attributes, &image.attributes)?;
    let [x0, y0, x1, y1] = header.region;
    let pos = layer.attributes.layer_position;
    let size = layer.size;
    if (pos.0 as i64, pos.1 as i64) != (x0 as i64, y0 as i64)
        || (size.0, size.1) != ((x1 - x0) as usize, (y1 - y0) as usize)
    {
        return Err(fail(format!(
            "the data window ({},{} size {}x{}) is not the region {x0},{y0},{x1},{y1} of its header",
            pos.0, pos.1, size.0, size.1
        )));
    }
    let n = size.0 * size.1;
    let channel = |name: &str| layer.channel_data.list.iter().find(|c| c.name == *name);
    let f32s = |name: &str| -> Result<Vec<f32>, PartError> {
        match channel(name).map(|c| &c.sample_data) {
            Some(FlatSamples::F32(v)) if v.len() == n => Ok(v.clone()),
            Some(_) => Err(fail(format!("channel {name} is not {n} f32 samples"))),
            None => Err(fail(format!("channel {name} is missing"))),
        }
    };
    let vec3s = |names: [&str; 3]| -> Result<Vec<Vec3>, PartError> {
        let [a, b, c] = [f32s(names[0])?, f32s(names[1])?, f32s(names[2])?];
        Ok((0..n).map(|i| Vec3::new(a[i], b[i], c[i])).collect())
    };
    let samples = header.samples;
    let pixels = if samples == [0, header.spp] {
        Pixels::Finished(Finished {
            color: vec3s(["R", "G", "B"])?,
            albedo: vec3s(["albedo.R", "albedo.G", "albedo.B"])?,
            normal: vec3s(["normal.X", "normal.Y", "normal.Z"])?,
            depth: f32s("depth.Z")?,
        })
    } else {
        let mut sums = vec![[0u128; 9]; n];
        for (c, name) in SUM_CHANNELS.iter().enumerate() {
            for word in 0..4 {
                let full = format!("sum.{name}.{word}");
                let data = match channel(&full).map(|c| &c.sample_data) {
                    Some(FlatSamples::U32(v)) if v.len() == n => v,
                    Some(_) => return Err(fail(format!("channel {full} is not {n} u32 samples"))),
                    None => return Err(fail(format!("channel {full} is missing"))),
                };
                for (s, &v) in sums.iter_mut().zip(data) {
                    s[c] |= (v as u128) << (32 * word);
                }
            }
        }
        let sums = sums
            .into_iter()
            .map(|s| PixelSum::from_channels(s.map(|v| v as i128)))
            .collect();
        let depth = if samples[0] == 0 {
            f32s("depth.Z")?
        } else {
            Vec::new()
        };
        Pixels::Sums { sums, depth }
    };
    Ok(Part { header, pixels })
}

fn parse_header(
    path: &Path,
    layer: &LayerAttributes,
    image: &ImageAttributes,
) -> Result<PartHeader, PartError> {
    let text = |name: &str| -> Option<String> {
        match layer.other.get(&Text::from(name)) {
            Some(AttributeValue::Text(t)) => Some(t.to_string()),
            _ => None,
        }
    };
    if text("sylva.part").is_none() {
        return Err(PartError::NotAPart {
            path: path.to_path_buf(),
        });
    }
    let bad = |name: &str, message: String| PartError::Header {
        path: path.to_path_buf(),
        name: name.to_string(),
        message,
    };
    let get = |name: &str| text(name).ok_or_else(|| bad(name, "missing".into()));
    fn num<T: std::str::FromStr>(s: &str) -> Option<T> {
        s.trim().parse().ok()
    }
    let field = |name: &str| -> Result<u64, PartError> {
        let s = get(name)?;
        num(&s).ok_or_else(|| bad(name, format!("\"{s}\" is not a whole number")))
    };
    let version = field("sylva.part")?;
    if version != VERSION as u64 {
        return Err(bad(
            "sylva.part",
            format!("version {version}; this Sylva reads version {VERSION}"),
        ));
    }
    let scene_text = get("sylva.scene")?;
    let scene = u64::from_str_radix(&scene_text, 16).map_err(|_| {
        bad(
            "sylva.scene",
            format!("\"{scene_text}\" is not 16 hex digits"),
        )
    })?;
    let small = |name: &str| -> Result<u32, PartError> {
        u32::try_from(field(name)?).map_err(|_| bad(name, "above 2^32 - 1".into()))
    };
    let samples_text = get("sylva.samples")?;
    let samples = samples_text
        .split_once("..")
        .and_then(|(a, b)| Some([num::<u32>(a)?, num::<u32>(b)?]))
        .filter(|[a, b]| a < b)
        .ok_or_else(|| {
            bad(
                "sylva.samples",
                format!("\"{samples_text}\" is not a..b with a < b"),
            )
        })?;
    let region_text = get("sylva.region")?;
    let region: Vec<u32> = region_text.split(',').filter_map(num).collect();
    let region: [u32; 4] = region
        .try_into()
        .ok()
        .filter(|[x0, y0, x1, y1]: &[u32; 4]| x0 < x1 && y0 < y1)
        .ok_or_else(|| {
            bad(
                "sylva.region",
                format!("\"{region_text}\" is not x0,y0,x1,y1"),
            )
        })?;
    let exposure_text = get("sylva.exposure")?;
    let exposure: f32 = num(&exposure_text)
        .filter(|e: &f32| *e > 0.0 && e.is_finite())
        .ok_or_else(|| {
            bad(
                "sylva.exposure",
                format!("\"{exposure_text}\" is not a positive number"),
            )
        })?;
    let display = image.display_window;
    let header = PartHeader {
        scene,
        options: get("sylva.options")?,
        seed: field("sylva.seed")?,
        frame: small("sylva.frame")?,
        width: display.size.0 as u32,
        height: display.size.1 as u32,
        spp: small("sylva.spp")?,
        samples,
        region,
        exposure,
    };
    if display.position.0 != 0 || display.position.1 != 0 {
        return Err(bad(
            "displayWindow",
            "must start at 0,0 (the whole image)".into(),
        ));
    }
    if samples[1] > header.spp {
        return Err(bad(
            "sylva.samples",
            format!("{samples_text} is not inside 0..{} (sylva.spp)", header.spp),
        ));
    }
    if region[2] > header.width || region[3] > header.height {
        return Err(bad(
            "sylva.region",
            format!(
                "{region_text} is not inside the {}x{} image (displayWindow)",
                header.width, header.height
            ),
        ));
    }
    Ok(header)
}
