use super::*;

const ALL: [Kind; 11] = [
    Kind::Leaf,
    Kind::Twig,
    Kind::Needles,
    Kind::GrassBlades,
    Kind::Petals,
    Kind::Bark,
    Kind::BarkNormal,
    Kind::Soil,
    Kind::Grass,
    Kind::Rock,
    Kind::Snow,
];

/// Ground and bark: everything but the atlases.
fn tileable() -> impl Iterator<Item = Kind> {
    ALL.into_iter().filter(|k| !k.is_atlas())
}

fn draw(kind: Kind, size: u32, seed: u64, threads: usize) -> Image {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| generate(&Params::new(kind, size, seed)).unwrap())
}

#[test]
fn bytes_do_not_depend_on_the_thread_count_and_follow_the_seed() {
    for kind in ALL {
        let one = draw(kind, 64, 5, 1);
        let two = draw(kind, 64, 5, 2);
        assert_eq!(one, two, "{kind:?}");
        let other = draw(kind, 64, 6, 2);
        assert_ne!(one.data, other.data, "{kind:?}: the seed changes nothing");
        assert_eq!(one.data.len(), 64 * 64 * one.channels as usize);
    }
}

#[test]
fn names_round_trip_and_unknown_kinds_list_the_known_ones() {
    for kind in ALL {
        assert_eq!(Kind::from_name(kind.name()), Ok(kind));
    }
    let e = Kind::from_name("marble").unwrap_err().to_string();
    assert!(e.contains("\"marble\"") && e.contains("bark-normal"), "{e}");
}

#[test]
fn sizes_and_parameters_out_of_range_are_refused_before_drawing() {
    let p = Params::new(Kind::Soil, 70_000, 0);
    assert_eq!(generate(&p), Err(TexgenError::Size { size: 70_000 }));
    assert!(generate(&Params::new(Kind::Soil, 8, 0)).is_err());
    let mut p = Params::new(Kind::Leaf, 64, 0);
    p.cells = Some(16);
    assert_eq!(generate(&p), Err(TexgenError::Cells { cells: 16 }));
    let mut p = Params::new(Kind::Rock, 64, 0);
    p.cells = Some(2);
    assert!(matches!(
        generate(&p),
        Err(TexgenError::UnusedParam { param: "cells", .. })
    ));
    let mut p = Params::new(Kind::BarkNormal, 64, 0);
    p.color = Some([0.5; 3]);
    assert!(matches!(
        generate(&p),
        Err(TexgenError::UnusedParam { param: "color", .. })
    ));
    let mut p = Params::new(Kind::Snow, 64, 0);
    p.color = Some([1.5, 0.0, 0.0]);
    assert!(matches!(generate(&p), Err(TexgenError::Color { .. })));
}

/// Mean absolute byte difference between texel rows/columns `a` and `b`.
fn line_difference(img: &Image, a: u32, b: u32, columns: bool) -> f64 {
    let (n, ch) = (img.width as usize, img.channels as usize);
    let at = |x: usize, y: usize, c: usize| img.data[(y * n + x) * ch + c] as f64;
    let mut sum = 0.0;
    for k in 0..n {
        for c in 0..3 {
            sum += if columns {
                (at(a as usize, k, c) - at(b as usize, k, c)).abs()
            } else {
                (at(k, a as usize, c) - at(k, b as usize, c)).abs()
            };
        }
    }
    sum / (3 * n) as f64
}

#[test]
fn ground_and_bark_textures_wrap_seamlessly() {
    for kind in tileable() {
        let p = Params::new(kind, 128, 3);
        // The function repeats with period 1 in u and v.
        for k in 0..50 {
            let (u, v) = (k as f32 * 0.0173 + 0.01, k as f32 * 0.0311 + 0.02);
            let a = sample(&p, u, v);
            for b in [sample(&p, u + 1.0, v), sample(&p, u, v + 1.0)] {
                assert!(
                    (a - b).abs().max_element() < 2e-3,
                    "{kind:?} at ({u}, {v}): {a} vs {b}"
                );
            }
        }
        // And the image: across the seam (last to first column or row)
        // differs no more than neighbours inside it do.
        let img = generate(&p).unwrap();
        let n = img.width;
        for columns in [true, false] {
            let seam = line_difference(&img, n - 1, 0, columns);
            let inside: f64 = (1..n - 1)
                .map(|i| line_difference(&img, i - 1, i, columns))
                .sum::<f64>()
                / (n - 2) as f64;
            assert!(
                seam <= 1.5 * inside + 0.5,
                "{kind:?}: seam {seam:.2}, inside {inside:.2}"
            );
        }
    }
}

