//! Normal maps baked for coarse levels of detail (`lod::bake`): the baked
//! normals of a coarse cylinder are the analytic cylinder's, their frames
//! orthonormal, the maps the same bit for bit on any thread count, and a
//! coarse level shades closer to full detail with its map than without.

use glam::{Vec2, Vec3};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use sylva::bench::lod_maps::{CloseUp, compare_levels};
use sylva::geometry::Mesh;
use sylva::lod::bake::bake_map;
use sylva::lod::{LodChain, NormalAtlas};
use sylva::lsystem::LSystem;
use sylva::render::IntegratorKind;

/// An open tube of `sides` x `rings` quads around the y axis, radius
/// `radius (1 + bump sin(6 theta) sin(5 y))`, 2 tall, outward winding;
/// radial vertex normals when `bump` is 0, else the faces' normals
/// averaged.
fn tube(sides: u32, rings: u32, bump: f32) -> Mesh {
    let mut m = Mesh::default();
    for j in 0..=rings {
        let y = 2.0 * j as f32 / rings as f32;
        for i in 0..sides {
            let th = std::f32::consts::TAU * i as f32 / sides as f32;
            let r = 1.0 + bump * (6.0 * th).sin() * (5.0 * y).sin();
            m.positions.push(Vec3::new(r * th.cos(), y, r * th.sin()));
            m.normals.push(Vec3::new(th.cos(), 0.0, th.sin()));
        }
    }
    let at = |i: u32, j: u32| j * sides + i % sides;
    for j in 0..rings {
        for i in 0..sides {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            m.triangles.push([a, d, b]);
            m.triangles.push([b, d, c]);
        }
    }
    if bump != 0.0 {
        m.normals.clear();
        m.compute_vertex_normals();
    }
    m
}

fn angle(a: Vec3, b: Vec3) -> f32 {
    a.normalize().dot(b.normalize()).clamp(-1.0, 1.0).acos()
}

/// A point and its shading normal (interpolated, or the face's) at
/// barycentrics `(b1, b2)`.
fn point_and_normal(m: &Mesh, tri: usize, b1: f32, b2: f32) -> (Vec3, Vec3) {
    let [p0, p1, p2] = m.corners(tri);
    let b0 = 1.0 - b1 - b2;
    let n = if m.has_normals() {
        let idx = m.triangles[tri].map(|i| i as usize);
        m.normals[idx[0]] * b0 + m.normals[idx[1]] * b1 + m.normals[idx[2]] * b2
    } else {
        (p1 - p0).cross(p2 - p0)
    };
    (p0 * b0 + p1 * b1 + p2 * b2, n.normalize())
}

fn random_barycentrics(rng: &mut Pcg64Mcg) -> (f32, f32) {
    let (mut u, mut v): (f32, f32) = (rng.random(), rng.random());
    if u + v > 1.0 {
        (u, v) = (1.0 - u, 1.0 - v);
    }
    (u, v)
}

/// A flat-shaded 4-sided tube (no vertex normals: its shading normals
/// are its faces') baked from a smooth 96-sided one: at random points, the
/// baked normal is the unit cylinder's normal where the ray along the face
/// normal meets it (solved in closed form), within the angle a texel
/// subtends on the unit radius plus 8-bit quantisation; without the map
/// the shading normal is off by up to 45 degrees.
#[test]
fn a_coarse_cylinder_baked_from_a_fine_one_has_the_analytic_normals() {
    let fine = tube(96, 8, 0.0);
    let mut coarse = tube(4, 2, 0.0);
    coarse.normals.clear();
    let map = bake_map(&fine, |_| true, &coarse, |_| true).unwrap();
    println!("{:?}", map.stats);
    assert!(map.lowers_the_error());
    let tol = map.stats.texel_size + 0.012;
    let mut rng = Pcg64Mcg::seed_from_u64(18);
    let (mut worst_with, mut worst_without) = (0.0f32, 0.0f32);
    for _ in 0..2000 {
        let tri = rng.random_range(0..coarse.triangles.len());
        let (b1, b2) = random_barycentrics(&mut rng);
        let (q, n) = point_and_normal(&coarse, tri, b1, b2);
        // |q + t n| = 1 in the xz plane, t > 0 (q is inside the cylinder).
        let (qx, nx) = (Vec2::new(q.x, q.z), Vec2::new(n.x, n.z));
        let (a, b, c) = (nx.dot(nx), 2.0 * qx.dot(nx), qx.dot(qx) - 1.0);
        let t = (-b + (b * b - 4.0 * a * c).sqrt()) / (2.0 * a);
        let h = qx + nx * t;
        let analytic = Vec3::new(h.x, 0.0, h.y).normalize();
        let baked = map.shading_normal(&coarse, tri, b1, b2);
        assert!((baked.length() - 1.0).abs() < 1e-4);
        worst_with = worst_with.max(angle(baked, analytic));
        worst_without = worst_without.max(angle(n, analytic));
    }
    println!(
        "texel {:.4}, worst angle with the map {:.4} rad (tolerance {tol:.4}), without {:.4}; {:?}",
        map.stats.texel_size, worst_with, worst_without, map.stats
    );
    assert!(worst_with < tol, "{worst_with} rad with the map");
    assert!(worst_without > 3.0 * tol, "{worst_without} rad without");
    assert_eq!(map.stats.missed, 0.0);
}

