//! The plant half of scene assembly: species grown into prototypes, the
//! terrain meshed, plants placed by the ecosystem simulation or read from
//! instance files, and the per-instance level-of-detail pass that decides
//! which (prototype, level) pairs get a BLAS.
//!
//! ```toml
//! [terrain]
//! size = [200.0, 200.0]
//! resolution = 257
//! material = "soil"
//! [terrain.noise]
//! frequency = 0.008
//! height = 25.0
//!
//! [[species]]
//! name = "spruce"
//! grammar = "plants/conifer.lsys"   # or generator = "weber-penn", preset = ".."
//! variants = 3
//! materials = { bark = "bark", leaf = "needles" }   # slot -> material
//! [species.ecology]
//! max_radius = 3.0
//! max_height = 20.0
//! # ... see crate::ecosystem::species
//!
//! [simulation]
//! mode = "simulate"        # or "poisson", "clustered"
//! steps = 150
//!
//! [lod]
//! pixel_error = 1.0
//! bake_normals = true      # coarse levels shade with the full level's normals
//! ```

use super::groups::{GROUP_BIT, Groups, choose_group_level};
use super::params::PLANT_SLOTS;
use super::prototypes::{Level, LodPolicy, NormalMaps, Prototype, chain_levels, choose_level};
use super::terrain_rules::RuleBinding;
use super::{BuildReport, InstancesDesc, LoadedScene, SceneError, SpeciesDesc};
use crate::accel::{Blas, Instance};
use crate::ecosystem::horizon::Horizon;
use crate::geometry::Mesh;
use crate::lod::LodChain;
use crate::lsystem::LSystem;
use crate::render::camera::Camera;
use crate::render::sampler::mix64;
use crate::render::terrain_rules::TerrainRules;
use crate::render::world::ShadingMesh;
use glam::{Affine3A, Mat3, Vec3};
use rayon::prelude::*;

/// What level-of-detail selection did.
#[derive(Clone, Debug, Default)]
pub struct LodStats {
    /// Instances per level index (all prototypes together).
    pub instances_per_level: Vec<u64>,
    /// (prototype, level) pairs that got a BLAS.
    pub blas_built: usize,
    /// Triangles summed over instances at the chosen levels.
    pub effective_triangles: u64,
    /// The same at full detail (groups unthinned, every member at level 0).
    pub effective_triangles_full: u64,
    /// Group placements (top-level and nested) per group level.
    pub group_placements_per_level: Vec<u64>,
}

/// Most levels a chain gets (each about half the triangles of the last).
pub const MAX_LEVELS: usize = 6;

/// Levels of an imported mesh: quadric simplification (only the mesh
/// itself when level of detail is off), with their baked normal maps.
pub fn lod_levels_for_mesh(mesh: Mesh, policy: &LodPolicy) -> (Vec<Level>, NormalMaps) {
    if policy.enabled {
        chain_levels(LodChain::from_mesh(&mesh, MAX_LEVELS), policy.bake_normals)
    } else {
        (vec![Level { mesh, error: 0.0 }], Vec::new())
    }
}

/// Levels of a generated plant: the same string re-tessellated coarser,
/// thin branches pruned, leaves thinned with area compensation.
fn lod_levels_for_plant(
    lsys: &LSystem,
    string: &crate::lsystem::ModuleString,
    policy: &LodPolicy,
) -> Result<(Vec<Level>, NormalMaps), String> {
    if !policy.enabled {
        let (mesh, _) = lsys
            .mesh(string, &crate::lsystem::tessellate::Detail::full())
            .map_err(|e| e.to_string())?;
        return Ok((vec![Level { mesh, error: 0.0 }], Vec::new()));
    }
    LodChain::from_lsystem(lsys, string, MAX_LEVELS)
        .map(|c| chain_levels(c, policy.bake_normals))
        .map_err(|e| e.to_string())
}

/// Levels of a generated skeleton: the same chain as an L-system plant's,
/// the skeleton re-meshed at each level's detail.
pub fn lod_levels_for_skeleton(
    skeleton: &crate::plants::Skeleton,
    policy: &LodPolicy,
) -> (Vec<Level>, NormalMaps) {
    let full = crate::lsystem::tessellate::Detail::full();
    let only_full = || {
        vec![Level {
            mesh: skeleton.mesh(&full),
            error: 0.0,
        }]
    };
    if !policy.enabled {
        return (only_full(), Vec::new());
    }
    let remesh = |d: &crate::lsystem::tessellate::Detail| -> Result<Mesh, crate::lod::LodError> {
        Ok(skeleton.mesh(d))
    };
    // Meshing a skeleton cannot fail: the chain's only error is an
    // L-system's.
    LodChain::from_remesher(&remesh, skeleton.max_width(), MAX_LEVELS)
        .map(|c| chain_levels(c, policy.bake_normals))
        .unwrap_or_else(|_| (only_full(), Vec::new()))
}

