//! BSDF tests: energy, pdf normalisation, sampling against the pdf
//! (pbrt-v3 chi2test style), reciprocity, Fresnel and GGX identities, and
//! the scene-description errors.

use glam::{Vec2, Vec3};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg32;
use std::f64::consts::PI as PI64;
use sylva::render::material::{
    BsdfSample, Conductor, ConductorFresnel, Leaf, Material, MaterialDesc, MaterialError, Phong,
    WhittedCoeffs,
};
use sylva::render::microfacet::{Ggx, fresnel_conductor_scalar, fresnel_dielectric};

// ---------------------------------------------------------------------------
// Test fixtures

fn phong(kd: f32, ks: f32, exponent: f32, kr: f32, kt: f32) -> Material {
    Material::Phong(Phong::new(WhittedCoeffs {
        ka: Vec3::ZERO,
        kd: Vec3::new(kd, kd * 0.8, kd * 0.5),
        ks: Vec3::splat(ks),
        exponent,
        kr: Vec3::splat(kr),
        kt: Vec3::splat(kt),
        ior: 1.5,
    }))
}

fn metal(name: &str, alpha: f32) -> Material {
    Material::Conductor(Conductor::metal(name, alpha).unwrap())
}

fn leaf(asymmetric: bool) -> Material {
    let back_t = if asymmetric {
        Vec3::new(0.2, 0.3, 0.1)
    } else {
        Vec3::new(0.1, 0.4, 0.05)
    };
    Material::Leaf(Leaf {
        reflectance: [Vec3::new(0.1, 0.3, 0.05), Vec3::new(0.2, 0.4, 0.1)],
        transmittance: [Vec3::new(0.1, 0.4, 0.05), back_t],
    })
}

/// Every material under test, with several parameter sets.
fn materials() -> Vec<(&'static str, Material)> {
    vec![
        ("diffuse 0.5", Material::diffuse(Vec3::new(0.5, 0.3, 0.1))),
        ("diffuse 1", Material::diffuse(Vec3::ONE)),
        ("phong kd+ks", phong(0.5, 0.3, 20.0, 0.0, 0.0)),
        ("phong glossy only", phong(0.0, 1.0, 5.0, 0.0, 0.0)),
        ("phong over-bright", phong(0.9, 0.8, 60.0, 0.0, 0.0)),
        ("phong all lobes", phong(0.3, 0.2, 10.0, 0.2, 0.3)),
        ("gold a=0.3", metal("gold", 0.3)),
        ("aluminium a=0.1", metal("aluminium", 0.1)),
        ("silver a=0.8", metal("silver", 0.8)),
        (
            "schlick aniso",
            Material::Conductor(Conductor::new(
                ConductorFresnel::Schlick {
                    f0: Vec3::new(0.9, 0.6, 0.3),
                },
                0.1,
                0.5,
            )),
        ),
        ("copper mirror", metal("copper", 0.0)),
        ("glass 1.5", Material::dielectric(1.5)),
        (
            "water tinted",
            Material::Dielectric(sylva::render::material::Dielectric {
                ior: 1.33,
                tint: Vec3::new(0.8, 0.9, 1.0),
            }),
        ),
        ("leaf", leaf(false)),
        ("leaf asymmetric", leaf(true)),
        ("emissive", Material::emissive(Vec3::splat(5.0), false)),
    ]
}

/// Outgoing directions, front and back side, near-normal to grazing.
fn wos() -> Vec<Vec3> {
    [
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::new(0.3, 0.2, 0.93),
        Vec3::new(0.7, -0.4, 0.3),
        Vec3::new(0.95, 0.1, 0.08),
        Vec3::new(-0.2, 0.1, -0.97),
        Vec3::new(0.6, 0.5, -0.2),
    ]
    .iter()
    .map(|v| v.normalize())
    .collect()
}

fn draw(rng: &mut Pcg32, m: &Material, wo: Vec3) -> Option<BsdfSample> {
    let u_lobe: f32 = rng.random();
    let u = Vec2::new(rng.random(), rng.random());
    m.sample(wo, u_lobe, u)
}

fn dir(theta: f64, phi: f64) -> Vec3 {
    let (st, ct) = theta.sin_cos();
    Vec3::new((st * phi.cos()) as f32, (st * phi.sin()) as f32, ct as f32)
}

/// Jittered-stratified quadrature of `f` over the sphere in (theta, phi)
/// with the sin(theta) Jacobian. Theta strata are denser near the poles,
/// where narrow lobes live, through theta = pi (3s^2 - 2s^3)... keep it
/// simple: uniform strata, many of them.
fn sphere_integral(n_theta: usize, n_phi: usize, seed: u64, f: impl Fn(Vec3) -> f64) -> f64 {
    let mut rng = Pcg32::seed_from_u64(seed);
    let (dt, dp) = (PI64 / n_theta as f64, 2.0 * PI64 / n_phi as f64);
    let mut sum = 0.0;
    for i in 0..n_theta {
        for j in 0..n_phi {
            let t = (i as f64 + rng.random::<f64>()) * dt;
            let p = (j as f64 + rng.random::<f64>()) * dp;
            sum += f(dir(t, p)) * t.sin();
        }
    }
    sum * dt * dp
}

