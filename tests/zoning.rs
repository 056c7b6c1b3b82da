//! Ecology to landscape: species zones (the tree line, the riparian strip
//! along the flow lines, ground cover in the gaps the simulation leaves)
//! and the horizon terrain's seam with the detailed terrain.

use std::path::Path;

use glam::{DVec3, Vec2, Vec3};
use sylva::ecosystem::horizon::Horizon;
use sylva::ecosystem::{EcosystemParams, Terrain, TerrainDesc};

/// The simulator's parameters of a scene file's text.
fn params(text: &str) -> EcosystemParams {
    let scene = sylva::scene::parse(Path::new("zoning.toml"), text.to_string()).unwrap();
    scene.ecosystem_params().unwrap().expect("a [terrain]")
}

/// A steep valley: 300 m of relief over 300 m, a spruce with its tree
/// line at 140 m (zero suitability from there up), a willow that needs
/// wet ground, a pine whose tree line is higher, and grass as ground cover.
const VALLEY: &str = r#"
[terrain]
size = [300.0, 300.0]
resolution = 151
moisture_spread = 6.0
[terrain.noise]
seed = 4
kind = "fbm"
octaves = 5
frequency = 0.006
height = 300.0

[[species]]
name = "spruce"
grammar = "plants/conifer.lsys"
[species.ecology]
max_radius = 2.5
max_height = 14.0
growth_rate = 0.3
lifespan = 80.0
maturity_age = 5.0
seeds_per_year = 2.0
dispersal = 12.0
altitude = [-1000.0, -1000.0, 110.0, 140.0]

[[species]]
name = "pine"
grammar = "plants/conifer.lsys"
[species.ecology]
max_radius = 2.0
max_height = 10.0
growth_rate = 0.3
lifespan = 80.0
maturity_age = 5.0
seeds_per_year = 2.0
dispersal = 12.0
altitude = [100.0, 140.0, 170.0, 190.0]

[[species]]
name = "willow"
grammar = "plants/shrub.lsys"
[species.ecology]
max_radius = 2.0
max_height = 6.0
growth_rate = 0.4
lifespan = 60.0
maturity_age = 4.0
seeds_per_year = 3.0
dispersal = 6.0
moisture = [0.5, 0.65, 1.0, 1.0]

[[species]]
name = "grass"
grammar = "plants/grass_tuft.lsys"
[species.ecology]
max_radius = 0.3
max_height = 0.4
growth_rate = 1.0
lifespan = 5.0
min_distance = 1.2
shade_tolerance = 0.1
ground_cover = true

[simulation]
steps = 40
seed = 3
initial_plants = 600
"#;

fn run_valley() -> (sylva::ecosystem::Ecosystem, Vec<sylva::ecosystem::Plant>) {
    let eco = params(VALLEY).build().unwrap();
    let r = eco.run(|_| {}).unwrap();
    assert!(r.warnings.is_empty(), "{:?}", r.warnings);
    (eco, r.plants)
}

fn species_index(eco: &sylva::ecosystem::Ecosystem, name: &str) -> u16 {
    eco.species.iter().position(|s| s.name == name).unwrap() as u16
}

/// Every tree of a real simulation stands below its species' tree line
/// (the altitude where its suitability reaches zero), in the plant list
/// and in the instance transforms the renderer gets; and the zone is
/// populated up to near that line, on a terrain that rises far above it,
/// so the bound is what stops the trees.
#[test]
fn no_tree_grows_above_its_tree_line() {
    let (eco, plants) = run_valley();
    let above = eco.terrain.heights.iter().filter(|&&h| h > 150.0).count();
    assert!(
        above * 5 > eco.terrain.heights.len(),
        "the terrain should rise well above the tree line"
    );
    let list = eco.instances(&plants);
    for (name, line) in [("spruce", 140.0f32), ("pine", 190.0)] {
        let s = species_index(&eco, name);
        let zone: Vec<_> = plants.iter().filter(|p| p.species == s).collect();
        assert!(zone.len() > 200, "{name}: {} plants", zone.len());
        let highest = zone.iter().map(|p| p.position.y).fold(f32::MIN, f32::max);
        assert!(highest < line, "{name} grew at {highest} m, above {line} m");
        assert!(highest > line - 15.0, "{name} stops at {highest} m");
        for (p, r) in plants.iter().zip(&list.records) {
            if p.species == s {
                assert!(r.world_from_object[7] < line, "{name} instance at {r:?}");
            }
        }
    }
}

