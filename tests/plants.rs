//! The plant generators (issue 19): Weber and Penn's trees against values
//! computed by hand from the paper's formulas, Vogel's phyllotaxis,
//! determinism, level-of-detail chains and bad input.

use std::path::{Path, PathBuf};
use sylva::lsystem::Detail;
use sylva::plants::weber_penn::shape::{Envelope, Shape};
use sylva::plants::weber_penn::{self, Params};
use sylva::plants::{GrowError, Skeleton, phyllotaxis};

fn close(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol
}

/// The eight shapes and the envelope at ratios where the paper's
/// formulas give round numbers (section 4.3).
#[test]
fn shape_ratios_at_known_ratios() {
    let env = Envelope {
        peak: 0.5,
        power_low: 0.5,
        power_high: 0.5,
    };
    let cases: [(Shape, f32, f32); 20] = [
        (Shape::Conical, 0.35, 0.48),
        (Shape::Conical, 1.0, 1.0),
        (Shape::Spherical, 0.5, 1.0),
        (
            Shape::Spherical,
            0.25,
            0.2 + 0.8 * std::f32::consts::FRAC_1_SQRT_2,
        ),
        (Shape::Hemispherical, 1.0, 1.0),
        (
            Shape::Hemispherical,
            0.5,
            0.2 + 0.8 * std::f32::consts::FRAC_1_SQRT_2,
        ),
        (Shape::Cylindrical, 0.3, 1.0),
        (Shape::TaperedCylindrical, 0.5, 0.75),
        (Shape::Flame, 0.35, 0.5),
        (Shape::Flame, 0.7, 1.0),
        (Shape::Flame, 0.85, 0.5),
        (Shape::InverseConical, 0.5, 0.6),
        (Shape::InverseConical, 0.0, 1.0),
        (Shape::TendFlame, 0.35, 0.75),
        (Shape::TendFlame, 0.85, 0.75),
        (Shape::TendFlame, 0.7, 1.0),
        (Shape::Envelope, 0.25, std::f32::consts::FRAC_1_SQRT_2),
        (Shape::Envelope, 0.5, 1.0),
        (Shape::Envelope, 0.875, 0.5),
        (Shape::Envelope, 1.2, 0.0),
    ];
    for (shape, ratio, want) in cases {
        let got = shape.ratio(ratio, &env);
        assert!(
            close(got, want, 1e-5),
            "{shape:?}({ratio}) = {got}, want {want}"
        );
    }
    // The paper's numbering: shape 7 is tend flame, 0 conical.
    let mut p = Params::quaking_aspen();
    assert_eq!(p.shape(), Shape::TendFlame);
    p.shape = 0;
    assert_eq!(p.shape(), Shape::Conical);
}

/// Quaking aspen with its variations off, so every length follows from
/// the paper's formulas alone.
fn exact_aspen() -> Params {
    Params {
        scale_v: 0.0,
        length_v: [0.0; 4],
        ..Params::quaking_aspen()
    }
}

fn children_of(sk: &Skeleton, parent: usize) -> Vec<usize> {
    (0..sk.stems.len())
        .filter(|&i| sk.stems[i].parent == parent as u32)
        .collect()
}