// ---------------------------------------------------------------------------
// Energy

#[test]
fn sampled_albedo_is_at_most_one() {
    const N: usize = 100_000;
    for (name, m) in materials() {
        for (k, wo) in wos().into_iter().enumerate() {
            let mut rng = Pcg32::seed_from_u64(1000 + k as u64);
            let (mut sum, mut sum2) = (glam::DVec3::ZERO, glam::DVec3::ZERO);
            for _ in 0..N {
                if let Some(s) = draw(&mut rng, &m, wo) {
                    assert!(
                        s.weight.is_finite() && s.weight.min_element() >= 0.0,
                        "{name}: bad weight {:?} for wo {wo:?}",
                        s.weight
                    );
                    assert!(
                        s.pdf > 0.0 && s.pdf.is_finite(),
                        "{name}: bad pdf {}",
                        s.pdf
                    );
                    assert!(
                        (s.wi.length() - 1.0).abs() < 1e-3,
                        "{name}: wi not unit: {:?}",
                        s.wi
                    );
                    let w = s.weight.as_dvec3();
                    sum += w;
                    sum2 += w * w;
                }
            }
            let mean = sum / N as f64;
            let var = sum2 / N as f64 - mean * mean;
            let err = (var.max(glam::DVec3::ZERO) / N as f64).powf(0.5);
            for c in 0..3 {
                assert!(
                    mean[c] <= 1.0 + 0.005 + 4.0 * err[c],
                    "{name}: albedo {:?} > 1 for wo {wo:?}",
                    mean
                );
            }
        }
    }
}

/// Mean sample weight (the directional albedo) at `wo` over `n` samples,
/// and its standard error per channel.
fn albedo(m: &Material, wo: Vec3, n: usize, seed: u64) -> (glam::DVec3, glam::DVec3) {
    let mut rng = Pcg32::seed_from_u64(seed);
    let (mut sum, mut sum2) = (glam::DVec3::ZERO, glam::DVec3::ZERO);
    for _ in 0..n {
        if let Some(s) = draw(&mut rng, m, wo) {
            let w = s.weight.as_dvec3();
            sum += w;
            sum2 += w * w;
        }
    }
    let mean = sum / n as f64;
    let var = (sum2 / n as f64 - mean * mean).max(glam::DVec3::ZERO);
    (mean, (var / n as f64).powf(0.5))
}

/// Albedo from below as well as above: energy is not only bounded but
/// there. At normal incidence the energy-normalised Phong lobe reflects
/// exactly ks, so the over-bright Phong (kd 0.9 / 0.72 / 0.45, ks 0.8,
/// scaled by 1 / 1.7) has albedo (kd + ks) / 1.7 = (1, 0.894, 0.735); a
/// leaf whose reflectance and transmittance sum to 1 carries weight 1 in
/// every sample; a Schlick conductor with F0 = 1 and alpha 0.05 reflects
/// at least 98% (single-scattering GGX loses little at that roughness).
#[test]
fn sampled_albedo_reaches_its_expected_value() {
    let (mean, err) = albedo(&phong(0.9, 0.8, 60.0, 0.0, 0.0), Vec3::Z, 200_000, 11);
    let want = [1.7 / 1.7, 1.52 / 1.7, 1.25 / 1.7];
    for c in 0..3 {
        assert!(
            (mean[c] - want[c]).abs() <= 0.005 + 4.0 * err[c],
            "phong: {mean:?} against {want:?}"
        );
    }
    let grey = Material::Leaf(Leaf {
        reflectance: [Vec3::splat(0.6), Vec3::splat(0.3)],
        transmittance: [Vec3::splat(0.4), Vec3::splat(0.7)],
    });
    // Chromatic lobes: the weights vary with the lobe chosen, the albedo
    // is still 1 per channel.
    let chromatic = Material::Leaf(Leaf {
        reflectance: [Vec3::new(0.2, 0.6, 0.9), Vec3::new(0.3, 0.5, 0.7)],
        transmittance: [Vec3::new(0.8, 0.4, 0.1), Vec3::new(0.7, 0.5, 0.3)],
    });
    for (k, wo) in wos().into_iter().enumerate() {
        let mut rng = Pcg32::seed_from_u64(12);
        for _ in 0..2000 {
            let s = draw(&mut rng, &grey, wo).unwrap();
            assert!(
                (s.weight - Vec3::ONE).abs().max_element() < 1e-5,
                "{:?}",
                s.weight
            );
        }
        let (mean, err) = albedo(&chromatic, wo, 100_000, 20 + k as u64);
        for c in 0..3 {
            assert!(
                (mean[c] - 1.0).abs() <= 1e-3 + 4.0 * err[c],
                "leaf at {wo:?}: {mean:?}"
            );
        }
    }
    let mirror = Material::Conductor(Conductor::new(
        ConductorFresnel::Schlick { f0: Vec3::ONE },
        0.05,
        0.05,
    ));
    let (mean, _) = albedo(&mirror, Vec3::Z, 100_000, 13);
    for c in 0..3 {
        assert!(
            mean[c] > 0.98 && mean[c] <= 1.0 + 1e-4,
            "F0 = 1 conductor: {mean:?}"
        );
    }
}

