//! Multi-level instancing (issue 19): groups of instances of groups,
//! traversed level by level, against the same scene flattened to two
//! levels and to one (every triangle in world space, intersected in f64);
//! the memory of a leaf-level member; the scene file's groups and their
//! errors.

use glam::{Affine3A, DVec3, Quat, Vec3, Vec3A};
use rand::{RngExt, SeedableRng};
use sylva::accel::{Blas, Hit, Instance, MAX_GROUP_DEPTH, Ray, TwoLevelBvh};

type Rng = rand_pcg::Pcg64Mcg;

/// A bent blade: a strip of `segments` quads, 1 m tall, narrowing to a tip.
fn blade(segments: usize, lean: f32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut p = Vec::new();
    let mut t = Vec::new();
    for s in 0..=segments {
        let y = s as f32 / segments as f32;
        let w = 0.04 * (1.0 - 0.8 * y);
        let x = lean * y * y;
        p.push(Vec3::new(x - w, y, 0.01 * y));
        p.push(Vec3::new(x + w, y, -0.01 * y));
    }
    for s in 0..segments as u32 {
        let a = 2 * s;
        t.push([a, a + 1, a + 2]);
        t.push([a + 1, a + 3, a + 2]);
    }
    (p, t)
}

/// A random similarity transform: rotation, scale in `scale`, translation
/// in a disc of `radius` (y in `lift`).
fn placement(r: &mut Rng, radius: f32, scale: (f32, f32), lift: f32) -> Affine3A {
    let axis = Vec3::new(
        r.random_range(-1.0..1.0),
        r.random_range(-1.0..1.0),
        r.random_range(-1.0..1.0),
    )
    .normalize_or(Vec3::Y);
    let rot = Quat::from_axis_angle(axis, r.random_range(0.0..std::f32::consts::TAU));
    let s = r.random_range(scale.0..scale.1);
    // Anisotropic on purpose: a squashed member.
    let sv = Vec3::new(s, s * r.random_range(0.8..1.25), s);
    let a = r.random_range(0.0..std::f32::consts::TAU);
    let d = radius * r.random_range(0.0f32..1.0).sqrt();
    Affine3A::from_scale_rotation_translation(
        sv,
        rot,
        Vec3::new(
            d * a.cos(),
            r.random_range(0.0..lift.max(1e-6)),
            d * a.sin(),
        ),
    )
}

/// The three-level test scene: BLAS 0 and 1 (blades), group 0 (a clump of
/// blades), group 1 (a patch of clumps and loose blades), and top-level
/// instances of the patch, of the clump and of a blade; every map rotated
/// and scaled.
struct Scene {
    meshes: Vec<(Vec<Vec3>, Vec<[u32; 3]>)>,
    /// Per group, its members' (group-from-member map, child id).
    groups: Vec<Vec<(Affine3A, u32)>>,
    top: Vec<(Affine3A, u32)>,
}

fn three_level_scene(seed: u64) -> Scene {
    let mut r = Rng::seed_from_u64(seed);
    let meshes = vec![blade(4, 0.3), blade(6, -0.2)];
    let nb = meshes.len() as u32;
    let clump: Vec<(Affine3A, u32)> = (0..24)
        .map(|k| (placement(&mut r, 0.2, (0.6, 1.3), 0.02), k % 2))
        .collect();
    let mut patch: Vec<(Affine3A, u32)> = (0..30)
        .map(|_| (placement(&mut r, 3.0, (0.8, 1.2), 0.1), nb))
        .collect();
    patch.extend((0..10).map(|k| (placement(&mut r, 3.0, (0.5, 1.5), 0.1), k % 2)));
    let mut top: Vec<(Affine3A, u32)> = (0..12)
        .map(|_| (placement(&mut r, 12.0, (0.7, 1.4), 0.5), nb + 1))
        .collect();
    top.extend((0..5).map(|_| (placement(&mut r, 12.0, (0.7, 1.4), 0.5), nb)));
    top.extend((0..5).map(|k| (placement(&mut r, 12.0, (0.7, 1.4), 0.5), k % 2)));
    Scene {
        meshes,
        groups: vec![clump, patch],
        top,
    }
}

fn blas_list(s: &Scene) -> Vec<Blas> {
    s.meshes.iter().map(|(p, t)| Blas::build(p, t)).collect()
}