#[test]
fn a_texture_that_does_not_tile_fails_the_seam_test() {
    // The seam measure above can fail: a ramp across the image has a
    // large jump at the wrap and none inside.
    let n = 64usize;
    let data = (0..n * n)
        .flat_map(|i| {
            let x = (i % n) as u8 * 4;
            [x, x, x]
        })
        .collect();
    let img = Image {
        width: n as u32,
        height: n as u32,
        channels: 3,
        data,
    };
    let seam = line_difference(&img, n as u32 - 1, 0, true);
    let inside = line_difference(&img, 10, 11, true);
    assert!(seam > 1.5 * inside + 0.5);
}

#[test]
fn atlases_cut_shapes_out_and_vary_their_colour() {
    for kind in [
        Kind::Leaf,
        Kind::Twig,
        Kind::Needles,
        Kind::GrassBlades,
        Kind::Petals,
    ] {
        let img = generate(&Params::new(kind, 256, 1)).unwrap();
        let px: Vec<&[u8]> = img.data.chunks_exact(4).collect();
        let opaque: Vec<&&[u8]> = px.iter().filter(|p| p[3] == 255).collect();
        let clear = px.iter().filter(|p| p[3] == 0).count();
        let cover = opaque.len() as f64 / px.len() as f64;
        assert!(cover > 0.04 && cover < 0.8, "{kind:?}: {cover}");
        assert!(clear as f64 / px.len() as f64 > 0.15, "{kind:?}");
        // Edges are soft: some texels partly covered.
        assert!(px.iter().any(|p| p[3] > 0 && p[3] < 255), "{kind:?}");
        // Not a flat fill: the green channel of covered texels varies.
        let g: Vec<f64> = opaque.iter().map(|p| p[1] as f64).collect();
        let mean = g.iter().sum::<f64>() / g.len() as f64;
        let sd = (g.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / g.len() as f64).sqrt();
        assert!(sd > 4.0, "{kind:?}: green sd {sd}");
    }
}

#[test]
fn the_bark_normal_map_leans_down_the_height_field() {
    let p = Params::new(Kind::BarkNormal, 128, 2);
    let d = 1.0 / 128.0;
    let mut agree = 0;
    let mut total = 0;
    for k in 0..400 {
        let (u, v) = (
            (k % 20) as f32 / 20.0 + 0.013,
            (k / 20) as f32 / 20.0 + 0.007,
        );
        let slope_u = bark::height(&p, u + d, v) - bark::height(&p, u - d, v);
        let n = sample(&p, u, v).truncate() * 2.0 - glam::Vec3::ONE;
        assert!((n.length() - 1.0).abs() < 1e-3 && n.z > 0.0);
        if slope_u.abs() > 1e-3 {
            total += 1;
            agree += (n.x * slope_u < 0.0) as u32;
        }
    }
    assert!(total > 100 && agree == total, "{agree} of {total}");
}

#[test]
fn atlas_cells_count_from_the_top_left() {
    let mut p = Params::new(Kind::Leaf, 64, 0);
    p.cells = Some(2);
    assert_eq!(cell(&p, 0.1, 0.9).0, 0);
    assert_eq!(cell(&p, 0.9, 0.9).0, 1);
    assert_eq!(cell(&p, 0.1, 0.1).0, 2);
    let (_, s, t) = cell(&p, 0.75, 0.25);
    assert!((s - 0.5).abs() < 1e-6 && (t - 0.5).abs() < 1e-6);
}