#[test]
fn white_furnace_diffuse_albedo_one_integrates_to_one() {
    let m = Material::diffuse(Vec3::ONE);
    for wo in wos() {
        let integral = sphere_integral(256, 128, 7, |wi| m.eval(wo, wi).x as f64);
        assert!((integral - 1.0).abs() < 1e-3, "wo {wo:?}: {integral}");
        // Every sample carries exactly the reflectance.
        let mut rng = Pcg32::seed_from_u64(3);
        for _ in 0..1000 {
            let s = draw(&mut rng, &m, wo).unwrap();
            assert!((s.weight - Vec3::ONE).abs().max_element() < 1e-6);
            assert_eq!(s.wi.z.signum(), wo.z.signum());
        }
    }
}

#[test]
fn smooth_dielectric_conserves_energy_exactly() {
    // Reflection weight 1 with probability F, refraction weight 1 otherwise.
    let m = Material::dielectric(1.5);
    for wo in wos() {
        let mut rng = Pcg32::seed_from_u64(5);
        for _ in 0..1000 {
            let s = draw(&mut rng, &m, wo).unwrap();
            assert!(s.delta);
            assert_eq!(s.weight, Vec3::ONE);
        }
    }
}

#[test]
fn phong_is_scaled_to_conserve_energy() {
    let Material::Phong(p) = phong(0.9, 0.8, 60.0, 0.0, 0.0) else {
        unreachable!()
    };
    assert!((p.scale() - 1.0 / 1.7).abs() < 1e-6);
    // The Whitted coefficients stay as given.
    assert_eq!(p.coeffs().kd.x, 0.9);
    let Material::Phong(p) = phong(0.3, 0.2, 10.0, 0.2, 0.1) else {
        unreachable!()
    };
    assert_eq!(p.scale(), 1.0);
    let probs = p.lobe_probabilities();
    assert!((probs.iter().sum::<f32>() - 1.0).abs() < 1e-6);
}

#[test]
fn phong_glossy_albedo_at_normal_incidence_equals_ks() {
    // The (n+2)/(2 pi) normalisation makes the lobe's albedo exactly ks
    // when the mirror direction is the normal.
    for n in [1.0f32, 10.0, 100.0] {
        let m = phong(0.0, 1.0, n, 0.0, 0.0);
        let a = sphere_integral(2048, 64, 11, |wi| m.eval(Vec3::Z, wi).x as f64);
        assert!((a - 1.0).abs() < 2e-3, "n = {n}: {a}");
    }
}

// ---------------------------------------------------------------------------
// pdf against sample

/// Fraction of `sample` calls returning a non-delta direction.
fn non_delta_fraction(m: &Material, wo: Vec3, n: usize, seed: u64) -> f64 {
    let mut rng = Pcg32::seed_from_u64(seed);
    let hits = (0..n)
        .filter(|_| draw(&mut rng, m, wo).is_some_and(|s| !s.delta))
        .count();
    hits as f64 / n as f64
}

#[test]
fn pdf_integrates_to_the_non_delta_sampling_probability() {
    for (name, m) in materials() {
        for wo in wos() {
            let integral = sphere_integral(1024, 512, 13, |wi| m.pdf(wo, wi) as f64);
            let n = 200_000;
            let expected = non_delta_fraction(&m, wo, n, 17);
            let sigma = (expected * (1.0 - expected) / n as f64).sqrt();
            assert!(
                (integral - expected).abs() < 0.01 + 4.0 * sigma,
                "{name}, wo {wo:?}: integral of pdf {integral}, sampled fraction {expected}"
            );
            if m.is_specular() || matches!(m, Material::Emissive(_)) {
                assert_eq!(integral, 0.0, "{name}");
            }
        }
    }
    // Pure non-delta materials with no lost samples integrate to exactly 1.
    for m in [Material::diffuse(Vec3::splat(0.4)), leaf(true)] {
        for wo in wos() {
            let integral = sphere_integral(512, 256, 19, |wi| m.pdf(wo, wi) as f64);
            assert!((integral - 1.0).abs() < 1e-3, "{m:?}: {integral}");
        }
    }
}

