//! Sky tests: pdf normalisation, sample/pdf consistency, unbiased
//! importance sampling, Preetham behaviour and units, EXR environments.

use glam::{Vec2, Vec3};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg32;
use std::f64::consts::PI as PI64;
use std::path::{Path, PathBuf};
use sylva::render::sky::{
    GROUND_ALBEDO, NOMINAL_SUN_IRRADIANCE, Sky, SkyDesc, SkyError, dir_from_uv, uv_from_dir,
};

fn sun(elevation_deg: f32, azimuth_deg: f32) -> Vec3 {
    let (e, a) = (elevation_deg.to_radians(), azimuth_deg.to_radians());
    Vec3::new(e.cos() * a.cos(), e.sin(), e.cos() * a.sin())
}

fn preetham(turbidity: f32, sun_dir: Vec3) -> Sky {
    SkyDesc {
        turbidity: Some(turbidity),
        ..SkyDesc::default()
    }
    .build(sun_dir, Path::new("."))
    .unwrap()
}

/// Jittered quadrature over the sphere, y-up (theta from +y).
fn sphere_integral(n_theta: usize, n_phi: usize, f: impl Fn(Vec3) -> f64) -> f64 {
    let mut rng = Pcg32::seed_from_u64(99);
    let (dt, dp) = (PI64 / n_theta as f64, 2.0 * PI64 / n_phi as f64);
    let mut sum = 0.0;
    for i in 0..n_theta {
        for j in 0..n_phi {
            let t = (i as f64 + rng.random::<f64>()) * dt;
            let p = (j as f64 + rng.random::<f64>()) * dp;
            let d = Vec3::new(
                (t.sin() * p.cos()) as f32,
                t.cos() as f32,
                (t.sin() * p.sin()) as f32,
            );
            sum += f(d) * t.sin();
        }
    }
    sum * dt * dp
}

fn lum(c: Vec3) -> f64 {
    (0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z) as f64
}

/// Temporary folder unique to this test process and name.
fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-sky-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A small lat-long EXR: dim blue everywhere, one bright texel.
fn write_test_exr(path: &Path, w: usize, h: usize, bright: (usize, usize)) {
    exr::prelude::write_rgb_file(path, w, h, |x, y| {
        if (x, y) == bright {
            (100.0f32, 80.0f32, 60.0f32)
        } else {
            (0.1f32, 0.2f32, 0.4f32)
        }
    })
    .unwrap();
}

fn envmap(
    dir: &Path,
    file: &str,
    rotation: Option<f32>,
    strength: Option<f32>,
) -> Result<Sky, SkyError> {
    SkyDesc {
        kind: Some("envmap".into()),
        file: Some(file.into()),
        rotation,
        strength,
        ..SkyDesc::default()
    }
    .build(Vec3::Y, dir)
}

/// Checks pdf normalisation, that `sample` reports `pdf` and `radiance`,
/// and that importance sampling reproduces the integral of the radiance.
fn check_sampling(sky: &Sky, label: &str) {
    let integral = sphere_integral(512, 1024, |d| sky.pdf(d) as f64);
    assert!(
        (integral - 1.0).abs() < 2e-3,
        "{label}: integral of pdf = {integral}"
    );

    let truth = sphere_integral(512, 1024, |d| lum(sky.radiance(d)));
    let mut rng = Pcg32::seed_from_u64(5);
    let n = 200_000;
    let (mut est, mut mismatched) = (0.0f64, 0usize);
    for _ in 0..n {
        let (d, l, pdf) = sky.sample(Vec2::new(rng.random(), rng.random()));
        assert!((d.length() - 1.0).abs() < 1e-4, "{label}: dir not unit");
        if pdf == 0.0 {
            continue;
        }
        assert_eq!(l, sky.radiance(d), "{label}: sample radiance differs");
        let p = sky.pdf(d);
        if (p - pdf).abs() > 1e-3 * pdf {
            // Only a texel-boundary round-off may land in the neighbour.
            mismatched += 1;
        }
        est += lum(l) / pdf as f64;
    }
    est /= n as f64;
    assert!(
        mismatched * 1000 < n,
        "{label}: {mismatched} sample/pdf mismatches"
    );
    assert!(
        (est - truth).abs() < 0.01 * truth,
        "{label}: importance-sampled {est} vs quadrature {truth}"
    );
}