/// The willow (moisture optimum above 0.65) grows along the flow lines:
/// nearly all of it where the spread flow-accumulation moisture is at
/// least 0.5, which is a small part of the terrain.
#[test]
fn riparian_species_follows_the_flow_lines() {
    let (eco, plants) = run_valley();
    let t = &eco.terrain;
    let wet_area =
        t.moisture.iter().filter(|&&m| m >= 0.5).count() as f64 / t.moisture.len() as f64;
    let s = species_index(&eco, "willow");
    let willows: Vec<_> = plants.iter().filter(|p| p.species == s).collect();
    assert!(willows.len() > 100, "{} willows", willows.len());
    let wet = willows
        .iter()
        .filter(|p| t.moisture_at(p.position.x, p.position.z) >= 0.5)
        .count() as f64
        / willows.len() as f64;
    println!("willows on wet ground {wet:.3}, wet ground {wet_area:.3} of the terrain");
    assert!(wet > 0.99, "{wet}");
    assert!(wet_area < 0.25, "{wet_area}");
    // The spread is what makes a strip: without it the wet samples are
    // the one-sample-wide D8 lines, a far smaller area.
    let mut desc: TerrainDesc = params(VALLEY).terrain;
    desc.moisture_spread = None;
    let bare = Terrain::from_desc(&desc, Path::new(".")).unwrap();
    let bare_area =
        bare.moisture.iter().filter(|&&m| m >= 0.5).count() as f64 / bare.moisture.len() as f64;
    assert!(bare_area * 2.0 < wet_area, "{bare_area} against {wet_area}");
}

/// Ground cover fills the gaps: grass density in the open (above the
/// pines' tree line, in clearings) is many times its density under the
/// simulated crowns, where only `shade_tolerance` of it survives.
#[test]
fn ground_cover_fills_the_gaps_the_simulation_leaves() {
    let (eco, plants) = run_valley();
    let grass = species_index(&eco, "grass");
    let trees: Vec<_> = plants
        .iter()
        .filter(|p| p.species != grass)
        .copied()
        .collect();
    let canopy = sylva::ecosystem::placement::Canopy::of(&eco.terrain, &eco.species, &trees);
    let (mut under, mut open) = (0usize, 0usize);
    for p in plants.iter().filter(|p| p.species == grass) {
        match canopy.covered(Vec2::new(p.position.x, p.position.z)) {
            true => under += 1,
            false => open += 1,
        }
    }
    // The covered area, measured on a lattice.
    let n = 400;
    let covered = (0..n * n)
        .filter(|k| {
            let u = Vec2::new((k % n) as f32 + 0.5, (k / n) as f32 + 0.5) / n as f32;
            canopy.covered(eco.terrain.min_corner() + u * eco.terrain.size)
        })
        .count() as f64
        / (n * n) as f64;
    println!(
        "{} trees cover {covered:.3}; grass: {under} under crowns, {open} in the open",
        trees.len()
    );
    assert!(covered > 0.1 && covered < 0.9, "{covered}");
    let ratio = (under as f64 / covered) / (open as f64 / (1.0 - covered));
    assert!(
        (ratio - 0.1).abs() < 0.05,
        "density under crowns / open = {ratio}"
    );
}

// --- the horizon ----------------------------------------------------------

const HORIZON: &str = r#"
[terrain]
size = [200.0, 160.0]
resolution = 41
[terrain.noise]
seed = 2
frequency = 0.01
height = 30.0
[terrain.horizon]
size = [3000.0, 2600.0]
resolution = 49
rise = 600.0
[terrain.horizon.noise]
seed = 9
kind = "ridged"
frequency = 0.002
height = 400.0
"#;

/// The terrain mesh with its horizon, and the detailed terrain.
fn horizon_mesh() -> (sylva::geometry::Mesh, usize, Terrain) {
    let p = params(HORIZON);
    let t = Terrain::from_desc(&p.terrain, Path::new(".")).unwrap();
    let mut mesh = t.mesh(p.terrain.resolution);
    let detail_triangles = mesh.triangles.len();
    let h = Horizon::build(&p.terrain, &t).unwrap().unwrap();
    let wet = h.append_to(&mut mesh, p.terrain.resolution, |p| p);
    assert_eq!(mesh.positions.len(), 41 * 41 + wet.len());
    (mesh, detail_triangles, t)
}

/// Barycentric coordinates of `p` in the xz projection of a triangle.
fn barycentric(p: Vec2, [a, b, c]: [Vec3; 3]) -> [f32; 3] {
    let xz = |v: Vec3| Vec2::new(v.x, v.z);
    let (a, b, c) = (xz(a), xz(b), xz(c));
    let d = (b - a).perp_dot(c - a);
    let l1 = (p - a).perp_dot(c - a) / d;
    let l2 = (b - a).perp_dot(p - a) / d;
    [1.0 - l1 - l2, l1, l2]
}

