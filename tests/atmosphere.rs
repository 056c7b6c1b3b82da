//! The air: transmittance against its closed forms and against quadrature,
//! free flights and phase functions against their densities, white
//! furnaces through a scattering fog, the Whitted tracer's single
//! scattering against its analytic value, and the `[atmosphere]` table's
//! errors.

use glam::Vec3;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use std::path::{Path, PathBuf};
use sylva::render::atmosphere::{
    Atmosphere, AtmosphereDesc, Component, Flight, MIE_HEIGHT, Phase, RAYLEIGH_HEIGHT,
    RAYLEIGH_SEA_LEVEL,
};
use sylva::render::{Film, render_world};

fn fog(sigma: f32, albedo: f32, height: Option<f64>) -> Atmosphere {
    AtmosphereDesc {
        kind: Some("fog".into()),
        fog: Some(sigma),
        fog_albedo: Some(albedo),
        fog_height: height,
        ..Default::default()
    }
    .build(0.0)
    .unwrap()
}

fn earth(altitude: f64) -> Atmosphere {
    AtmosphereDesc {
        altitude: Some(altitude),
        ..Default::default()
    }
    .build(0.0)
    .unwrap()
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs().max(1e-30)
}

#[test]
fn homogeneous_transmittance_is_exp_of_minus_sigma_t() {
    let a = fog(0.013, 0.7, None);
    for d in [Vec3::X, Vec3::Y, Vec3::new(0.3, -0.8, 0.52).normalize()] {
        for t in [0.0f32, 1.0, 37.5, 400.0] {
            let got = a.transmittance(Vec3::new(5.0, 2.0, -3.0), d, t);
            let want = (-0.013f64 * t as f64).exp();
            for c in 0..3 {
                assert!(close(got[c] as f64, want, 1e-5), "{d} {t}: {got} vs {want}");
            }
        }
    }
}

/// Optical depth of the exponential air by Simpson's rule in f64: an
/// independent check of the closed form.
fn optical_depth_by_quadrature(h0: f64, dir: Vec3, t: f64) -> [f64; 3] {
    let n = 20_000;
    let step = t / n as f64;
    let mie_t = (sylva::render::atmosphere::MIE_SCATTERING
        + sylva::render::atmosphere::MIE_ABSORPTION) as f64;
    let sigma = |s: f64| {
        let h = h0 + s * dir.y as f64;
        let r = (-h / RAYLEIGH_HEIGHT).exp();
        let m = (-h / MIE_HEIGHT).exp() * mie_t;
        [
            RAYLEIGH_SEA_LEVEL.x as f64 * r + m,
            RAYLEIGH_SEA_LEVEL.y as f64 * r + m,
            RAYLEIGH_SEA_LEVEL.z as f64 * r + m,
        ]
    };
    let mut tau = [0.0; 3];
    for i in 0..=n {
        let w = if i == 0 || i == n {
            1.0
        } else if i % 2 == 1 {
            4.0
        } else {
            2.0
        };
        let s = sigma(i as f64 * step);
        for c in 0..3 {
            tau[c] += w * s[c];
        }
    }
    tau.map(|x| x * step / 3.0)
}

#[test]
fn exponential_optical_depth_matches_quadrature() {
    for altitude in [0.0, 600.0, 3000.0] {
        let a = earth(altitude);
        for d in [
            Vec3::X,
            Vec3::new(1.0, 0.1, 0.0).normalize(),
            Vec3::new(1.0, -0.05, 0.2).normalize(),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.2, -1.0, 0.0).normalize(),
        ] {
            for t in [10.0f32, 2_000.0, 20_000.0] {
                // Stay above sea level - 5 km, where the closed form and
                // the quadrature are both well conditioned.
                if altitude + ((d.y * t) as f64) < -5000.0 {
                    continue;
                }
                let o = Vec3::new(0.0, 0.0, 0.0);
                let got = a.optical_depth(o, d, t);
                let want = optical_depth_by_quadrature(altitude, d, t as f64);
                for c in 0..3 {
                    assert!(
                        close(got[c] as f64, want[c], 1e-4),
                        "altitude {altitude} dir {d} t {t} channel {c}: {} vs {}",
                        got[c],
                        want[c]
                    );
                }
            }
        }
    }
}

