//! accel: BLAS, instances, two-level traversal, checked against brute force.

use glam::{Affine3A, DVec3, Quat, Vec3, Vec3A};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
#[path = "support/reference.rs"]
mod reference;
use reference::{RefBlas, RefScene};
use sylva::accel::{AccelError, Blas, Hit, Instance, Ray, TwoLevelBvh};
use sylva::geometry::primitives::Analytic;

// ---- brute force in f64 ----------------------------------------------------

/// Möller–Trumbore in f64: `(t, margin)` where margin = min(u, v, 1-u-v) is
/// how far inside the triangle the ray passes (negative: outside).
fn mt64(o: DVec3, d: DVec3, p: [DVec3; 3]) -> Option<(f64, f64)> {
    let e1 = p[1] - p[0];
    let e2 = p[2] - p[0];
    let pv = d.cross(e2);
    let det = e1.dot(pv);
    if det == 0.0 {
        return None;
    }
    let s = o - p[0];
    let u = s.dot(pv) / det;
    let q = s.cross(e1);
    let v = d.dot(q) / det;
    let t = e2.dot(q) / det;
    // Scale-free margin: barycentrics are dimensionless.
    Some((t, u.min(v).min(1.0 - u - v)))
}

const EDGE: f64 = 1e-4;
const TREL: f64 = 1e-4;

/// Checks one traversal answer against all world-space triangles.
/// `ours`: (t, triangle id in `tris`) or None. Returns whether the case was
/// an edge case (the ray passes within EDGE of some triangle's boundary).
fn check(ray: &Ray, tris: &[[Vec3; 3]], ours: Option<(f32, usize)>) -> bool {
    let o = Vec3::from(ray.origin).as_dvec3();
    let d = Vec3::from(ray.direction).as_dvec3();
    let (tmin, tmax) = (ray.tmin as f64, ray.tmax as f64);
    let mut sure: Option<f64> = None; // nearest certain hit
    let mut edge_case = false;
    for tri in tris {
        let p = [tri[0].as_dvec3(), tri[1].as_dvec3(), tri[2].as_dvec3()];
        if let Some((t, m)) = mt64(o, d, p) {
            let tol = TREL * t.abs().max(1e-3);
            if t >= tmin - tol && t <= tmax + tol && m > -EDGE {
                if m > EDGE && t > tmin + tol && t < tmax - tol {
                    sure = Some(sure.map_or(t, |s: f64| s.min(t)));
                } else {
                    edge_case = true;
                }
            }
        }
    }
    match ours {
        None => assert!(
            sure.is_none(),
            "missed a certain hit at t={sure:?} ray {ray:?}"
        ),
        Some((t, id)) => {
            let tri = &tris[id];
            let p = [tri[0].as_dvec3(), tri[1].as_dvec3(), tri[2].as_dvec3()];
            let (tt, m) = mt64(o, d, p).expect("reported triangle is parallel to the ray");
            let t = t as f64;
            assert!(
                (tt - t).abs() <= TREL * tt.abs().max(1e-3),
                "reported t {t} but triangle {id} is at {tt}"
            );
            assert!(m > -EDGE, "reported triangle {id} is not hit (margin {m})");
            if let Some(s) = sure {
                assert!(
                    t <= s + TREL * s.abs().max(1e-3),
                    "reported t {t} behind a certain hit at {s}"
                );
            }
        }
    }
    edge_case
}

fn random_mesh(rng: &mut Pcg64Mcg, n: usize, size: f32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut pos = Vec::new();
    let mut tris = Vec::new();
    for i in 0..n {
        let c = Vec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        for _ in 0..3 {
            pos.push(
                c + Vec3::new(
                    rng.random_range(-size..size),
                    rng.random_range(-size..size),
                    rng.random_range(-size..size),
                ),
            );
        }
        tris.push([3 * i as u32, 3 * i as u32 + 1, 3 * i as u32 + 2]);
    }
    (pos, tris)
}

fn random_dir(rng: &mut Pcg64Mcg) -> Vec3A {
    loop {
        let v = Vec3A::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let l = v.length_squared();
        if l > 1e-3 && l <= 1.0 {
            return v / l.sqrt();
        }
    }
}