fn grouped(s: &Scene) -> TwoLevelBvh {
    let groups = s
        .groups
        .iter()
        .map(|g| {
            g.iter()
                .map(|(m, c)| Instance::new(m, *c).unwrap())
                .collect()
        })
        .collect();
    let top = s
        .top
        .iter()
        .map(|(m, c)| Instance::new(m, *c).unwrap())
        .collect();
    TwoLevelBvh::build_grouped(blas_list(s), groups, top, vec![], Default::default()).unwrap()
}

/// One placement of a BLAS reached through the levels: the composed
/// world-from-object map (f64), the BLAS, the top instance and the path.
struct Leaf {
    world_from_object: ([DVec3; 3], DVec3),
    blas: u32,
    instance: u32,
    path: [u32; MAX_GROUP_DEPTH],
}

fn to64(m: &Affine3A) -> ([DVec3; 3], DVec3) {
    (
        [
            Vec3::from(m.matrix3.x_axis).as_dvec3(),
            Vec3::from(m.matrix3.y_axis).as_dvec3(),
            Vec3::from(m.matrix3.z_axis).as_dvec3(),
        ],
        Vec3::from(m.translation).as_dvec3(),
    )
}

fn compose(a: &([DVec3; 3], DVec3), b: &([DVec3; 3], DVec3)) -> ([DVec3; 3], DVec3) {
    // a after b: x -> A (B x + tb) + ta
    let apply = |v: DVec3| a.0[0] * v.x + a.0[1] * v.y + a.0[2] * v.z;
    (b.0.map(apply), apply(b.1) + a.1)
}

fn expand(s: &Scene) -> Vec<Leaf> {
    let nb = s.meshes.len() as u32;
    let mut out = Vec::new();
    /// `at`: the top instance, the path so far and its level.
    fn rec(
        s: &Scene,
        nb: u32,
        m: ([DVec3; 3], DVec3),
        child: u32,
        at: (u32, [u32; MAX_GROUP_DEPTH], usize),
        out: &mut Vec<Leaf>,
    ) {
        let (instance, path, level) = at;
        if child < nb {
            out.push(Leaf {
                world_from_object: m,
                blas: child,
                instance,
                path,
            });
            return;
        }
        for (k, (mm, c)) in s.groups[(child - nb) as usize].iter().enumerate() {
            let mut p = path;
            p[level] = k as u32;
            rec(
                s,
                nb,
                compose(&m, &to64(mm)),
                *c,
                (instance, p, level + 1),
                out,
            );
        }
    }
    for (i, (m, c)) in s.top.iter().enumerate() {
        rec(s, nb, to64(m), *c, (i as u32, Hit::NO_PATH, 0), &mut out);
    }
    out
}

fn affine(m: &([DVec3; 3], DVec3)) -> Affine3A {
    Affine3A::from_cols(
        m.0[0].as_vec3().into(),
        m.0[1].as_vec3().into(),
        m.0[2].as_vec3().into(),
        m.1.as_vec3().into(),
    )
}

/// Every triangle in world space, f64.
fn world_triangles(s: &Scene, leaves: &[Leaf]) -> Vec<([DVec3; 3], usize)> {
    let mut out = Vec::new();
    for (li, l) in leaves.iter().enumerate() {
        let (p, t) = &s.meshes[l.blas as usize];
        let (m, tr) = l.world_from_object;
        let w = |v: Vec3| {
            let v = v.as_dvec3();
            m[0] * v.x + m[1] * v.y + m[2] * v.z + tr
        };
        for tri in t {
            out.push((tri.map(|i| w(p[i as usize])), li));
        }
    }
    out
}

/// Closest f64 hit over all triangles: (t, leaf index).
fn brute(tris: &[([DVec3; 3], usize)], o: DVec3, d: DVec3, tmax: f64) -> Option<(f64, usize)> {
    let mut best: Option<(f64, usize)> = None;
    for (c, li) in tris {
        let e1 = c[1] - c[0];
        let e2 = c[2] - c[0];
        let p = d.cross(e2);
        let det = e1.dot(p);
        if det.abs() < 1e-300 {
            continue;
        }
        let inv = 1.0 / det;
        let s = o - c[0];
        let u = s.dot(p) * inv;
        let q = s.cross(e1);
        let v = d.dot(q) * inv;
        let t = e2.dot(q) * inv;
        if u >= 0.0
            && v >= 0.0
            && u + v <= 1.0
            && t >= 0.0
            && t <= tmax
            && best.is_none_or(|b| t < b.0)
        {
            best = Some((t, *li));
        }
    }
    best
}

