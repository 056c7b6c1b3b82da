//! Ecosystem stage: terrain, competition model, direct placement, instance
//! files, and the bad inputs each must reject.

use std::path::{Path, PathBuf};

use glam::Vec2;
use sylva::ecosystem::placement::poisson_disk;
use sylva::ecosystem::{
    ClusterDesc, ClusterKernel, EcosystemError, EcosystemParams, Mode, Plant, SimulationDesc,
    Species, SpeciesEcology, Terrain, TerrainDesc, Trapezoid, Warning, placement, simulate,
    to_instances,
};
use sylva::geometry::instance_file::{self, InstanceFileError, InstanceList, InstanceRecord};

fn flat(w: f32, d: f32) -> Terrain {
    Terrain::from_desc(&TerrainDesc::flat([w, d], 2), Path::new(".")).unwrap()
}

/// A terrain rising along x: height = x + w/2, from 0 to w.
fn ramp(w: f32) -> Terrain {
    let n = 65;
    let h = (0..n * n)
        .map(|k| (k % n) as f32 / (n - 1) as f32 * w)
        .collect();
    Terrain::from_heights(Vec2::splat(w), n, h).unwrap()
}

fn sim(steps: u32, seed: u64) -> SimulationDesc {
    SimulationDesc {
        steps,
        seed,
        ..SimulationDesc::default()
    }
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sylva-eco-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Least-squares slope of y on x.
fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), p| (a + p.0 / n, b + p.1 / n));
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    sxy / sxx
}

// --- the model --------------------------------------------------------------

#[test]
fn self_thinning_follows_yoda() {
    let terrain = flat(60.0, 60.0);
    let mut e = SpeciesEcology::new(1.5, 8.0, 0.35, 10_000.0);
    e.seedling_radius = Some(0.05);
    e.stress_mortality = 0.0;
    let species = [Species::new("pine", e)];
    let mut s = sim(80, 7);
    s.initial_density = Some(3.0);
    let r = simulate(&terrain, &species, &s, |_| {}).unwrap();
    let st = &r.stats;
    let n0 = st.count(0, 0) as f64;
    assert!(n0 > 10_000.0);
    let last = st.len() - 1;
    // Density falls while mean size rises.
    assert!(
        (st.count(last, 0) as f64) < 0.2 * n0,
        "{} of {n0} left",
        st.count(last, 0)
    );
    assert!(st.radius(last, 0) > 5.0 * st.radius(0, 0));
    // Fit log mean mass (r^3) against log density over the thinning phase:
    // after a fifth of the stand died, while the plants still grow.
    let pts: Vec<(f64, f64)> = (1..st.len())
        .filter(|&k| {
            let n = st.count(k, 0) as f64;
            n < 0.8 * n0 && n < st.count(k - 1, 0) as f64 && st.radius(k, 0) < 0.8 * 1.5
        })
        .map(|k| ((st.count(k, 0) as f64).ln(), (st.mass(k, 0) as f64).ln()))
        .collect();
    assert!(pts.len() >= 5, "thinning phase too short: {pts:?}");
    let b = slope(&pts);
    println!(
        "self-thinning slope d ln(mean r^3) / d ln(density) = {b:.3} over {} steps",
        pts.len()
    );
    assert!(
        (-2.2..=-1.0).contains(&b),
        "slope {b} is far from Yoda's -3/2"
    );
}

fn understory(name: &str, tolerance: f32) -> Species {
    let mut e = SpeciesEcology::new(0.4, 1.0, 1.0, 8.0);
    e.seedling_radius = Some(0.05);
    e.maturity_age = Some(1.0);
    e.seeds_per_year = 1.0;
    e.dispersal = Some(3.0);
    e.shade_tolerance = tolerance;
    e.mortality = 0.02;
    Species::new(name, e)
}

#[test]
fn succession_shade_tolerant_persists_under_canopy() {
    let terrain = flat(60.0, 60.0);
    let mut tree = SpeciesEcology::new(3.0, 20.0, 0.4, 1000.0);
    tree.seedling_radius = Some(0.3);
    let species = [
        Species::new("tree", tree),
        understory("tolerant", 0.95),
        understory("intolerant", 0.0),
    ];
    let mut s = sim(40, 3);
    s.initial_plants = Some(200);
    let r = simulate(&terrain, &species, &s, |_| {}).unwrap();
    let trees: Vec<&Plant> = r.plants.iter().filter(|p| p.species == 0).collect();
    assert!(trees.len() > 40, "{} trees", trees.len());
    let under = |sp: u16| {
        r.plants
            .iter()
            .filter(|p| p.species == sp)
            .filter(|p| {
                trees.iter().any(|t| {
                    let d = (t.position - p.position).truncate().length();
                    d + 0.4 * p.scale < 0.9 * 3.0 * t.scale
                })
            })
            .count()
    };
    let (tol, intol) = (under(1), under(2));
    println!("under the canopy: {tol} tolerant, {intol} intolerant");
    assert!(
        tol > 50,
        "the shade-tolerant species should persist under trees: {tol}"
    );
    assert_eq!(intol, 0, "the intolerant species must not live under trees");
    // Over the run the intolerant species loses ground as the canopy closes.
    let st = &r.stats;
    let peak = (0..st.len()).map(|k| st.count(k, 2)).max().unwrap();
    assert!(st.count(st.len() - 1, 2) < peak / 2);
    assert!(st.count(st.len() - 1, 1) > st.count(st.len() - 1, 2));
}