/// Scales every level so the finest is `height` tall (its base stays put).
fn normalise_height(levels: &mut [Level], height: f32) {
    let Some((lo, hi)) = levels.first().and_then(|l| l.mesh.bounds()) else {
        return;
    };
    let h = hi.y - lo.y;
    if h <= 0.0 || !h.is_finite() {
        return;
    }
    let s = height / h;
    for l in levels {
        for p in &mut l.mesh.positions {
            *p *= s;
        }
        l.error *= s;
    }
}

/// Adds the terrain and species prototypes and, if `[simulation]` is
/// given, the simulated plants.
pub fn add_ecosystem(
    scene: &LoadedScene,
    lookup: &dyn Fn(&toml::Spanned<String>) -> Result<u32, SceneError>,
    protos: &mut Vec<Prototype>,
    instances: &mut Vec<Instance>,
    report: &mut BuildReport,
    policy: &LodPolicy,
    rules: Option<RuleBinding>,
) -> Result<Option<TerrainRules>, SceneError> {
    let f = &scene.file;
    // Parameters come only with a terrain.
    let (Some(params), Some(terrain)) = (scene.ecosystem_params()?, &f.terrain) else {
        return Ok(None);
    };
    let eco = params
        .build()
        .map_err(|e| scene.error_at(terrain.span(), e.to_string()))?;

    // --- The terrain: one prototype, placed once ---
    let tdesc = terrain.get_ref();
    let tmat = match &rules {
        Some(b) => b.rules.marker,
        None => lookup(&toml::Spanned::new(terrain.span(), tdesc.material.clone()))?,
    };
    let mut tmesh = eco.terrain.mesh_tiled(tdesc.resolution, tdesc.texture_tile);
    let mut moisture: Vec<f32> = match &rules {
        Some(_) => tmesh
            .positions
            .iter()
            .map(|p| eco.terrain.moisture_at(p.x, p.z))
            .collect(),
        None => Vec::new(),
    };
    let horizon = Horizon::build(tdesc, &eco.terrain)
        .map_err(|e| scene.error_at_field("terrain.horizon", terrain.span(), e.to_string()))?;
    if let Some(h) = horizon {
        let (corner, extent) = (eco.terrain.min_corner(), eco.terrain.size);
        let tile = tdesc.texture_tile;
        let wet = h.append_to(&mut tmesh, tdesc.resolution, |p| {
            tile.map_or((p - corner) / extent, |t| (p - corner) / t)
        });
        if rules.is_some() {
            moisture.extend(wet);
        }
    }
    let terrain_proto = protos.len() as u32;
    protos.push(Prototype::new(
        "terrain".into(),
        vec![Level {
            mesh: tmesh,
            error: 0.0,
        }],
        vec![tmat],
    ));
    instances
        .push(Instance::new(&Affine3A::IDENTITY, terrain_proto).expect("identity is invertible"));

    // --- Species variants: grown in parallel, deterministically by seed ---
    // Geometry depends on the simulation seed only: `--seed` changes the
    // sampling, never the plants.
    let seed = mix64(params.simulation.seed ^ 0x005E_ED0F_91A7);
    let mut first_proto = Vec::with_capacity(f.species.len());
    let mut jobs: Vec<(usize, u16)> = Vec::new();
    for (si, sp) in eco.species.iter().enumerate() {
        if let Some(g) = species_group(scene, si)? {
            first_proto.push(g);
            continue;
        }
        first_proto.push(protos.len() as u32 + jobs.len() as u32);
        for v in 0..sp.variants {
            jobs.push((si, v));
        }
    }
    let species_slots: Vec<Vec<u32>> = f
        .species
        .iter()
        .map(|d| match d.get_ref().group {
            // Drawn by a group: its members bind their own materials.
            Some(_) => Ok(Vec::new()),
            None => species_materials(scene, d, lookup),
        })
        .collect::<Result<_, _>>()?;
    let grown: Vec<Result<Prototype, SceneError>> = jobs
        .par_iter()
        .map(|&(si, v)| {
            let variant = Variant {
                desc: &f.species[si],
                species: si,
                variant: v,
                seed,
            };
            variant.grow(scene, species_slots[si].clone(), policy)
        })
        .collect();
    for g in grown {
        protos.push(g?);
    }

    // --- Plants ---
    let mut crowns = Vec::new();
    let want_crowns = rules.as_ref().is_some_and(RuleBinding::reads_density);
    if f.simulation.is_some() {
        let keep = want_crowns.then_some(&mut crowns);
        place_plants(scene, &eco, &first_proto, instances, report, keep)?;
    }
    Ok(rules.map(|b| {
        let density = match want_crowns {
            true => eco
                .terrain
                .crown_cover(tdesc.resolution, crowns.into_iter()),
            false => Vec::new(),
        };
        b.with_fields(moisture, density)
    }))
}

