//! Groups (`[[group]]`): prototypes that are sets of instances of other
//! prototypes or groups, to any depth up to [`accel::MAX_GROUP_DEPTH`]
//! levels, each built once into its own TLAS and shared by all its
//! instances (multi-level instancing).
//!
//! ```toml
//! [[group]]
//! name = "clump"                  # a tuft of blades
//! [[group.member]]
//! prototype = "blade"             # a [[mesh]], a species variant ("grass:0"), or another group
//! scatter = { count = 40, radius = 0.15, seed = 3, scale = [0.7, 1.2], tilt = 12.0 }
//! [[group.member]]
//! prototype = "daisy"
//! transforms = [[1, 0, 0, 0.05,  0, 1, 0, 0,  0, 0, 1, 0]]   # row-major 3x4, group from member
//!
//! [[group]]
//! name = "patch"
//! [[group.member]]
//! prototype = "clump"
//! scatter = { count = 400, radius = 4.0, seed = 9 }
//!
//! [[instances]]
//! prototype = "patch"             # a group is placed like any prototype
//! transforms = [[1, 0, 0, 0,  0, 1, 0, 0,  0, 0, 1, 0]]
//! ```
//!
//! A member places one prototype by `scatter` (a deterministic disc
//! scatter in the group's xz plane: positions uniform over the disc of
//! `radius`, a turn about y uniform in 360 degrees, a lean of up to `tilt`
//! degrees toward a random side, a uniform scale in `scale`; the same
//! `seed` gives the same placements), by `transforms`, or by an instance
//! `file` (text or binary, the prototypes named in it). A `[[species]]`
//! with `group = "patch"` is drawn by the group: the simulation places
//! patches as it places plants.
//!
//! Level of detail applies per level: a group's level `k` keeps a nested
//! subset of about `2^-k` of its members (by a hash of each member's
//! index: every member of level `k + 1` is in level `k`), each enlarged
//! by `2^(k/2)` about its own origin so that the summed area stays (the
//! aggregate thinning of Cook, Halstead, Planck and Ryu 2007, applied to
//! instances), and places each kept member at the member's own level `k`
//! (its coarsest, if it has fewer). Level `k`'s error is the largest of
//! the members' errors at `k` and of their enlarged radii (`k > 0`), times
//! their scale; a group instance takes the coarsest level whose error
//! projects under `[lod] pixel_error` at its distance, as a plant does.

use super::prototypes::{LodPolicy, Prototype, choose_level_for};
use super::{LoadedScene, SceneError};
use crate::accel::{self, Instance};
use crate::render::camera::Camera;
use crate::render::sampler::mix64;
use glam::{Affine3A, Mat3, Quat, Vec3};
use serde::Deserialize;
use toml::Spanned;

/// A prototype id with this bit set names group `id & !GROUP_BIT` (in the
/// file's order) rather than a mesh prototype.
pub const GROUP_BIT: u32 = 1 << 31;

/// Most members all groups together may hold (stored records, not what
/// they expand to): as many as a scene's instances.
pub const MAX_GROUP_MEMBERS: usize = accel::MAX_INSTANCES;

/// One `[[group]]` table.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroupDesc {
    pub name: Spanned<String>,
    #[serde(default, rename = "member")]
    pub members: Vec<Spanned<MemberDesc>>,
}

/// One `[[group.member]]`: a prototype and its placements in the group.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MemberDesc {
    /// A `[[mesh]]` name, a species variant (`species:variant`) or a group;
    /// not with `file`.
    #[serde(default)]
    pub prototype: Option<Spanned<String>>,
    #[serde(default)]
    pub scatter: Option<Spanned<ScatterDesc>>,
    /// Row-major 3x4 group-from-member maps.
    #[serde(default)]
    pub transforms: Option<Spanned<Vec<crate::input::Exact<f32, 12>>>>,
    /// An instance file (text or `.instb`) whose records are the members.
    #[serde(default)]
    pub file: Option<Spanned<std::path::PathBuf>>,
}

fn unit_scale() -> [f32; 2] {
    [1.0, 1.0]
}

/// `scatter = { ... }`: `count` placements over a disc.
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScatterDesc {
    pub count: u64,
    /// Metres, the disc's radius about the group's origin.
    pub radius: f32,
    #[serde(default)]
    pub seed: u64,
    /// Uniform scale range `[lo, hi]` (default `[1, 1]`).
    #[serde(default = "unit_scale")]
    #[serde(deserialize_with = "crate::input::exact")]
    pub scale: [f32; 2],
    /// Largest lean from the vertical, degrees (default 0).
    #[serde(default)]
    pub tilt: f32,
}