#[test]
fn preferences_keep_species_off_unsuitable_terrain() {
    let terrain = ramp(100.0);
    let mut e = SpeciesEcology::new(0.5, 1.0, 0.8, 20.0);
    e.seeds_per_year = 4.0;
    e.dispersal = Some(6.0);
    e.maturity_age = Some(1.0);
    e.altitude = Some(Trapezoid([0.0, 0.0, 30.0, 40.0]));
    let species = [Species::new("lowland", e)];
    let mut s = sim(30, 1);
    s.initial_plants = Some(2000);
    let r = simulate(&terrain, &species, &s, |_| {}).unwrap();
    assert!(r.plants.len() > 1000);
    let highest = r.plants.iter().map(|p| p.position.y).fold(0.0f32, f32::max);
    assert!(highest <= 40.0 + 1e-3, "a plant grew at altitude {highest}");
    // Direct placement obeys the same curves.
    let mut s = sim(0, 1);
    s.mode = Mode::Poisson;
    let r = placement::poisson(&terrain, &species, &s, None, |_| {}).unwrap();
    assert!(r.plants.len() > 1000);
    assert!(r.plants.iter().all(|p| p.position.y <= 40.0 + 1e-3));
    // And the density follows the curve: more plants on the optimum than on the ramp down.
    let band = |lo: f32, hi: f32| {
        r.plants
            .iter()
            .filter(|p| p.position.y >= lo && p.position.y < hi)
            .count()
    };
    assert!(band(10.0, 20.0) > 3 * band(35.0, 45.0));
}

fn meadow_species() -> Vec<Species> {
    let mut tree = SpeciesEcology::new(3.0, 15.0, 0.3, 80.0);
    tree.seeds_per_year = 2.0;
    tree.maturity_age = Some(5.0);
    tree.variants = Some(3);
    let mut grass = SpeciesEcology::new(0.3, 0.5, 1.2, 5.0);
    grass.seeds_per_year = 3.0;
    grass.maturity_age = Some(1.0);
    grass.variants = Some(2);
    vec![
        Species::new("tree", tree),
        understory("shrub", 0.9),
        Species::new("grass", grass),
    ]
}

fn bits(plants: &[Plant]) -> Vec<[u32; 8]> {
    plants
        .iter()
        .map(|p| {
            [
                p.species as u32 | (p.variant as u32) << 16,
                p.position.x.to_bits(),
                p.position.y.to_bits(),
                p.position.z.to_bits(),
                p.yaw.to_bits(),
                p.tilt.to_bits(),
                p.scale.to_bits(),
                p.age.to_bits(),
            ]
        })
        .collect()
}

#[test]
fn identical_results_for_any_thread_count() {
    let terrain = ramp(40.0);
    let species = meadow_species();
    let mut s = sim(15, 42);
    s.initial_plants = Some(500);
    let run = |threads: usize, mode: Mode| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut s = s.clone();
            s.mode = mode;
            let r = match mode {
                Mode::Simulate => simulate(&terrain, &species, &s, |_| {}),
                _ => placement::poisson(&terrain, &species, &s, None, |_| {}),
            }
            .unwrap();
            (bits(&r.plants), r.stats)
        })
    };
    for mode in [Mode::Simulate, Mode::Poisson] {
        let (a, sa) = run(1, mode);
        let (b, sb) = run(2, mode);
        let (c, _) = run(3, mode);
        assert!(a.len() > 100, "{mode:?}: {} plants", a.len());
        assert!(a == b && b == c, "{mode:?} differs between thread counts");
        assert_eq!(sa, sb);
    }
    // A different seed gives a different ecosystem.
    let mut s2 = s.clone();
    s2.seed = 43;
    let other = simulate(&terrain, &species, &s2, |_| {}).unwrap();
    assert_ne!(bits(&other.plants), run(2, Mode::Simulate).0);
}

#[test]
fn variants_and_scales_are_in_range() {
    let terrain = flat(40.0, 40.0);
    let species = meadow_species();
    let mut s = sim(20, 5);
    s.initial_plants = Some(300);
    let r = simulate(&terrain, &species, &s, |_| {}).unwrap();
    let mut seen = [[false; 3]; 3];
    for p in &r.plants {
        let sp = &species[p.species as usize];
        assert!(p.variant < sp.variants);
        seen[p.species as usize][p.variant as usize] = true;
        assert!(p.scale > 0.0 && p.scale <= 1.0);
        assert!(p.tilt >= 0.0 && p.tilt <= sp.ecology.max_tilt.to_radians());
        assert!(terrain.contains(p.position.x, p.position.z));
    }
    assert!(seen[0].iter().all(|&v| v), "all tree variants drawn");
}