#[test]
fn sample_reports_its_own_pdf_and_weight() {
    // For non-delta samples, pdf == pdf(wo, wi) and weight == eval / pdf.
    for (name, m) in materials() {
        for wo in wos() {
            let mut rng = Pcg32::seed_from_u64(23);
            for _ in 0..2000 {
                let Some(s) = draw(&mut rng, &m, wo) else {
                    continue;
                };
                if s.delta {
                    if m.is_specular() {
                        assert_eq!(m.pdf(wo, s.wi), 0.0, "{name}");
                        assert_eq!(m.eval(wo, s.wi), Vec3::ZERO, "{name}");
                    }
                    continue;
                }
                let pdf = m.pdf(wo, s.wi);
                assert!(
                    (pdf - s.pdf).abs() <= 1e-3 * pdf.max(1.0),
                    "{name}: sample pdf {} vs pdf() {pdf}",
                    s.pdf
                );
                let w = m.eval(wo, s.wi) / pdf;
                assert!(
                    (w - s.weight).abs().max_element() <= 2e-3 * w.max_element().max(1.0),
                    "{name}: weight {:?} vs eval/pdf {w:?}",
                    s.weight
                );
            }
        }
    }
}

/// Regularised upper incomplete gamma Q(a, x) (Numerical Recipes 6.2).
fn gamma_q(a: f64, x: f64) -> f64 {
    fn ln_gamma(x: f64) -> f64 {
        let c = [
            76.18009172947146,
            -86.50532032941677,
            24.01409824083091,
            -1.231739572450155,
            0.1208650973866179e-2,
            -0.5395239384953e-5,
        ];
        let mut y = x;
        let tmp = x + 5.5;
        let tmp = tmp - (x + 0.5) * tmp.ln();
        let mut ser = 1.000000000190015;
        for cj in c {
            y += 1.0;
            ser += cj / y;
        }
        -tmp + (2.5066282746310005 * ser / x).ln()
    }
    if x <= 0.0 {
        return 1.0;
    }
    let gln = ln_gamma(a);
    if x < a + 1.0 {
        let (mut ap, mut del) = (a, 1.0 / a);
        let mut sum = del;
        for _ in 0..1000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-15 {
                break;
            }
        }
        1.0 - sum * (-x + a * x.ln() - gln).exp()
    } else {
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / 1e-300;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..1000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < 1e-300 {
                d = 1e-300;
            }
            c = b + an / c;
            if c.abs() < 1e-300 {
                c = 1e-300;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-15 {
                break;
            }
        }
        (-x + a * x.ln() - gln).exp() * h
    }
}

/// pbrt-v3 style chi-square test: histogram of `sample` over (theta, phi)
/// cells against the integral of `pdf` over each cell; cells with expected
/// counts below 5 are pooled. Returns the p-value.
fn chi2_p_value(m: &Material, wo: Vec3, seed: u64) -> f64 {
    chi2_p_value_of(|rng| draw(rng, m, wo), |wi| m.pdf(wo, wi), seed)
}

/// The chi-square test for any sampler / pdf pair.
fn chi2_p_value_of(
    mut sample: impl FnMut(&mut Pcg32) -> Option<BsdfSample>,
    pdf: impl Fn(Vec3) -> f32,
    seed: u64,
) -> f64 {
    const THETA: usize = 20;
    const PHI: usize = 40;
    const N: usize = 400_000;
    const SUB: usize = 12;
    let mut observed = vec![0.0f64; THETA * PHI];
    let mut rng = Pcg32::seed_from_u64(seed);
    for _ in 0..N {
        let Some(s) = sample(&mut rng) else {
            continue;
        };
        if s.delta {
            continue;
        }
        let theta = (s.wi.z.clamp(-1.0, 1.0) as f64).acos();
        let phi = (s.wi.y as f64).atan2(s.wi.x as f64).rem_euclid(2.0 * PI64);
        let i = ((theta / PI64 * THETA as f64) as usize).min(THETA - 1);
        let j = ((phi / (2.0 * PI64) * PHI as f64) as usize).min(PHI - 1);
        observed[i * PHI + j] += 1.0;
    }
    // Expected counts: midpoint rule on SUB x SUB sub-cells of every cell.
    let (dt, dp) = (PI64 / THETA as f64, 2.0 * PI64 / PHI as f64);
    let mut expected = vec![0.0f64; THETA * PHI];
    for i in 0..THETA {
        for j in 0..PHI {
            let mut acc = 0.0;
            for a in 0..SUB {
                for b in 0..SUB {
                    let t = (i as f64 + (a as f64 + 0.5) / SUB as f64) * dt;
                    let p = (j as f64 + (b as f64 + 0.5) / SUB as f64) * dp;
                    acc += pdf(dir(t, p)) as f64 * t.sin();
                }
            }
            expected[i * PHI + j] = acc * dt * dp / (SUB * SUB) as f64 * N as f64;
        }
    }
    // Sort by expected count and pool the small cells (pbrt-v3).
    let mut cells: Vec<(f64, f64)> = expected.into_iter().zip(observed).collect();
    cells.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap());
    let (mut pool_e, mut pool_o, mut chsq, mut dof) = (0.0, 0.0, 0.0, 0usize);
    for (e, o) in cells {
        if e == 0.0 {
            assert!(o == 0.0, "{o} samples where the pdf is 0");
        } else if e < 5.0 {
            pool_e += e;
            pool_o += o;
        } else if pool_e > 0.0 && pool_e < 5.0 {
            // Fold what is pooled so far into this cell.
            let (ee, oo) = (e + pool_e, o + pool_o);
            chsq += (oo - ee) * (oo - ee) / ee;
            dof += 1;
            pool_e = 0.0;
            pool_o = 0.0;
        } else {
            chsq += (o - e) * (o - e) / e;
            dof += 1;
        }
    }
    if pool_e > 0.0 {
        chsq += (pool_o - pool_e) * (pool_o - pool_e) / pool_e;
        dof += 1;
    }
    let dof = dof.saturating_sub(1).max(1);
    gamma_q(dof as f64 / 2.0, chsq / 2.0)
}

