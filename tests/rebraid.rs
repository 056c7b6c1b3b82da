//! Partial re-braiding: a TLAS whose leaves reference parts of instances
//! answers every query as the plain TLAS does and as brute force over every
//! instance's triangles does, and keeps to its reference budget.

use glam::{Affine3A, DVec3, Quat, Vec3, Vec3A};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use sylva::accel::{Blas, Hit, Instance, Ray, TlasOptions, TwoLevelBvh};
use sylva::bench::forest;
use sylva::bench::forest::Mesh;

/// Möller-Trumbore in f64: the hit distance, if any.
fn mt64(o: DVec3, d: DVec3, p: [DVec3; 3]) -> Option<f64> {
    let (e1, e2) = (p[1] - p[0], p[2] - p[0]);
    let q = d.cross(e2);
    let det = e1.dot(q);
    if det.abs() < 1e-14 {
        return None;
    }
    let s = o - p[0];
    let u = s.dot(q) / det;
    let r = s.cross(e1);
    let v = d.dot(r) / det;
    let t = e2.dot(r) / det;
    (u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 0.0).then_some(t)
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

/// A dense stand of two tree meshes: rotated about every axis, scaled
/// unevenly, overlapping, so that opening them pays.
fn stand(rng: &mut Pcg64Mcg, n: usize) -> (Vec<Mesh>, Vec<Affine3A>) {
    let trees = vec![forest::tree(1, 700), forest::tree(2, 1200)];
    let side = (n as f32).sqrt() * 2.5;
    let places = (0..n)
        .map(|_| {
            let tilt = Quat::from_axis_angle(random_dir(rng).into(), rng.random_range(0.0..0.6));
            let yaw = Quat::from_rotation_y(rng.random_range(0.0..std::f32::consts::TAU));
            let scale = Vec3::new(
                rng.random_range(0.6..1.6),
                rng.random_range(0.6..1.4),
                rng.random_range(0.6..1.6),
            );
            let at = Vec3::new(
                rng.random_range(0.0..side),
                0.0,
                rng.random_range(0.0..side),
            );
            Affine3A::from_translation(at)
                * Affine3A::from_quat(tilt * yaw)
                * Affine3A::from_scale(scale)
        })
        .collect();
    (trees, places)
}

fn build(trees: &[Mesh], places: &[Affine3A], options: TlasOptions) -> TwoLevelBvh {
    let blas = trees
        .iter()
        .map(|t| Blas::build(&t.positions, &t.triangles))
        .collect();
    let instances = places
        .iter()
        .enumerate()
        .map(|(i, m)| Instance::new(m, (i % trees.len()) as u32).unwrap())
        .collect();
    TwoLevelBvh::build_with(blas, instances, vec![], options)
}

fn rebraided(budget: usize, gain: f32) -> TlasOptions {
    TlasOptions {
        rebraid: budget,
        rebraid_gain: gain,
        ..TlasOptions::default()
    }
}

/// Rays through the stand: from above the canopy down through it, and
/// level ones at crown height, as the camera and the sun's shadow rays go.
fn stand_ray(rng: &mut Pcg64Mcg, side: f32) -> Ray {
    let o = Vec3A::new(
        rng.random_range(-5.0..side + 5.0),
        rng.random_range(0.5..16.0),
        rng.random_range(-5.0..side + 5.0),
    );
    let mut d = random_dir(rng);
    if rng.random_range(0..2) == 0 {
        d.y *= 0.1;
    }
    Ray::new(o, d * rng.random_range(0.5..2.0), 0.0, f32::INFINITY)
}

#[test]
fn rebraided_tlas_answers_as_the_plain_tlas_does() {
    let mut rng = Pcg64Mcg::seed_from_u64(23);
    let (trees, places) = stand(&mut rng, 600);
    let side = (600f32).sqrt() * 2.5;
    let plain = build(&trees, &places, TlasOptions::default());
    assert_eq!(plain.reference_count(), places.len());
    let braided: Vec<TwoLevelBvh> = [(2, 1.5), (4, 100.0), (8, 100.0)]
        .into_iter()
        .map(|(b, g)| build(&trees, &places, rebraided(b, g)))
        .collect();
    // Something was opened: the test is about references, not instances.
    for s in &braided {
        assert!(s.reference_count() > places.len());
    }
    let (mut hits, mut ties) = (0, 0);
    for _ in 0..4000 {
        let ray = stand_ray(&mut rng, side);
        let want = plain.intersect(&ray);
        hits += want.is_hit() as usize;
        for s in &braided {
            let got = s.intersect(&ray);
            assert_eq!(got.is_hit(), want.is_hit(), "{got:?} against {want:?}");
            // The same triangles, the same ray transform: the same bits,
            // but for exact ties between triangles, found in another order.
            assert_eq!(
                got.t.to_bits(),
                want.t.to_bits(),
                "{got:?} against {want:?}"
            );
            if (got.instance, got.prim) != (want.instance, want.prim) {
                ties += 1;
            }
            assert_eq!(s.occluded(&ray), want.is_hit());
        }
    }
    assert!(hits > 1500, "only {hits} of 4000 rays hit");
    assert!(ties < 10, "{ties} differing triangles at equal t");
}

#[test]
fn rebraided_tlas_matches_brute_force() {
    let mut rng = Pcg64Mcg::seed_from_u64(5);
    let (trees, places) = stand(&mut rng, 60);
    let side = (60f32).sqrt() * 2.5;
    let scene = build(&trees, &places, rebraided(4, 100.0));
    assert!(scene.reference_count() > 2 * places.len());
    // Every instance's triangles in world space, in f64.
    let world: Vec<Vec<[DVec3; 3]>> = places
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let t = &trees[i % trees.len()];
            t.triangles
                .iter()
                .map(|tri| tri.map(|v| m.transform_point3(t.positions[v as usize]).as_dvec3()))
                .collect()
        })
        .collect();
    let (mut hits, mut close) = (0, 0);
    for _ in 0..600 {
        let ray = stand_ray(&mut rng, side);
        let (o, d) = (
            Vec3::from(ray.origin).as_dvec3(),
            Vec3::from(ray.direction).as_dvec3(),
        );
        let best = world
            .iter()
            .flatten()
            .filter_map(|&p| mt64(o, d, p))
            .fold(f64::INFINITY, f64::min);
        let got = scene.intersect(&ray);
        if best.is_finite() {
            hits += 1;
        }
        // Grazing rays through shared edges may go either way in f32.
        if got.is_hit() == best.is_finite()
            && (!got.is_hit() || (got.t as f64 - best).abs() <= 1e-4 * best.max(1.0))
        {
            close += 1;
        }
    }
    assert!(hits > 150, "only {hits} of 600 rays hit");
    assert!(close >= 597, "{close} of 600 rays agree with brute force");
}