// --- direct placement ----------------------------------------------------------

#[test]
fn poisson_disk_respects_min_distance() {
    for (d, seed) in [(1.0f32, 1u64), (0.37, 2), (2.5, 3)] {
        let lo = Vec2::new(-20.0, -15.0);
        let hi = Vec2::new(25.0, 15.0);
        let pts = poisson_disk(lo, hi, d, seed, 10);
        for (i, a) in pts.iter().enumerate() {
            assert!(a.x >= lo.x && a.x <= hi.x && a.y >= lo.y && a.y <= hi.y);
            for b in &pts[i + 1..] {
                assert!(a.distance(*b) >= d, "{a} and {b} closer than {d}");
            }
        }
        // Near-maximal: a saturated random packing holds about 0.7 points per d^2.
        let density = pts.len() as f32 * d * d / (45.0 * 30.0);
        assert!(density > 0.55, "d = {d}: only {density} points per d^2");
    }
}

/// Clark-Evans ratio: mean nearest-neighbour distance over its value for
/// complete spatial randomness (1 random, < 1 clustered, > 1 regular).
fn clark_evans(pts: &[Vec2], area: f32) -> f32 {
    let mean_nn = pts
        .iter()
        .enumerate()
        .map(|(i, a)| {
            pts.iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, b)| a.distance(*b))
                .fold(f32::MAX, f32::min)
        })
        .sum::<f32>()
        / pts.len() as f32;
    mean_nn / (0.5 * (area / pts.len() as f32).sqrt())
}

#[test]
fn clustered_placement_clusters_and_poisson_spreads() {
    let terrain = flat(100.0, 100.0);
    let mut e = SpeciesEcology::new(0.5, 1.0, 1.0, 10.0);
    e.min_distance = Some(1.5);
    let species = [Species::new("bush", e)];
    let mut s = sim(0, 9);
    s.mode = Mode::Clustered;
    for kernel in [ClusterKernel::Thomas, ClusterKernel::Matern] {
        s.cluster = Some(ClusterDesc {
            kernel,
            parents_per_hectare: 40.0,
            plants_per_cluster: 30.0,
            radius: Some(2.0),
        });
        let r = placement::clustered(&terrain, &species, &s, None, |_| {}).unwrap();
        let pts: Vec<Vec2> = r
            .plants
            .iter()
            .map(|p| Vec2::new(p.position.x, p.position.z))
            .collect();
        // About 40 clusters of 30, minus those whose plants fall off the edge.
        assert!(
            (800..1600).contains(&pts.len()),
            "{kernel:?}: {}",
            pts.len()
        );
        let ce = clark_evans(&pts, 1.0e4);
        assert!(ce < 0.6, "{kernel:?} is not clustered: Clark-Evans {ce}");
    }
    s.mode = Mode::Poisson;
    let r = placement::poisson(&terrain, &species, &s, None, |_| {}).unwrap();
    let pts: Vec<Vec2> = r
        .plants
        .iter()
        .map(|p| Vec2::new(p.position.x, p.position.z))
        .collect();
    let ce = clark_evans(&pts, 1.0e4);
    assert!(ce > 1.3, "Poisson disk is not regular: Clark-Evans {ce}");
}

#[test]
fn density_map_scales_placement() {
    // Left half black, right half white.
    let map = tmp("half.png");
    image::GrayImage::from_fn(64, 64, |x, _| image::Luma([if x < 32 { 0 } else { 255 }]))
        .save(&map)
        .unwrap();
    let text = format!(
        r#"
[terrain]
size = [40.0, 40.0]
resolution = 9
[[species]]
name = "fern"
[species.ecology]
max_radius = 0.3
max_height = 0.5
growth_rate = 1.0
lifespan = 5.0
min_distance = 0.8
density_map = "{}"
[simulation]
mode = "poisson"
"#,
        map.file_name().unwrap().to_str().unwrap()
    );
    let f = parse_at(&text, &map.parent().unwrap().join("fern.toml")).unwrap();
    let eco = f.build().unwrap();
    let r = eco.run(|_| {}).unwrap();
    let left = r.plants.iter().filter(|p| p.position.x < -1.0).count();
    let right = r.plants.iter().filter(|p| p.position.x > 1.0).count();
    assert!(right > 600 && left == 0, "left {left}, right {right}");
}

// --- terrain ------------------------------------------------------------------------

#[test]
fn heightmap_16_bit_loads_and_scales() {
    let path = tmp("ramp16.png");
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(5, 5, |x, _| {
        image::Luma([(x * 65535 / 4) as u16])
    })
    .save(&path)
    .unwrap();
    let mut desc = TerrainDesc::flat([10.0, 10.0], 5);
    desc.heightmap = Some(sylva::ecosystem::terrain::HeightmapDesc {
        path: path.file_name().unwrap().into(),
        height: 20.0,
    });
    let t = Terrain::from_desc(&desc, path.parent().unwrap()).unwrap();
    assert!((t.height(-5.0, 0.0) - 0.0).abs() < 1e-3);
    assert!((t.height(0.0, 1.0) - 10.0).abs() < 1e-3);
    assert!((t.height(5.0, 0.0) - 20.0).abs() < 1e-3);
    let m = t.mesh(9);
    assert_eq!(m.positions.len(), 81);
    assert!(m.has_normals() && m.has_uvs());
}