/// Every point of the horizon's extent is covered by exactly one triangle
/// of the joined mesh, seen from above: no gap along the seam, no horizon
/// triangle over the detailed terrain. Points are random over the whole
/// extent and dense in a band of 20 m about the border.
#[test]
fn horizon_covers_everything_once_around_the_terrain() {
    let (mesh, detail_triangles, t) = horizon_mesh();
    let half = 0.5 * t.size;
    let mut g = rand_pcg::Pcg32::new(7, 11);
    use rand::RngExt;
    let mut points: Vec<Vec2> = (0..3000)
        .map(|_| {
            Vec2::new(
                g.random_range(-1499.0..1499.0),
                g.random_range(-1299.0..1299.0),
            )
        })
        .collect();
    for _ in 0..6000 {
        let along: f32 = g.random_range(-1.0..1.0);
        let off: f32 = g.random_range(-10.0..10.0);
        let p = match g.random_range(0..4) {
            0 => Vec2::new(-half.x + off, along * (half.y + 10.0)),
            1 => Vec2::new(half.x + off, along * (half.y + 10.0)),
            2 => Vec2::new(along * (half.x + 10.0), -half.y + off),
            _ => Vec2::new(along * (half.x + 10.0), half.y + off),
        };
        points.push(p);
    }
    for p in points {
        let mut hits = Vec::new();
        for tri in 0..mesh.triangles.len() {
            let b = barycentric(p, mesh.corners(tri));
            if b.iter().all(|&w| w >= -1e-6) {
                hits.push(tri);
            }
        }
        // A point on a shared edge lies in both triangles; count a
        // triangle only when the point is strictly inside, unless no
        // triangle has it strictly inside.
        let strict: Vec<usize> = hits
            .iter()
            .copied()
            .filter(|&tri| barycentric(p, mesh.corners(tri)).iter().all(|&w| w > 1e-5))
            .collect();
        assert!(!hits.is_empty(), "gap at {p}");
        assert!(strict.len() <= 1, "{p} lies in triangles {strict:?}");
        let inside = p.x.abs() < half.x - 1e-3 && p.y.abs() < half.y - 1e-3;
        if inside {
            assert!(
                hits.iter().all(|&tri| tri < detail_triangles),
                "a horizon triangle covers {p}, inside the terrain"
            );
        }
    }
}

/// Heights agree along the border: the strip's inner corners are the
/// detailed terrain's own border vertices, so the surface is continuous
/// (a point on the border interpolates to the same height from the
/// triangles on both sides), and the horizon continues the terrain's
/// noise, then rises into mountains away from it.
#[test]
fn horizon_joins_the_terrain_along_its_border() {
    let (mesh, detail_triangles, t) = horizon_mesh();
    let half = 0.5 * t.size;
    let height_in = |tri: usize, p: Vec2| {
        let c = mesh.corners(tri);
        let b = barycentric(p, c);
        (b.iter().all(|&w| w >= -1e-5)).then(|| b[0] * c[0].y + b[1] * c[1].y + b[2] * c[2].y)
    };
    let mut checked = 0;
    for k in 0..400 {
        let s = (k as f32 + 0.37) / 400.0 * 2.0 - 1.0;
        for p in [
            Vec2::new(-half.x, s * half.y),
            Vec2::new(half.x, s * half.y),
            Vec2::new(s * half.x, -half.y),
            Vec2::new(s * half.x, half.y),
        ] {
            let inner: Vec<f32> = (0..detail_triangles)
                .filter_map(|i| height_in(i, p))
                .collect();
            let outer: Vec<f32> = (detail_triangles..mesh.triangles.len())
                .filter_map(|i| height_in(i, p))
                .collect();
            assert!(!inner.is_empty() && !outer.is_empty(), "{p}");
            for h in inner.iter().chain(&outer) {
                assert!((h - inner[0]).abs() < 1e-3, "{p}: {inner:?} {outer:?}");
            }
            assert!((inner[0] - t.height(p.x, p.y)).abs() < 1e-3);
            checked += 1;
        }
    }
    assert_eq!(checked, 1600);
    // Mountains beyond: the far ring stands well above the detailed terrain.
    let top = t.heights.iter().copied().fold(f32::MIN, f32::max);
    let far = mesh.positions[41 * 41..]
        .iter()
        .filter(|p| p.x.abs() > 1000.0 || p.z.abs() > 1000.0)
        .map(|p| p.y)
        .fold(f32::MIN, f32::max);
    assert!(far > top + 150.0, "far {far}, terrain top {top}");
}

/// A scene file around the ecosystem tables `eco`: a camera, a size and
/// the terrain's material.
fn scene_text(eco: &str) -> String {
    format!(
        "[render]\nwidth = 8\nheight = 8\n[camera]\nposition = [0.0, 500.0, -900.0]\n\
         look_at = [0.0, 0.0, 0.0]\nfov = 40.0\n[[material]]\nname = \"terrain\"\n\
         type = \"diffuse\"\ncolor = [0.5, 0.5, 0.5]\n{eco}"
    )
}