#[test]
fn packets_through_a_rebraided_tlas_find_what_single_rays_find() {
    let mut rng = Pcg64Mcg::seed_from_u64(8);
    let (trees, places) = stand(&mut rng, 400);
    let side = (400f32).sqrt() * 2.5;
    let scene = build(&trees, &places, rebraided(4, 100.0));
    assert!(scene.reference_count() > places.len());
    let n = sylva::accel::PACKET;
    let mut hits = 0;
    for _ in 0..300 {
        let eye = stand_ray(&mut rng, side).origin;
        let centre = random_dir(&mut rng);
        let rays: Vec<Ray> = (0..n)
            .map(|_| {
                let d = centre + random_dir(&mut rng) * 0.01;
                Ray::new(eye, d, 0.0, f32::INFINITY)
            })
            .collect();
        let mut got = vec![Hit::none(f32::INFINITY); n];
        scene.intersect_packet(&rays, &mut got);
        for (r, g) in rays.iter().zip(&got) {
            let want = scene.intersect(r);
            assert_eq!(g.is_hit(), want.is_hit());
            hits += want.is_hit() as usize;
            if want.is_hit() {
                assert_eq!(g.t.to_bits(), want.t.to_bits(), "{g:?} against {want:?}");
            }
        }
    }
    assert!(hits > 300, "only {hits} hits");
}

#[test]
fn the_reference_budget_is_kept() {
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let (trees, places) = stand(&mut rng, 500);
    for budget in [1, 2, 3, 4, 8, 20] {
        let s = build(&trees, &places, rebraided(budget, 100.0));
        let most = budget.clamp(1, 8) * places.len();
        assert!(
            s.reference_count() <= most,
            "budget {budget}: {}",
            s.reference_count()
        );
        // With a gain that always opens, every instance takes all its
        // budget (the trees' roots have more children than 2).
        if budget == 2 {
            assert_eq!(s.reference_count(), most);
        }
        // Memory counts the starts with the references.
        let m = s.memory();
        assert!(m.tlas_bytes >= s.reference_count() * 4);
    }
    // An instance is opened only where its parts are smaller than its box.
    let never = build(&trees, &places, rebraided(8, 0.0));
    assert_eq!(never.reference_count(), places.len());
}

/// Leaves of one instance, named by the leaf reference itself (the default
/// layout), answer as leaves of up to three instances through the slot
/// array do, closest and any hit, re-braided or not; an instance that can
/// never be hit (no such BLAS) is left out of both and of their reference
/// counts.
#[test]
fn one_instance_leaves_answer_as_slot_array_leaves_do() {
    let mut rng = Pcg64Mcg::seed_from_u64(31);
    let (trees, places) = stand(&mut rng, 400);
    let side = (400f32).sqrt() * 2.5;
    let with = |leaf: u32, rebraid: usize| {
        let base = rebraided(rebraid, 100.0);
        let options = TlasOptions {
            build: obvhs::BvhBuildParams {
                max_prims_per_leaf: leaf,
                ..base.build
            },
            ..base
        };
        let blas = trees
            .iter()
            .map(|t| Blas::build(&t.positions, &t.triangles))
            .collect();
        let mut instances: Vec<Instance> = places
            .iter()
            .enumerate()
            .map(|(i, m)| Instance::new(m, (i % trees.len()) as u32).unwrap())
            .collect();
        instances.insert(7, Instance::new(&places[7], 99).unwrap());
        TwoLevelBvh::build_with(blas, instances, vec![], options)
    };
    let direct = with(1, 1);
    let slots = with(3, 1);
    assert_eq!(direct.reference_count(), places.len());
    assert_eq!(slots.reference_count(), places.len());
    assert_eq!(direct.skipped_instances(), 1);
    let (direct2, slots2) = (with(1, 2), with(3, 2));
    assert_eq!(direct2.reference_count(), 2 * places.len());
    assert_eq!(slots2.reference_count(), 2 * places.len());
    let mut hits = 0;
    for _ in 0..3000 {
        let ray = stand_ray(&mut rng, side);
        let want = slots.intersect(&ray);
        hits += want.is_hit() as usize;
        for s in [&direct, &direct2, &slots2] {
            let got = s.intersect(&ray);
            assert_eq!(got.is_hit(), want.is_hit(), "{got:?} against {want:?}");
            if want.is_hit() {
                assert_eq!(
                    got.t.to_bits(),
                    want.t.to_bits(),
                    "{got:?} against {want:?}"
                );
                assert_eq!(got.instance, want.instance, "{got:?} against {want:?}");
            }
            assert_eq!(s.occluded(&ray), want.is_hit());
        }
    }
    assert!(hits > 1000, "only {hits} hits");
}