#[test]
fn altitude_is_taken_from_the_file_not_the_render_origin() {
    // The render frame's y = 0 at 900 m: a point at y = 100 is at 1 km.
    let a = AtmosphereDesc::default().build(900.0).unwrap();
    let b = AtmosphereDesc::default().build(0.0).unwrap();
    let d = Vec3::new(1.0, 0.02, 0.0).normalize();
    let ta = a.optical_depth(Vec3::new(0.0, 100.0, 0.0), d, 5000.0);
    let tb = b.optical_depth(Vec3::new(0.0, 1000.0, 0.0), d, 5000.0);
    assert!(
        (ta - tb).abs().max_element() <= 1e-6 * tb.max_element(),
        "{ta} {tb}"
    );
}

#[test]
fn passing_weights_average_to_the_transmittance() {
    // Chromatic air: the channel that drives the sampling is chosen at
    // random, so E[weight * passed] must be each channel's transmittance.
    let a = earth(0.0);
    let (o, d, t_end) = (
        Vec3::new(0.0, 5.0, 0.0),
        Vec3::new(1.0, 0.01, 0.0).normalize(),
        30_000.0,
    );
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let n = 200_000;
    let mut sum = Vec3::ZERO;
    let mut scattered = 0usize;
    for _ in 0..n {
        let u: [f32; 3] = [rng.random(), rng.random(), rng.random()];
        match a.sample_flight(o, d, t_end, rng.random(), &u) {
            Flight::Passed { weight } => sum += weight,
            Flight::Scattered { t, .. } => {
                assert!(t > 0.0 && t < t_end);
                scattered += 1;
            }
        }
    }
    let mean = sum / n as f32;
    let want = a.transmittance(o, d, t_end);
    for c in 0..3 {
        assert!(
            (mean[c] - want[c]).abs() < 0.01,
            "channel {c}: {} vs {}",
            mean[c],
            want[c]
        );
    }
    assert!(
        scattered > n / 10,
        "the air scatters a long ray often: {scattered}"
    );
}

#[test]
fn grey_fog_flights_are_exponential() {
    let sigma = 0.02f32;
    let a = fog(sigma, 1.0, None);
    let mut rng = Pcg64Mcg::seed_from_u64(11);
    let n = 100_000;
    let (mut before_half, mut scattered) = (0usize, 0usize);
    for _ in 0..n {
        let u = [rng.random(), 0.0, 0.0];
        if let Flight::Scattered { t, weight } =
            a.sample_flight(Vec3::ZERO, Vec3::Z, 100.0, rng.random(), &u)
        {
            scattered += 1;
            before_half += (t < 50.0) as usize;
            // Grey and non-absorbing: the weight is the albedo, 1.
            assert!((weight - Vec3::ONE).abs().max_element() < 1e-4, "{weight}");
        }
    }
    let p = scattered as f64 / n as f64;
    let want = 1.0 - (-(sigma as f64) * 100.0).exp();
    assert!((p - want).abs() < 0.006, "{p} vs {want}");
    let half = before_half as f64 / n as f64;
    let want_half = 1.0 - (-(sigma as f64) * 50.0).exp();
    assert!((half - want_half).abs() < 0.006, "{half} vs {want_half}");
}