/// Rays from a shell around the unit cube towards random points inside it.
fn random_ray(rng: &mut Pcg64Mcg, extent: f32) -> Ray {
    let o = random_dir(rng) * 3.0 * extent;
    let target = Vec3A::new(
        rng.random_range(-extent..extent),
        rng.random_range(-extent..extent),
        rng.random_range(-extent..extent),
    );
    // Non-normalised directions on purpose: t is in units of the direction.
    let d = (target - o) * rng.random_range(0.3..2.0);
    Ray::new(o, d, 0.0, f32::INFINITY)
}

fn single(blas: Blas) -> TwoLevelBvh {
    TwoLevelBvh::build(
        vec![blas],
        vec![Instance::new(&Affine3A::IDENTITY, 0).unwrap()],
        vec![],
    )
}

fn world_tris(pos: &[Vec3], tris: &[[u32; 3]], m: &Affine3A) -> Vec<[Vec3; 3]> {
    tris.iter()
        .map(|t| t.map(|i| m.transform_point3(pos[i as usize])))
        .collect()
}

// ---- BLAS --------------------------------------------------------------------

#[test]
fn blas_closest_hit_matches_brute_force() {
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    let (pos, tris) = random_mesh(&mut rng, 3000, 0.08);
    let scene = single(Blas::build(&pos, &tris));
    let world = world_tris(&pos, &tris, &Affine3A::IDENTITY);
    let (mut edge, mut hits) = (0, 0);
    for _ in 0..10_000 {
        let ray = random_ray(&mut rng, 1.0);
        let h = scene.intersect(&ray);
        hits += h.is_hit() as usize;
        let ours = h.is_hit().then_some((h.t, h.prim as usize));
        edge += check(&ray, &world, ours) as usize;
        if h.is_hit() {
            assert_eq!(h.instance, 0);
            // Barycentrics reproduce the hit point from the original corners.
            let [a, b, c] = world[h.prim as usize];
            let p = a * (1.0 - h.u - h.v) + b * h.u + c * h.v;
            let q = Vec3::from(ray.origin + ray.direction * h.t);
            assert!((p - q).length() < 1e-4, "barycentrics {p} vs {q}");
        } else {
            assert_eq!(h.t, ray.tmax);
        }
    }
    assert!(
        hits > 3000,
        "too few hits ({hits}) for the test to mean much"
    );
    assert!(edge < 200, "{edge} edge cases");
}

#[test]
fn blas_counts_and_bounds() {
    let pos = vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(0.0, 0.0, 2.0)];
    let blas = Blas::build(&pos, &[[0, 1, 2], [0, 1, 3]]);
    assert_eq!(blas.triangle_count(), 2);
    assert!(blas.memory_bytes() > 0);
    let b = blas.bounds();
    assert_eq!(Vec3::from(b.min), Vec3::ZERO);
    assert_eq!(Vec3::from(b.max), Vec3::new(1.0, 1.0, 2.0));
}

// ---- two-level ---------------------------------------------------------------

fn random_affine(rng: &mut Pcg64Mcg, spread: f32) -> Affine3A {
    let axis = random_dir(rng);
    let rot = Quat::from_axis_angle(axis.into(), rng.random_range(0.0..std::f32::consts::TAU));
    let scale = Vec3::new(
        rng.random_range(0.2..2.0),
        rng.random_range(0.2..2.0),
        rng.random_range(0.2..2.0),
    );
    let tr = Vec3::new(
        rng.random_range(-spread..spread),
        rng.random_range(-spread..spread),
        rng.random_range(-spread..spread),
    );
    // Shear too: scale in a rotated frame, then rotate again.
    let rot2 = Quat::from_axis_angle(
        random_dir(rng).into(),
        rng.random_range(0.0..std::f32::consts::TAU),
    );
    Affine3A::from_translation(tr)
        * Affine3A::from_quat(rot)
        * Affine3A::from_scale(scale)
        * Affine3A::from_quat(rot2)
}

