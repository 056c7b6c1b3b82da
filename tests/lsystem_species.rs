//! The species of ABOP chapters 3 and 5 in `ecosystems/plants/`: module,
//! leaf and flower counts after n steps against the counts derived by hand
//! from each grammar's productions, and the grass blade's triangles and
//! curvature.

use std::path::PathBuf;
use sylva::lsystem::{Detail, LSystem, ModuleString};

fn grammar(name: &str) -> LSystem {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("ecosystems/plants")
        .join(name);
    LSystem::parse_file(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// Modules named `name` in `s`.
fn count(s: &ModuleString, name: &str) -> usize {
    s.iter().filter(|(n, _)| *n == name).count()
}

/// Fig. 5.11 (opposite leaflets, D = 4). Let Z(k) be the apices with d = 0
/// after k steps: each fires at step k + 1, keeping its A(0) and adding two
/// A(D) that reach d = 0 D steps later, so Z(k) = Z(k-1) + 2 Z(k-1-D),
/// Z(0) = 1: 1, 1, 1, 1, 1, 3, 5, 7, 9, 11, 17, 27, 41, 59, 81, 115, 169,
/// 251, 369, 531, 761 for k = 0..20. After n steps the apices are Z(n) plus
/// the 2 Z(n-j) laterals still waiting (j = 1..D): 761 + 2 (531 + 369 +
/// 251 + 169) = 3401; the internodes 2 sum Z(k<n) = 3400 (one fewer, as in
/// any binary-branched tree); the modules 4 (axiom) + 10 per firing =
/// 17,004.
/// At the book's n = 30 the same recurrence gives 140,145 apices.
#[test]
fn compound_leaf_fig_5_11_counts() {
    let l = grammar("abop_fig_5_11_compound_leaf.lsys");
    let s = l.derive(None, 0).unwrap();
    assert_eq!(
        (count(&s, "A"), count(&s, "I"), s.len()),
        (3401, 3400, 17004)
    );
    let s30 = l.derive(Some(30), 0).unwrap();
    assert_eq!((count(&s30, "A"), count(&s30, "I")), (140145, 140144));
    // The homomorphism draws a leaflet at every apex.
    let (_, stats) = l.mesh(&s, &Detail::full()).unwrap();
    assert_eq!((stats.leaves, stats.flowers), (3401, 0));
    // The first step is the book's production.
    let s1 = l.derive(Some(1), 0).unwrap().to_string();
    assert!(s1.ends_with("I(1)[+A(4)][-A(4)]I(1)A(0)"), "{s1}");
}

/// Fig. 5.12a (alternating, D = 1): one lateral a firing, so Z(k) =
/// Z(k-1) + Z(k-2), the Fibonacci numbers 1, 1, 2, 3, .., Z(14) = 610.
/// Apices after 14 steps: 610 + 377 = 987; internodes 2 (1 + 1 + .. +
/// 377) = 1972; modules 4 + 6 per firing (A -> I[+A]IB) = 5920. At the
/// book's n = 20: 17,711 apices.
#[test]
fn compound_leaf_fig_5_12_counts() {
    let l = grammar("abop_fig_5_12_compound_leaf.lsys");
    let s = l.derive(None, 0).unwrap();
    let apices = count(&s, "A") + count(&s, "B");
    assert_eq!((apices, count(&s, "I"), s.len()), (987, 1972, 5920));
    let s20 = l.derive(Some(20), 0).unwrap();
    assert_eq!(count(&s20, "A") + count(&s20, "B"), 17711);
    let (_, stats) = l.mesh(&s, &Detail::full()).unwrap();
    assert_eq!(stats.leaves, 987);
}

/// Fig. 3.14, Lychnis coronaria: the axiom fires at step 1, an apex made at
/// step k fires at k + 4 (A(4)) and k + 8 (A(0)), so the firings at steps
/// 1, 5, 9, .., 29 are 1, 1, 2, 3, 5, 8, 13, 21 (f(n) = f(n-4) + f(n-8))
/// and each adds one flower K and two leaves L: 1, 2, 4, 7, 12, 20, 33, 54
/// flowers. Drawn, each flower or bud is five petal surfaces.
#[test]
fn lychnis_flowers_follow_the_fibonacci_firings() {
    let l = grammar("abop_fig_3_14_lychnis.lsys");
    let mut flowers = Vec::new();
    l.derive_each(Some(29), 0, |step, s| {
        if step % 4 == 1 {
            assert_eq!(count(s, "L"), 2 * count(s, "K"), "step {step}");
            flowers.push(count(s, "K"));
        }
    })
    .unwrap();
    assert_eq!(flowers, [1, 2, 4, 7, 12, 20, 33, 54]);
    let s = l.derive(None, 0).unwrap();
    assert_eq!((count(&s, "K"), count(&s, "L")), (54, 108));
    // Every axis ends in a flower: apices still waiting are those made at
    // steps 25 (A(0), 13 of them) and 29 (21 A(0) and 21 A(4)).
    assert_eq!(count(&s, "A"), 13 + 2 * 21);
    let (_, stats) = l.mesh(&s, &Detail::full()).unwrap();
    assert_eq!((stats.leaves, stats.flowers), (108, 5 * 54));
}

/// The lilac: a thyrse of N = 7 levels holds 2 sum_k (6k + 1) + 1 = 351
/// florets (a raceme of k nodes: two three-floret cymes a node and one at
/// its tip), the shoot two thyrses; four lobe polygons a floret and three
/// pairs of leaves, whatever the seed.
#[test]
fn lilac_florets_and_lobes() {
    let l = grammar("syringa_lilac.lsys");
    for seed in 0..3 {
        let s = l.derive(None, seed).unwrap();
        assert_eq!(count(&s, "Floret"), 702, "seed {seed}");
        let (mesh, stats) = l.mesh(&s, &Detail::full()).unwrap();
        assert_eq!((stats.flowers, stats.leaves), (4 * 702, 8), "seed {seed}");
        // A lobe is a four-vertex polygon: two triangles in the flower slot.
        let petals = mesh.material_slots.iter().filter(|&&m| m == 2).count();
        assert_eq!(petals, 2 * 4 * 702);
    }
}

/// The rose: six canes of nine nodes; a cane carries a leaf at each node,
/// one more at its tip and one on each of the four side shoots (14 leaves),
/// and five flowers (four side shoots and the tip). A leaf is three pairs
/// of leaflets and a terminal one: 6 x 14 x 7 = 588 leaflets and 6 x 5 x 5
/// = 150 petals.
#[test]
fn rose_leaflets_and_petals() {
    let l = grammar("rose.lsys");
    for seed in 0..3 {
        let s = l.derive(None, seed).unwrap();
        assert_eq!(count(&s, "Leaflet"), 588, "seed {seed}");
        assert_eq!(count(&s, "Flower"), 30, "seed {seed}");
        let (_, stats) = l.mesh(&s, &Detail::full()).unwrap();
        assert_eq!((stats.leaves, stats.flowers), (588, 150), "seed {seed}");
    }
}

/// The grass blade: 6 segments give 14 outline points (base, six pairs,
/// tip), so 12 triangles, all in the leaf slot, and one level of detail;
/// it bends
/// (the tip droops below its length) and tapers.
#[test]
fn grass_blade_is_a_curved_tapering_ribbon_of_twelve_triangles() {
    let l = grammar("grass_blade.lsys");
    let s = l.derive(None, 0).unwrap();
    let (mesh, stats) = l.mesh(&s, &Detail::full()).unwrap();
    assert_eq!((mesh.triangles.len(), stats.leaves), (12, 1));
    assert!(mesh.material_slots.iter().all(|&m| m == 1));
    // Too small to thin: a species of it keeps the one level.
    let chain = sylva::lod::LodChain::from_lsystem(&l, &s, 6).unwrap();
    assert_eq!(chain.triangle_counts(), [12]);
    let (mesh, _) = l.mesh(&s, &Detail::full()).unwrap();
    // `f` and `.` record each side point twice: the outline is the
    // positions with repeats dropped.
    let mut p = mesh.positions.clone();
    p.dedup_by(|a, b| a.distance(*b) < 1e-7);
    let tip = p
        .iter()
        .copied()
        .max_by(|a, b| a.length().total_cmp(&b.length()))
        .unwrap();
    // Arc length 0.45 + 0.045 along the blade; bent, its tip is well below
    // that and off to the side.
    assert!(tip.y < 0.42 && tip.y > 0.2, "{tip}");
    assert!(tip.z.abs() > 0.15, "{tip}");
    // Width of the outline's first pair against its last pair.
    let w = |i: usize, j: usize| p[i].distance(p[j]);
    let n = p.len();
    assert_eq!(n, 14);
    assert!(w(1, n - 1) > 2.0 * w(6, 8), "{} {}", w(1, n - 1), w(6, 8));
}

/// The new species grow at full detail in bounded time and size: under
/// 200,000 triangles each (a species is grown once per variant and its
/// chain meshes it up to ten times a level), every vertex finite.
#[test]
fn chapter_3_and_5_species_stay_within_their_budget() {
    for name in [
        "abop_fig_3_14_lychnis.lsys",
        "abop_fig_5_11_compound_leaf.lsys",
        "abop_fig_5_12_compound_leaf.lsys",
        "rose.lsys",
        "syringa_lilac.lsys",
        "grass_blade.lsys",
    ] {
        let (mesh, stats) = grammar(name).grow(None, 1, &Detail::full()).unwrap();
        assert!(stats.triangles < 200_000, "{name}: {stats:?}");
        assert!(mesh.positions.iter().all(|p| p.is_finite()), "{name}");
        assert!(mesh.normals.iter().all(|n| n.is_finite()), "{name}");
    }
}