#[test]
fn chi2_matches_gamma_tables() {
    // Chi-square survival function: 1 dof at 3.841 -> 0.05, 10 dof at 23.209 -> 0.01.
    assert!((gamma_q(0.5, 3.841 / 2.0) - 0.05).abs() < 1e-3);
    assert!((gamma_q(5.0, 23.209 / 2.0) - 0.01).abs() < 1e-4);
}

#[test]
fn chi2_sampling_matches_pdf() {
    let cases: Vec<(&str, Material)> = materials()
        .into_iter()
        .filter(|(_, m)| !m.is_specular() && !matches!(m, Material::Emissive(_)))
        .collect();
    let wos = wos();
    let tests = (cases.len() * wos.len()) as f64;
    // Sidak correction: overall significance 1% across all tests.
    let alpha = 1.0 - 0.99f64.powf(1.0 / tests);
    for (ci, (name, m)) in cases.iter().enumerate() {
        for (wi, wo) in wos.iter().enumerate() {
            let p = chi2_p_value(m, *wo, (ci * 100 + wi) as u64);
            assert!(p > alpha, "{name}, wo {wo:?}: chi2 p-value {p} < {alpha}");
        }
    }
}

#[test]
fn chi2_detects_a_wrong_pdf() {
    // The test must be able to fail: a Lambertian sampler judged against a
    // slightly different lobe (Phong glossy n = 1.5 about the normal) and
    // against the right pdf. (n = 1 about the normal would be exactly
    // cos / pi; n = 1.5 differs by a few percent per cell.)
    let lambert = Material::diffuse(Vec3::ONE);
    let glossy = phong(0.0, 1.0, 1.5, 0.0, 0.0);
    let wo = Vec3::Z;
    let p_wrong = chi2_p_value_of(|rng| draw(rng, &lambert, wo), |wi| glossy.pdf(wo, wi), 1);
    assert!(p_wrong < 1e-6, "p = {p_wrong}");
    let p_right = chi2_p_value_of(|rng| draw(rng, &lambert, wo), |wi| lambert.pdf(wo, wi), 1);
    assert!(p_right > 1e-3, "p = {p_right}");
}

// ---------------------------------------------------------------------------
// Reciprocity and symmetry

#[test]
fn reciprocity_where_it_holds() {
    let cases = [
        Material::diffuse(Vec3::new(0.5, 0.3, 0.1)),
        phong(0.5, 0.3, 20.0, 0.0, 0.0),
        phong(0.3, 0.2, 10.0, 0.2, 0.3),
        metal("gold", 0.3),
        metal("aluminium", 0.1),
        Material::Conductor(Conductor::new(
            ConductorFresnel::Schlick {
                f0: Vec3::new(0.9, 0.6, 0.3),
            },
            0.1,
            0.5,
        )),
        // Reflection is reciprocal on each side; transmission needs equal
        // front and back transmittances.
        Material::Leaf(Leaf {
            reflectance: [Vec3::splat(0.2), Vec3::splat(0.3)],
            transmittance: [Vec3::splat(0.4), Vec3::splat(0.4)],
        }),
    ];
    let mut rng = Pcg32::seed_from_u64(29);
    for m in &cases {
        for _ in 0..2000 {
            let a = sylva::render::warp::uniform_sphere(Vec2::new(rng.random(), rng.random()));
            let b = sylva::render::warp::uniform_sphere(Vec2::new(rng.random(), rng.random()));
            if a.z.abs() < 0.05 || b.z.abs() < 0.05 {
                continue;
            }
            // f(a, b) = eval(a, b) / |b.z| must equal f(b, a).
            let fab = m.eval(a, b) / b.z.abs();
            let fba = m.eval(b, a) / a.z.abs();
            let scale = fab.max_element().max(fba.max_element()).max(1e-3);
            assert!(
                (fab - fba).abs().max_element() <= 1e-3 * scale,
                "{m:?}: f({a:?}, {b:?}) = {fab:?} but f(b, a) = {fba:?}"
            );
        }
    }
}