/// Trunk 13 m (scale 13, length 1), radius 13 * 0.015 = 0.195 m.
/// Level 1: branches[1] = 50 children above base_size 0.4. Per trunk
/// segment (curve_res 3) the density is 50 / (3 * 0.6) = 27.78: segment 1
/// holds 27.78 * 0.8 = 22.2 -> 22 of them over z in [0.4, 2/3], segment 2
/// 27.78 + 0.22 -> 28. The lowest sits at z = 0.4 + (2/3 - 0.4) * 0.5 / 22
/// = 0.40606, offset 5.2788 m; ratio (13 - 5.2788) / (13 - 5.2) = 0.98990,
/// tend flame 0.5 + 0.5 (1 - 0.9899) / 0.3 = 0.51684, so its length is
/// 13 * 0.3 * 0.51684 = 2.01567 m and its radius 0.195 (2.01567 /
/// 13)^1.2 = 0.020824 m. It bears branches[2] (0.2 + 0.8 (2.01567 / 13) /
/// 0.3) = 18.40 -> 18 children, each 0.6 (2.01567 - 0.6 offset) long.
#[test]
fn weber_penn_aspen_counts_and_lengths_match_the_paper() {
    let p = exact_aspen();
    let sk = weber_penn::grow(&p, 7).unwrap();
    let trunk = &sk.stems.iter().position(|s| s.level == 0).unwrap();
    let t = sk.stems[*trunk];
    assert!(close(t.length, 13.0, 1e-4), "trunk {}", t.length);
    assert!(
        close(t.radius, 0.195 * (1.0 + 0.6 * 0.99), 1e-4),
        "flared base {}",
        t.radius
    );
    let level1 = children_of(&sk, *trunk);
    assert_eq!(level1.len(), 50, "level-1 branch count");
    assert_eq!(sk.stems_per_level()[1], 50);
    for &i in &level1 {
        let s = sk.stems[i];
        let ratio = (13.0 - s.offset) / (13.0 - 0.4 * 13.0);
        let want = 13.0 * 0.3 * Shape::TendFlame.ratio(ratio, &p.envelope());
        assert!(
            close(s.length, want, 1e-4),
            "child at {}: {} != {want}",
            s.offset,
            s.length
        );
        assert!(s.offset >= 0.4 * 13.0, "below the base: {}", s.offset);
    }
    let low = *level1
        .iter()
        .min_by(|&&a, &&b| sk.stems[a].offset.total_cmp(&sk.stems[b].offset))
        .unwrap();
    let s = sk.stems[low];
    assert!(close(s.offset, 5.2788, 1e-3), "lowest offset {}", s.offset);
    assert!(close(s.length, 2.01567, 1e-3), "lowest length {}", s.length);
    assert!(
        close(s.radius, 0.020824, 1e-4),
        "lowest radius {}",
        s.radius
    );
    let level2 = children_of(&sk, low);
    assert_eq!(level2.len(), 18, "children of the lowest branch");
    for &i in &level2 {
        let c = sk.stems[i];
        let want = 0.6 * (s.length - 0.6 * c.offset);
        assert!(close(c.length, want, 1e-4), "{} != {want}", c.length);
        assert!(c.offset <= s.length + 1e-4);
    }
    // Leaves on the last level: 25 (0.5 + 0.5 offset / L_parent) per stem,
    // so 12.5 to 25 each.
    let n2 = sk.stems_per_level()[2];
    assert!(
        sk.cards.len() >= 12 * n2 && sk.cards.len() <= 25 * n2,
        "{} leaves on {n2}",
        sk.cards.len()
    );
}

/// The paper's taper: a cone for 1, a cylinder for 0, a hemispherical
/// end for 2.
#[test]
fn weber_penn_taper() {
    use sylva::plants::weber_penn::stem::taper_radius;
    assert!(close(taper_radius(1.0, 0.2, 5.0, 0.25), 0.15, 1e-6));
    assert!(close(taper_radius(0.0, 0.2, 5.0, 0.9), 0.2, 1e-6));
    assert!(close(taper_radius(0.5, 0.2, 5.0, 0.5), 0.15, 1e-6));
    // Taper 2: a cylinder ending in a hemisphere of its radius: at 0.1 m
    // from the tip sqrt(0.2^2 - 0.1^2).
    let z = 1.0 - 0.1 / 5.0;
    assert!(close(
        taper_radius(2.0, 0.2, 5.0, z),
        (0.04f32 - 0.01).sqrt(),
        1e-5
    ));
    assert!(close(taper_radius(2.0, 0.2, 5.0, 0.5), 0.2, 1e-6));
}

fn mesh_bytes(sk: &Skeleton, d: &Detail) -> Vec<u8> {
    let mut out = Vec::new();
    sylva::geometry::ply::write_ply_to(&mut out, &sk.mesh(d)).unwrap();
    out
}

/// Same parameters and seed, same mesh bytes; another seed, another tree.
#[test]
fn generators_are_deterministic() {
    for preset in weber_penn::PRESETS {
        let p = Params::preset(preset).unwrap();
        let p = Params {
            levels: p.levels.min(3),
            ..p
        };
        let a = weber_penn::grow(&p, 11).unwrap();
        let b = weber_penn::grow(&p, 11).unwrap();
        assert_eq!(
            mesh_bytes(&a, &Detail::full()),
            mesh_bytes(&b, &Detail::full()),
            "{preset}"
        );
        let c = weber_penn::grow(&p, 12).unwrap();
        assert_ne!(a, c, "{preset}: seeds 11 and 12 grew the same tree");
        assert!(!a.cards.is_empty(), "{preset} has no leaves");
    }
    let p = phyllotaxis::Params::sunflower();
    let (a, b) = (phyllotaxis::grow(&p, 3), phyllotaxis::grow(&p, 3));
    assert_eq!(
        mesh_bytes(&a, &Detail::full()),
        mesh_bytes(&b, &Detail::full())
    );
}