/// The group that draws species `si` (`group = "..."`), as a prototype
/// id ([`GROUP_BIT`] | its index), or `None` for a grown species.
fn species_group(scene: &LoadedScene, si: usize) -> Result<Option<u32>, SceneError> {
    let desc = &scene.file.species[si];
    let sp = desc.get_ref();
    let Some(name) = &sp.group else {
        return Ok(None);
    };
    let at = |e: String| scene.error_at(desc.span(), format!("species[{si}] \"{}\": {e}", sp.name));
    if sp.grammar.is_some() || sp.mesh.is_some() || sp.generator.is_some() {
        return Err(at(
            "\"group\" draws the species: give no \"grammar\", \"mesh\" or \"generator\" with it"
                .into(),
        ));
    }
    if sp.variants.is_some_and(|v| v != 1) {
        return Err(at("a species drawn by a \"group\" has one variant".into()));
    }
    let groups = &scene.file.groups;
    match groups
        .iter()
        .position(|g| g.get_ref().name.get_ref() == name)
    {
        Some(g) => Ok(Some(GROUP_BIT | g as u32)),
        None => {
            let known: Vec<&str> = groups
                .iter()
                .map(|g| g.get_ref().name.get_ref().as_str())
                .collect();
            Err(at(format!(
                "\"group\" names no [[group]]: \"{name}\" (groups: {})",
                known.join(", ")
            )))
        }
    }
}

/// One variant of a species to grow.
struct Variant<'a> {
    desc: &'a toml::Spanned<SpeciesDesc>,
    /// Index of the species in the file.
    species: usize,
    variant: u16,
    /// The ecosystem's geometry seed.
    seed: u64,
}

impl Variant<'_> {
    /// The variant's prototype: its grammar derived with its own seed (or
    /// its mesh), levels of detail, scaled to the species' `max_height`.
    fn grow(
        &self,
        scene: &LoadedScene,
        slots: Vec<u32>,
        policy: &LodPolicy,
    ) -> Result<Prototype, SceneError> {
        let (desc, v) = (self.desc, self.variant);
        let sp = desc.get_ref();
        let at = |e: String| scene.error_at(desc.span(), format!("species \"{}\": {e}", sp.name));
        let (mut levels, maps) = match (&sp.grammar, &sp.mesh) {
            (Some(g), None) => {
                let path = scene.resolve(g);
                let mut lsys = LSystem::parse_file(&path)
                    .map_err(|e| scene.error_at(desc.span(), e.to_string()))?;
                if let Some(cells) = sp.leaf_cards {
                    if !(1..=16).contains(&cells) {
                        return Err(at(format!("\"leaf_cards\" must be in 1..=16, got {cells}")));
                    }
                    lsys.turtle.leaf_cards = cells;
                }
                let s = mix64(self.seed ^ mix64(((self.species as u64) << 16) | v as u64));
                let string = lsys.derive(None, s).map_err(|e| at(e.to_string()))?;
                lod_levels_for_plant(&lsys, &string, policy).map_err(at)?
            }
            (None, Some(m)) => {
                if sp.leaf_cards.is_some() {
                    return Err(at("\"leaf_cards\" applies to a grammar, not a mesh".into()));
                }
                let (mesh, _, _) =
                    super::load_mesh(&scene.resolve(m)).map_err(|e| at(e.to_string()))?;
                lod_levels_for_mesh(mesh, policy)
            }
            (None, None) if sp.generator.is_some() => {
                let s = mix64(self.seed ^ mix64(((self.species as u64) << 16) | v as u64));
                let generator = sp.generator.as_deref().unwrap_or_default();
                let preset = sp.preset.as_deref().unwrap_or_default();
                let skeleton = crate::plants::grow(generator, preset, sp.overrides.as_ref(), s)
                    .map_err(|e| at(e.to_string()))?;
                lod_levels_for_skeleton(&skeleton, policy)
            }
            _ => {
                return Err(at(
                    "give exactly one of \"grammar\", \"mesh\", \"generator\" or \"group\"".into(),
                ));
            }
        };
        if levels.first().is_none_or(|l| l.mesh.triangles.is_empty()) {
            return Err(scene.error_at(
                desc.span(),
                format!("species \"{}\" grows no geometry", sp.name),
            ));
        }
        normalise_height(&mut levels, sp.ecology.max_height);
        Ok(Prototype::new(format!("{}:{v}", sp.name), levels, slots).with_normal_maps(maps))
    }
}

