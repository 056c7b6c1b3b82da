//! Levels of detail: chains that halve, errors that are real distances,
//! simplification that keeps closed meshes closed, area-compensated leaf
//! pruning, and level selection against hand-computed footprints.

use glam::{Vec2, Vec3};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use std::collections::HashMap;
use std::path::Path;
use sylva::geometry::Mesh;
use sylva::lod::{LodChain, select_level, simplify};
use sylva::lsystem::LSystem;
use sylva::render::camera::Camera;

fn root(p: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn plant(name: &str, seed: u64) -> LodChain {
    let l = LSystem::parse_file(root(&format!("ecosystems/plants/{name}"))).unwrap();
    let s = l.derive(None, seed).unwrap();
    LodChain::from_lsystem(&l, &s, 6).unwrap()
}

fn torus() -> Mesh {
    sylva::geometry::ply::read_ply(&root("ecosystems/meshes/torus.ply"))
        .unwrap()
        .0
}

/// An icosphere: 20 * 4^n triangles on the unit sphere, vertices shared.
fn icosphere(n: u32) -> Mesh {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut pos: Vec<Vec3> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .iter()
    .map(|p| Vec3::from_array(*p).normalize())
    .collect();
    let mut tris: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..n {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut out = Vec::new();
        for &[a, b, c] in &tris {
            let mut m = |x: u32, y: u32| {
                *mid.entry((x.min(y), x.max(y))).or_insert_with(|| {
                    pos.push(((pos[x as usize] + pos[y as usize]) * 0.5).normalize());
                    (pos.len() - 1) as u32
                })
            };
            let (ab, bc, ca) = (m(a, b), m(b, c), m(c, a));
            out.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        tris = out;
    }
    let mut m = Mesh {
        positions: pos,
        triangles: tris,
        ..Mesh::default()
    };
    m.compute_vertex_normals();
    m
}

fn assert_halves(counts: &[usize], what: &str) {
    assert!(counts.len() >= 4, "{what}: only {counts:?}");
    for w in counts.windows(2) {
        let r = w[1] as f64 / w[0] as f64;
        assert!((0.35..=0.65).contains(&r), "{what}: {counts:?} ratio {r}");
    }
}

fn assert_monotone(errors: &[f32], what: &str) {
    assert_eq!(errors[0], 0.0, "{what}");
    for w in errors.windows(2) {
        assert!(w[1] >= w[0] && w[1].is_finite(), "{what}: {errors:?}");
    }
    assert!(
        errors.len() < 2 || errors[1] > 0.0,
        "{what}: a coarser level has no error {errors:?}"
    );
}

/// Distance from `p` to triangle `abc`, computed differently from the
/// library: projection to the plane if it falls inside (barycentric signs),
/// else the nearest of the three edges.
fn brute_distance(p: Vec3, [a, b, c]: [Vec3; 3]) -> f32 {
    let seg = |x: Vec3, y: Vec3| {
        let d = y - x;
        let s = ((p - x).dot(d) / d.length_squared().max(1e-30)).clamp(0.0, 1.0);
        p.distance(x + d * s)
    };
    let n = (b - a).cross(c - a);
    if n.length_squared() > 1e-24 {
        let n = n.normalize();
        let q = p - n * (p - a).dot(n);
        let inside = [(a, b), (b, c), (c, a)]
            .iter()
            .all(|&(x, y)| (y - x).cross(q - x).dot(n) >= 0.0);
        if inside {
            return (p - q).length();
        }
    }
    seg(a, b).min(seg(b, c)).min(seg(c, a))
}

/// Largest distance from `n` random points on `fine` (uniform by area) to
/// `coarse`, by brute force over every coarse triangle.
fn sampled_hausdorff(fine: &Mesh, coarse: &Mesh, n: usize, seed: u64) -> f32 {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let areas: Vec<f32> = (0..fine.triangles.len())
        .map(|t| {
            let [a, b, c] = fine.corners(t);
            0.5 * (b - a).cross(c - a).length()
        })
        .collect();
    let mut cdf = Vec::with_capacity(areas.len());
    let mut acc = 0.0;
    for a in &areas {
        acc += a;
        cdf.push(acc);
    }
    let coarse_tris: Vec<[Vec3; 3]> = (0..coarse.triangles.len())
        .map(|t| coarse.corners(t))
        .collect();
    let mut worst = 0.0f32;
    for _ in 0..n {
        let x = rng.random_range(0.0..acc);
        let t = cdf.partition_point(|&c| c < x).min(areas.len() - 1);
        let [a, b, c] = fine.corners(t);
        let (mut u, mut v) = (rng.random_range(0.0..1.0f32), rng.random_range(0.0..1.0f32));
        if u + v > 1.0 {
            (u, v) = (1.0 - u, 1.0 - v);
        }
        let p = a + (b - a) * u + (c - a) * v;
        let d = coarse_tris
            .iter()
            .map(|&t| brute_distance(p, t))
            .fold(f32::INFINITY, f32::min);
        worst = worst.max(d);
    }
    worst
}

/// Edge use counts of a mesh after welding identical positions.
fn edge_uses(m: &Mesh) -> (usize, HashMap<(u32, u32), u32>) {
    let mut ids: HashMap<[i32; 3], u32> = HashMap::new();
    let remap: Vec<u32> = m
        .positions
        .iter()
        .map(|p| {
            let n = ids.len() as u32;
            // The torus file's seam is equal to about 1e-7, not bitwise.
            let key = (*p * 1e5).round().as_ivec3().to_array();
            *ids.entry(key).or_insert(n)
        })
        .collect();
    let mut e = HashMap::new();
    for t in &m.triangles {
        let t = t.map(|i| remap[i as usize]);
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *e.entry((a.min(b), a.max(b))).or_insert(0) += 1;
        }
    }
    (ids.len(), e)
}

fn leaf_area(m: &Mesh) -> f64 {
    (0..m.triangles.len())
        .filter(|&t| m.slot(t) == 1)
        .map(|t| {
            let [a, b, c] = m.corners(t);
            0.5 * (b - a).cross(c - a).length() as f64
        })
        .sum()
}

#[test]
fn monopodial_tree_levels_keep_coverage_with_monotone_errors() {
    // Its thinned levels' coarser bark covers 7% more than the full tree
    // from every elevation, beyond what rescaling the leaves can undo: the
    // chain ends before such a level rather than offer it.
    let c = plant("abop_fig_2_6_monopodial.lsys", 1);
    assert_monotone(&c.errors(), "monopodial");
    assert_eq!(c.coverage_errors.len(), c.levels.len());
    for (i, e) in c.coverage_errors.iter().enumerate() {
        assert!(*e <= sylva::lod::MAX_COVERAGE_ERROR, "level {i}: {e}");
    }
}

#[test]
fn shrub_levels_halve_and_keep_leaf_coverage() {
    let c = plant("shrub.lsys", 3);
    let counts = c.triangle_counts();
    assert_halves(&counts, "shrub");
    assert_monotone(&c.errors(), "shrub");
    let a0 = leaf_area(&c.levels[0].mesh);
    assert!(a0 > 0.0);
    let leaf_tris = |m: &Mesh| (0..m.triangles.len()).filter(|&t| m.slot(t) == 1).count();
    let t0 = leaf_tris(&c.levels[0].mesh);
    // Leaf area is kept to within what matching the coverage takes (fewer,
    // larger leaves overlap differently); coverage within the limit.
    for (i, l) in c.levels.iter().enumerate() {
        let a = leaf_area(&l.mesh);
        assert!(
            (a / a0 - 1.0).abs() < 0.15,
            "level {i}: leaf area {a} vs {a0} ({counts:?})"
        );
        let e = c.coverage_errors[i];
        assert!(
            e <= sylva::lod::MAX_COVERAGE_ERROR,
            "level {i}: coverage {e}"
        );
    }
    // The leaves really were pruned, not only the bark coarsened.
    assert!(leaf_tris(&c.levels.last().unwrap().mesh) * 4 < t0);
}

#[test]
fn plant_error_bounds_the_distance_from_the_full_bark() {
    // An independent check of the reported errors: random points on the
    // full level's bark are no farther from a level's bark than its error.
    let c = plant("abop_fig_2_6_monopodial.lsys", 1);
    let bark = |m: &Mesh| Mesh {
        positions: m.positions.clone(),
        triangles: (0..m.triangles.len())
            .filter(|&t| m.slot(t) == 0)
            .map(|t| m.triangles[t])
            .collect(),
        ..Mesh::default()
    };
    let full = bark(&c.levels[0].mesh);
    let diag = {
        let (lo, hi) = full.bounds().unwrap();
        (hi - lo).length()
    };
    for (i, l) in c.levels.iter().enumerate().skip(1).take(2) {
        let d = sampled_hausdorff(&full, &bark(&l.mesh), 300, i as u64);
        assert!(
            d <= l.error * 1.1 + 1e-4 * diag,
            "level {i}: measured {d}, reported {}",
            l.error
        );
    }
}

#[test]
fn plant_chain_is_deterministic() {
    let a = plant("shrub.lsys", 7);
    let b = plant("shrub.lsys", 7);
    assert_eq!(a.triangle_counts(), b.triangle_counts());
    let bits = |c: &LodChain| c.errors().iter().map(|e| e.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(a.levels.last().unwrap().mesh, b.levels.last().unwrap().mesh);
}

#[test]
fn torus_levels_halve_and_errors_are_measured_distances() {
    let m = torus();
    let c = LodChain::from_mesh(&m, 6);
    let counts = c.triangle_counts();
    assert_eq!(counts[0], m.triangles.len());
    assert_halves(&counts, "torus");
    assert_monotone(&c.errors(), "torus");
    let (lo, hi) = m.bounds().unwrap();
    let diag = (hi - lo).length();
    for (i, l) in c.levels.iter().enumerate().skip(1) {
        let d = sampled_hausdorff(&m, &l.mesh, 1500, 10 + i as u64);
        assert!(
            d <= l.error * 1.1 + 1e-4 * diag,
            "level {i}: measured {d}, reported {}",
            l.error
        );
        // And not an over-the-top bound either: within 4x of the sample.
        assert!(
            l.error <= 4.0 * d + 1e-4 * diag,
            "level {i}: {} vs {d}",
            l.error
        );
    }
}

#[test]
fn simplify_reports_an_error_an_independent_measure_does_not_exceed() {
    let s = icosphere(4); // 5120 triangles
    let (m, err) = simplify(&s, 600);
    assert!(
        m.triangles.len() <= 600 && m.triangles.len() > 500,
        "{}",
        m.triangles.len()
    );
    let d = sampled_hausdorff(&s, &m, 2000, 5);
    assert!(d <= err * 1.1 + 1e-4, "measured {d}, reported {err}");
    // An inscribed polyhedron of ~600 faces stays close to the sphere.
    assert!(err > 0.0 && err < 0.05, "{err}");
}

#[test]
fn simplify_keeps_closed_meshes_closed_with_finite_normals() {
    for (name, mesh, euler) in [("torus", torus(), 0i64), ("sphere", icosphere(4), 2)] {
        let (v, edges) = edge_uses(&mesh);
        assert!(
            edges.values().all(|&n| n == 2),
            "{name} is not closed to begin with"
        );
        let chi = v as i64 - edges.len() as i64 + mesh.triangles.len() as i64;
        assert_eq!(chi, euler, "{name}: Euler characteristic of the input");
        for target in [2000, 500, 100] {
            let (m, _) = simplify(&mesh, target);
            let (v, edges) = edge_uses(&m);
            let open = edges.values().filter(|&&n| n != 2).count();
            assert_eq!(
                open, 0,
                "{name} at {target}: {open} edges not shared by two faces"
            );
            let chi = v as i64 - edges.len() as i64 + m.triangles.len() as i64;
            assert_eq!(chi, euler, "{name} at {target}: Euler characteristic");
            assert_eq!(m.normals.len(), m.positions.len());
            for n in &m.normals {
                assert!(
                    n.is_finite() && (n.length() - 1.0).abs() < 1e-3,
                    "{name}: {n}"
                );
            }
            // No face turned inside out: outward normals on a convex-ish
            // shape (the sphere) point away from its centre.
            if name == "sphere" {
                for t in 0..m.triangles.len() {
                    let [a, b, c] = m.corners(t);
                    assert!(
                        (b - a).cross(c - a).dot(a + b + c) > 0.0,
                        "flipped face {t}"
                    );
                }
            }
        }
    }
}

#[test]
fn simplify_keeps_outlines_and_material_borders() {
    // A 40x40 grid on [-1, 1]^2, slot 0 left of x = 0, slot 1 right.
    let n = 40;
    let mut m = Mesh::default();
    for j in 0..=n {
        for i in 0..=n {
            let p = Vec2::new(i as f32, j as f32) / n as f32 * 2.0 - 1.0;
            // A gentle bump so there is something to measure.
            m.positions
                .push(Vec3::new(p.x, p.y, 0.05 * (p.x * 3.0).sin()));
        }
    }
    let id = |i: u32, j: u32| j * (n + 1) + i;
    for j in 0..n {
        for i in 0..n {
            let slot = u16::from(i >= n / 2);
            m.triangles.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            m.triangles.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            m.material_slots.extend([slot, slot]);
        }
    }
    let (s, _) = simplify(&m, 400);
    assert!(s.triangles.len() <= 400);
    for t in 0..s.triangles.len() {
        for p in s.corners(t) {
            // The outline stays on the square.
            assert!(p.x.abs() <= 1.0 + 1e-4 && p.y.abs() <= 1.0 + 1e-4, "{p}");
            // Each material stays on its side of the border.
            if s.slot(t) == 0 {
                assert!(p.x <= 1e-4, "slot 0 crossed the border: {p}");
            } else {
                assert!(p.x >= -1e-4, "slot 1 crossed the border: {p}");
            }
        }
    }
    // Area (of the projection) is kept: the outline did not shrink.
    let area: f32 = (0..s.triangles.len())
        .map(|t| {
            let [a, b, c] = s.corners(t);
            0.5 * (b - a).truncate().perp_dot((c - a).truncate()).abs()
        })
        .sum();
    assert!((area - 4.0).abs() < 1e-3, "{area}");
}

#[test]
fn select_level_matches_hand_computed_footprints() {
    // fov 60, 1000 px high: at 100 m a pixel is 2 tan(30) 100 / 1000 =
    // 0.11547 m.
    let cam = Camera::new(Vec3::ZERO, Vec3::Z, Vec3::Y, 60.0, 1500, 1000, 0.0, 1.0);
    assert!((cam.pixel_footprint(100.0) - 0.115_470_05).abs() < 1e-6);
    let e = [0.0, 0.01, 0.02, 0.04];
    assert_eq!(
        select_level(&e, 1.0, 100.0, cam.pixel_footprint(1.0), 1.0),
        3
    );
    // 0.3 px: budget 0.03464 m, so 0.02 fits and 0.04 does not.
    assert_eq!(
        select_level(&e, 1.0, 100.0, cam.pixel_footprint(1.0), 0.3),
        2
    );
    // 0.1 px: budget 0.011547 m.
    assert_eq!(
        select_level(&e, 1.0, 100.0, cam.pixel_footprint(1.0), 0.1),
        1
    );
    // 0.05 px: budget 0.0057735 m, below every coarser level.
    assert_eq!(
        select_level(&e, 1.0, 100.0, cam.pixel_footprint(1.0), 0.05),
        0
    );
    // A 10x instance: errors 0.1, 0.2, 0.4 m against 0.11547 m.
    assert_eq!(
        select_level(&e, 10.0, 100.0, cam.pixel_footprint(1.0), 1.0),
        1
    );
    // At 10 m a pixel is 0.011547 m.
    assert_eq!(
        select_level(&e, 1.0, 10.0, cam.pixel_footprint(1.0), 1.0),
        1
    );
    assert_eq!(select_level(&e, 1.0, 0.0, cam.pixel_footprint(1.0), 1.0), 0);
    assert_eq!(
        select_level(&e, 1.0, f32::NAN, cam.pixel_footprint(1.0), 1.0),
        0
    );
    assert_eq!(
        select_level(&[0.0], 1.0, 1e9, cam.pixel_footprint(1.0), 1.0),
        0
    );
    // Far enough, the coarsest.
    assert_eq!(select_level(&e, 1.0, 1e6, cam.pixel_footprint(1.0), 1.0), 3);
}

#[test]
fn from_lsystem_reports_turtle_errors() {
    let l = LSystem::parse_str("Axiom: F}F\nendlsystem\n", "bad.lsys").unwrap();
    let s = l.derive(None, 0).unwrap();
    let e = LodChain::from_lsystem(&l, &s, 4).unwrap_err().to_string();
    assert!(e.contains("bad.lsys"), "{e}");
}

#[test]
fn tiny_inputs_give_a_single_level() {
    let c = LodChain::from_mesh(&Mesh::default(), 5);
    assert_eq!(c.triangle_counts(), [0]);
    let c = LodChain::from_mesh(&icosphere(0), 5);
    assert_eq!(c.triangle_counts(), [20]);
    assert_eq!(c.errors(), [0.0]);
    let (m, e) = simplify(&Mesh::default(), 10);
    assert!(m.triangles.is_empty() && e == 0.0);
}

#[test]
fn selected_level_never_gets_finer_with_distance() {
    // On a real chain: farther instances take the same or a coarser level,
    // every level is reached, and a 2x bigger instance at 2x the distance
    // takes the same level as the original.
    let c = plant("abop_fig_2_6_monopodial.lsys", 1);
    let e = c.errors();
    let cam = Camera::new(Vec3::ZERO, Vec3::Z, Vec3::Y, 45.0, 640, 360, 0.0, 1.0);
    let mut last = 0;
    let mut seen = vec![false; e.len()];
    for k in 0..400 {
        let d = 0.5 * 1.05f32.powi(k);
        let l = select_level(&e, 1.0, d, cam.pixel_footprint(1.0), 1.0);
        assert!(l >= last, "distance {d}: level {l} after {last}");
        assert_eq!(
            select_level(&e, 2.0, 2.0 * d, cam.pixel_footprint(1.0), 1.0),
            l,
            "distance {d}"
        );
        seen[l] = true;
        last = l;
    }
    assert!(seen.iter().all(|&s| s), "{e:?} {seen:?}");
}