/// The map's frame at random points of every triangle: unit tangent,
/// bitangent and normal, mutually orthogonal, and right-handed (B = N x T,
/// the MikkTSpace sign +1 the charts are laid out with).
#[test]
fn baked_tangent_frames_are_orthonormal_and_right_handed() {
    let coarse = tube(5, 3, 0.0);
    let mut rng = Pcg64Mcg::seed_from_u64(7);
    for tri in 0..coarse.triangles.len() {
        for _ in 0..20 {
            let (b1, b2) = random_barycentrics(&mut rng);
            let [t, b, n] = NormalAtlas::frame(&coarse, tri, b1, b2).unwrap();
            for v in [t, b, n] {
                assert!((v.length() - 1.0).abs() < 1e-5, "{v}");
            }
            assert!(t.dot(n).abs() < 1e-5 && b.dot(n).abs() < 1e-5 && t.dot(b).abs() < 1e-5);
            assert!((n.cross(t) - b).length() < 1e-5);
        }
    }
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

/// A grammar plant's chain baked on one thread and on two: the same maps,
/// texel for texel, chart for chart, statistic for statistic; and at least
/// one level gets a map (coarser bark than the full level's).
#[test]
fn baking_is_bit_for_bit_deterministic_across_thread_counts() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("ecosystems/plants/shrub.lsys");
    let lsys = LSystem::parse_file(&path).unwrap();
    let string = lsys.derive(None, 7).unwrap();
    let chain = LodChain::from_lsystem(&lsys, &string, 6).unwrap();
    let one = in_pool(1, || chain.bake_normal_maps());
    let two = in_pool(2, || chain.bake_normal_maps());
    assert_eq!(one, two);
    assert!(one[0].is_none());
    let baked = one.iter().flatten().count();
    println!(
        "{} levels {:?}, {baked} maps: {:?}",
        chain.levels.len(),
        chain.triangle_counts(),
        one.iter()
            .map(|m| m.as_ref().map(|m| (m.width(), m.height(), m.stats)))
            .collect::<Vec<_>>()
    );
    assert!(baked >= 1);
}

/// A bumpy tube simplified by the quadric chain: every level with a map,
/// rendered close up (Whitted, so nearly no sampling noise), is closer to
/// the full level's image with its map than without: mean absolute error
/// by a margin (20%) far beyond the renders' noise, RMSE (which the
/// simplified silhouette dominates) lower; and the simplified levels do
/// get maps.
#[test]
fn a_coarse_level_with_its_map_renders_closer_to_full_detail() {
    let full = tube(96, 48, 0.06);
    let chain = LodChain::from_mesh(&full, 6);
    let maps = chain.bake_normal_maps();
    let meshes: Vec<Mesh> = chain.levels.iter().map(|l| l.mesh.clone()).collect();
    let view = CloseUp {
        width: 96,
        height: 96,
        spp: 4,
        integrator: IntegratorKind::Whitted,
        max_depth: 2,
        fov: 30.0,
        aim: 0.5,
        zoom: 0.8,
    };
    let rows = compare_levels(&meshes, &maps, &view);
    for r in &rows {
        println!("{r:?}");
    }
    assert_eq!(rows[0].without.mean_abs, 0.0);
    let mapped: Vec<_> = rows.iter().filter(|r| r.map_bytes > 0).collect();
    assert!(mapped.len() >= 2, "{} levels with maps", mapped.len());
    for r in mapped {
        assert!(
            r.with.mean_abs < 0.8 * r.without.mean_abs && r.with.rmse < r.without.rmse,
            "level {}: {:?} with, {:?} without",
            r.level,
            r.with,
            r.without
        );
    }
}