/// Runs the ecosystem's placement and adds an instance per plant
/// (`first_proto[s]` is species s's first variant prototype).
fn place_plants(
    scene: &LoadedScene,
    eco: &crate::ecosystem::Ecosystem,
    first_proto: &[u32],
    instances: &mut Vec<Instance>,
    report: &mut BuildReport,
    crowns: Option<&mut Vec<(glam::Vec2, f32)>>,
) -> Result<(), SceneError> {
    let result = eco.run(|_| {}).map_err(|e| {
        let field = match &e {
            crate::ecosystem::EcosystemError::Invalid { error, .. } => error.field.as_str(),
            _ => "simulation",
        };
        scene.error_at_field(field, scene.table_span(field), e.to_string())
    })?;
    for w in &result.warnings {
        report.warnings.push(w.to_string());
    }
    instances.reserve(result.plants.len());
    let mut skipped = 0usize;
    for p in &result.plants {
        let proto = first_proto[p.species as usize] + p.variant as u32;
        match Instance::new(&p.world_from_object(), proto) {
            Ok(i) => instances.push(i),
            Err(_) => skipped += 1,
        }
    }
    if let Some(crowns) = crowns {
        crowns.extend(result.plants.iter().map(|p| {
            let max = eco.species[p.species as usize].ecology.max_radius;
            (glam::Vec2::new(p.position.x, p.position.z), p.scale * max)
        }));
    }
    if skipped > 0 {
        report.warnings.push(format!(
            "{skipped} plants with degenerate transforms were skipped"
        ));
    }
    Ok(())
}

/// Material indices of a species' slots: `materials = { bark = "..",
/// leaf = "..", flower = ".." }`; a missing slot falls back to the
/// material named like the slot, then to the bark's.
fn species_materials(
    scene: &LoadedScene,
    desc: &toml::Spanned<SpeciesDesc>,
    lookup: &dyn Fn(&toml::Spanned<String>) -> Result<u32, SceneError>,
) -> Result<Vec<u32>, SceneError> {
    let sp = desc.get_ref();
    let table = sp.materials.clone().unwrap_or_default();
    for key in table.keys() {
        if !PLANT_SLOTS.contains(&key.as_str()) {
            return Err(scene.error_at(
                desc.span(),
                format!(
                    "species \"{}\": materials has unknown slot \"{key}\" (bark, leaf, flower)",
                    sp.name
                ),
            ));
        }
    }
    let mut out = Vec::with_capacity(PLANT_SLOTS.len());
    for slot in PLANT_SLOTS {
        let name = match table.get(slot) {
            Some(toml::Value::String(s)) => s.clone(),
            Some(_) => {
                return Err(scene.error_at(
                    desc.span(),
                    format!(
                        "species \"{}\": materials.{slot} must be a material name",
                        sp.name
                    ),
                ));
            }
            None => slot.to_string(),
        };
        let spanned = toml::Spanned::new(desc.span(), name);
        match lookup(&spanned) {
            Ok(m) => out.push(m),
            Err(_) if slot == "bark" && !table.contains_key(slot) => {
                return Err(scene.error_at(
                    desc.span(),
                    format!(
                        "species \"{}\": no material is named \"bark\", the default of \
                         materials.bark; give the species materials = {{ bark = \"...\" }}",
                        sp.name
                    ),
                ));
            }
            Err(e) if slot == "bark" => return Err(e),
            Err(_) => out.push(out[0]),
        }
    }
    Ok(out)
}