#[test]
fn opaque_materials_look_the_same_from_both_sides() {
    let flip = |v: Vec3| Vec3::new(v.x, v.y, -v.z);
    let mut rng = Pcg32::seed_from_u64(31);
    for m in [
        Material::diffuse(Vec3::splat(0.5)),
        phong(0.5, 0.3, 20.0, 0.0, 0.0),
        metal("gold", 0.3),
    ] {
        for _ in 0..500 {
            let wo = sylva::render::warp::uniform_sphere(Vec2::new(rng.random(), rng.random()));
            let wi = sylva::render::warp::uniform_sphere(Vec2::new(rng.random(), rng.random()));
            assert!(
                (m.eval(wo, wi) - m.eval(flip(wo), flip(wi)))
                    .abs()
                    .max_element()
                    < 1e-5
            );
            assert!((m.pdf(wo, wi) - m.pdf(flip(wo), flip(wi))).abs() < 1e-4);
            // Never scatters through to the other side.
            if wo.z * wi.z < 0.0 {
                assert_eq!(m.eval(wo, wi), Vec3::ZERO);
            }
        }
    }
}

#[test]
fn leaf_uses_front_and_back_colours() {
    let m = leaf(true);
    let up = Vec3::Z;
    let down = -Vec3::Z;
    let pi = std::f32::consts::PI;
    // Front: reflectance [0] and transmittance [0].
    assert!(
        (m.eval(up, up) * pi - Vec3::new(0.1, 0.3, 0.05))
            .abs()
            .max_element()
            < 1e-6
    );
    assert!(
        (m.eval(up, down) * pi - Vec3::new(0.1, 0.4, 0.05))
            .abs()
            .max_element()
            < 1e-6
    );
    // Back.
    assert!(
        (m.eval(down, down) * pi - Vec3::new(0.2, 0.4, 0.1))
            .abs()
            .max_element()
            < 1e-6
    );
    assert!(
        (m.eval(down, up) * pi - Vec3::new(0.2, 0.3, 0.1))
            .abs()
            .max_element()
            < 1e-6
    );
}

// ---------------------------------------------------------------------------
// Fresnel, refraction and microfacet identities

#[test]
fn fresnel_at_normal_incidence() {
    for n in [1.33f32, 1.5, 2.42] {
        let expected = ((n - 1.0) / (n + 1.0)).powi(2);
        assert!(
            (fresnel_dielectric(1.0, n) - expected).abs() < 1e-6,
            "n = {n}"
        );
        // The same from inside.
        assert!(
            (fresnel_dielectric(-1.0, n) - expected).abs() < 1e-6,
            "n = {n}"
        );
        // The smooth dielectric picks reflection with that probability.
        let s = Material::dielectric(n)
            .sample(Vec3::Z, 0.0, Vec2::ZERO)
            .unwrap();
        assert!((s.pdf - expected).abs() < 1e-6);
        assert_eq!(s.wi, Vec3::Z);
    }
    // Conductor: ((eta-1)^2 + k^2) / ((eta+1)^2 + k^2).
    for (eta, k) in [(0.2f32, 3.9f32), (1.65, 9.2), (1.5, 0.0)] {
        let expected = ((eta - 1.0).powi(2) + k * k) / ((eta + 1.0).powi(2) + k * k);
        assert!((fresnel_conductor_scalar(1.0, eta, k) - expected).abs() < 1e-5);
    }
    // A conductor with k = 0 is a dielectric at every angle.
    for c in [0.1f32, 0.5, 0.9] {
        let a = fresnel_conductor_scalar(c, 1.5, 0.0);
        let b = fresnel_dielectric(c, 1.5);
        assert!((a - b).abs() < 1e-5, "cos {c}: {a} vs {b}");
    }
    // Grazing incidence reflects everything.
    assert!(fresnel_dielectric(1e-4, 1.5) > 0.99);
    assert!(fresnel_conductor_scalar(1e-4, 0.2, 3.9) > 0.99);
}

#[test]
fn dielectric_refraction_obeys_snell_and_total_internal_reflection() {
    let ior = 1.5f32;
    let m = Material::dielectric(ior);
    let sin = |v: Vec3| (v.x * v.x + v.y * v.y).sqrt();
    // From outside: u_lobe = 1 - eps always refracts (F < 1).
    let wo = Vec3::new(0.6, 0.0, 0.8);
    let s = m.sample(wo, 0.9999, Vec2::ZERO).unwrap();
    assert!(s.wi.z < 0.0 && s.delta);
    assert!((sin(wo) - ior * sin(s.wi)).abs() < 1e-5);
    assert!(s.wi.x < 0.0, "refracted ray continues forward");
    // From inside beyond the critical angle (sin > 1/1.5): always reflects.
    let wo = Vec3::new(0.8, 0.0, -0.6);
    assert_eq!(fresnel_dielectric(wo.z, ior), 1.0);
    for u in [0.0, 0.5, 0.9999] {
        let s = m.sample(wo, u, Vec2::ZERO).unwrap();
        assert!((s.wi - Vec3::new(-0.8, 0.0, -0.6)).length() < 1e-6);
    }
    // From inside below the critical angle it can leave.
    let wo = Vec3::new(0.3, 0.0, -(1.0f32 - 0.09).sqrt());
    let s = m.sample(wo, 0.9999, Vec2::ZERO).unwrap();
    assert!(s.wi.z > 0.0);
    assert!((ior * sin(wo) - sin(s.wi)).abs() < 1e-5);
}