/// A resolved group: its members and what level-of-detail selection needs.
#[derive(Clone, Debug)]
pub struct GroupProto {
    pub name: String,
    /// Member-from-group placements; each `blas` field a prototype id, or
    /// [`GROUP_BIT`] | a group id.
    pub members: Vec<Instance>,
    /// Per level: the largest member error (or thinned member radius)
    /// times the member's scale.
    pub errors: Vec<f32>,
    /// Per member, in [0, 1): kept at level `k` when below `2^-k`.
    pub rank: Vec<f32>,
    /// Group-space bounding sphere of the members' spheres.
    pub center: Vec3,
    pub radius: f32,
}

/// The groups of the file resolved against `protos`, and their order with
/// every group after the groups it places (what the TLAS build needs).
pub struct Groups {
    pub groups: Vec<GroupProto>,
    pub children_first: Vec<usize>,
}

/// The id of prototype or group `name`: a prototype's index, or
/// [`GROUP_BIT`] | the group's index in the file.
pub fn prototype_id(scene: &LoadedScene, protos: &[Prototype], name: &str) -> Option<u32> {
    protos
        .iter()
        .position(|p| p.name == name)
        .map(|i| i as u32)
        .or_else(|| {
            scene
                .file
                .groups
                .iter()
                .position(|g| g.get_ref().name.get_ref() == name)
                .map(|g| GROUP_BIT | g as u32)
        })
}

/// Reads every `[[group]]`: names, members, placements, then the checks
/// of the whole: no cycle, at most [`accel::MAX_GROUP_DEPTH`] levels.
pub fn resolve(scene: &LoadedScene, protos: &[Prototype]) -> Result<Groups, SceneError> {
    let descs = &scene.file.groups;
    check_names(scene, protos)?;
    check_member_counts(scene)?;
    let mut groups = Vec::with_capacity(descs.len());
    for (gi, g) in descs.iter().enumerate() {
        let mut members = Vec::new();
        for (mi, m) in g.get_ref().members.iter().enumerate() {
            add_member(scene, protos, gi, mi, m, &mut members)?;
        }
        let seed = mix64(0x7E57_0F6A_0F00 ^ gi as u64);
        let rank = (0..members.len() as u64)
            .map(|k| (mix64(seed ^ k) >> 40) as f32 / (1u64 << 24) as f32)
            .collect();
        groups.push(GroupProto {
            name: g.get_ref().name.get_ref().clone(),
            members,
            rank,
            errors: Vec::new(),
            center: Vec3::ZERO,
            radius: 0.0,
        });
    }
    let children_first = order(scene, &groups)?;
    check_expansion(scene, &groups, &children_first)?;
    for &g in &children_first {
        let (errors, center, radius) = bounds_and_errors(&groups[g], protos, &groups);
        let grp = &mut groups[g];
        (grp.errors, grp.center, grp.radius) = (errors, center, radius);
    }
    Ok(Groups {
        groups,
        children_first,
    })
}

/// Most prototype placements one instance of a group may expand to,
/// through all its levels (10^12: a meadow group of 400 clumps of 40
/// blades expands to 16,000).
pub const MAX_GROUP_EXPANSION: u64 = 1_000_000_000_000;

/// Every group's expansion (its placements, through its member groups)
/// against [`MAX_GROUP_EXPANSION`], children first.
fn check_expansion(
    scene: &LoadedScene,
    groups: &[GroupProto],
    children_first: &[usize],
) -> Result<(), SceneError> {
    let mut expands = vec![0u64; groups.len()];
    for &g in children_first {
        let n = groups[g].members.iter().fold(0u64, |n, m| {
            let id = m.blas();
            let one = if id & GROUP_BIT != 0 {
                expands[(id & !GROUP_BIT) as usize]
            } else {
                1
            };
            n.saturating_add(one)
        });
        if n > MAX_GROUP_EXPANSION {
            return Err(scene.error_at(
                scene.file.groups[g].span(),
                format!(
                    "group \"{}\" expands to more than {MAX_GROUP_EXPANSION} placed plants per instance through its member groups; place fewer members",
                    groups[g].name
                ),
            ));
        }
        expands[g] = n;
    }
    Ok(())
}