/// Adds one `[[instances]]` entry.
pub fn add_instance_set(
    scene: &LoadedScene,
    set: &InstancesDesc,
    protos: &[Prototype],
    instances: &mut Vec<Instance>,
    report: &mut BuildReport,
) -> Result<(), SceneError> {
    let unknown = |name: &str| {
        let mut names: Vec<&str> = protos.iter().map(|p| p.name.as_str()).take(12).collect();
        if protos.len() > 12 {
            names.push("...");
        }
        format!("unknown prototype \"{name}\" (known: {})", names.join(", "))
    };
    let position = |name: &str| super::groups::prototype_id(scene, protos, name);
    let find = |name: &str, span: std::ops::Range<usize>| -> Result<u32, SceneError> {
        position(name).ok_or_else(|| scene.error_at(span, unknown(name)))
    };
    if let (Some(file), None) = (&set.file, &set.transforms)
        && super::gltf::is_gltf(file.get_ref())
    {
        return super::gltf::add_instances(scene, set, file, protos, instances);
    }
    match (&set.file, &set.prototype, &set.transforms) {
        (Some(file), None, None) => {
            let path = scene.resolve(file.get_ref());
            let list = crate::geometry::instance_file::read(&path)
                .map_err(|e| scene.error_at(file.span(), e.to_string()))?;
            // A name no record uses is harmless; a used unknown one is an
            // error at the line (text) or record (binary) that first uses it.
            let ids: Vec<u32> = (0..list.prototypes.len())
                .map(|i| {
                    let name = &list.prototypes[i];
                    match position(name) {
                        Some(id) => Ok(id),
                        None => match crate::geometry::instance_file::first_use(&path, &list, i) {
                            None => Ok(u32::MAX),
                            Some(at) => {
                                Err(scene.error_at(file.span(), format!("{at}: {}", unknown(name))))
                            }
                        },
                    }
                })
                .collect::<Result<_, _>>()?;
            instances.reserve(list.records.len());
            let mut skipped = 0usize;
            let mut first_bad = None;
            for (k, r) in list.records.iter().enumerate() {
                match Instance::new(
                    &rows_to_affine(&r.world_from_object),
                    ids[r.prototype as usize],
                ) {
                    Ok(i) => instances.push(i),
                    Err(_) => {
                        skipped += 1;
                        first_bad.get_or_insert(k);
                    }
                }
            }
            if let Some(k) = first_bad {
                report.warnings.push(format!(
                    "{}: skipped {skipped} instances with degenerate transforms (first: record {k})",
                    path.display()
                ));
            }
            Ok(())
        }
        (None, Some(proto), Some(ts)) => {
            let id = find(proto.get_ref(), proto.span())?;
            for (k, m) in ts.get_ref().iter().enumerate() {
                let inst = Instance::new(&rows_to_affine(m), id).map_err(|e| {
                    scene.error_at(ts.span(), format!("instances: transform {k}: {e}"))
                })?;
                instances.push(inst);
            }
            Ok(())
        }
        _ => {
            let span = set
                .file
                .as_ref()
                .map(|f| f.span())
                .or(set.prototype.as_ref().map(|p| p.span()))
                .unwrap_or(0..0);
            Err(scene.error_at(
                span,
                "[[instances]] takes either \"file\", or \"prototype\" with \"transforms\"",
            ))
        }
    }
}

/// Per group, the full-detail triangles one instance of it expands to
/// (every member, each at level 0), counted children first.
fn full_triangles(protos: &[Prototype], groups: &Groups) -> Vec<u64> {
    let mut full = vec![0u64; groups.groups.len()];
    for &g in &groups.children_first {
        full[g] = groups.groups[g]
            .members
            .iter()
            .map(|m| match m.blas() {
                id if id & GROUP_BIT != 0 => full[(id & !GROUP_BIT) as usize],
                id => protos[id as usize].levels[0].mesh.triangles.len() as u64,
            })
            .fold(0u64, u64::saturating_add);
    }
    full
}

/// A row-major 3x4 object-to-world map (as instance files and
/// `transforms` give it).
pub(super) fn rows_to_affine(m: &[f32; 12]) -> Affine3A {
    let r = |i: usize| Vec3::new(m[i * 4], m[i * 4 + 1], m[i * 4 + 2]);
    Affine3A::from_mat3_translation(
        Mat3::from_cols(r(0), r(1), r(2)).transpose(),
        Vec3::new(m[3], m[7], m[11]),
    )
}