/// Rays from around and inside the scene, half aimed at a random
/// triangle's interior (so most hit), half at random.
fn rays(tris: &[([DVec3; 3], usize)], n: usize, seed: u64) -> Vec<Ray> {
    let mut r = Rng::seed_from_u64(seed);
    (0..n)
        .map(|k| {
            let o = Vec3A::new(
                r.random_range(-16.0..16.0),
                r.random_range(0.2..6.0),
                r.random_range(-16.0..16.0),
            );
            let target = if k % 2 == 0 {
                let (c, _) = &tris[r.random_range(0..tris.len())];
                let (a, b) = (r.random_range(0.05..0.9), r.random_range(0.05..0.9));
                let (a, b) = if a + b > 0.95 {
                    (1.0 - a, 1.0 - b)
                } else {
                    (a, b)
                };
                (c[0] + (c[1] - c[0]) * a + (c[2] - c[0]) * b).as_vec3a()
            } else {
                Vec3A::new(
                    r.random_range(-14.0..14.0),
                    r.random_range(0.0..1.5),
                    r.random_range(-14.0..14.0),
                )
            };
            Ray::new(o, (target - o).normalize(), 0.0, f32::INFINITY)
        })
        .collect()
}

/// Closest and any hit of the three-level scene against its two-level
/// flattening (every BLAS placement a top-level instance, maps composed in
/// f64) and against f64 brute force over its triangles in world space.
///
/// Tolerances: multi-level traversal maps the ray level by level in f32,
/// the flattening once with the composed map, so `t` is not bitwise the
/// same; it agrees within 2e-5 relative (measured largest: about 2e-6),
/// and with the f64 brute force within 1e-4. The same triangle of the same
/// placement is hit except at near-ties (two hits within the tolerance).
#[test]
fn three_levels_agree_with_two_levels_and_brute_force() {
    let s = three_level_scene(7);
    let bvh = grouped(&s);
    let leaves = expand(&s);
    assert_eq!(leaves.len(), 12 * (30 * 24 + 10) + 5 * 24 + 5);
    let flat = TwoLevelBvh::build(
        blas_list(&s),
        leaves
            .iter()
            .map(|l| Instance::new(&affine(&l.world_from_object), l.blas).unwrap())
            .collect(),
        vec![],
    );
    let tris = world_triangles(&s, &leaves);
    let rs = rays(&tris, 3000, 11);
    let (mut hits, mut ties) = (0, 0);
    for (k, ray) in rs.iter().enumerate() {
        let h = bvh.intersect(ray);
        let f = flat.intersect(ray);
        let o = ray.origin.as_dvec3();
        let d = ray.direction.as_dvec3();
        let b = brute(&tris, o, d, f64::INFINITY);
        assert_eq!(h.is_hit(), f.is_hit(), "ray {k}: grouped {h:?} flat {f:?}");
        assert_eq!(
            h.is_hit(),
            b.is_some(),
            "ray {k}: grouped {h:?} brute {b:?}"
        );
        // The portable path: the same hit, `t` within the tests' tolerance
        // between the FMA and the plain arithmetic (tests/accel.rs).
        let sc = bvh.intersect_scalar(ray);
        assert_eq!(
            (sc.instance, sc.path, sc.prim),
            (h.instance, h.path, h.prim),
            "ray {k}: scalar and SIMD paths"
        );
        assert!(
            ((sc.t - h.t) / h.t.max(1e-6)).abs() <= 1e-5 || !h.is_hit(),
            "ray {k}"
        );
        let mut packet = [Hit::none(0.0)];
        bvh.intersect_packet(std::slice::from_ref(ray), &mut packet);
        assert_eq!(packet[0], h, "ray {k}: packet");
        let Some((bt, bl)) = b else {
            continue;
        };
        hits += 1;
        assert!(
            ((h.t - f.t) / f.t).abs() <= 2e-5,
            "ray {k}: grouped t {} flat t {}",
            h.t,
            f.t
        );
        assert!(
            ((h.t as f64 - bt) / bt).abs() <= 1e-4,
            "ray {k}: t {} brute {bt}",
            h.t
        );
        let leaf = &leaves[f.instance as usize];
        let same = h.instance == leaf.instance && h.path == leaf.path && h.prim == f.prim;
        if !same {
            // Only a near-tie may pick another triangle.
            ties += 1;
            assert!(((h.t - f.t) / f.t).abs() <= 2e-5, "ray {k}");
        } else {
            assert_eq!(bvh.hit_instance(&h).blas(), leaf.blas);
            let bl = &leaves[bl];
            assert!(
                (bl.instance, bl.path) == (leaf.instance, leaf.path) || ties > 0,
                "ray {k}: brute force hit another placement"
            );
        }
        // Any hit: just short of the hit and just past it.
        let short = Ray::new(ray.origin, ray.direction, 0.0, (bt * (1.0 - 1e-3)) as f32);
        let past = Ray::new(ray.origin, ray.direction, 0.0, (bt * (1.0 + 1e-3)) as f32);
        assert!(bvh.occluded(&past) && flat.occluded(&past), "ray {k}");
        let blocked = brute(&tris, o, d, short.tmax as f64).is_some();
        assert_eq!(bvh.occluded(&short), blocked, "ray {k}: any hit short of t");
        assert_eq!(flat.occluded(&short), blocked, "ray {k}: flat any hit");
        assert_eq!(
            bvh.occluded_scalar(&short),
            blocked,
            "ray {k}: scalar any hit"
        );
    }
    assert!(hits > 1500, "{hits} of 3000 rays hit");
    assert!(ties * 100 <= hits, "{ties} near-ties in {hits} hits");
}