#[test]
fn two_level_matches_flattened_single_level() {
    let mut rng = Pcg64Mcg::seed_from_u64(2);
    let meshes: Vec<_> = (0..3)
        .map(|i| random_mesh(&mut rng, 200 + 150 * i, 0.15))
        .collect();
    let blas: Vec<Blas> = meshes.iter().map(|(p, t)| Blas::build(p, t)).collect();
    let mut instances = Vec::new();
    let mut transforms = Vec::new();
    for i in 0..300 {
        let m = random_affine(&mut rng, 6.0);
        instances.push(Instance::new(&m, (i % 3) as u32).unwrap());
        transforms.push(m);
    }
    let scene = TwoLevelBvh::build(blas, instances.clone(), vec![]);
    let ref_blas = meshes.iter().map(|(p, t)| RefBlas::build(p, t)).collect();
    let reference = RefScene::build(ref_blas, instances.clone(), vec![]);

    // Flattened: every instance's triangles in world space, one BLAS.
    let mut fpos = Vec::new();
    let mut ftris = Vec::new();
    let mut origin = Vec::new(); // (instance, prim) per flattened triangle
    for (i, m) in transforms.iter().enumerate() {
        let (p, t) = &meshes[i % 3];
        for (k, tri) in t.iter().enumerate() {
            let base = fpos.len() as u32;
            fpos.extend(tri.map(|v| m.transform_point3(p[v as usize])));
            ftris.push([base, base + 1, base + 2]);
            origin.push((i as u32, k as u32));
        }
    }
    let flat = single(Blas::build(&fpos, &ftris));
    let world = world_tris(&fpos, &ftris, &Affine3A::IDENTITY);
    let index_of = |inst: u32, prim: u32| origin.iter().position(|&o| o == (inst, prim)).unwrap();

    let (mut agree, mut hits, mut edge) = (0, 0, 0);
    for _ in 0..3000 {
        let ray = random_ray(&mut rng, 6.0);
        let a = scene.intersect(&ray);
        let b = flat.intersect(&ray);
        let r = reference.intersect(&ray);
        assert_eq!(r.is_hit(), a.is_hit(), "obvhs reference {r:?} vs {a:?}");
        let ours = a.is_hit().then(|| (a.t, index_of(a.instance, a.prim)));
        edge += check(&ray, &world, ours) as usize;
        if a.is_hit() {
            hits += 1;
            // Normal through the instance vs the flattened geometric normal.
            let inst = &scene.instance(a.instance);
            let (p, t) = &meshes[a.instance as usize % 3];
            let c = t[a.prim as usize].map(|v| p[v as usize]);
            let nl = (c[1] - c[0]).cross(c[2] - c[0]);
            let w = world[index_of(a.instance, a.prim)];
            let nw = (w[1] - w[0]).cross(w[2] - w[0]).normalize();
            let n = inst.normal_to_world(nl);
            assert!(n.dot(nw) > 0.999, "normal {n} vs flattened {nw}");
        }
        if a.is_hit() == b.is_hit()
            && (!a.is_hit() || (origin[b.prim as usize] == (a.instance, a.prim)))
        {
            agree += 1;
        }
        // Wherever both hit, the same distance (the two levels transform
        // the ray, the flattened BVH the triangles: float tolerance).
        if a.is_hit() && b.is_hit() {
            assert!(
                (a.t - b.t).abs() <= 1e-4 * a.t.max(1.0),
                "t {} two-level vs {} flattened",
                a.t,
                b.t
            );
        }
    }
    assert!(hits > 500, "only {hits} hits");
    assert!(
        agree >= 2990,
        "two-level and flattened agree on {agree}/3000"
    );
    assert!(edge < 60, "{edge} edge cases");
}

#[test]
fn rotation_and_nonuniform_scale_give_exact_hits_and_normals() {
    // Unit square in the xy plane, normal +z.
    let pos = vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y];
    let blas = Blas::build(&pos, &[[0, 1, 2], [0, 2, 3]]);
    // Scale x by 4, z by 0.25 (irrelevant for the plane), then tilt about x
    // by 30 degrees and move.
    let m = Affine3A::from_translation(Vec3::new(1.0, 2.0, 3.0))
        * Affine3A::from_rotation_x(30f32.to_radians())
        * Affine3A::from_scale(Vec3::new(4.0, 2.0, 0.25));
    let scene = TwoLevelBvh::build(vec![blas], vec![Instance::new(&m, 0).unwrap()], vec![]);
    // World plane: through (1,2,3), normal R_x(30) * z = (0, -sin30, cos30).
    let n = Vec3::new(0.0, -0.5, 3f32.sqrt() / 2.0);
    let target = m.transform_point3(Vec3::new(0.3, 0.6, 0.0));
    let o = target + Vec3::new(0.5, 1.0, 7.0);
    let d = (target - o) * 0.5; // t = 2 at the target
    let hit = scene.intersect(&Ray::new(o.into(), d.into(), 0.0, f32::INFINITY));
    assert!(hit.is_hit());
    assert!((hit.t - 2.0).abs() < 1e-5, "t = {}", hit.t);
    assert_eq!(hit.prim, 1); // (0.3, 0.6) lies in the second triangle
    // p = (1-u-v) p0 + u p2 + v p3 with p0 = 0, p2 = (1,1), p3 = (0,1).
    assert!(
        (hit.u - 0.3).abs() < 1e-5 && (hit.v - 0.3).abs() < 1e-5,
        "{hit:?}"
    );
    let nw = scene.instance(0).normal_to_world(Vec3::Z);
    assert!((nw - n).length() < 1e-5, "normal {nw} vs {n}");
    // With a shear-free non-uniform scale in the plane the normal must not
    // follow the naive forward transform of z (that is also n here), so check a
    // tilted local normal: plane x + z = 0 under scale (4, 1, 1).
    let s = Instance::new(&Affine3A::from_scale(Vec3::new(4.0, 1.0, 1.0)), 0).unwrap();
    let nl = Vec3::new(1.0, 0.0, 1.0).normalize();
    // World plane x/4 + z = 0, normal (1/4, 0, 1) normalised.
    let expect = Vec3::new(0.25, 0.0, 1.0).normalize();
    assert!((s.normal_to_world(nl) - expect).length() < 1e-6);
}