/// Vogel's model: floret n at n * 137.5 degrees and c sqrt(n), c = head
/// radius / sqrt(florets); the rays ring the disc.
#[test]
fn phyllotaxis_angles_and_radii() {
    for p in [
        phyllotaxis::Params::sunflower(),
        phyllotaxis::Params::daisy(),
    ] {
        let p = phyllotaxis::Params {
            head_tilt: 0.0,
            ..p
        };
        let sk = phyllotaxis::grow(&p, 5);
        let stem = sk.stems[0];
        let top = sk.points[stem.end as usize - 1];
        let florets: Vec<_> = sk
            .cards
            .iter()
            .filter(|c| c.uv == p.floret_uv && c.slot == 2)
            .map(|c| c.base + c.axis * (0.5 * c.length) - top)
            .collect();
        assert_eq!(florets.len(), p.florets as usize);
        let c = p.c();
        assert!(close(c, p.head_radius / (p.florets as f32).sqrt(), 1e-9));
        let mut prev: Option<f32> = None;
        for (i, f) in florets.iter().enumerate() {
            let n = (i + 1) as f32;
            let r = (f.x * f.x + f.z * f.z).sqrt();
            assert!(
                close(r, c * n.sqrt(), 1e-5 * p.head_radius.max(1.0)),
                "floret {n}: r {r}"
            );
            let angle = f.z.atan2(f.x).to_degrees();
            if let Some(a) = prev {
                // Successive florets differ by the golden angle (mod 360,
                // either sense: the head's frame may mirror atan2's).
                let d = (angle - a).rem_euclid(360.0);
                let d = d.min(360.0 - d);
                assert!(close(d, 137.5078, 0.02), "floret {n}: step {d}");
            }
            prev = Some(angle);
        }
        let rays = sk.cards.iter().filter(|c| c.uv == p.petal_uv).count();
        assert_eq!(rays, p.petals as usize);
    }
    assert!(close(
        phyllotaxis::GOLDEN_ANGLE,
        360.0 * (1.0 - 2.0 / (1.0 + 5f32.sqrt())),
        1e-3
    ));
}

/// A generated plant gets the same kind of chain as an L-system plant:
/// about half the triangles per level, errors non-decreasing, cards
/// thinned as a nested subset.
#[test]
fn skeleton_lod_chain_halves() {
    let p = Params::quaking_aspen();
    let sk = weber_penn::grow(&p, 0).unwrap();
    let (levels, _) =
        sylva::scene::plants::lod_levels_for_skeleton(&sk, &sylva::scene::LodPolicy::default());
    assert!(levels.len() >= 3, "{} levels", levels.len());
    assert_eq!(levels[0].mesh, sk.mesh(&Detail::full()));
    for w in levels.windows(2) {
        let (a, b) = (
            w[0].mesh.triangles.len() as f64,
            w[1].mesh.triangles.len() as f64,
        );
        assert!(b >= 0.35 * a && b <= 0.65 * a, "{a} -> {b}");
        assert!(w[1].error >= w[0].error);
    }
    // Every leaf is two triangles with UVs inside the atlas cell.
    let m = sk.mesh(&Detail::full());
    let leaf_tris = (0..m.triangles.len()).filter(|&t| m.slot(t) == 1).count();
    assert_eq!(leaf_tris, 2 * sk.cards.len());
    let [u0, v0, u1, v1] = p.leaf_uv();
    for t in (0..m.triangles.len()).filter(|&t| m.slot(t) == 1) {
        for &i in &m.triangles[t] {
            let uv = m.uvs[i as usize];
            assert!(uv.x >= u0 && uv.x <= u1 && uv.y >= v0 && uv.y <= v1, "{uv}");
        }
    }
}