#[test]
fn constant_sky_is_uniform() {
    let sky = SkyDesc {
        kind: Some("constant".into()),
        color: Some([0.5, 0.6, 0.8]),
        strength: Some(2.0),
        ..SkyDesc::default()
    }
    .build(Vec3::Y, Path::new("."))
    .unwrap();
    assert_eq!(sky.radiance(Vec3::X), Vec3::new(1.0, 1.2, 1.6));
    assert_eq!(sky.average(), Vec3::new(1.0, 1.2, 1.6));
    check_sampling(&sky, "constant");
}

#[test]
fn preetham_pdf_integrates_to_one_and_matches_sample() {
    for (t, elev, az) in [
        (3.0, 45.0, 30.0),
        (2.0, 10.0, 200.0),
        (8.0, 80.0, 0.0),
        (3.0, -5.0, 90.0),
    ] {
        let sky = preetham(t, sun(elev, az));
        check_sampling(&sky, &format!("preetham T={t} elevation {elev}"));
    }
}

#[test]
fn preetham_is_brighter_toward_the_sun() {
    let s = sun(30.0, 40.0);
    let sky = preetham(3.0, s);
    // Same elevation (60 degrees), toward and away from the sun's azimuth.
    let toward = lum(sky.radiance(sun(60.0, 40.0)));
    let away = lum(sky.radiance(sun(60.0, 220.0)));
    assert!(toward > 1.2 * away, "toward {toward}, away {away}");
    // The circumsolar region beats the zenith.
    let near_sun = lum(sky.radiance(sun(33.0, 40.0)));
    let zenith = lum(sky.radiance(Vec3::Y));
    assert!(
        near_sun > 2.0 * zenith,
        "near sun {near_sun}, zenith {zenith}"
    );
    // A clear sky is blue overhead.
    let z = sky.radiance(Vec3::Y);
    assert!(z.z > z.x, "zenith {z:?}");
    // A higher sun brightens the zenith.
    let high = preetham(3.0, sun(70.0, 40.0));
    assert!(lum(high.radiance(Vec3::Y)) > zenith);
}

#[test]
fn preetham_units_are_plausible_next_to_a_1000_w_sun() {
    // Diffuse sky irradiance on a horizontal plane, W/m^2.
    let horizontal =
        |sky: &Sky| sphere_integral(256, 512, |d| lum(sky.radiance(d)) * d.y.max(0.0) as f64);
    let e45 = horizontal(&preetham(3.0, sun(45.0, 0.0)));
    // Clear days measure diffuse/direct ratios of roughly 0.1-0.3; the
    // Preetham fit gives ~0.29 against a 1000 W/m^2 sun.
    assert!((150.0..350.0).contains(&e45), "sky irradiance {e45} W/m^2");
    // Haze adds diffuse light.
    let hazy = horizontal(&preetham(8.0, sun(45.0, 0.0)));
    assert!(hazy > e45, "T=8 {hazy} vs T=3 {e45}");
    // The implied ground below the horizon: Lambertian, albedo 0.2, lit by
    // the sky and the nominal sun.
    let sky = preetham(3.0, sun(45.0, 0.0));
    let ground = lum(sky.radiance(-Vec3::Y));
    let sun_e = NOMINAL_SUN_IRRADIANCE as f64 * 45f64.to_radians().sin();
    let expected = GROUND_ALBEDO as f64 * (e45 + sun_e) / PI64;
    assert!(
        (ground - expected).abs() < 0.02 * expected,
        "ground {ground} vs {expected}"
    );
    assert_eq!(
        sky.radiance(Vec3::new(0.3, -0.2, 0.1).normalize()),
        sky.radiance(-Vec3::Y)
    );
    // Whitted's ambient: the sphere average.
    let avg = sphere_integral(256, 512, |d| lum(sky.radiance(d))) / (4.0 * PI64);
    assert!((lum(sky.average()) - avg).abs() < 0.01 * avg);
}