#[test]
fn any_hit_agrees_with_closest_hit() {
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let meshes: Vec<_> = (0..2).map(|_| random_mesh(&mut rng, 400, 0.1)).collect();
    let blas: Vec<Blas> = meshes.iter().map(|(p, t)| Blas::build(p, t)).collect();
    let instances: Vec<Instance> = (0..100)
        .map(|i| Instance::new(&random_affine(&mut rng, 4.0), i % 2).unwrap())
        .collect();
    let analytic = vec![Analytic::Sphere {
        center: Vec3::new(0.0, 0.0, 0.0),
        radius: 0.7,
    }];
    let scene = TwoLevelBvh::build(blas, instances, analytic);
    let (mut occ, mut free) = (0, 0);
    for _ in 0..5000 {
        let mut ray = random_ray(&mut rng, 4.0);
        ray.tmax = rng.random_range(0.1..1.5);
        let h = scene.intersect(&ray);
        let o = scene.occluded(&ray);
        assert_eq!(o, h.is_hit(), "occluded {o} vs closest {h:?} for {ray:?}");
        // The portable path answers the same as the SIMD one.
        assert_eq!(scene.occluded_scalar(&ray), o);
        let s = scene.intersect_scalar(&ray);
        assert_eq!((s.instance, s.prim), (h.instance, h.prim));
        assert!(
            (s.t - h.t).abs() <= 1e-5 * h.t.abs().max(1.0),
            "{s:?} vs {h:?}"
        );
        if o { occ += 1 } else { free += 1 }
    }
    assert!(occ > 500 && free > 500, "occluded {occ}, free {free}");
}