/// The hit's composed placement is the flattened instance's map (f64
/// composition, rounded once): shading sees the same transform.
#[test]
fn hit_instance_composes_the_levels() {
    let s = three_level_scene(3);
    let bvh = grouped(&s);
    let leaves = expand(&s);
    let tris = world_triangles(&s, &leaves);
    let mut checked = 0;
    for ray in rays(&tris, 400, 5) {
        let h = bvh.intersect(&ray);
        if !h.in_group() {
            continue;
        }
        let leaf = leaves
            .iter()
            .find(|l| l.instance == h.instance && l.path == h.path)
            .expect("the hit's path is a placement");
        let want = Instance::new(&affine(&leaf.world_from_object), leaf.blas).unwrap();
        let got = bvh.hit_instance(&h);
        assert_eq!(got.blas(), want.blas());
        for (a, b) in got.rows().iter().zip(want.rows()) {
            assert!(
                (a - b).abs() <= 1e-5 * (1.0 + b.abs()),
                "{got:?} vs {want:?}"
            );
        }
        checked += 1;
    }
    assert!(checked > 100, "{checked}");
}

/// Bytes per leaf-level member, from the structures' own sizes: a clump of
/// 400 blades (its records and TLAS) placed by a patch and a field. The
/// counts per level and the effective triangles are products, counted
/// without expanding.
#[test]
fn three_level_memory_per_leaf_member_is_under_64_bytes() {
    let mut r = Rng::seed_from_u64(1);
    let (p, t) = blade(4, 0.3);
    let blas = vec![Blas::build(&p, &t)];
    let clump: Vec<Instance> = (0..400)
        .map(|_| Instance::new(&placement(&mut r, 0.3, (0.7, 1.2), 0.0), 0).unwrap())
        .collect();
    let patch: Vec<Instance> = (0..300)
        .map(|_| Instance::new(&placement(&mut r, 4.0, (0.9, 1.1), 0.0), 1).unwrap())
        .collect();
    let top: Vec<Instance> = (0..1000)
        .map(|_| Instance::new(&placement(&mut r, 200.0, (0.9, 1.1), 0.0), 2).unwrap())
        .collect();
    let bvh = TwoLevelBvh::build_grouped(blas, vec![clump, patch], top, vec![], Default::default())
        .unwrap();
    let m = bvh.memory();
    let g = m.groups;
    assert_eq!((g.groups, g.members, g.leaf_members), (2, 700, 400));
    assert_eq!(&g.per_level[..3], &[1000, 300_000, 120_000_000]);
    assert_eq!(g.leaf_instances, 120_000_000);
    assert_eq!(m.effective_triangles, 120_000_000 * t.len() as u64);
    let per = g.bytes_per_leaf_member();
    println!(
        "bytes per leaf-level member: {per:.1}; all group bytes {}",
        g.bytes
    );
    // A record is 50 bytes (48-byte map + u16 child): the TLAS share is the rest.
    assert!((50.0..64.0).contains(&per), "{per} B per leaf member");
}