/// The same seam as the renderer sees it: rays straight down across the
/// border of a built scene all hit the ground, at the terrain's height.
#[test]
fn rays_down_the_seam_all_hit_the_ground() {
    let scene = sylva::scene::parse(Path::new("seam.toml"), scene_text(HORIZON)).unwrap();
    let (world, _) = sylva::scene::build(&scene, &Default::default()).unwrap();
    let t = Terrain::from_desc(&params(HORIZON).terrain, Path::new(".")).unwrap();
    let half = 0.5 * t.size;
    let mut misses = 0;
    for k in 0..4000 {
        let s = (k as f64 + 0.5) / 4000.0 * 2.0 - 1.0;
        let off = ((k * 7919) % 200) as f64 / 10.0 - 10.0;
        let (x, z) = match k % 4 {
            0 => (-half.x as f64 + off, s * half.y as f64),
            1 => (half.x as f64 + off, s * half.y as f64),
            2 => (s * half.x as f64, -half.y as f64 + off),
            _ => (s * half.x as f64, half.y as f64 + off),
        };
        let ray = world.scene_ray(DVec3::new(x, 2000.0, z), Vec3::NEG_Y, 0.0, f32::INFINITY);
        let hit = world.intersect(&ray);
        if !hit.is_hit() {
            misses += 1;
            continue;
        }
        let y = 2000.0 - hit.t as f64;
        if x.abs() <= half.x as f64 && z.abs() <= half.y as f64 {
            let h = t.height(x as f32, z as f32) as f64;
            assert!(
                (y - h).abs() < 0.05 * (1.0 + h.abs()),
                "({x}, {z}): {y} against {h}"
            );
        }
    }
    assert_eq!(misses, 0, "rays through the seam");
}

// --- the default landscape ------------------------------------------------

/// `ecosystems/default.toml`, built as `sylva render` builds it (at 8x8,
/// the counts do not depend on the image size): at least 10^6 plant
/// instances and 10^10 effective triangles at full detail, every one of
/// the forest's species present, ground cover in the meadows.
#[test]
fn default_landscape_has_a_million_plants_and_ten_billion_triangles() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("ecosystems/default.toml");
    let scene = sylva::scene::load(&path).unwrap();
    let overrides = sylva::scene::Overrides {
        width: Some(8),
        height: Some(8),
        ..Default::default()
    };
    let (world, report) = sylva::scene::build(&scene, &overrides).unwrap();
    let instances = world.accel.instance_count() as u64;
    let lod = &report.lod;
    println!(
        "default landscape: {instances} instances, {} effective triangles ({} at full detail)",
        lod.effective_triangles, lod.effective_triangles_full
    );
    assert!(instances >= 1_000_000, "{instances} instances");
    assert!(
        lod.effective_triangles_full >= 10_000_000_000,
        "{} effective triangles",
        lod.effective_triangles_full
    );
    let params = scene.ecosystem_params().unwrap().unwrap();
    let eco = params.build().unwrap();
    let plants = eco.run(|_| {}).unwrap().plants;
    let mut count = vec![0usize; eco.species.len()];
    for p in &plants {
        count[p.species as usize] += 1;
    }
    for (s, n) in eco.species.iter().zip(&count) {
        println!("  {}: {n}", s.name);
        assert!(*n > 100, "{}: {n} plants", s.name);
    }
}

/// A horizon that leaves no ring of its cells around the terrain, and a
/// spread beyond its limit, are errors naming the field and its line.
#[test]
fn bad_horizons_and_spreads_are_errors_naming_the_field() {
    let cases = [
        (
            HORIZON.replace("size = [3000.0, 2600.0]", "size = [205.0, 2600.0]"),
            "terrain.horizon.size",
        ),
        (
            HORIZON.replace("resolution = 49", "resolution = 2"),
            "terrain.horizon.resolution",
        ),
        (
            HORIZON.replace("rise = 600.0", "rise = -1.0"),
            "terrain.horizon.rise",
        ),
        (
            HORIZON.replace(
                "resolution = 41",
                "resolution = 41\nmoisture_spread = 1000.0",
            ),
            "terrain.moisture_spread",
        ),
    ];
    for (text, field) in cases {
        let scene = sylva::scene::parse(Path::new("zoning.toml"), scene_text(&text)).unwrap();
        let message = match sylva::scene::build(&scene, &Default::default()) {
            Ok(_) => panic!("{field}: accepted"),
            Err(e) => e.to_string(),
        };
        assert!(
            message.starts_with("zoning.toml:") && message.contains(field),
            "{field}: {message}"
        );
    }
}