#[test]
fn phase_functions_integrate_to_one_and_sample_their_moments() {
    for (phase, mean_mu, mean_mu2) in [
        (Phase::Rayleigh, 0.0, 0.4),
        (Phase::HenyeyGreenstein(0.0), 0.0, 1.0 / 3.0),
        (Phase::HenyeyGreenstein(0.8), 0.8, f64::NAN),
        (Phase::HenyeyGreenstein(-0.4), -0.4, f64::NAN),
    ] {
        let n = 200_000;
        let integral: f64 = (0..n)
            .map(|i| {
                let mu = -1.0 + 2.0 * (i as f64 + 0.5) / n as f64;
                phase.eval(mu as f32) as f64 * 2.0 * std::f64::consts::PI * 2.0 / n as f64
            })
            .sum();
        assert!((integral - 1.0).abs() < 1e-3, "{phase:?}: {integral}");
        let mut rng = Pcg64Mcg::seed_from_u64(5);
        let (mut m1, mut m2) = (0.0f64, 0.0f64);
        for _ in 0..n {
            let mu = phase.sample_mu(rng.random()) as f64;
            m1 += mu;
            m2 += mu * mu;
        }
        let (m1, m2) = (m1 / n as f64, m2 / n as f64);
        assert!((m1 - mean_mu).abs() < 0.005, "{phase:?}: E[mu] = {m1}");
        if mean_mu2.is_finite() {
            assert!((m2 - mean_mu2).abs() < 0.005, "{phase:?}: E[mu^2] = {m2}");
        }
    }
}

#[test]
fn mixture_phase_density_matches_its_sampling() {
    // The air's Rayleigh + Mie mixture: a histogram of sampled cosines
    // against the returned density.
    let a = earth(0.0);
    let m = a.at(Vec3::ZERO);
    let dir = Vec3::new(0.3, 0.2, -0.93).normalize();
    let mut rng = Pcg64Mcg::seed_from_u64(9);
    let bins = 20;
    let mut hist = vec![0usize; bins];
    let n = 400_000;
    for _ in 0..n {
        let wi = a.sample_phase(
            &m,
            dir,
            rng.random(),
            glam::Vec2::new(rng.random(), rng.random()),
        );
        assert!((wi.length() - 1.0).abs() < 1e-4);
        let mu = wi.dot(dir).clamp(-1.0, 0.999_999);
        hist[((mu + 1.0) / 2.0 * bins as f32) as usize] += 1;
    }
    for (b, &count) in hist.iter().enumerate() {
        // Expected fraction: integral of pdf over the bin (midpoint rule on
        // 200 sub-intervals).
        let (lo, hi) = (
            -1.0 + 2.0 * b as f64 / bins as f64,
            -1.0 + 2.0 * (b + 1) as f64 / bins as f64,
        );
        let k = 200;
        let mut want = 0.0;
        for j in 0..k {
            let mu = lo + (hi - lo) * (j as f64 + 0.5) / k as f64;
            let s = (1.0 - mu * mu).sqrt() as f32;
            // A direction at that cosine to `dir`.
            let f = sylva::render::warp::Frame::from_z(dir);
            let wi = f.to_world(Vec3::new(s, 0.0, mu as f32));
            want +=
                a.phase(&m, dir, wi).1 as f64 * 2.0 * std::f64::consts::PI * (hi - lo) / k as f64;
        }
        let got = count as f64 / n as f64;
        assert!(
            (got - want).abs() < 0.004 + 0.03 * want,
            "bin {b}: {got} vs {want}"
        );
    }
}

fn render(text: &str) -> Film {
    let dir = temp_dir();
    let scene = sylva::scene::parse(&dir.join("scene.toml"), text.to_string()).unwrap();
    let r = scene.render().unwrap().get_ref();
    let settings = r.film_settings();
    let world = sylva::scene::build(&scene, &Default::default()).unwrap().0;
    render_world(&world, r.integrator, r.max_depth, &settings, &|_, _| {})
}

fn temp_dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-test-atmosphere-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn furnace(albedo: f32) -> String {
    format!(
        r#"
        [render]
        width = 16
        height = 16
        spp = 512
        max_depth = 256
        [camera]
        position = [0.0, 0.0, 3.0]
        look_at = [0.0, 0.0, 0.0]
        fov = 30.0
        [sky]
        color = [1.0, 1.0, 1.0]
        [atmosphere]
        type = "fog"
        fog = 0.5
        fog_albedo = {albedo}
        fog_g = 0.3
        [[material]]
        name = "white"
        type = "diffuse"
        color = [1.0, 1.0, 1.0]
        [[sphere]]
        center = [0.0, 0.0, 0.0]
        radius = 1.0
        material = "white"
    "#
    )
}