/// Bounds: a tree that would hold billions of stems stops with an error.
#[test]
fn weber_penn_refuses_runaway_trees() {
    let p = Params {
        levels: 4,
        branches: [0, 2000, 2000, 2000],
        ..Params::quaking_aspen()
    };
    match weber_penn::grow(&p, 1) {
        Err(GrowError::TooLarge { .. }) => {}
        other => panic!("{:?}", other.map(|s| s.points.len())),
    }
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-plants-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

const HEAD: &str = r#"
[render]
width = 32
height = 24
spp = 1
[camera]
position = [0.0, 8.0, 40.0]
look_at = [0.0, 5.0, 0.0]
fov = 40.0
[[material]]
name = "bark"
type = "diffuse"
color = [0.3, 0.25, 0.2]
[[material]]
name = "leaf"
type = "leaf"
color = [0.2, 0.5, 0.1]
[terrain]
size = [20.0, 20.0]
resolution = 9
material = "bark"
[simulation]
mode = "poisson"
seed = 2
"#;

fn species(generator: &str, preset: &str, extra: &str) -> String {
    format!(
        "[[species]]\nname = \"t\"\ngenerator = \"{generator}\"\npreset = \"{preset}\"\nvariants = 2\n{extra}\n\
         [species.ecology]\nmax_radius = 4.0\nmax_height = 10.0\ngrowth_rate = 0.3\nlifespan = 80.0\n"
    )
}

fn build(text: &str, dir: &Path) -> Result<sylva::scene::BuildReport, String> {
    let scene = sylva::scene::parse(&dir.join("scene.toml"), text.to_string())
        .map_err(|e| e.to_string())?;
    sylva::scene::build(&scene, &Default::default())
        .map(|(_, r)| r)
        .map_err(|e| e.to_string())
}

/// A weber-penn species builds into a scene; bad values are refused with
/// the file and the field named.
#[test]
fn weber_penn_species_in_a_scene_and_bad_overrides() {
    let dir = temp_dir("scene");
    let ok = format!(
        "{HEAD}{}",
        species(
            "weber-penn",
            "quaking_aspen",
            "[species.overrides]\nlevels = 2\n"
        )
    );
    build(&ok, &dir).unwrap();
    let flower = format!("{HEAD}{}", species("phyllotaxis", "daisy", ""));
    build(&flower, &dir).unwrap();
    let cases: [(String, &[&str]); 8] = [
        (
            species(
                "weber-penn",
                "quaking_aspen",
                "[species.overrides]\nlevels = 9\n",
            ),
            &["scene.toml", "species[0].overrides.levels", "1..=4"],
        ),
        (
            species(
                "weber-penn",
                "quaking_aspen",
                "[species.overrides]\nlevelz = 2\n",
            ),
            &["scene.toml", "species[0].overrides", "levelz"],
        ),
        (
            species(
                "weber-penn",
                "quaking_aspen",
                "[species.overrides]\nlength = [1, 1, 1, 1, 1]\n",
            ),
            &["species[0].overrides.length", "1 to 4 values"],
        ),
        (
            species(
                "weber-penn",
                "quaking_aspen",
                "[species.overrides]\ncurve_res = [3, 0]\n",
            ),
            &["species[0].overrides.curve_res[1]"],
        ),
        (
            species(
                "weber-penn",
                "quaking_aspen",
                "[species.overrides]\nratio = nan\n",
            ),
            &["species[0].overrides.ratio"],
        ),
        (
            species("weber-penn", "giant_sequoia", ""),
            &["species[0].preset", "giant_sequoia", "quaking_aspen"],
        ),
        (
            species("l-system", "quaking_aspen", ""),
            &["species[0].generator", "unknown generator"],
        ),
        (
            species(
                "phyllotaxis",
                "daisy",
                "[species.overrides]\nflorets = 1000000\n",
            ),
            &["species[0].overrides.florets"],
        ),
    ];
    for (sp, wants) in cases {
        let err = build(&format!("{HEAD}{sp}"), &dir).expect_err(&sp);
        for w in wants {
            assert!(err.contains(w), "{sp}\n-> {err}\n(missing {w:?})");
        }
    }
    let both = format!(
        "{HEAD}{}",
        species("weber-penn", "sassafras", "grammar = \"x.lsys\"\n")
    );
    let err = build(&both, &dir).unwrap_err();
    assert!(err.contains("no grammar or mesh"), "{err}");
}