#[test]
fn conductor_mirror_is_a_delta_reflection() {
    let m = metal("silver", 0.0);
    assert!(m.is_specular());
    let wo = Vec3::new(0.3, -0.4, 0.866).normalize();
    let s = m.sample(wo, 0.5, Vec2::new(0.3, 0.7)).unwrap();
    assert!(s.delta);
    assert!((s.wi - Vec3::new(-wo.x, -wo.y, wo.z)).length() < 1e-6);
    let Material::Conductor(c) = m else {
        unreachable!()
    };
    assert!((s.weight - c.fresnel.eval(wo.z)).abs().max_element() < 1e-6);
    assert_eq!(m.eval(wo, s.wi), Vec3::ZERO);
    // Back side mirrors on the back.
    let s = m.sample(-wo, 0.5, Vec2::ZERO).unwrap();
    assert!((s.wi - Vec3::new(wo.x, wo.y, -wo.z)).length() < 1e-6);
}

/// Integral over the upper hemisphere with theta = (pi/2) s^2, which packs
/// strata near the pole where narrow GGX lobes live.
fn hemisphere_integral_polar(n_s: usize, n_phi: usize, f: impl Fn(Vec3) -> f64) -> f64 {
    let mut sum = 0.0;
    let (ds, dp) = (1.0 / n_s as f64, 2.0 * PI64 / n_phi as f64);
    for i in 0..n_s {
        let s = (i as f64 + 0.5) * ds;
        let theta = 0.5 * PI64 * s * s;
        let jac = PI64 * s * theta.sin(); // d theta / ds * sin(theta)
        for j in 0..n_phi {
            let phi = (j as f64 + 0.5) * dp;
            sum += f(dir(theta, phi)) * jac;
        }
    }
    sum * ds * dp
}

#[test]
fn ggx_distribution_is_normalised() {
    for (ax, ay) in [
        (0.05f32, 0.05f32),
        (0.2, 0.2),
        (0.6, 0.6),
        (1.0, 1.0),
        (0.1, 0.5),
    ] {
        let g = Ggx::new(ax, ay);
        let i = hemisphere_integral_polar(4096, 256, |m| g.d(m) as f64 * m.z as f64);
        assert!((i - 1.0).abs() < 2e-3, "alpha ({ax}, {ay}): {i}");
        // The visible normals of every view direction form a distribution too.
        for wo in [
            Vec3::Z,
            Vec3::new(0.6, 0.3, 0.74).normalize(),
            Vec3::new(0.9, 0.0, 0.1).normalize(),
        ] {
            let i = hemisphere_integral_polar(4096, 256, |m| g.d_visible(wo, m) as f64);
            assert!((i - 1.0).abs() < 3e-3, "alpha ({ax}, {ay}), wo {wo:?}: {i}");
        }
    }
}

#[test]
fn whitted_coefficients() {
    let p = phong(0.9, 0.8, 60.0, 0.1, 0.2);
    let w = p.whitted();
    // Phong is passed through untouched (not energy-scaled).
    assert_eq!(w.kd, Vec3::new(0.9, 0.9 * 0.8, 0.9 * 0.5));
    assert_eq!(w.ks, Vec3::splat(0.8));
    assert_eq!(w.exponent, 60.0);
    assert_eq!(w.kt, Vec3::splat(0.2));
    let g = Material::dielectric(1.5).whitted();
    assert!((g.kr.x - 0.04).abs() < 1e-6 && (g.kt.x - 0.96).abs() < 1e-6 && g.ior == 1.5);
    let d = Material::diffuse(Vec3::splat(0.3)).whitted();
    assert_eq!(d.kd, Vec3::splat(0.3));
    assert_eq!(d.kr, Vec3::ZERO);
    let mirror = metal("silver", 0.0).whitted();
    assert!(mirror.kr.min_element() > 0.9 && mirror.kd == Vec3::ZERO);
}

#[test]
fn emissive_surfaces() {
    let one = Material::emissive(Vec3::new(2.0, 1.0, 0.5), false);
    let two = Material::emissive(Vec3::new(2.0, 1.0, 0.5), true);
    let up = Vec3::new(0.1, 0.2, 0.97).normalize();
    assert_eq!(one.emitted(up), Vec3::new(2.0, 1.0, 0.5));
    assert_eq!(one.emitted(-up), Vec3::ZERO);
    assert_eq!(two.emitted(-up), Vec3::new(2.0, 1.0, 0.5));
    assert!(one.is_emissive() && !Material::diffuse(Vec3::ONE).is_emissive());
    assert!(one.sample(up, 0.5, Vec2::splat(0.5)).is_none());
    assert_eq!(Material::diffuse(Vec3::ONE).emitted(up), Vec3::ZERO);
}

// ---------------------------------------------------------------------------
// Scene description

fn desc(kind: &str) -> MaterialDesc {
    MaterialDesc {
        name: "m".into(),
        kind: kind.into(),
        ..Default::default()
    }
}