/// Mean over the pixels whose centre sees the sphere (radius 1 at 3 m,
/// 30 degree field: the central 8x8 pixels all do).
fn sphere_mean(film: &Film) -> Vec3 {
    let mut sum = Vec3::ZERO;
    for y in 4..12 {
        for x in 4..12 {
            sum += film.color[y * 16 + x];
        }
    }
    sum / 64.0
}

#[test]
fn white_furnace_through_non_absorbing_fog_is_radiance_one() {
    let film = render(&furnace(1.0));
    let mean = sphere_mean(&film);
    for c in 0..3 {
        assert!((mean[c] - 1.0).abs() < 0.02, "{mean}");
    }
    for (i, p) in film.color.iter().enumerate() {
        assert!((p.x - 1.0).abs() < 0.15, "pixel {i}: {p}");
    }
}

#[test]
fn absorbing_fog_darkens_the_furnace() {
    // Albedo 0.5 over an optical depth of about 1 between camera and
    // sphere: well below 1 (0.57 by a single-scattering estimate).
    let mean = sphere_mean(&render(&furnace(0.5)));
    assert!(mean.x < 0.8 && mean.x > 0.3, "{mean}");
}

#[test]
fn whitted_single_scattering_of_a_uniform_sky_is_analytic() {
    // A black ground 40 m below the camera seen straight down through a
    // non-absorbing fog under a uniform sky: (1 - exp(-sigma t)) * L_sky.
    let sigma = 0.02f64;
    let text = format!(
        r#"
        [render]
        width = 3
        height = 3
        spp = 1
        integrator = "whitted"
        max_depth = 1
        filter = "box"
        [camera]
        position = [0.0, 40.0, 0.0]
        look_at = [0.0, 0.0, 0.001]
        fov = 1.0
        [sky]
        color = [0.5, 0.8, 1.2]
        [atmosphere]
        type = "fog"
        fog = {sigma}
        fog_albedo = 1.0
        [[material]]
        name = "black"
        type = "diffuse"
        color = [0.0, 0.0, 0.0]
        [ground]
        material = "black"
    "#
    );
    let film = render(&text);
    let centre = film.color[4];
    let t = 40.0;
    let k = 1.0 - (-sigma * t).exp();
    let want = Vec3::new(0.5, 0.8, 1.2) * k as f32;
    assert!(
        (centre - want).abs().max_element() < 2e-3 * want.max_element(),
        "{centre} vs {want}"
    );
}

#[test]
fn no_atmosphere_and_a_vacuum_agree() {
    // A fog of zero density is refused, but air thinned a millionfold
    // must leave an image within noise of no air at all.
    let base = r#"
        [render]
        width = 16
        height = 16
        spp = 64
        max_depth = 4
        [camera]
        position = [0.0, 1.0, 4.0]
        look_at = [0.0, 0.5, 0.0]
        fov = 40.0
        [sun]
        direction = [0.3, 1.0, 0.2]
        irradiance = 1000.0
        [sky]
        type = "preetham"
        [[material]]
        name = "grey"
        type = "diffuse"
        color = [0.5, 0.5, 0.5]
        [[sphere]]
        center = [0.0, 0.5, 0.0]
        radius = 0.5
        material = "grey"
        [ground]
        material = "grey"
    "#;
    let plain = render(base);
    let thin = render(&format!(
        "{base}\n[atmosphere]\nrayleigh = 1e-6\nmie = 1e-6\n"
    ));
    let mean = |f: &Film| f.color.iter().copied().sum::<Vec3>() / f.color.len() as f32;
    let (a, b) = (mean(&plain), mean(&thin));
    assert!(
        (a - b).abs().max_element() < 0.02 * a.max_element(),
        "{a} vs {b}"
    );
}