#[test]
fn groups_nested_beyond_the_bound_or_out_of_order_are_errors() {
    let (p, t) = blade(2, 0.0);
    let one = |c: u32| vec![Instance::new(&Affine3A::IDENTITY, c).unwrap()];
    // Groups 0..=MAX each placing the one before: MAX + 1 levels.
    let groups: Vec<Vec<Instance>> = (0..=MAX_GROUP_DEPTH as u32).map(one).collect();
    let e = TwoLevelBvh::build_grouped(
        vec![Blas::build(&p, &t)],
        groups,
        vec![],
        vec![],
        Default::default(),
    )
    .err()
    .expect("too deep");
    assert!(e.to_string().contains("at most 4"), "{e}");
    // A group placing itself (or a later group).
    let e = TwoLevelBvh::build_grouped(
        vec![Blas::build(&p, &t)],
        vec![one(1)],
        vec![],
        vec![],
        Default::default(),
    )
    .err()
    .expect("self reference");
    assert!(
        e.to_string().contains("not a BLAS or an earlier group"),
        "{e}"
    );
}

// --- The scene file ---

fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-multilevel-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

const HEAD: &str = r#"
[render]
width = 64
height = 36
spp = 2
[camera]
position = [0.0, 1.2, 4.0]
look_at = [0.0, 0.3, 0.0]
fov = 40.0
[[material]]
name = "green"
type = "diffuse"
color = [0.2, 0.5, 0.1]
[[mesh]]
file = "blade.obj"
material = "green"
name = "blade"
place = false
"#;