/// Group names: unique, not a prototype's name.
fn check_names(scene: &LoadedScene, protos: &[Prototype]) -> Result<(), SceneError> {
    let descs = &scene.file.groups;
    for (gi, g) in descs.iter().enumerate() {
        let name = &g.get_ref().name;
        if protos.iter().any(|p| &p.name == name.get_ref()) {
            return Err(scene.error_at(
                name.span(),
                format!(
                    "group[{gi}].name \"{}\" is also a prototype's name",
                    name.get_ref()
                ),
            ));
        }
        if descs[..gi]
            .iter()
            .any(|h| h.get_ref().name.get_ref() == name.get_ref())
        {
            return Err(scene.error_at(
                name.span(),
                format!("group[{gi}].name \"{}\" names two groups", name.get_ref()),
            ));
        }
    }
    Ok(())
}

/// Every scatter's count against the member limit, before anything is
/// allocated.
fn check_member_counts(scene: &LoadedScene) -> Result<(), SceneError> {
    let mut total: u64 = 0;
    for (gi, g) in scene.file.groups.iter().enumerate() {
        for (mi, m) in g.get_ref().members.iter().enumerate() {
            let m = m.get_ref();
            let n = match (&m.scatter, &m.transforms) {
                (Some(s), _) => s.get_ref().count,
                (None, Some(t)) => t.get_ref().len() as u64,
                _ => 0,
            };
            total = total.saturating_add(n);
            if total > MAX_GROUP_MEMBERS as u64 {
                let span = m.scatter.as_ref().map_or(g.span(), |s| s.span());
                return Err(scene.error_at(
                    span,
                    format!(
                        "group[{gi}].member[{mi}].scatter.count {n}: the groups would hold more than {MAX_GROUP_MEMBERS} members (a group's members are stored once; place it more often instead)"
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// One `[[group.member]]`'s placements, appended to `out`.
fn add_member(
    scene: &LoadedScene,
    protos: &[Prototype],
    gi: usize,
    mi: usize,
    m: &Spanned<MemberDesc>,
    out: &mut Vec<Instance>,
) -> Result<(), SceneError> {
    let field = format!("group[{gi}].member[{mi}]");
    let desc = m.get_ref();
    let err =
        |span: std::ops::Range<usize>, msg: String| scene.error_at(span, format!("{field}{msg}"));
    let find = |name: &Spanned<String>| {
        prototype_id(scene, protos, name.get_ref()).ok_or_else(|| {
            err(
                name.span(),
                format!(
                    ".prototype: unknown prototype or group \"{}\"",
                    name.get_ref()
                ),
            )
        })
    };
    match (&desc.prototype, &desc.scatter, &desc.transforms, &desc.file) {
        (Some(p), Some(s), None, None) => {
            let id = find(p)?;
            let s = *s.get_ref();
            check_scatter(&s).map_err(|e| err(m.span(), format!(".scatter: {e}")))?;
            out.reserve(s.count as usize);
            for k in 0..s.count {
                let inst = Instance::new(&scatter_placement(&s, k), id)
                    .map_err(|e| err(m.span(), format!(".scatter: placement {k}: {e}")))?;
                out.push(inst);
            }
            Ok(())
        }
        (Some(p), None, Some(ts), None) => {
            let id = find(p)?;
            for (k, t) in ts.get_ref().iter().enumerate() {
                let inst = Instance::new(&super::plants::rows_to_affine(t), id)
                    .map_err(|e| err(ts.span(), format!(".transforms[{k}]: {e}")))?;
                out.push(inst);
            }
            Ok(())
        }
        (None, None, None, Some(file)) => {
            let path = scene.resolve(file.get_ref());
            let list = crate::geometry::instance_file::read(&path)
                .map_err(|e| err(file.span(), format!(".file: {e}")))?;
            if out.len() + list.records.len() > MAX_GROUP_MEMBERS {
                return Err(err(
                    file.span(),
                    format!(".file: more than {MAX_GROUP_MEMBERS} members"),
                ));
            }
            let ids: Vec<Option<u32>> = list
                .prototypes
                .iter()
                .map(|n| prototype_id(scene, protos, n))
                .collect();
            out.reserve(list.records.len());
            for (k, r) in list.records.iter().enumerate() {
                let Some(id) = ids[r.prototype as usize] else {
                    let name = &list.prototypes[r.prototype as usize];
                    return Err(err(
                        file.span(),
                        format!(".file: record {k}: unknown prototype or group \"{name}\""),
                    ));
                };
                let inst = Instance::new(&super::plants::rows_to_affine(&r.world_from_object), id)
                    .map_err(|e| err(file.span(), format!(".file: record {k}: {e}")))?;
                out.push(inst);
            }
            Ok(())
        }
        _ => Err(err(
            m.span(),
            ": give \"prototype\" with one of \"scatter\" or \"transforms\", or \"file\" alone"
                .into(),
        )),
    }
}

fn check_scatter(s: &ScatterDesc) -> Result<(), String> {
    if !(s.radius.is_finite() && s.radius >= 0.0) {
        return Err(format!("radius {} must be finite and >= 0", s.radius));
    }
    let [lo, hi] = s.scale;
    if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
        return Err(format!("scale [{lo}, {hi}] must be 0 < lo <= hi"));
    }
    if !(0.0..=90.0).contains(&s.tilt) {
        return Err(format!("tilt {} must be in 0..=90 degrees", s.tilt));
    }
    Ok(())
}

/// Placement `k` of a scatter: a pure function of the seed and `k`.
pub fn scatter_placement(s: &ScatterDesc, k: u64) -> Affine3A {
    let h = mix64(mix64(s.seed ^ 0x6A09_E667_F3BC_C908) ^ k);
    let unit = |i: u64| {
        (mix64(h ^ i.wrapping_mul(0x9E37_79B9_7F4A_7C15)) >> 40) as f32 / (1u64 << 24) as f32
    };
    let r = s.radius * unit(1).sqrt();
    let a = std::f32::consts::TAU * unit(2);
    let yaw = std::f32::consts::TAU * unit(3);
    let lean = s.tilt.to_radians() * unit(4);
    let side = std::f32::consts::TAU * unit(5);
    let scale = s.scale[0] + (s.scale[1] - s.scale[0]) * unit(6);
    let axis = Vec3::new(side.cos(), 0.0, side.sin());
    let rot = Quat::from_axis_angle(axis, lean) * Quat::from_rotation_y(yaw);
    Affine3A::from_scale_rotation_translation(
        Vec3::splat(scale),
        rot,
        Vec3::new(r * a.cos(), 0.0, r * a.sin()),
    )
}

/// The groups in an order that places every group after those it
/// contains; a cycle or more than [`accel::MAX_GROUP_DEPTH`] nested levels
/// is an error naming the group.
fn order(scene: &LoadedScene, groups: &[GroupProto]) -> Result<Vec<usize>, SceneError> {
    // 0 unvisited, 1 on the current path, 2 done; depth of each done group.
    let mut state = vec![0u8; groups.len()];
    let mut depth = vec![0usize; groups.len()];
    let mut out = Vec::with_capacity(groups.len());
    for root in 0..groups.len() {
        visit(
            scene,
            groups,
            root,
            &mut state,
            &mut depth,
            &mut out,
            &mut Vec::new(),
        )?;
    }
    Ok(out)
}

fn children(g: &GroupProto) -> impl Iterator<Item = usize> + '_ {
    let mut seen = std::collections::BTreeSet::new();
    g.members
        .iter()
        .filter(|m| m.blas() & GROUP_BIT != 0)
        .map(|m| (m.blas() & !GROUP_BIT) as usize)
        .filter(move |&h| seen.insert(h))
}

fn visit(
    scene: &LoadedScene,
    groups: &[GroupProto],
    g: usize,
    state: &mut [u8],
    depth: &mut [usize],
    out: &mut Vec<usize>,
    path: &mut Vec<usize>,
) -> Result<(), SceneError> {
    let desc = &scene.file.groups[g];
    match state[g] {
        2 => return Ok(()),
        1 => {
            let start = path.iter().position(|&h| h == g).unwrap_or(0);
            let mut names: Vec<&str> = path[start..]
                .iter()
                .map(|&h| groups[h].name.as_str())
                .collect();
            names.push(&groups[g].name);
            return Err(scene.error_at(
                desc.span(),
                format!(
                    "group \"{}\" contains itself: {}",
                    groups[g].name,
                    names.join(" -> ")
                ),
            ));
        }
        _ => {}
    }
    state[g] = 1;
    path.push(g);
    let mut d = 1;
    for h in children(&groups[g]).collect::<Vec<_>>() {
        visit(scene, groups, h, state, depth, out, path)?;
        d = d.max(depth[h] + 1);
    }
    path.pop();
    if d > accel::MAX_GROUP_DEPTH {
        return Err(scene.error_at(
            desc.span(),
            format!(
                "group \"{}\" nests {d} levels of groups; at most {}",
                groups[g].name,
                accel::MAX_GROUP_DEPTH
            ),
        ));
    }
    depth[g] = d;
    state[g] = 2;
    out.push(g);
    Ok(())
}

/// A group's per-level errors and bounding sphere from its members' (the
/// member groups' already computed).
fn bounds_and_errors(
    g: &GroupProto,
    protos: &[Prototype],
    groups: &[GroupProto],
) -> (Vec<f32>, Vec3, f32) {
    let child = |id: u32| -> (&[f32], Vec3, f32) {
        if id & GROUP_BIT != 0 {
            let h = &groups[(id & !GROUP_BIT) as usize];
            (&h.errors, h.center, h.radius)
        } else {
            let p = &protos[id as usize];
            (&p.errors, p.center, p.radius)
        }
    };
    let levels = g
        .members
        .iter()
        .map(|m| child(m.blas()).0.len())
        .max()
        .unwrap_or(1)
        .max(thinning_levels(g.members.len()));
    let mut errors = vec![0.0f32; levels];
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    let mut spheres = Vec::with_capacity(g.members.len());
    for m in &g.members {
        let (errs, c, r) = child(m.blas());
        let w = m.world_from_instance();
        let s = max_scale(&Mat3::from(w.matrix3));
        for (k, e) in errors.iter_mut().enumerate() {
            let ce = errs.get(k).or(errs.last()).copied().unwrap_or(0.0);
            let thinned = if k == 0 { 0.0 } else { r * enlargement(k) };
            *e = e.max(ce.max(thinned) * s);
        }
        let wc = w.transform_point3(c);
        lo = lo.min(wc - Vec3::splat(r * s));
        hi = hi.max(wc + Vec3::splat(r * s));
        spheres.push((wc, r * s));
    }
    // Errors non-decreasing, as selection expects.
    for k in 1..errors.len() {
        errors[k] = errors[k].max(errors[k - 1]);
    }
    if spheres.is_empty() {
        return (errors, Vec3::ZERO, 0.0);
    }
    let center = 0.5 * (lo + hi);
    let radius = spheres
        .iter()
        .map(|(c, r)| (*c - center).length() + r)
        .fold(0.0, f32::max);
    (errors, center, radius)
}

/// Levels a group of `n` members has from thinning alone: down to about
/// one member, at most [`super::plants::MAX_LEVELS`].
fn thinning_levels(n: usize) -> usize {
    (1 + n.max(1).ilog2() as usize).min(super::plants::MAX_LEVELS)
}

/// How much a member kept at level `k` is enlarged: `2^(k/2)`, so that
/// `2^-k` of the members keep the area of all.
fn enlargement(k: usize) -> f32 {
    (k as f32 * 0.5).exp2()
}

impl GroupProto {
    /// The members placed at level `k`: all of them as given at level 0;
    /// at `k > 0` those of rank below `2^-k` (and the lowest ranked, so
    /// that one is always kept), enlarged by [`enlargement`] about their
    /// origin. Each member's `blas` field is its prototype or group id.
    pub fn members_at(&self, k: usize) -> Vec<Instance> {
        if k == 0 {
            return self.members.clone();
        }
        let keep = (-(k as f32)).exp2();
        let first = (0..self.rank.len()).min_by(|&a, &b| self.rank[a].total_cmp(&self.rank[b]));
        let grow = Affine3A::from_scale(Vec3::splat(enlargement(k)));
        self.members
            .iter()
            .enumerate()
            .filter(|&(i, _)| self.rank[i] < keep || Some(i) == first)
            .filter_map(|(_, m)| Instance::new(&(m.world_from_instance() * grow), m.blas()).ok())
            .collect()
    }
}

fn max_scale(m: &Mat3) -> f32 {
    m.x_axis
        .length()
        .max(m.y_axis.length())
        .max(m.z_axis.length())
}

/// The level an instance of group `g` placed by `world_from_object` takes.
pub fn choose_group_level(
    g: &GroupProto,
    world_from_object: &Affine3A,
    camera: &Camera,
    policy: &LodPolicy,
) -> usize {
    choose_level_for(
        &g.errors,
        g.center,
        g.radius,
        world_from_object,
        camera,
        policy,
    )
}