#[test]
fn far_ground_is_veiled_more_than_near_ground() {
    // Aerial perspective: two black quads in air, at 300 m and 12 km; the
    // far one shows the lit air (brighter), the near one stays dark.
    let text = r#"
        [render]
        width = 2
        height = 1
        spp = 256
        max_depth = 3
        filter = "box"
        [camera]
        position = [0.0, 2.0, 0.0]
        look_at = [0.0, 2.0, -1.0]
        fov = 0.2
        [sun]
        direction = [0.0, 1.0, 0.3]
        irradiance = 1000.0
        [sky]
        type = "preetham"
        [atmosphere]
        visibility = 15000.0
        [[material]]
        name = "black"
        type = "diffuse"
        color = [0.0, 0.0, 0.0]
        [[quad]]
        origin = [-5.0, -5.0, -300.0]
        edge_u = [5.0, 0.0, 0.0]
        edge_v = [0.0, 20.0, 0.0]
        material = "black"
        [[quad]]
        origin = [0.0, -500.0, -12000.0]
        edge_u = [500.0, 0.0, 0.0]
        edge_v = [0.0, 1000.0, 0.0]
        material = "black"
    "#;
    let film = render(text);
    let (near, far) = (film.color[0], film.color[1]);
    assert!(far.y > 5.0 * near.y && far.y > 0.0, "near {near} far {far}");
    // Rayleigh makes the veil bluer than red.
    assert!(far.z > far.x, "{far}");
}

fn bad(extra: &str) -> String {
    let dir = temp_dir();
    let text = format!(
        "[render]\nwidth = 4\nheight = 4\n[camera]\nposition = [0.0, 0.0, 1.0]\nlook_at = [0.0, 0.0, 0.0]\nfov = 40.0\n[atmosphere]\n{extra}\n"
    );
    let path: &Path = &dir.join("bad.toml");
    let scene = match sylva::scene::parse(path, text) {
        Ok(s) => s,
        Err(e) => return e.to_string(),
    };
    match sylva::scene::build(&scene, &Default::default()) {
        Ok(_) => panic!("{extra:?} was accepted"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_atmosphere_tables_name_their_field_and_line() {
    for (extra, field, line) in [
        ("type = \"smog\"", "type", 9),
        ("fog_albedo = 1.5\nfog = 0.1", "fog_albedo", 9),
        ("visibility = 5.0e8", "visibility", 9),
        ("visibility = 20000.0\nmie = 2.0", "visibility", 9),
        ("type = \"fog\"", "fog", 8),
        ("type = \"fog\"\nfog = 0.1\nrayleigh = 1.0", "rayleigh", 11),
        ("mie_g = 1.0", "mie_g", 9),
        ("altitude = 1e9", "altitude", 9),
        ("fog_height = 30.0", "fog_height", 9),
        ("colour = 3", "colour", 9),
    ] {
        let e = bad(extra);
        assert!(e.contains(field), "{extra:?}: {e}");
        assert!(e.contains("bad.toml"), "{extra:?}: {e}");
        assert!(
            e.contains(&format!(":{line}:")) || e.contains(&format!("line {line}")),
            "{extra:?} (line {line}): {e}"
        );
    }
}

#[test]
fn components_are_what_the_table_says() {
    let a = AtmosphereDesc {
        fog: Some(0.01),
        fog_height: Some(50.0),
        ..Default::default()
    }
    .build(0.0)
    .unwrap();
    assert_eq!(a.components.len(), 3);
    let fog: &Component = &a.components[2];
    assert!((fog.scattering.x - 0.009).abs() < 1e-7 && (fog.absorption.x - 0.001).abs() < 1e-7);
    assert_eq!(fog.scale_height, 50.0);
    // Koschmieder: 20 km of visibility is 3.912 / 20000 of extinction at
    // 550 nm, air included.
    let v = AtmosphereDesc {
        visibility: Some(20_000.0),
        ..Default::default()
    }
    .build(0.0)
    .unwrap();
    let e = v.at(Vec3::ZERO).extinction.y;
    assert!((e - 3.912 / 20_000.0).abs() < 1e-8, "{e}");
}