#[test]
fn noise_terrain_is_seeded() {
    let mut desc = TerrainDesc::flat([100.0, 100.0], 33);
    let text = "seed = 4\nfrequency = 0.02\nheight = 30.0\nkind = \"ridged\"";
    desc.noise = Some(toml::from_str(text).unwrap());
    let a = Terrain::from_desc(&desc, Path::new(".")).unwrap();
    let b = Terrain::from_desc(&desc, Path::new(".")).unwrap();
    assert_eq!(a.heights, b.heights);
    let (lo, hi) = a
        .heights
        .iter()
        .fold((f32::MAX, f32::MIN), |(l, h), &v| (l.min(v), h.max(v)));
    assert!(lo >= 0.0 && hi <= 30.0 && hi - lo > 5.0, "{lo} {hi}");
    desc.noise.as_mut().unwrap().seed = 5;
    assert_ne!(
        Terrain::from_desc(&desc, Path::new(".")).unwrap().heights,
        a.heights
    );
}

// --- the ecosystem file and bad input ---------------------------------------------------

const MINIMAL: &str = r#"
[render]
width = 64
height = 36
spp = 16
[camera]
position = [0.0, 2.0, 10.0]
look_at = [0.0, 0.0, 0.0]
fov = 40.0
[[material]]
name = "bark"
type = "diffuse"
color = [0.4, 0.3, 0.2]

[terrain]
size = [50.0, 50.0]
resolution = 17

[[species]]
name = "oak"
grammar = "plants/oak.lsys"
variants = 2
materials = { bark = "bark" }
[species.ecology]
max_radius = 2.0
max_height = 10.0
growth_rate = 0.3
lifespan = 100.0

[simulation]
steps = 5
initial_plants = 50
"#;

/// The simulator's parameters of a scene file's text, as `sylva simulate`
/// reads them; an error as the user sees it.
fn parse_at(text: &str, path: &Path) -> Result<EcosystemParams, String> {
    let scene = sylva::scene::parse(path, text.to_string()).map_err(|e| e.to_string())?;
    let params = scene.ecosystem_params().map_err(|e| e.to_string())?;
    Ok(params.expect("the text has a [terrain]"))
}

fn parse(text: &str) -> Result<EcosystemParams, String> {
    parse_at(text, Path::new("test.toml"))
}

/// The field a validation error names: `test.toml:LINE:COLUMN: FIELD: why`.
fn invalid_field(text: &str) -> String {
    let message = parse(text).map(|_| ()).unwrap_err();
    let rest = message.splitn(4, ':').nth(3).unwrap_or_default();
    match rest.trim_start().split_once(": ") {
        Some((field, _)) if message.starts_with("test.toml:") => field.to_string(),
        _ => panic!("expected a validation error at a line, got {message}"),
    }
}

#[test]
fn simulate_reads_the_scene_files_own_tables_and_runs() {
    let f = parse(MINIMAL).unwrap();
    let eco = f.build().unwrap();
    assert_eq!(eco.species[0].variants, 2);
    let r = eco.run(|_| {}).unwrap();
    assert!(!r.plants.is_empty());
    assert_eq!(r.stats.len(), 6);
    let list = eco.instances(&r.plants);
    assert_eq!(list.prototypes, ["oak:0", "oak:1"]);
}

#[test]
fn the_meadow_example_parses() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("ecosystems/meadow.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let f = parse_at(&text, &path).unwrap();
    assert_eq!(f.species.len(), 3);
    let eco = f.build().unwrap();
    assert!(eco.species.iter().any(|s| s.ecology.shade_tolerance >= 0.5));
    assert!(eco.species.iter().any(|s| s.ecology.shade_tolerance == 0.0));
}

#[test]
fn unknown_keys_in_own_tables_are_errors() {
    let text = MINIMAL.replace("growth_rate = 0.3", "growth_rate = 0.3\ngrowht = 2");
    let err = parse(&text).unwrap_err().to_string();
    assert!(err.contains("test.toml") && err.contains("growht"), "{err}");
    // One line with the place, as the scene loader writes it.
    let line = MINIMAL
        .lines()
        .position(|l| l == "growth_rate = 0.3")
        .unwrap()
        + 2;
    assert!(err.starts_with(&format!("test.toml:{line}:")), "{err}");
    assert!(!err.contains('\n'), "{err}");
    let text = MINIMAL.replace("resolution = 17", "resolution = 17\nsizee = 3");
    assert!(parse(&text).unwrap_err().to_string().contains("sizee"));
}