/// The prototype levels that instances use, in BLAS order: for each, the
/// prototype's index and the level's.
pub type UsedLevels = Vec<(usize, usize)>;

/// The baked normal map of each (prototype, level) in `used`, in its
/// order; empty when none of them has one.
pub fn normal_maps_in_use(protos: &[Prototype], used: &UsedLevels) -> NormalMaps {
    let maps: NormalMaps = used
        .iter()
        .map(|&(p, l)| protos[p].normal_map(l).cloned())
        .collect();
    if maps.iter().all(Option::is_none) {
        Vec::new()
    } else {
        maps
    }
}

/// Chooses every instance's level, builds one BLAS per (prototype, level)
/// in use (in parallel; none when `with_blas` is false, as for an export,
/// which needs only the meshes), and points each instance at its BLAS.
/// Returns the shading data and BLAS in the same order, and which level
/// each is.
pub fn select_and_build(
    protos: &[Prototype],
    instances: &mut [Instance],
    camera: &Camera,
    policy: &LodPolicy,
    with_blas: bool,
) -> (Vec<ShadingMesh>, Vec<Blas>, UsedLevels, LodStats) {
    let empty = Groups {
        groups: Vec::new(),
        children_first: Vec::new(),
    };
    let built = select_and_build_grouped(protos, &empty, instances, camera, policy, with_blas);
    (built.shading, built.blas, built.used, built.stats)
}

/// What [`select_and_build_grouped`] builds.
pub struct Selected {
    pub shading: Vec<ShadingMesh>,
    pub blas: Vec<Blas>,
    pub used: UsedLevels,
    pub stats: LodStats,
    /// The accel's groups, children first: per (group, level) in use, its
    /// members with their BLAS index a BLAS or `blas.len() + h`.
    pub groups: Vec<Vec<Instance>>,
}