#[test]
fn equirect_mapping_round_trips() {
    let mut rng = Pcg32::seed_from_u64(8);
    for _ in 0..1000 {
        let uv = Vec2::new(rng.random(), rng.random::<f32>() * 0.998 + 0.001);
        let back = uv_from_dir(dir_from_uv(uv));
        let du = (back.x - uv.x).abs();
        assert!(
            du.min(1.0 - du) < 1e-4 && (back.y - uv.y).abs() < 1e-4,
            "{uv} -> {back}"
        );
    }
    // Documented landmarks: centre looks toward -z, u = 0.75 toward +x.
    assert!((dir_from_uv(Vec2::new(0.5, 0.5)) - Vec3::NEG_Z).length() < 1e-6);
    assert!((dir_from_uv(Vec2::new(0.75, 0.5)) - Vec3::X).length() < 1e-6);
    assert!((dir_from_uv(Vec2::new(0.3, 0.0)) - Vec3::Y).length() < 1e-6);
}

#[test]
fn envmap_loads_a_small_exr_and_samples_its_bright_texel() {
    let dir = temp_dir("load");
    let (w, h, bright) = (16, 8, (12usize, 2usize));
    write_test_exr(&dir.join("env.exr"), w, h, bright);
    let sky = envmap(&dir, "env.exr", None, Some(2.0)).unwrap();
    // Radiance at the bright texel's centre (strength applied).
    let centre = Vec2::new(
        (bright.0 as f32 + 0.5) / w as f32,
        (bright.1 as f32 + 0.5) / h as f32,
    );
    assert_eq!(
        sky.radiance(dir_from_uv(centre)),
        Vec3::new(200.0, 160.0, 120.0)
    );
    assert_eq!(sky.radiance(Vec3::NEG_Y), Vec3::new(0.2, 0.4, 0.8));
    check_sampling(&sky, "envmap");
    // The bright texel receives its share of samples.
    let texel_weight = |x: usize, y: usize| {
        let sin_t = ((y as f64 + 0.5) / h as f64 * PI64).sin();
        let l = if (x, y) == bright {
            lum(Vec3::new(100.0, 80.0, 60.0))
        } else {
            lum(Vec3::new(0.1, 0.2, 0.4))
        };
        l * sin_t
    };
    let total: f64 = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| texel_weight(x, y))
        .sum();
    let share = texel_weight(bright.0, bright.1) / total;
    let mut rng = Pcg32::seed_from_u64(4);
    let n = 50_000;
    let hits = (0..n)
        .filter(|_| {
            let (d, _, _) = sky.sample(Vec2::new(rng.random(), rng.random()));
            let uv = uv_from_dir(d);
            ((uv.x * w as f32) as usize, (uv.y * h as f32) as usize) == bright
        })
        .count() as f64
        / n as f64;
    assert!(
        (hits - share).abs() < 0.01,
        "bright texel got {hits}, expected {share}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn envmap_rotation_turns_the_map_about_y() {
    let dir = temp_dir("rotate");
    let (w, h, bright) = (16, 8, (12usize, 3usize));
    write_test_exr(&dir.join("env.exr"), w, h, bright);
    let plain = envmap(&dir, "env.exr", None, None).unwrap();
    let turned = envmap(&dir, "env.exr", Some(90.0), None).unwrap();
    let centre = Vec2::new(
        (bright.0 as f32 + 0.5) / w as f32,
        (bright.1 as f32 + 0.5) / h as f32,
    );
    let d = dir_from_uv(centre);
    // Counter-clockwise seen from above (right-handed about +y).
    let (s, c) = 90f32.to_radians().sin_cos();
    let d_turned = Vec3::new(c * d.x + s * d.z, d.y, -s * d.x + c * d.z);
    assert_eq!(plain.radiance(d), Vec3::new(100.0, 80.0, 60.0));
    assert_eq!(turned.radiance(d_turned), Vec3::new(100.0, 80.0, 60.0));
    assert_ne!(turned.radiance(d), Vec3::new(100.0, 80.0, 60.0));
    check_sampling(&turned, "rotated envmap");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn envmap_errors_name_the_file() {
    let dir = temp_dir("errors");
    let e = envmap(&dir, "nowhere.exr", None, None).unwrap_err();
    assert!(matches!(e, SkyError::MissingFile { .. }));
    assert_eq!(e.field(), "file");
    assert!(e.to_string().contains("nowhere.exr"), "{e}");
    // Not an EXR.
    std::fs::write(dir.join("junk.exr"), b"this is not an exr file").unwrap();
    let e = envmap(&dir, "junk.exr", None, None).unwrap_err();
    assert!(matches!(e, SkyError::Exr { .. }), "{e}");
    assert!(e.to_string().contains("junk.exr"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sky_desc_errors_name_the_field() {
    let build = |d: SkyDesc| d.build(sun(30.0, 0.0), Path::new(".")).unwrap_err();
    let e = build(SkyDesc {
        kind: Some("constant".into()),
        turbidity: Some(3.0),
        ..SkyDesc::default()
    });
    assert_eq!(
        e.to_string(),
        "field \"turbidity\" is not used by type \"constant\""
    );
    let e = build(SkyDesc {
        turbidity: Some(20.0),
        ..SkyDesc::default()
    });
    assert_eq!(e.field(), "turbidity");
    let e = build(SkyDesc {
        kind: Some("hosek".into()),
        ..SkyDesc::default()
    });
    assert!(matches!(e, SkyError::UnknownType { .. }));
    let e = build(SkyDesc {
        kind: Some("envmap".into()),
        ..SkyDesc::default()
    });
    assert_eq!(e.field(), "file");
    let e = build(SkyDesc {
        kind: Some("constant".into()),
        color: Some([1.0, -1.0, 0.0]),
        ..SkyDesc::default()
    });
    assert_eq!(e.field(), "color");
    let e = build(SkyDesc {
        strength: Some(f32::NAN),
        ..SkyDesc::default()
    });
    assert_eq!(e.field(), "strength");
}

#[test]
fn sky_table_parses_from_toml() {
    #[derive(serde::Deserialize)]
    struct File {
        sky: SkyDesc,
    }
    let f: File = toml::from_str("[sky]\nturbidity = 4.0\n").unwrap();
    assert_eq!(f.sky.kind(), "preetham");
    assert!(matches!(
        f.sky.build(Vec3::Y, Path::new(".")).unwrap(),
        Sky::Preetham(_)
    ));
    // The type is inferred from the fields when omitted.
    let f: File = toml::from_str("[sky]\ncolor = [0.2, 0.3, 0.4]\n").unwrap();
    assert_eq!(f.sky.kind(), "constant");
    assert!(matches!(
        f.sky.build(Vec3::Y, Path::new(".")).unwrap(),
        Sky::Constant(_)
    ));
    let f: File = toml::from_str("[sky]\nfile = \"a.exr\"\n").unwrap();
    assert_eq!(f.sky.kind(), "envmap");
    let e = toml::from_str::<File>("[sky]\ntype = \"constant\"\ncolour = [1, 1, 1]\n")
        .err()
        .unwrap();
    assert!(
        e.to_string().contains("colour") && e.to_string().contains("line 3"),
        "{e}"
    );
}