#[test]
fn negative_sizes_are_errors() {
    let text = MINIMAL.replace("max_radius = 2.0", "max_radius = -2.0");
    assert_eq!(invalid_field(&text), "species[0].ecology.max_radius");
    let text = MINIMAL.replace("max_height = 10.0", "max_height = 0.0");
    assert_eq!(invalid_field(&text), "species[0].ecology.max_height");
    let text = MINIMAL.replace("lifespan = 100.0", "lifespan = 100.0\ndispersal = -1.0");
    assert_eq!(invalid_field(&text), "species[0].ecology.dispersal");
    let text = MINIMAL.replace("lifespan = 100.0", "lifespan = -5.0");
    let msg = parse(&text).unwrap_err().to_string();
    assert!(
        msg.contains("test.toml") && msg.contains("lifespan") && msg.contains("-5"),
        "{msg}"
    );
}

#[test]
fn probabilities_outside_unit_interval_are_errors() {
    for (key, v) in [
        ("shade_tolerance", "1.5"),
        ("mortality", "-0.1"),
        ("stress_mortality", "2.0"),
    ] {
        let text = MINIMAL.replace(
            "lifespan = 100.0",
            &format!("lifespan = 100.0\n{key} = {v}"),
        );
        assert_eq!(invalid_field(&text), format!("species[0].ecology.{key}"));
        let msg = parse(&text).unwrap_err().to_string();
        assert!(msg.contains("[0, 1]"), "{msg}");
    }
}

#[test]
fn bad_response_curves_are_errors() {
    let text = MINIMAL.replace(
        "lifespan = 100.0",
        "lifespan = 100.0\nslope = [10.0, 5.0, 20.0, 30.0]",
    );
    assert_eq!(invalid_field(&text), "species[0].ecology.slope");
}