#[test]
fn doc_snippet_materials_all_build() {
    // The module doc's TOML is the format's reference: it must stay valid.
    let src = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/src/render/material/desc.rs"
    ))
    .unwrap();
    let start = src.find("//! ```toml\n").unwrap() + "//! ```toml\n".len();
    let end = start + src[start..].find("//! ```\n").unwrap();
    let toml_text: String = src[start..end]
        .lines()
        .map(|l| {
            l.strip_prefix("//!")
                .unwrap()
                .strip_prefix(' ')
                .unwrap_or("")
        })
        .collect::<Vec<_>>()
        .join("\n");
    #[derive(serde::Deserialize)]
    struct File {
        material: Vec<MaterialDesc>,
    }
    let file: File = toml::from_str(&toml_text).unwrap();
    let kinds: Vec<&str> = file.material.iter().map(|m| m.kind.as_str()).collect();
    assert_eq!(
        kinds,
        [
            "diffuse",
            "phong",
            "conductor",
            "dielectric",
            "leaf",
            "emissive"
        ]
    );
    for m in &file.material {
        m.build().unwrap_or_else(|e| panic!("{e}"));
    }
}

#[test]
fn desc_errors_name_material_and_field() {
    let mut g = desc("dielectric");
    g.name = "glass".into();
    g.ior = Some(1.0);
    let e = g.build().unwrap_err();
    assert_eq!(e.field(), "ior");
    assert_eq!(
        e.to_string(),
        "material \"glass\": field \"ior\" must be > 1.0, got 1"
    );

    let mut d = desc("diffuse");
    d.exponent = Some(10.0);
    assert_eq!(
        d.build().unwrap_err().to_string(),
        "material \"m\": field \"exponent\" is not used by type \"diffuse\""
    );

    let e = desc("plastic").build().unwrap_err();
    assert!(matches!(e, MaterialError::UnknownType { .. }));
    assert!(e.to_string().contains("\"plastic\""));

    let mut c = desc("conductor");
    assert_eq!(c.build().unwrap_err().field(), "metal");
    c.metal = Some("unobtainium".into());
    assert!(c.build().unwrap_err().to_string().contains("unobtainium"));
    c.metal = Some("Aluminum".into());
    assert!(c.build().is_ok());
    c.color = Some([0.9, 0.9, 0.9]);
    assert_eq!(c.build().unwrap_err().field(), "color");
    let mut c = desc("conductor");
    c.eta = Some([0.2, 0.9, 1.1]);
    assert_eq!(c.build().unwrap_err().field(), "k");
    c.k = Some([3.9, 2.4, 2.1]);
    c.roughness = Some(1.5);
    assert_eq!(c.build().unwrap_err().field(), "roughness");
    c.roughness = Some(0.3);
    assert!(matches!(c.build().unwrap(), Material::Conductor(_)));

    let mut p = desc("phong");
    p.kd = Some([0.5, f32::NAN, 0.5]);
    assert_eq!(p.build().unwrap_err().field(), "kd");
    p.kd = Some([0.5, 0.5, 0.5]);
    p.exponent = Some(-1.0);
    assert_eq!(p.build().unwrap_err().field(), "exponent");

    let mut em = desc("emissive");
    em.strength = Some(f32::INFINITY);
    assert_eq!(em.build().unwrap_err().field(), "strength");
}

#[test]
fn leaf_energy_is_enforced_at_build() {
    let mut l = desc("leaf");
    l.name = "oak".into();
    l.color = Some([0.6, 0.3, 0.1]);
    l.transmittance = Some([0.5, 0.3, 0.1]);
    let e = l.build().unwrap_err();
    assert_eq!(e.field(), "transmittance");
    assert!(
        e.to_string()
            .starts_with("material \"oak\": field \"transmittance\"")
    );
    l.transmittance = Some([0.4, 0.3, 0.1]);
    assert!(l.build().is_ok());
    l.back_color = Some([0.7, 0.1, 0.1]);
    assert_eq!(l.build().unwrap_err().field(), "back_color");
    l.back_transmittance = Some([0.3, 0.1, 0.1]);
    assert!(l.build().is_ok());
    l.back_transmittance = Some([0.31, 0.1, 0.1]);
    assert_eq!(l.build().unwrap_err().field(), "back_transmittance");
}

#[test]
fn unknown_toml_field_is_rejected_with_its_line() {
    #[derive(Debug, serde::Deserialize)]
    #[allow(dead_code)]
    struct File {
        material: Vec<MaterialDesc>,
    }
    let text = "[[material]]\nname = \"a\"\ntype = \"diffuse\"\ncolour = [1, 0, 0]\n";
    let e = toml::from_str::<File>(text).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("colour"), "{msg}");
    assert!(msg.contains("line 4"), "{msg}");
    let span = e.span().unwrap();
    assert_eq!(&text[span.clone()], "colour");
    // Integer components are accepted as colours.
    let ok: File =
        toml::from_str("[[material]]\nname = \"a\"\ntype = \"diffuse\"\ncolor = [1, 0, 0]\n")
            .unwrap();
    assert_eq!(ok.material[0].build().unwrap(), Material::diffuse(Vec3::X));
}