/// [`select_and_build`] with groups: a group instance's level is chosen
/// by its distance; group level `k` places every member at its own level
/// `k` (clamped), and one accel group is made per (group, level) in use.
pub fn select_and_build_grouped(
    protos: &[Prototype],
    groups: &Groups,
    instances: &mut [Instance],
    camera: &Camera,
    policy: &LodPolicy,
    with_blas: bool,
) -> Selected {
    let gs = &groups.groups;
    // --- Levels per instance (the instance's blas field holds its prototype) ---
    let levels: Vec<u8> = instances
        .par_iter()
        .map(|inst| {
            let w = inst.world_from_instance();
            let id = inst.blas();
            if id & GROUP_BIT != 0 {
                choose_group_level(&gs[(id & !GROUP_BIT) as usize], &w, camera, policy) as u8
            } else {
                choose_level(&protos[id as usize], &w, camera, policy) as u8
            }
        })
        .collect();
    let mut offsets = Vec::with_capacity(protos.len() + 1);
    let mut total = 0usize;
    for p in protos {
        offsets.push(total);
        total += p.levels.len();
    }
    let group_levels = |g: usize| gs[g].errors.len().max(1);
    let mut goffsets = Vec::with_capacity(gs.len());
    let mut gtotal = 0usize;
    for g in 0..gs.len() {
        goffsets.push(gtotal);
        gtotal += group_levels(g);
    }
    let mut key_blas = vec![u32::MAX; total];
    // Expanded placements per (group, level) key.
    let mut group_count = vec![0u64; gtotal];
    let mut stats = LodStats::default();
    let max_levels = protos
        .iter()
        .map(|p| p.levels.len())
        .chain((0..gs.len()).map(group_levels))
        .max()
        .unwrap_or(1);
    stats.instances_per_level = vec![0; max_levels];
    let mesh_use = |p: usize, l: usize, n: u64, stats: &mut LodStats, key: &mut [u32]| {
        key[offsets[p] + l] = 0;
        // Saturating: a scene of groups may expand past u64 (the groups
        // cap each one's expansion, not their product with its instances).
        let tris = protos[p].levels[l].mesh.triangles.len() as u64;
        stats.instances_per_level[l] = stats.instances_per_level[l].saturating_add(n);
        stats.effective_triangles = stats
            .effective_triangles
            .saturating_add(n.saturating_mul(tris));
    };
    let full = full_triangles(protos, groups);
    for (inst, &l) in instances.iter().zip(&levels) {
        let id = inst.blas();
        if id & GROUP_BIT != 0 {
            let g = (id & !GROUP_BIT) as usize;
            group_count[goffsets[g] + l as usize] += 1;
            stats.effective_triangles_full = stats.effective_triangles_full.saturating_add(full[g]);
        } else {
            mesh_use(id as usize, l as usize, 1, &mut stats, &mut key_blas);
            stats.effective_triangles_full +=
                protos[id as usize].levels[0].mesh.triangles.len() as u64;
        }
    }
    // --- Through the groups, parents first: what each (group, level) places ---
    let clamp = |levels: usize, k: usize| k.min(levels.max(1) - 1);
    if !gs.is_empty() {
        stats.group_placements_per_level = vec![0; max_levels];
    }
    for &g in groups.children_first.iter().rev() {
        for k in 0..group_levels(g) {
            let n = group_count[goffsets[g] + k];
            if n == 0 {
                continue;
            }
            stats.group_placements_per_level[k] =
                stats.group_placements_per_level[k].saturating_add(n);
            for m in &gs[g].members_at(k) {
                let id = m.blas();
                if id & GROUP_BIT != 0 {
                    let h = (id & !GROUP_BIT) as usize;
                    let c = &mut group_count[goffsets[h] + clamp(group_levels(h), k)];
                    *c = c.saturating_add(n);
                } else {
                    let p = id as usize;
                    let l = clamp(protos[p].levels.len(), k);
                    mesh_use(p, l, n, &mut stats, &mut key_blas);
                }
            }
        }
    }
    // --- Number the used keys, then build their BLAS in parallel ---
    let mut used: Vec<(usize, usize)> = Vec::new();
    for (p, proto) in protos.iter().enumerate() {
        for l in 0..proto.levels.len() {
            let k = offsets[p] + l;
            if key_blas[k] == 0 {
                key_blas[k] = used.len() as u32;
                used.push((p, l));
            }
        }
    }
    stats.blas_built = used.len();
    let total: usize = used
        .iter()
        .map(|&(p, l)| protos[p].levels[l].mesh.triangles.len())
        .sum();
    let params = Blas::params_for(total);
    let built: Vec<(ShadingMesh, Option<Blas>)> = used
        .par_iter()
        .map(|&(p, l)| {
            let proto = &protos[p];
            let mesh = &proto.levels[l].mesh;
            (
                ShadingMesh {
                    mesh: mesh.clone(),
                    slot_materials: proto.slot_materials.clone(),
                },
                with_blas.then(|| Blas::build_with(&mesh.positions, &mesh.triangles, params)),
            )
        })
        .collect();
    // --- The accel groups, children first, one per (group, level) in use ---
    let nblas = used.len() as u32;
    let mut key_group = vec![u32::MAX; gtotal];
    let mut accel_groups: Vec<Vec<Instance>> = Vec::new();
    for &g in &groups.children_first {
        for k in 0..group_levels(g) {
            if group_count[goffsets[g] + k] == 0 {
                continue;
            }
            let members = gs[g]
                .members_at(k)
                .into_iter()
                .map(|m| {
                    let id = m.blas();
                    let b = if id & GROUP_BIT != 0 {
                        let h = (id & !GROUP_BIT) as usize;
                        nblas + key_group[goffsets[h] + clamp(group_levels(h), k)]
                    } else {
                        let p = id as usize;
                        key_blas[offsets[p] + clamp(protos[p].levels.len(), k)]
                    };
                    m.with_blas(b)
                })
                .collect();
            key_group[goffsets[g] + k] = accel_groups.len() as u32;
            accel_groups.push(members);
        }
    }
    instances
        .par_iter_mut()
        .zip(levels.par_iter())
        .for_each(|(inst, &l)| {
            let id = inst.blas();
            let b = if id & GROUP_BIT != 0 {
                nblas + key_group[goffsets[(id & !GROUP_BIT) as usize] + l as usize]
            } else {
                key_blas[offsets[id as usize] + l as usize]
            };
            *inst = inst.with_blas(b);
        });
    let (shading, blas): (Vec<ShadingMesh>, Vec<Option<Blas>>) = built.into_iter().unzip();
    let blas = blas.into_iter().flatten().collect();
    Selected {
        shading,
        blas,
        used,
        stats,
        groups: accel_groups,
    }
}