#[test]
fn analytic_primitives_and_meshes_share_closest_hit() {
    let pos = vec![
        Vec3::new(-1.0, -1.0, 0.0),
        Vec3::new(1.0, -1.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
    ];
    let blas = Blas::build(&pos, &[[0, 1, 2]]);
    let inst = Instance::new(&Affine3A::IDENTITY, 0).unwrap();
    let sphere = Analytic::Sphere {
        center: Vec3::new(0.0, 0.0, 3.0),
        radius: 1.0,
    };
    let scene = TwoLevelBvh::build(vec![blas], vec![inst], vec![sphere]);
    // From +z: sphere first (t = 10 - 4 = 6 with |d| = 1).
    let h = scene.intersect(&Ray::new(
        Vec3A::new(0.0, 0.0, 10.0),
        -Vec3A::Z,
        0.0,
        f32::INFINITY,
    ));
    assert_eq!((h.instance, h.prim), (Hit::ANALYTIC, 0));
    assert!((h.t - 6.0).abs() < 1e-5);
    // From -z: triangle first at t = 10.
    let h = scene.intersect(&Ray::new(
        Vec3A::new(0.0, 0.0, -10.0),
        Vec3A::Z,
        0.0,
        f32::INFINITY,
    ));
    assert_eq!((h.instance, h.prim), (0, 0));
    assert!((h.t - 10.0).abs() < 1e-5);
    assert!(scene.occluded(&Ray::new(Vec3A::new(0.0, 0.0, -10.0), Vec3A::Z, 0.0, 11.0)));
    assert!(!scene.occluded(&Ray::new(Vec3A::new(0.0, 0.0, -10.0), Vec3A::Z, 0.0, 9.9)));
}

#[test]
fn hit_distance_is_in_units_of_the_direction() {
    let pos = vec![
        Vec3::new(-1.0, -1.0, 0.0),
        Vec3::new(1.0, -1.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
    ];
    let blas = Blas::build(&pos, &[[0, 1, 2]]);
    // Instance scaled by 5: local direction shrinks, t must not change.
    let m = Affine3A::from_scale(Vec3::splat(5.0));
    let scene = TwoLevelBvh::build(vec![blas], vec![Instance::new(&m, 0).unwrap()], vec![]);
    for len in [0.25f32, 1.0, 3.0] {
        let d = Vec3A::new(0.0, 0.0, -len);
        let h = scene.intersect(&Ray::new(Vec3A::new(0.0, 0.0, 12.0), d, 0.0, f32::INFINITY));
        assert!(
            (h.t - 12.0 / len).abs() < 1e-4 * (12.0 / len),
            "len {len}: t {}",
            h.t
        );
    }
    // tmin beyond the surface: no hit; tmax before it: no hit.
    let d = -Vec3A::Z;
    let o = Vec3A::new(0.0, 0.0, 12.0);
    assert!(
        !scene
            .intersect(&Ray::new(o, d, 12.5, f32::INFINITY))
            .is_hit()
    );
    assert!(!scene.intersect(&Ray::new(o, d, 0.0, 11.5)).is_hit());
    assert!(scene.intersect(&Ray::new(o, d, 11.5, 12.5)).is_hit());
}

// ---- degenerate inputs ----------------------------------------------------------

fn down(x: f32, y: f32) -> Ray {
    Ray::new(Vec3A::new(x, y, 5.0), -Vec3A::Z, 0.0, f32::INFINITY)
}

#[test]
fn empty_scene_misses() {
    let scene = TwoLevelBvh::build(vec![], vec![], vec![]);
    let h = scene.intersect(&down(0.0, 0.0));
    assert!(!h.is_hit() && h.t == f32::INFINITY);
    assert!(!scene.occluded(&down(0.0, 0.0)));
    assert_eq!(scene.memory().instances, 0);
    // An empty BLAS, instanced, and an instance of a BLAS that does not exist.
    let scene = TwoLevelBvh::build(
        vec![Blas::build(&[], &[])],
        vec![
            Instance::new(&Affine3A::IDENTITY, 0).unwrap(),
            Instance::new(&Affine3A::IDENTITY, 7).unwrap(),
        ],
        vec![],
    );
    assert!(!scene.intersect(&down(0.0, 0.0)).is_hit());
    assert!(!scene.occluded(&down(0.0, 0.0)));
    assert_eq!(scene.skipped_instances(), 2);
}

#[test]
fn one_triangle_and_zero_area_triangles() {
    let pos = vec![
        Vec3::ZERO,
        Vec3::X,
        Vec3::Y,
        Vec3::new(2.0, 0.0, 0.0), // collinear with 0 and 1
        Vec3::new(f32::NAN, 0.0, 0.0),
    ];
    // one good triangle, a collinear one, a point, out-of-range and NaN corners
    let tris = [[0, 1, 3], [0, 0, 0], [0, 1, 2], [0, 1, 99], [0, 4, 2]];
    let scene = single(Blas::build(&pos, &tris));
    let h = scene.intersect(&down(0.25, 0.25));
    assert!(h.is_hit());
    assert_eq!(h.prim, 2);
    assert!((h.t - 5.0).abs() < 1e-6);
    assert!(!scene.intersect(&down(0.75, 0.75)).is_hit());
    assert!(!scene.intersect(&down(1.5, 0.0)).is_hit()); // along the collinear one
    let only_degenerate = single(Blas::build(&pos, &[[0, 1, 3], [2, 2, 2]]));
    assert!(!only_degenerate.intersect(&down(0.5, 0.0)).is_hit());
    assert!(!only_degenerate.occluded(&down(0.5, 0.0)));
}

#[test]
fn identical_boxes_build_and_answer() {
    // 1000 copies of one triangle in one BLAS, and 1000 identical instances.
    let pos = vec![Vec3::ZERO, Vec3::X, Vec3::Y];
    let tris = vec![[0u32, 1, 2]; 1000];
    let scene = single(Blas::build(&pos, &tris));
    let h = scene.intersect(&down(0.2, 0.2));
    assert!(h.is_hit() && (h.t - 5.0).abs() < 1e-6 && h.prim < 1000);
    let inst = vec![Instance::new(&Affine3A::IDENTITY, 0).unwrap(); 1000];
    let scene = TwoLevelBvh::build(vec![Blas::build(&pos, &tris[..1])], inst, vec![]);
    let h = scene.intersect(&down(0.2, 0.2));
    assert!(h.is_hit() && (h.t - 5.0).abs() < 1e-6 && h.instance < 1000 && h.prim == 0);
    assert!(scene.occluded(&down(0.2, 0.2)));
    assert!(!scene.intersect(&down(0.8, 0.8)).is_hit());
}

#[test]
fn instance_new_rejects_bad_transforms() {
    let nan = Affine3A::from_translation(Vec3::new(f32::NAN, 0.0, 0.0));
    assert_eq!(Instance::new(&nan, 0), Err(AccelError::NonFinite));
    let inf = Affine3A::from_scale(Vec3::new(1.0, f32::INFINITY, 1.0));
    assert_eq!(Instance::new(&inf, 0), Err(AccelError::NonFinite));
    let flat = Affine3A::from_scale(Vec3::new(1.0, 0.0, 1.0));
    assert!(matches!(
        Instance::new(&flat, 0),
        Err(AccelError::Singular { .. })
    ));
    // Dependent columns at a large scale.
    let dep = Affine3A::from_cols(
        Vec3A::new(1e3, 0.0, 0.0),
        Vec3A::new(0.0, 1e3, 0.0),
        Vec3A::new(1e3, 1e3, 0.0),
        Vec3A::ZERO,
    );
    assert!(matches!(
        Instance::new(&dep, 0),
        Err(AccelError::Singular { .. })
    ));
    // Tiny but well-conditioned is fine.
    let tiny = Affine3A::from_scale(Vec3::splat(1e-3));
    let i = Instance::new(&tiny, 3).unwrap();
    assert_eq!(i.blas(), 3);
    let back = i.world_from_instance();
    assert!((back.matrix3.x_axis.x - 1e-3).abs() < 1e-9);
}

#[test]
fn memory_report_counts() {
    let pos = vec![Vec3::ZERO, Vec3::X, Vec3::Y];
    let blas = vec![Blas::build(&pos, &[[0, 1, 2], [0, 2, 1]])];
    let inst: Vec<Instance> = (0..10)
        .map(|i| Instance::new(&Affine3A::from_translation(Vec3::X * i as f32 * 2.0), 0).unwrap())
        .collect();
    let scene = TwoLevelBvh::build(blas, inst, vec![]);
    let m = scene.memory();
    assert_eq!(m.instances, 10);
    // 48-byte rows + u16 BLAS index, and the record order's two maps
    // (instance to record and back) of 4 bytes each.
    assert_eq!(m.instance_bytes, 580);
    // Every instance comes back as given, whatever record holds it.
    for i in 0..10 {
        let want = Affine3A::from_translation(Vec3::X * i as f32 * 2.0);
        let got = scene.instance(i).world_from_instance();
        assert!((Vec3::from(got.translation) - Vec3::from(want.translation)).length() < 1e-5);
        assert_eq!(scene.instance(i).blas(), 0);
    }
    assert_eq!(m.unique_triangles, 2);
    assert_eq!(m.effective_triangles, 20);
    assert!(m.tlas_bytes > 0 && m.blas_node_bytes > 0 && m.blas_triangle_bytes > 0);
    let b = scene.bounds();
    // Instance boxes are padded by at most 3e-5 of their coordinates.
    assert!(
        (b.max.x - 19.0).abs() < 19.0 * 1e-4 && b.min.x.abs() < 1e-4,
        "{b:?}"
    );
    assert!(
        b.max.x >= 19.0 && b.min.x <= 0.0,
        "padding only grows the box: {b:?}"
    );
}

#[test]
fn builds_and_hits_are_deterministic() {
    // Enough instances for obvhs's PLOC to go parallel.
    let tree = sylva::bench::forest::tree(3, 600);
    let build = || {
        let blas = vec![Blas::build(&tree.positions, &tree.triangles)];
        TwoLevelBvh::build(
            blas,
            sylva::bench::forest::instances(9, 20_000, 300.0, 1),
            vec![],
        )
    };
    let (a, b) = (build(), build());
    assert_eq!(a.memory(), b.memory());
    let eye = Vec3::new(150.0, 1.7, 150.0);
    let rays = sylva::bench::forest::camera_rays(64, 32, eye, eye + Vec3::X, 60.0);
    let mut hits = 0;
    for r in &rays {
        let (ha, hb) = (a.intersect(r), b.intersect(r));
        assert_eq!(
            (ha.t.to_bits(), ha.instance, ha.prim),
            (hb.t.to_bits(), hb.instance, hb.prim)
        );
        hits += ha.is_hit() as usize;
    }
    assert!(hits > 100, "{hits} hits");
}

#[test]
fn traversal_counts_follow_the_work_done() {
    // Unit quads at z = 0; one scene with one, one with two 10 apart.
    let pos = [
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
    ];
    let blas = Blas::build(&pos, &[[0, 1, 2], [0, 2, 3]]);
    let at =
        |x: f32| Instance::new(&Affine3A::from_translation(Vec3::new(x, 0.0, 0.0)), 0).unwrap();
    let one = TwoLevelBvh::build(vec![blas.clone()], vec![at(10.0)], vec![]);
    let two = TwoLevelBvh::build(vec![blas], vec![at(0.0), at(10.0)], vec![]);
    let ray = |x: f32| {
        Ray::new(
            Vec3A::new(x, 0.5, 5.0),
            Vec3A::new(0.0, 0.0, -1.0),
            0.0,
            f32::INFINITY,
        )
    };
    // A hit: the same answer as the plain path, one instance entered, its
    // BLAS root and at least one triangle block tested.
    let mut c = sylva::accel::TraversalCounts::default();
    let hit = one.intersect_counted(&ray(10.5), &mut c);
    assert_eq!(hit, one.intersect(&ray(10.5)));
    assert!(hit.is_hit() && (hit.t - 5.0).abs() < 1e-5);
    assert_eq!((c.rays, c.instances), (1, 1), "{c:?}");
    assert!(
        c.tlas_nodes >= 1 && c.blas_nodes >= 1 && c.tri4 >= 1,
        "{c:?}"
    );
    // Beside the quad: the TLAS box test rejects it, nothing else is done.
    let mut m = sylva::accel::TraversalCounts::default();
    assert!(!one.intersect_counted(&ray(20.0), &mut m).is_hit());
    assert_eq!(
        (m.rays, m.instances, m.blas_nodes, m.tri4),
        (1, 0, 0, 0),
        "{m:?}"
    );
    // Between two quads that may share a TLAS leaf: whatever is entered is
    // rejected at its BLAS root, and no triangle is tested.
    let mut b = sylva::accel::TraversalCounts::default();
    assert!(!two.intersect_counted(&ray(5.0), &mut b).is_hit());
    assert!(b.instances <= 2 && b.blas_nodes == b.instances, "{b:?}");
    assert_eq!((b.blas_no_child, b.tri4), (b.instances, 0), "{b:?}");
    // Counts add up over rays.
    c.add(&m);
    assert_eq!(c.rays, 2);
    assert_eq!(c.per_ray()[3], 0.5);
}

#[test]
fn tlas_qualities_give_the_same_hits() {
    use sylva::accel::{SAH_MIN_INSTANCES, TlasOptions, TlasQuality};
    // Fast and Balanced build with SAH at every size (Fast on a smaller
    // sample), High with PLOC up to the threshold.
    let fast = TlasOptions::with_quality(TlasQuality::Fast);
    assert_eq!((fast.sah_above, TlasOptions::default().sah_above), (0, 0));
    assert!(fast.sah_sample < TlasOptions::default().sah_sample);
    assert_eq!(
        TlasOptions::with_quality(TlasQuality::High).sah_above,
        SAH_MIN_INSTANCES
    );
    assert_eq!(TlasQuality::from_name("high"), Some(TlasQuality::High));
    assert_eq!(TlasQuality::from_name("best"), None);
    // Three builds of one instance set (PLOC; SAH binning every instance;
    // SAH binning samples of 16 to 32): different trees, the same answers.
    let mut rng = Pcg64Mcg::seed_from_u64(9);
    let meshes: Vec<_> = (0..2)
        .map(|i| random_mesh(&mut rng, 150 + 100 * i, 0.15))
        .collect();
    let blas: Vec<Blas> = meshes.iter().map(|(p, t)| Blas::build(p, t)).collect();
    let instances: Vec<Instance> = (0..400)
        .map(|i| Instance::new(&random_affine(&mut rng, 6.0), (i % 2) as u32).unwrap())
        .collect();
    let sampled = TlasOptions {
        sah_sample: 16,
        ..fast
    };
    let scenes: Vec<TwoLevelBvh> = [
        TlasOptions::with_quality(TlasQuality::High),
        TlasOptions::default(),
        sampled,
    ]
    .into_iter()
    .map(|o| TwoLevelBvh::build_with(blas.clone(), instances.clone(), vec![], o))
    .collect();
    let mut hits = 0;
    for _ in 0..2000 {
        let ray = random_ray(&mut rng, 6.0);
        let a = scenes[0].intersect(&ray);
        hits += a.is_hit() as usize;
        for s in &scenes[1..] {
            let b = s.intersect(&ray);
            assert_eq!(a.is_hit(), b.is_hit(), "{a:?} vs {b:?}");
            if a.is_hit() {
                assert!((a.t - b.t).abs() <= 1e-5 * a.t.max(1.0), "{a:?} vs {b:?}");
            }
            assert_eq!(s.occluded(&ray), a.is_hit());
        }
    }
    assert!(hits > 300, "only {hits} hits");
}

/// Packets of camera rays (one pixel's samples: one origin, jittered
/// directions), of rays in random directions from scattered origins, and
/// part-filled packets find the closest hits single rays find: the same
/// instance, triangle and t (bit for bit but for exact ties between
/// triangles, where t must still agree), with a ground quad in the way.
#[test]
fn packets_match_single_rays() {
    use sylva::accel::PACKET;
    let trees = [
        sylva::bench::forest::tree(1, 900),
        sylva::bench::forest::tree(2, 1500),
    ];
    let blas = trees
        .iter()
        .map(|t| Blas::build(&t.positions, &t.triangles))
        .collect();
    let ground = Analytic::Quad {
        origin: Vec3::ZERO,
        edge_u: Vec3::new(0.0, 0.0, 200.0),
        edge_v: Vec3::new(200.0, 0.0, 0.0),
    };
    let scene = TwoLevelBvh::build(
        blas,
        sylva::bench::forest::instances(5, 4000, 200.0, 2),
        vec![ground],
    );
    let mut rng = Pcg64Mcg::seed_from_u64(17);
    let (mut checked, mut hits, mut ties) = (0, 0, 0);
    for p in 0..600 {
        let n = [PACKET, PACKET, PACKET, 1, 5, PACKET - 1][p % 6];
        let eye = Vec3A::new(
            rng.random_range(20.0..180.0),
            rng.random_range(1.0..25.0),
            rng.random_range(20.0..180.0),
        );
        let centre = random_dir(&mut rng);
        let rays: Vec<Ray> = (0..n)
            .map(|_| {
                if p % 3 == 2 {
                    // Incoherent: every ray its own origin and direction.
                    let o = Vec3A::new(
                        rng.random_range(0.0..200.0),
                        rng.random_range(0.5..20.0),
                        rng.random_range(0.0..200.0),
                    );
                    Ray::new(
                        o,
                        random_dir(&mut rng) * rng.random_range(0.5..2.0),
                        0.0,
                        f32::INFINITY,
                    )
                } else {
                    let d = centre + random_dir(&mut rng) * 0.002;
                    Ray::new(eye, d, 0.0, f32::INFINITY)
                }
            })
            .collect();
        let mut packet = vec![Hit::none(0.0); n];
        scene.intersect_packet(&rays, &mut packet);
        for (r, got) in rays.iter().zip(&packet) {
            let want = scene.intersect(r);
            assert_eq!(
                got.is_hit(),
                want.is_hit(),
                "packet {p}: {got:?} against {want:?}"
            );
            if (got.instance, got.prim) == (want.instance, want.prim) {
                assert_eq!(
                    (got.t.to_bits(), got.u.to_bits(), got.v.to_bits()),
                    (want.t.to_bits(), want.u.to_bits(), want.v.to_bits()),
                    "packet {p}"
                );
            } else {
                ties += 1;
                assert!(
                    (got.t - want.t).abs() <= 1e-6 * want.t.abs(),
                    "packet {p}: {got:?} against {want:?}"
                );
            }
            hits += want.is_hit() as usize;
            checked += 1;
        }
    }
    assert!(
        hits > checked / 4 && ties * 1000 <= checked,
        "{hits} hits, {ties} ties of {checked}"
    );
    #[cfg(target_arch = "x86_64")]
    assert_eq!(
        scene.packets(),
        is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"),
        "packets are traced together wherever AVX2 and FMA are"
    );
}