#[test]
fn missing_heightmap_is_an_error_naming_it() {
    let text = MINIMAL.replace(
        "resolution = 17",
        "resolution = 17\n[terrain.heightmap]\npath = \"no_such_height.png\"\nheight = 10.0",
    );
    let err = parse(&text).unwrap().build().unwrap_err();
    assert!(matches!(err, EcosystemError::Heightmap { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(
        msg.contains("no_such_height.png") && msg.contains("not found"),
        "{msg}"
    );
}

#[test]
fn eight_bit_heightmap_is_an_error() {
    let path = tmp("height8.png");
    image::GrayImage::from_fn(8, 8, |x, _| image::Luma([x as u8 * 30]))
        .save(&path)
        .unwrap();
    let text = MINIMAL.replace(
        "resolution = 17",
        &format!(
            "resolution = 17\n[terrain.heightmap]\npath = \"{}\"\nheight = 10.0",
            path.display()
        ),
    );
    let err = parse(&text).unwrap().build().unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("height8.png") && msg.contains("16-bit"),
        "{msg}"
    );
}

#[test]
fn species_without_habitat_is_a_warning() {
    let text = MINIMAL.replace(
        "lifespan = 100.0",
        "lifespan = 100.0\naltitude = [1000.0, 1100.0, 1200.0, 1300.0]",
    );
    let r = parse(&text).unwrap().build().unwrap().run(|_| {}).unwrap();
    assert!(r.plants.is_empty());
    assert_eq!(
        r.warnings,
        [Warning::NoHabitat {
            species: "oak".into()
        }]
    );
    assert!(r.warnings[0].to_string().contains("'oak'"));
}

#[test]
fn empty_or_zero_area_terrain_is_an_error() {
    let text = MINIMAL.replace("size = [50.0, 50.0]", "size = [0.0, 50.0]");
    assert_eq!(invalid_field(&text), "terrain.size[0]");
    let text = MINIMAL.replace("size = [50.0, 50.0]", "size = [50.0, -3.0]");
    assert_eq!(invalid_field(&text), "terrain.size[1]");
    let text = MINIMAL.replace("resolution = 17", "resolution = 1");
    assert_eq!(invalid_field(&text), "terrain.resolution");
    let text = MINIMAL.replace("resolution = 17", "resolution = 100000");
    assert_eq!(invalid_field(&text), "terrain.resolution");
    assert!(Terrain::from_heights(Vec2::new(10.0, 0.0), 2, vec![0.0; 4]).is_err());
    assert!(Terrain::from_heights(Vec2::new(10.0, 10.0), 0, vec![]).is_err());
}

#[test]
fn other_simulation_errors() {
    let text = MINIMAL.replace(
        "initial_plants = 50",
        "initial_plants = 50\ninitial_density = 0.1",
    );
    assert_eq!(invalid_field(&text), "simulation.initial_density");
    let text = MINIMAL.replace("steps = 5", "steps = 5\nmode = \"clustered\"");
    assert_eq!(invalid_field(&text), "simulation.cluster");
    let text = MINIMAL.replace("steps = 5", "steps = 5\nmax_plants = 0");
    assert_eq!(invalid_field(&text), "simulation.max_plants");
    // A Poisson placement that would exceed the cap is refused before allocating.
    let text = MINIMAL
        .replace(
            "steps = 5",
            "steps = 5\nmode = \"poisson\"\nmax_plants = 1000",
        )
        .replace("lifespan = 100.0", "lifespan = 100.0\nmin_distance = 0.01");
    let err = parse(&text)
        .unwrap()
        .build()
        .unwrap()
        .run(|_| {})
        .unwrap_err();
    assert!(err.to_string().contains("max_plants"), "{err}");
    // Even with preferences that would thin it all away, the grid is bounded.
    let text = MINIMAL
        .replace("steps = 5", "steps = 5\nmode = \"poisson\"")
        .replace(
            "lifespan = 100.0",
            "lifespan = 100.0\nmin_distance = 0.0001\naltitude = [5.0, 6.0, 7.0, 8.0]",
        );
    let err = parse(&text)
        .unwrap()
        .build()
        .unwrap()
        .run(|_| {})
        .unwrap_err();
    assert!(err.to_string().contains("min_distance"), "{err}");
}

#[test]
fn huge_seed_counts_do_not_hang() {
    // 10^4 seeds a year from every plant: the cap thins before sowing.
    let terrain = flat(50.0, 50.0);
    let mut e = SpeciesEcology::new(0.5, 1.0, 1.0, 10.0);
    e.seeds_per_year = 10_000.0;
    e.maturity_age = Some(0.0);
    let mut s = sim(5, 1);
    s.initial_plants = Some(5000);
    s.max_plants = 20_000;
    let r = simulate(&terrain, &[Species::new("weed", e)], &s, |_| {}).unwrap();
    assert!(r.stats.total(r.stats.len() - 1) <= 20_000);
    assert!(matches!(
        r.warnings[..],
        [Warning::CapReached { step: 1, .. }]
    ));
}

// --- instance files -------------------------------------------------------------------

fn sample_list() -> InstanceList {
    let terrain = flat(20.0, 20.0);
    let species = meadow_species();
    let mut s = sim(0, 2);
    s.mode = Mode::Poisson;
    let r = placement::poisson(&terrain, &species[..1], &s, None, |_| {}).unwrap();
    to_instances(&r.plants, &species[..1])
}

#[test]
fn instance_files_round_trip_text_and_binary() {
    let list = sample_list();
    assert!(list.records.len() > 5);
    for name in ["plants.inst", "plants.instb"] {
        let path = tmp(name);
        instance_file::write(&path, &list).unwrap();
        let back = instance_file::read(&path).unwrap();
        assert_eq!(back.records.len(), list.records.len());
        for (a, b) in back.records.iter().zip(&list.records) {
            assert_eq!(
                back.prototypes[a.prototype as usize],
                list.prototypes[b.prototype as usize]
            );
            // Bitwise: text prints the shortest round-tripping decimal.
            assert_eq!(
                a.world_from_object.map(f32::to_bits),
                b.world_from_object.map(f32::to_bits)
            );
        }
        if name.ends_with('b') {
            assert_eq!(back, list);
            // Streaming from plants writes the same bytes as the built list.
            let again = tmp("again.instb");
            let terrain = flat(20.0, 20.0);
            let species = meadow_species();
            let mut s = sim(0, 2);
            s.mode = Mode::Poisson;
            let r = placement::poisson(&terrain, &species[..1], &s, None, |_| {}).unwrap();
            sylva::ecosystem::write_instances(&again, &r.plants, &species[..1]).unwrap();
            assert_eq!(
                std::fs::read(&again).unwrap(),
                std::fs::read(&path).unwrap()
            );
            let bytes = std::fs::read(&path).unwrap();
            assert_eq!(&bytes[..8], b"SYLVINST");
        }
    }
}

#[test]
fn plant_transform_is_translate_yaw_tilt_scale() {
    let p = Plant {
        species: 0,
        variant: 1,
        position: glam::Vec3::new(1.0, 2.0, 3.0),
        yaw: std::f32::consts::FRAC_PI_2,
        tilt: 0.0,
        scale: 2.0,
        age: 4.0,
    };
    let mut e = SpeciesEcology::new(1.0, 1.0, 1.0, 1.0);
    e.variants = Some(2);
    let list = to_instances(&[p], &[Species::new("oak", e)]);
    assert_eq!(list.prototypes, ["oak:0", "oak:1"]);
    assert_eq!(list.records[0].prototype, 1);
    let m = list.records[0].world_from_object;
    // Object +x maps to world -z under a quarter turn about y, scaled by 2.
    let expect = [0.0, 0.0, 2.0, 1.0, 0.0, 2.0, 0.0, 2.0, -2.0, 0.0, 0.0, 3.0];
    for (a, b) in m.iter().zip(expect) {
        assert!((a - b).abs() < 1e-6, "{m:?}");
    }
    // A tilt leans the up axis away from y.
    let tilted = Plant { tilt: 0.1, ..p }.world_from_object();
    let up = tilted.transform_vector3(glam::Vec3::Y).normalize();
    assert!((up.y - 0.1f32.cos()).abs() < 1e-6);
}

fn text_error(body: &str) -> (usize, String) {
    let path = tmp("bad.inst");
    std::fs::write(&path, body).unwrap();
    match instance_file::read(&path) {
        Err(InstanceFileError::Text {
            line,
            message,
            path: p,
        }) => {
            assert_eq!(p, path);
            (line, message)
        }
        other => panic!("expected a text error, got {other:?}"),
    }
}

#[test]
fn bad_text_instance_files() {
    let ok = "oak:0 1 0 0 0 0 1 0 0 0 0 1 0";
    let (line, msg) = text_error(&format!("# header\n{ok}\noak:1 1 0 0 0 0 1 0 0 0 0 1\n"));
    assert_eq!(line, 3);
    assert!(
        msg.contains("12 matrix entries") && msg.contains("12 columns"),
        "{msg}"
    );
    let (line, msg) = text_error(&format!("{ok}\n\n{ok} 5\n"));
    assert_eq!(line, 3);
    assert!(msg.contains("14 columns"), "{msg}");
    let (_, msg) = text_error("oak:0 1 0 0 0 0 1 zero 0 0 0 1 0\n");
    assert!(msg.contains("m12") && msg.contains("'zero'"), "{msg}");
    let (_, msg) = text_error("oak:0 1 0 0 0 0 NaN 0 0 0 0 1 0\n");
    assert!(msg.contains("m11") && msg.contains("NaN"), "{msg}");
    let (_, msg) = text_error("oak:0 1 0 0 inf 0 1 0 0 0 0 1 0\n");
    assert!(msg.contains("m03") && msg.contains("inf"), "{msg}");
    let (_, msg) = text_error("oak:0 1 0 0 0 1 0 0 0 0 0 1 0\n");
    assert!(msg.contains("singular"), "{msg}");
    let (_, msg) = text_error("oak:0 1e-9 0 0 0 0 1 0 0 0 0 1 0\n");
    assert!(msg.contains("singular"), "{msg}");
    // A tiny but well-shaped transform is fine: only shape matters.
    let path = tmp("tiny.inst");
    std::fs::write(&path, "moss 1e-4 0 0 0 0 1e-4 0 0 0 0 1e-4 0\n").unwrap();
    assert_eq!(instance_file::read(&path).unwrap().records.len(), 1);
}

fn binary(prototypes: &[&str], records: &[(u32, [f32; 12])], count: Option<u64>) -> Vec<u8> {
    let mut b = b"SYLVINST".to_vec();
    b.extend_from_slice(&1u32.to_le_bytes());
    b.extend_from_slice(&(prototypes.len() as u32).to_le_bytes());
    for p in prototypes {
        b.extend_from_slice(&(p.len() as u32).to_le_bytes());
        b.extend_from_slice(p.as_bytes());
    }
    b.extend_from_slice(&count.unwrap_or(records.len() as u64).to_le_bytes());
    for (i, m) in records {
        b.extend_from_slice(&i.to_le_bytes());
        for v in m {
            b.extend_from_slice(&v.to_le_bytes());
        }
    }
    b
}

fn binary_error(bytes: &[u8]) -> InstanceFileError {
    let path = tmp("bad.instb");
    std::fs::write(&path, bytes).unwrap();
    instance_file::read(&path).unwrap_err()
}

#[test]
fn bad_binary_instance_files() {
    let id = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    let good = binary(&["a", "b"], &[(0, id), (1, id)], None);
    let path = tmp("good.instb");
    std::fs::write(&path, &good).unwrap();
    let list = instance_file::read(&path).unwrap();
    assert_eq!(
        list.records[1],
        InstanceRecord {
            prototype: 1,
            world_from_object: id
        }
    );

    // Truncated in the middle of the second record.
    match binary_error(&good[..good.len() - 10]) {
        InstanceFileError::Record {
            record, message, ..
        } => {
            assert_eq!(record, 1);
            assert!(message.contains("truncated"), "{message}");
        }
        e => panic!("{e:?}"),
    }
    // Truncated header.
    assert!(binary_error(&good[..14]).to_string().contains("truncated"));
    // Bytes after the records, and a wrong magic in a .instb file.
    let mut junk = good.clone();
    junk.extend_from_slice(b"xyz");
    assert!(
        binary_error(&junk)
            .to_string()
            .contains("3 bytes after the 2 records"),
        "{}",
        binary_error(&junk)
    );
    let mut magic = good.clone();
    magic[0] = b'X';
    assert!(
        binary_error(&magic)
            .to_string()
            .contains("does not start with")
    );
    // A header claiming 2^60 records cannot make us allocate them.
    let huge = binary(&["a"], &[(0, id)], Some(1 << 60));
    assert!(matches!(
        binary_error(&huge),
        InstanceFileError::Record { record: 1, .. }
    ));
    // Unknown prototype index.
    match binary_error(&binary(&["a"], &[(0, id), (3, id)], None)) {
        InstanceFileError::Record {
            record, message, ..
        } => {
            assert_eq!(record, 1);
            assert!(message.contains("prototype index 3"), "{message}");
        }
        e => panic!("{e:?}"),
    }
    // NaN and singular entries.
    let mut nan = id;
    nan[7] = f32::NAN;
    let e = binary_error(&binary(&["a"], &[(0, id), (0, id), (0, nan)], None));
    assert!(
        matches!(e, InstanceFileError::Record { record: 2, .. }),
        "{e:?}"
    );
    let mut flat = id;
    flat[10] = 0.0;
    let e = binary_error(&binary(&["a"], &[(0, flat)], None));
    assert!(
        e.to_string().contains("record 0") && e.to_string().contains("singular"),
        "{e}"
    );
    // Wrong version.
    let mut v2 = good.clone();
    v2[8] = 2;
    assert!(binary_error(&v2).to_string().contains("version 2"));
}

#[test]
fn writer_rejects_bad_lists_and_leaves_no_temp_files() {
    let dir = tmp("w").parent().unwrap().join("writer");
    std::fs::create_dir_all(&dir).unwrap();
    let bad = InstanceList {
        prototypes: vec!["two words".into()],
        records: vec![],
    };
    assert!(instance_file::write(&dir.join("x.inst"), &bad).is_err());
    let list = sample_list();
    instance_file::write(&dir.join("y.inst"), &list).unwrap();
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["y.inst"]);
}

/// More plants than the instance limit, or than memory holds at
/// `BYTES_PER_PLANT`, is an error naming `simulation.max_plants` before
/// anything is allocated (a reviewer's 10^9 seedlings grew to 15 GB).
#[test]
fn plant_counts_beyond_limits_or_memory_are_errors_up_front() {
    let text = MINIMAL.replace(
        "initial_plants = 50",
        "initial_plants = 50\nmax_plants = 268435456",
    );
    assert_eq!(invalid_field(&text), "simulation.max_plants");
    let most = sylva::ecosystem::PLANT_LIMIT;
    let text = MINIMAL.replace(
        "initial_plants = 50",
        &format!("initial_plants = {most}\nmax_plants = {most}"),
    );
    let eco = parse(&text).unwrap().build().unwrap();
    let need = most * sylva::ecosystem::BYTES_PER_PLANT;
    match sylva::bench::default_memory_limit() {
        Some(limit) if limit < need => match eco.run(|_| {}) {
            Err(EcosystemError::Invalid { error, .. }) => {
                assert_eq!(error.field, "simulation.max_plants");
                assert!(
                    error.message.contains("lower max_plants"),
                    "{}",
                    error.message
                );
            }
            other => panic!(
                "expected the memory check, got {:?}",
                other.map(|r| r.plants.len())
            ),
        },
        // A machine with over 90 GB would run it: not here.
        _ => {}
    }
}

/// Initial seedlings beyond max_plants / species are cut, with a warning.
#[test]
fn capped_initial_plants_warn() {
    let text = MINIMAL.replace(
        "initial_plants = 50",
        "initial_plants = 50\nmax_plants = 20",
    );
    let r = parse(&text).unwrap().build().unwrap().run(|_| {}).unwrap();
    assert!(
        r.warnings
            .contains(&sylva::ecosystem::Warning::InitialCapped {
                requested: 50,
                sown: 20
            }),
        "{:?}",
        r.warnings
    );
}

/// A min_distance too small for Poisson-disk sampling's grid names that
/// field (it used to blame max_plants with the comparison backwards).
#[test]
fn poisson_grid_too_fine_names_min_distance() {
    let text = MINIMAL
        .replace("initial_plants = 50", "mode = \"poisson\"")
        .replace("lifespan = 100.0", "lifespan = 100.0\nmin_distance = 0.003");
    match parse(&text).unwrap().build().unwrap().run(|_| {}) {
        Err(EcosystemError::Invalid { error, .. }) => {
            assert_eq!(error.field, "species[0].ecology.min_distance");
            assert!(
                error.message.contains("raise min_distance"),
                "{}",
                error.message
            );
        }
        other => panic!("{:?}", other.map(|r| r.plants.len())),
    }
}

/// `simulate` and `render` read one model of the file: a mistake in a
/// table only rendering uses is an error for `simulate` too, at its line,
/// and a file without `[render]` and `[camera]` simulates but does not
/// render.
#[test]
fn simulate_and_render_read_one_model_of_the_file() {
    let text = MINIMAL.replace("spp = 16", "spp = 16\nsamples = 4");
    let e = parse(&text).unwrap_err();
    let line = text.lines().position(|l| l == "samples = 4").unwrap() + 1;
    assert!(
        e.starts_with(&format!("test.toml:{line}:")) && e.contains("unknown field `samples`"),
        "{e}"
    );
    let bare = &MINIMAL[MINIMAL.find("[[material]]").unwrap()..];
    let params = parse(bare).unwrap();
    assert_eq!(params.species[0].variants, 2);
    let scene = sylva::scene::parse(Path::new("test.toml"), bare.to_string()).unwrap();
    let e = sylva::scene::build(&scene, &Default::default())
        .err()
        .expect("no [render]: no world")
        .to_string();
    assert_eq!(e, "test.toml: no [render] table: rendering needs one");
}