fn write_blade(dir: &std::path::Path) {
    let (p, t) = blade(3, 0.2);
    let mut s = String::new();
    for v in &p {
        s += &format!("v {} {} {}\n", v.x, v.y, v.z);
    }
    for f in &t {
        s += &format!("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1);
    }
    std::fs::write(dir.join("blade.obj"), s).unwrap();
}

fn build_text(name: &str, body: &str) -> Result<sylva::render::World, String> {
    let dir = temp_dir(name);
    write_blade(&dir);
    let path = dir.join(format!("{name}.toml"));
    let text = format!("{HEAD}{body}");
    std::fs::write(&path, &text).unwrap();
    let scene = sylva::scene::parse(&path, text).map_err(|e| e.to_string())?;
    sylva::scene::build(&scene, &Default::default())
        .map(|(w, _)| w)
        .map_err(|e| e.to_string())
}

#[test]
fn a_scene_file_places_groups_of_groups() {
    let w = build_text(
        "ok",
        r#"
[[group]]
name = "clump"
[[group.member]]
prototype = "blade"
scatter = { count = 40, radius = 0.15, seed = 3, scale = [0.7, 1.2], tilt = 12.0 }
[[group]]
name = "patch"
[[group.member]]
prototype = "clump"
scatter = { count = 50, radius = 1.5, seed = 9 }
[[group.member]]
prototype = "blade"
transforms = [[1, 0, 0, 0.5,  0, 1, 0, 0,  0, 0, 1, 0]]
[[instances]]
prototype = "patch"
transforms = [[1, 0, 0, 0,  0, 1, 0, 0,  0, 0, 1, 0], [0, 0, 1, 2,  0, 1, 0, 0,  -1, 0, 0, 0]]
"#,
    )
    .unwrap();
    let m = w.accel.memory();
    assert_eq!(m.instances, 2);
    assert_eq!(m.groups.leaf_instances, 2 * (50 * 40 + 1));
    assert_eq!(&m.groups.per_level[..3], &[2, 2 * 51, 2 * 50 * 40]);
    // The camera looks at the patch: its centre pixel hits a blade.
    let (o, d) = w
        .camera
        .generate_ray(glam::Vec2::new(32.0, 18.0), glam::Vec2::splat(0.5));
    let hit = w.intersect(&Ray::new(o.into(), d.into(), 0.0, f32::INFINITY));
    assert!(hit.is_hit() && hit.in_group(), "{hit:?}");
}

fn error_of(name: &str, body: &str) -> String {
    match build_text(name, body) {
        Ok(_) => panic!("{name}: built"),
        Err(e) => e,
    }
}

#[test]
fn group_errors_name_the_file_and_field() {
    let cycle = error_of(
        "cycle",
        r#"
[[group]]
name = "a"
[[group.member]]
prototype = "b"
transforms = [[1, 0, 0, 0,  0, 1, 0, 0,  0, 0, 1, 0]]
[[group]]
name = "b"
[[group.member]]
prototype = "a"
transforms = [[1, 0, 0, 0,  0, 1, 0, 0,  0, 0, 1, 0]]
"#,
    );
    assert!(
        cycle.contains("cycle.toml:") && cycle.contains("group \"a\" contains itself: a -> b -> a"),
        "{cycle}"
    );
    let unknown = error_of(
        "unknown",
        r#"
[[group]]
name = "a"
[[group.member]]
prototype = "bladd"
transforms = [[1, 0, 0, 0,  0, 1, 0, 0,  0, 0, 1, 0]]
"#,
    );
    assert!(
        unknown.contains("unknown.toml:")
            && unknown.contains("group[0].member[0].prototype")
            && unknown.contains("\"bladd\""),
        "{unknown}"
    );
    let mut deep = String::from(
        "[[group]]\nname = \"g0\"\n[[group.member]]\nprototype = \"blade\"\ntransforms = [[1, 0, 0, 0,  0, 1, 0, 0,  0, 0, 1, 0]]\n",
    );
    for k in 1..=MAX_GROUP_DEPTH {
        deep += &format!(
            "[[group]]\nname = \"g{k}\"\n[[group.member]]\nprototype = \"g{}\"\ntransforms = [[1, 0, 0, 0,  0, 1, 0, 0,  0, 0, 1, 0]]\n",
            k - 1
        );
    }
    let deep = error_of("deep", &deep);
    assert!(
        deep.contains("deep.toml:")
            && deep.contains("group \"g4\" nests 5 levels of groups; at most 4"),
        "{deep}"
    );
    // Three levels of 10,001 placements expand to 1.0003e12 plants an
    // instance: past the limit, though each group holds few members.
    let mut vast = String::new();
    for (k, member) in ["blade", "g0", "g1"].iter().enumerate() {
        vast += &format!(
            "[[group]]\nname = \"g{k}\"\n[[group.member]]\nprototype = \"{member}\"\nscatter = {{ count = 10001, radius = 1.0 }}\n"
        );
    }
    let vast = error_of("vast", &vast);
    assert!(
        vast.contains("vast.toml:")
            && vast.contains("group \"g2\" expands to more than 1000000000000 placed plants"),
        "{vast}"
    );
    // Refused before anything is allocated: 2^40 placements would be 52 TB.
    let body = r#"
[[group]]
name = "a"
[[group.member]]
prototype = "blade"
scatter = { count = 1099511627776, radius = 1.0 }
"#;
    let huge = error_of("huge", body);
    let text = format!("{HEAD}{body}");
    let line = text[..text.find("scatter = { count").unwrap()]
        .lines()
        .count()
        + 1;
    assert!(
        huge.contains(&format!("huge.toml:{line}:"))
            && huge.contains("group[0].member[0].scatter.count 1099511627776"),
        "{huge}"
    );
    let species = error_of(
        "species",
        r#"
[terrain]
size = [10.0, 10.0]
resolution = 9
material = "green"
[[species]]
name = "meadow"
group = "nope"
[species.ecology]
max_radius = 1.0
max_height = 0.5
growth_rate = 1.0
lifespan = 10.0
[simulation]
mode = "poisson"
"#,
    );
    assert!(
        species.contains("species.toml:")
            && species.contains("\"group\" names no [[group]]: \"nope\""),
        "{species}"
    );
}

// --- Images ---

fn render_text(text: &str, dir: &std::path::Path, lod: bool) -> sylva::render::Film {
    use sylva::render::render_world;
    let scene = sylva::scene::parse(&dir.join("scene.toml"), text.to_string()).unwrap();
    let r = scene.render().unwrap().get_ref();
    let settings = r.film_settings();
    let overrides = sylva::scene::Overrides {
        lod: Some(lod),
        ..Default::default()
    };
    let world = sylva::scene::build(&scene, &overrides).unwrap().0;
    render_world(&world, r.integrator, r.max_depth, &settings, &|_, _| {})
}

/// Means of the 8-row bands and of the image (luminance as the mean of
/// R, G and B), as tests/landscape.rs takes them.
fn bands(film: &sylva::render::Film) -> (Vec<f64>, f64) {
    let (w, h) = (film.width as usize, film.height as usize);
    let luma = |c: &Vec3| (c.x as f64 + c.y as f64 + c.z as f64) / 3.0;
    let b = (0..h / 8)
        .map(|band| {
            let sum: f64 = (band * 8..band * 8 + 8)
                .flat_map(|y| film.color[y * w..(y + 1) * w].iter())
                .map(luma)
                .sum();
            sum / (8 * w) as f64
        })
        .collect();
    (
        b,
        film.color.iter().map(luma).sum::<f64>() / film.color.len() as f64,
    )
}

/// Mean ratio and the worst 8-row band ratio of `a` against `b`.
fn compare(a: &sylva::render::Film, b: &sylva::render::Film) -> (f64, f64) {
    let ((ba, ma), (bb, mb)) = (bands(a), bands(b));
    let worst = ba
        .iter()
        .zip(&bb)
        .map(|(x, y)| x / y)
        .max_by(|x, y| (x - 1.0).abs().total_cmp(&(y - 1.0).abs()))
        .unwrap();
    (ma / mb, worst)
}

/// A meadow of patches of clumps of blades (the meadow_billion meshes and
/// groups, 4,000 patches) from a hillside, so that most of it is far and
/// drawn by coarse levels.
fn meadow_text(placement: &str) -> String {
    let meshes = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("ecosystems/meshes");
    format!(
        r#"
[render]
width = 160
height = 96
spp = 8
seed = 3
max_depth = 3
[camera]
position = [0.0, 6.0, -70.0]
look_at = [0.0, 0.0, 20.0]
fov = 40.0
[sun]
direction = [-0.4, 0.5, 0.75]
irradiance = 1000.0
[sky]
type = "preetham"
[[material]]
name = "grass"
type = "leaf"
color = [0.20, 0.32, 0.07]
transmittance = [0.16, 0.26, 0.05]
[[material]]
name = "stem"
type = "diffuse"
color = [0.16, 0.28, 0.06]
[[material]]
name = "petal"
type = "diffuse"
color = [0.85, 0.84, 0.80]
[[material]]
name = "disc"
type = "diffuse"
color = [0.80, 0.55, 0.05]
[[material]]
name = "soil"
type = "diffuse"
color = [0.22, 0.17, 0.10]
[ground]
height = 0.0
size = 400.0
material = "soil"
[[mesh]]
file = "{blade}"
material = "grass"
name = "blade"
place = false
[[mesh]]
file = "{flower}"
name = "flower"
place = false
[[group]]
name = "clump"
[[group.member]]
prototype = "blade"
scatter = {{ count = 40, radius = 0.09, seed = 3, scale = [0.6, 1.3], tilt = 18.0 }}
[[group]]
name = "patch"
[[group.member]]
prototype = "clump"
scatter = {{ count = 150, radius = 2.5, seed = 9, scale = [0.8, 1.2], tilt = 4.0 }}
[[group.member]]
prototype = "flower"
scatter = {{ count = 6, radius = 2.5, seed = 10 }}
{placement}
[lod]
pixel_error = 1.0
"#,
        blade = meshes.join("grass_blade.obj").display(),
        flower = meshes.join("flower.obj").display(),
    )
}

/// 4,000 patches on a jittered grid over 160 m x 100 m, as one
/// [[instances]] set of `prototype`.
fn patch_grid() -> Vec<[f32; 12]> {
    let mut r = Rng::seed_from_u64(2);
    let mut out = Vec::new();
    for i in 0..50 {
        for j in 0..80 {
            let (x, z) = (-80.0 + 2.0 * j as f32, -10.0 + 2.0 * i as f32);
            let a: f32 = r.random_range(0.0..std::f32::consts::TAU);
            let (s, c) = a.sin_cos();
            out.push([
                c,
                0.0,
                s,
                x + r.random_range(-0.5..0.5),
                0.0,
                1.0,
                0.0,
                0.0,
                -s,
                0.0,
                c,
                z,
            ]);
        }
    }
    out
}

fn instances_toml(prototype: &str, ts: &[[f32; 12]]) -> String {
    let rows: Vec<String> = ts
        .iter()
        .map(|t| format!("[{}]", t.map(|x| x.to_string()).join(", ")))
        .collect();
    format!(
        "[[instances]]\nprototype = \"{prototype}\"\ntransforms = [{}]\n",
        rows.join(", ")
    )
}

/// Level of detail per group level keeps a far meadow's brightness: LOD
/// on against off, mean within 1% and every 8-row band within 3% (the
/// project's rule for level of detail, tests/landscape.rs).
#[test]
fn group_level_of_detail_keeps_a_meadows_brightness() {
    let dir = temp_dir("lod");
    let text = meadow_text(&instances_toml("patch", &patch_grid()));
    // Far patches do take coarse levels (else this test could not fail).
    let scene = sylva::scene::parse(&dir.join("scene.toml"), text.clone()).unwrap();
    let (world, report) = sylva::scene::build(&scene, &Default::default()).unwrap();
    let lod = &report.lod;
    let per_level = &lod.group_placements_per_level;
    println!(
        "group placements per LOD level: {per_level:?}; effective triangles {} of {} at full detail",
        lod.effective_triangles, lod.effective_triangles_full
    );
    assert!(
        per_level.iter().skip(1).sum::<u64>() * 3 > per_level.iter().sum(),
        "{per_level:?}"
    );
    assert!(lod.effective_triangles * 10 < lod.effective_triangles_full * 9);
    assert_eq!(
        world.accel.memory().effective_triangles,
        lod.effective_triangles
    );
    drop(world);
    let on = render_text(&text, &dir, true);
    let off = render_text(&text, &dir, false);
    let (mean, worst) = compare(&on, &off);
    println!("group LOD on against off: mean x{mean:.4}, worst band x{worst:.4}");
    assert!((mean - 1.0).abs() < 0.01, "mean x{mean}");
    assert!((worst - 1.0).abs() < 0.03, "worst band x{worst}");
}

/// The same meadow with its patches placed as groups and with every blade
/// and flower an instance of its own (two levels): the images agree, mean
/// within 0.5% and every band within 1% (the rays are the same; the maps
/// are applied level by level in one and composed in the other, so a few
/// grazing rays differ).
#[test]
fn grouped_and_flattened_meadows_render_alike() {
    let dir = temp_dir("flat");
    let grid: Vec<[f32; 12]> = patch_grid().into_iter().step_by(40).collect();
    let grouped = render_text(&meadow_text(&instances_toml("patch", &grid)), &dir, false);
    // The flattening: every clump's blades and every flower, composed.
    let clump = sylva::scene::groups::ScatterDesc {
        count: 40,
        radius: 0.09,
        seed: 3,
        scale: [0.6, 1.3],
        tilt: 18.0,
    };
    let clumps = sylva::scene::groups::ScatterDesc {
        count: 150,
        radius: 2.5,
        seed: 9,
        scale: [0.8, 1.2],
        tilt: 4.0,
    };
    let flowers = sylva::scene::groups::ScatterDesc {
        count: 6,
        radius: 2.5,
        seed: 10,
        scale: [1.0, 1.0],
        tilt: 0.0,
    };
    let place = sylva::scene::groups::scatter_placement;
    let rows = |m: Affine3A| sylva::ecosystem::affine_rows(&m);
    let (mut blades, mut flower) = (Vec::new(), Vec::new());
    for t in &grid {
        let top = Affine3A::from_cols_array(&[
            t[0], t[4], t[8], t[1], t[5], t[9], t[2], t[6], t[10], t[3], t[7], t[11],
        ]);
        for c in 0..clumps.count {
            let pc = top * place(&clumps, c);
            blades.extend((0..clump.count).map(|b| rows(pc * place(&clump, b))));
        }
        flower.extend((0..flowers.count).map(|f| rows(top * place(&flowers, f))));
    }
    // A binary instance file (README, "Instance files").
    let mut bytes = b"SYLVINST".to_vec();
    bytes.extend(1u32.to_le_bytes());
    bytes.extend(2u32.to_le_bytes());
    for name in ["blade", "flower"] {
        bytes.extend((name.len() as u32).to_le_bytes());
        bytes.extend(name.as_bytes());
    }
    bytes.extend(((blades.len() + flower.len()) as u64).to_le_bytes());
    for (proto, list) in [(0u32, &blades), (1, &flower)] {
        for r in list {
            bytes.extend(proto.to_le_bytes());
            r.iter().for_each(|x| bytes.extend(x.to_le_bytes()));
        }
    }
    std::fs::write(dir.join("flat.instb"), bytes).unwrap();
    let flat_text = meadow_text("[[instances]]\nfile = \"flat.instb\"\n");
    let flat = render_text(&flat_text, &dir, false);
    let (mean, worst) = compare(&grouped, &flat);
    println!("grouped against flattened: mean x{mean:.4}, worst band x{worst:.4}");
    assert!((mean - 1.0).abs() < 0.005, "mean x{mean}");
    assert!((worst - 1.0).abs() < 0.01, "worst band x{worst}");
}
