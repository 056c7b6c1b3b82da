//! L-systems: ABOP's worked examples reproduced exactly, the turtle, the
//! generalized cylinders, the species library and bad input.

use glam::Vec3;
use std::collections::{HashMap, HashSet};
use sylva::lsystem::{Detail, Error, LSystem, turtle};

fn parse(text: &str) -> LSystem {
    match LSystem::parse_str(text, "test.lsys") {
        Ok(l) => l,
        Err(e) => panic!("{e}"),
    }
}

fn strings(l: &LSystem, steps: u32, seed: u64) -> Vec<String> {
    let mut out = Vec::new();
    l.derive_each(Some(steps), seed, |_, s| out.push(s.to_string()))
        .unwrap();
    out
}

#[test]
fn algae_strings_and_fibonacci_lengths() {
    // ABOP section 1.2: Lindenmayer's original system.
    let l = parse("Axiom: A\nproduction:\nA --> AB\nB --> A\nendlsystem\n");
    let s = strings(&l, 5, 0);
    assert_eq!(s, ["A", "AB", "ABA", "ABAAB", "ABAABABA", "ABAABABAABAAB"]);
    let mut fib = (1usize, 2usize);
    let mut len = Vec::new();
    l.derive_each(Some(25), 0, |_, s| len.push(s.len()))
        .unwrap();
    for n in len {
        assert_eq!(n, fib.0);
        fib = (fib.1, fib.0 + fib.1);
    }
}

#[test]
fn quadratic_koch_island() {
    // ABOP fig. 1.7a: ω = F-F-F-F, F -> F-F+F+FF-F-F+F, δ = 90.
    let l = parse(
        "#define angle 90\nderivation length: 2\nAxiom: F-F-F-F\nproduction:\nF --> F-F+F+FF-F-F+F\nendlsystem\n",
    );
    let s = strings(&l, 3, 0);
    let p = "F-F+F+FF-F-F+F";
    assert_eq!(s[1], [p, p, p, p].join("-"));
    let expected2: String = s[1]
        .chars()
        .map(|c| {
            if c == 'F' {
                p.to_string()
            } else {
                c.to_string()
            }
        })
        .collect();
    assert_eq!(s[2], expected2);
    // F count 4*8^n; signs grow by 6 per rewritten F.
    let (mut f, mut signs) = (4usize, 3usize);
    for (n, st) in s.iter().enumerate() {
        assert_eq!(st.len(), f + signs, "step {n}");
        signs += 6 * f;
        f *= 8;
    }
    // The island is a closed curve: the turtle comes home, having turned
    // right three times (every Koch segment turns by zero in total).
    let lsys_string = l.derive(None, 0).unwrap();
    let fr = turtle::final_frame(&l, &lsys_string).unwrap();
    assert!(fr.position.length() < 1e-3, "{:?}", fr.position);
    assert!(
        (fr.heading - Vec3::NEG_X).length() < 1e-4,
        "{:?}",
        fr.heading
    );
}

#[test]
fn context_sensitive_signal_propagation() {
    // ABOP section 1.8: the signal b travels right through a's.
    let l = parse("Axiom: baaaaaaa\nproduction:\nb < a --> b\nb --> a\nendlsystem\n");
    let s = strings(&l, 8, 0);
    for (n, st) in s.iter().enumerate() {
        let expected: String = (0..8).map(|k| if k == n { 'b' } else { 'a' }).collect();
        assert_eq!(*st, expected, "step {n}");
    }
    // Right context: the signal travels left.
    let l = parse("Axiom: aaaab\nproduction:\na > b --> b\nb --> a\nendlsystem\n");
    assert_eq!(strings(&l, 2, 0), ["aaaab", "aaaba", "aabaa"]);
}

#[test]
fn parametric_example_of_section_1_10() {
    // ABOP eq. 1.7 and fig. 1.32, step by step.
    let l = parse(
        "Axiom: B(2)A(4,4)\nproduction:\n\
         A(x,y) : y <= 3 --> A(x*2,x+y)\n\
         A(x,y) : y > 3 --> B(x)A(x/y,0)\n\
         B(x) : x < 1 --> C\n\
         B(x) : x >= 1 --> B(x-1)\nendlsystem\n",
    );
    let s = strings(&l, 5, 0);
    let last = format!("CB(0)B(8)A({},0)", 8f32 / 7f32);
    assert_eq!(
        s,
        [
            "B(2)A(4,4)",
            "B(1)B(4)A(1,0)",
            "B(0)B(3)A(2,1)",
            "CB(2)A(4,3)",
            "CB(1)A(8,7)",
            last.as_str()
        ]
    );
    assert_eq!(last, "CB(0)B(8)A(1.1428572,0)");
}

#[test]
fn bracket_aware_context_matching() {
    // ABOP section 1.8: BC < S > G[H]M matches S in ABC[DE][SG[HI[JK]L]MNO].
    let l =
        parse("Axiom: ABC[DE][SG[HI[JK]L]MNO]\nproduction:\nBC < S > G[H]M --> X\nendlsystem\n");
    assert_eq!(
        l.derive(Some(1), 0).unwrap().to_string(),
        "ABC[DE][XG[HI[JK]L]MNO]"
    );
    // A context that is not there does not match.
    for p in [
        "DE < S --> X",
        "S > GH --> X",
        "S > G[H]N --> X",
        "CD < S --> X",
    ] {
        let l = parse(&format!(
            "Axiom: ABC[DE][SG[HI[JK]L]MNO]\nproduction:\n{p}\nendlsystem\n"
        ));
        assert_eq!(
            l.derive(Some(1), 0).unwrap().to_string(),
            "ABC[DE][SG[HI[JK]L]MNO]",
            "{p}"
        );
    }
    // The parent is the left context of a branch's first module, and a
    // branch is skipped on the way left.
    let l =
        parse("Axiom: A[B]C[D]\nproduction:\nA < B --> X\nA < C --> Y\nC < D --> Z\nendlsystem\n");
    assert_eq!(l.derive(Some(1), 0).unwrap().to_string(), "A[X]Y[Z]");
    // #ignore makes turtle symbols invisible to context.
    let text = "Axiom: A+-B\nproduction:\nA < B --> X\nendlsystem\n";
    assert_eq!(parse(text).derive(Some(1), 0).unwrap().to_string(), "A+-B");
    let l = parse(&format!("#ignore: + -\n{text}"));
    assert_eq!(l.derive(Some(1), 0).unwrap().to_string(), "A+-X");
}

#[test]
fn context_parameters_are_bound() {
    let l = parse(
        "Axiom: A(1)B(2)C(3)\nproduction:\nA(a) < B(b) > C(c) --> B(a+b*10+c*100)\nendlsystem\n",
    );
    assert_eq!(l.derive(Some(1), 0).unwrap().to_string(), "A(1)B(321)C(3)");
}

#[test]
fn stochastic_frequencies_match_probabilities() {
    let l =
        parse("Axiom: F\nproduction:\nF --> A : 0.2\nF --> B : 0.3\nF --> C : 0.5\nendlsystem\n");
    let probs = [0.2, 0.3, 0.5];
    let n = 20_000;
    let mut counts = [0usize; 3];
    for seed in 0..n {
        match l.derive(Some(1), seed).unwrap().to_string().as_str() {
            "A" => counts[0] += 1,
            "B" => counts[1] += 1,
            "C" => counts[2] += 1,
            other => panic!("{other}"),
        }
    }
    let chi2_of = |counts: &[usize; 3]| -> f64 {
        counts
            .iter()
            .zip(probs)
            .map(|(&c, p)| {
                let e = p * n as f64;
                (c as f64 - e).powi(2) / e
            })
            .sum()
    };
    let chi2 = chi2_of(&counts);
    // 2 degrees of freedom: P(chi2 > 18.4) = 1e-4.
    assert!(chi2 < 18.4, "{counts:?} chi2 {chi2}");
    // Within one string too: 20,000 F rewritten in one derivation draw
    // their successors independently (a shared draw per string would give
    // all A, all B or all C); the same seed gives the same string, another
    // seed another.
    let l2 = parse(&format!(
        "Axiom: {}\nproduction:\nG --> FFFFFFFFFF\nF --> A : 0.2\nF --> B : 0.3\nF --> C : 0.5\nendlsystem\n",
        "G".repeat(2000)
    ));
    let one = l2.derive(Some(2), 7).unwrap().to_string();
    assert_eq!(one.len() as u64, n);
    let mut counts = [0usize; 3];
    for ch in one.chars() {
        counts[(ch as u8 - b'A') as usize] += 1;
    }
    let chi2 = chi2_of(&counts);
    assert!(chi2 < 18.4, "one string: {counts:?} chi2 {chi2}");
    assert_eq!(one, l2.derive(Some(2), 7).unwrap().to_string());
    assert_ne!(one, l2.derive(Some(2), 8).unwrap().to_string());
}

#[test]
fn derivation_is_the_same_on_any_number_of_threads() {
    // Big enough to take the parallel path (over 2^17 modules).
    let l = parse(
        "#define angle 25\nAxiom: X\nproduction:\n\
         X --> F[+X][-X]FX : 0.5\nX --> F[&X]F[^X]X : 0.5\nF --> FF\n\
         endlsystem\n",
    );
    // Explicit pools: the default one may have a single thread.
    let on = |threads: usize, f: &(dyn Fn() -> sylva::lsystem::ModuleString + Sync)| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(f)
    };
    let many = on(4, &|| l.derive(Some(10), 42).unwrap());
    assert!(many.len() > 1 << 17, "{}", many.len());
    assert_eq!(many, on(1, &|| l.derive(Some(10), 42).unwrap()));
    assert_ne!(many, l.derive(Some(10), 43).unwrap());
    let p =
        parse("Axiom: A(0)\nproduction:\nA(x) --> A(x+uniform(0,1))A(normal(0,1))\nendlsystem\n");
    let a = on(4, &|| p.derive(Some(18), 5).unwrap());
    assert_eq!(a, on(1, &|| p.derive(Some(18), 5).unwrap()));
}

#[test]
fn cut_removes_the_rest_of_the_branch() {
    let l = parse("Axiom: F[AFF[G]F]F\nproduction:\nA --> %\nendlsystem\n");
    assert_eq!(l.derive(Some(1), 0).unwrap().to_string(), "F[]F");
}

#[test]
fn printing_is_minimal_and_reads_back() {
    let l = parse("Axiom: A(1,0.5)B(-2.25)C\nproduction:\nendlsystem\n");
    let s = l.derive(Some(0), 0).unwrap();
    assert_eq!(s.to_string(), "A(1,0.5)B(-2.25)C");
    assert_eq!(l.parse_modules("A(1,0.5)B(-2.25)C").unwrap(), *l.axiom());
    let l =
        parse("module Apex\nAxiom: Apex(3)A\nproduction:\nApex(x) --> Apex(x+1)F\nendlsystem\n");
    assert_eq!(l.derive(Some(2), 0).unwrap().to_string(), "Apex(5)FFA");
    // Names longer than one character are kept apart where nothing else
    // separates them, and the string reads back.
    let l = parse(
        "module plant flower\nAxiom: A\nproduction:\nA --> F[plant flower]plant(2)flower\nendlsystem\n",
    );
    let s = l.derive(Some(1), 0).unwrap();
    assert_eq!(s.to_string(), "F[plant flower]plant(2)flower");
    assert_eq!(l.parse_modules(&s.to_string()).unwrap(), s);
}

#[test]
fn header_forms_and_comments() {
    let l = parse(
        "/* cpfg comment */\n# comment\n#define N 3\n#define angle 2*10\nderivation length: N\n\
         Axiom: A(N) # trailing\nproductions:\nA(x) : x > 0 -> A(x-1)B\nA(x) : * --> C\nendlsystem\n",
    );
    assert_eq!(l.derivation_length, 3);
    assert_eq!(l.turtle.angle, 20.0);
    assert_eq!(l.derive(None, 0).unwrap().to_string(), "A(0)BBB");
    assert_eq!(l.derive(Some(4), 0).unwrap().to_string(), "CBBB");
}

#[test]
fn interpretation_is_not_part_of_derivation() {
    let l = parse("Axiom: A\nproduction:\nA --> AB\ninterpretation:\nB --> F\nendlsystem\n");
    let s = l.derive(Some(3), 0).unwrap();
    assert_eq!(s.to_string(), "ABBB");
    let mapped = l.interpretation(&s).unwrap().unwrap();
    assert_eq!(mapped.to_string(), "AFFF");
    let fr = turtle::final_frame(&l, &s).unwrap();
    assert!((fr.position - Vec3::new(0.0, 3.0, 0.0)).length() < 1e-6);
}

#[test]
fn turtle_position_and_heading() {
    let at = |text: &str| {
        let l = parse(&format!(
            "#define angle 90\nAxiom: {text}\nproduction:\nendlsystem\n"
        ));
        turtle::final_frame(&l, l.axiom()).unwrap()
    };
    let close = |a: Vec3, b: Vec3| (a - b).length() < 1e-5;
    let f = at("F+F");
    assert!(
        close(f.position, Vec3::new(-1.0, 1.0, 0.0)),
        "{:?}",
        f.position
    );
    assert!(close(f.heading, Vec3::NEG_X), "{:?}", f.heading);
    let f = at("F-F");
    assert!(close(f.position, Vec3::new(1.0, 1.0, 0.0)));
    let f = at("F&F");
    assert!(
        close(f.position, Vec3::new(0.0, 1.0, -1.0)),
        "{:?}",
        f.position
    );
    let f = at("F(2)[+F]F(0.5)");
    assert!(close(f.position, Vec3::new(0.0, 2.5, 0.0)));
    let f = at("F|F");
    assert!(close(f.position, Vec3::ZERO));
    // Roll then turn: / rolls, so + turns about a different axis. The
    // sign pins ABOP's matrix for / as printed, R_H(-delta):
    // L' = L cos(delta) - U sin(delta), so /(90) takes L to -U = -z and
    // + then heads along -z; \ = R_H(delta) the other way. (Swapping
    // / and \ fails here.)
    let f = at("/(90)+F");
    assert!(close(f.position, Vec3::NEG_Z), "{:?}", f.position);
    let f = at("\\(90)+F");
    assert!(close(f.position, Vec3::Z), "{:?}", f.position);
    // $ makes L horizontal after a pitch and a roll.
    let f = at("&(30)/(40)$");
    assert!(f.left.y.abs() < 1e-5, "{:?}", f.left);
    assert!((f.up.dot(f.heading)).abs() < 1e-5);
    // Tropism bends a horizontal branch towards T by e|H x T| per segment.
    let l = parse("#define elasticity 0.1\nAxiom: &(90)F\nproduction:\nendlsystem\n");
    let f = turtle::final_frame(&l, l.axiom()).unwrap();
    assert!(
        (f.heading.angle_between(Vec3::NEG_Z) - 0.1).abs() < 1e-4,
        "{:?}",
        f.heading
    );
    assert!(f.heading.y < 0.0);
}

fn weld(mesh: &sylva::geometry::Mesh) -> Vec<u32> {
    let mut map: HashMap<[i64; 3], u32> = HashMap::new();
    mesh.positions
        .iter()
        .map(|p| {
            let k = [
                (p.x * 1e4).round() as i64,
                (p.y * 1e4).round() as i64,
                (p.z * 1e4).round() as i64,
            ];
            let n = map.len() as u32;
            *map.entry(k).or_insert(n)
        })
        .collect()
}

#[test]
fn straight_branch_is_one_watertight_tube() {
    let l = parse("Axiom: !(0.2)FFF\nproduction:\nendlsystem\n");
    let detail = Detail {
        sides: 8,
        ..Detail::full()
    };
    let (mesh, stats) = turtle::interpret(&l, l.axiom(), &detail).unwrap();
    assert_eq!(stats.branches, 1);
    assert_eq!(stats.segments, 3);
    // Four shared rings of 9 vertices (one seam) and a cap tip.
    assert_eq!(mesh.positions.len(), 4 * 9 + 1);
    assert_eq!(mesh.triangles.len(), 3 * 16 + 8);
    let id = weld(&mesh);
    let mut edges: HashMap<(u32, u32), usize> = HashMap::new();
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (id[t[k] as usize], id[t[(k + 1) % 3] as usize]);
            *edges.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    let open: Vec<_> = edges.iter().filter(|(_, c)| **c != 2).collect();
    // Only the base ring is open: 8 edges used once; nothing used thrice.
    assert_eq!(open.len(), 8, "{open:?}");
    assert!(open.iter().all(|(_, c)| **c == 1));
    // Connected: union-find over welded vertices.
    let mut parent: Vec<u32> = (0..mesh.positions.len() as u32).collect();
    fn find(p: &mut [u32], x: u32) -> u32 {
        let mut x = x;
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    for t in &mesh.triangles {
        for k in 1..3 {
            let (a, b) = (
                find(&mut parent, id[t[0] as usize]),
                find(&mut parent, id[t[k] as usize]),
            );
            parent[a as usize] = b;
        }
    }
    let roots: HashSet<u32> = mesh
        .triangles
        .iter()
        .map(|t| find(&mut parent, id[t[0] as usize]))
        .collect();
    assert_eq!(roots.len(), 1);
    // Radius 0.1, normals unit and outward.
    for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
        assert!(n.is_finite() && (n.length() - 1.0).abs() < 1e-4);
        if p.y < 3.0 - 1e-4 {
            assert!((Vec3::new(p.x, 0.0, p.z).length() - 0.1).abs() < 1e-5);
            assert!(n.dot(Vec3::new(p.x, 0.0, p.z)) > 0.0);
        }
    }
    // Triangles face outwards: their normal agrees with the vertex normals.
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
        let f = (b - a).cross(c - a);
        let n: Vec3 = t.iter().map(|&i| mesh.normals[i as usize]).sum();
        assert!(f.dot(n) > 0.0);
    }
    // UVs: v is arc length over circumference.
    let top = mesh.uvs[3 * 9].y;
    assert!(
        (top - 3.0 / (std::f32::consts::TAU * 0.1)).abs() < 1e-3,
        "{top}"
    );
}

#[test]
fn branches_are_separate_tubes_and_bends_share_rings() {
    let l = parse("#define angle 30\nAxiom: !(0.1)F[+F]F+F\nproduction:\nendlsystem\n");
    let (mesh, stats) = turtle::interpret(&l, l.axiom(), &Detail::full()).unwrap();
    assert_eq!(stats.branches, 2);
    assert_eq!(stats.segments, 4);
    // Main tube: 4 rings (3 segments), branch: 2 rings; 2 caps.
    assert_eq!(mesh.positions.len(), (4 + 2) * 13 + 2);
    // Coarser detail merges the straight joint of the main axis.
    let d = Detail {
        max_merge: 4,
        merge_angle: 10.0,
        ..Detail::full()
    };
    let (m2, s2) = turtle::interpret(&l, l.axiom(), &d).unwrap();
    assert_eq!(s2.segments, 4);
    assert_eq!(m2.positions.len(), (3 + 2) * 13 + 2);
}

#[test]
fn polygons_surfaces_and_materials() {
    let l = parse(
        "#define angle 90\nAxiom: !(0.1)F[{.+f-f-f.}]['(2){.+f-f-f.}][~(leaf,2)][~(petal,1)]\nproduction:\nendlsystem\n",
    );
    let (mesh, stats) = turtle::interpret(&l, l.axiom(), &Detail::full()).unwrap();
    assert_eq!(stats.leaves, 2);
    assert_eq!(stats.flowers, 2);
    assert_eq!(mesh.material_slots.len(), mesh.triangles.len());
    let slots: HashSet<u16> = mesh.material_slots.iter().copied().collect();
    assert_eq!(slots, HashSet::from([0, 1, 2]));
    // The square polygon: 1 x 1, two triangles.
    let area_slot = |s: u16| -> f64 {
        (0..mesh.triangles.len())
            .filter(|&t| mesh.slot(t) == s)
            .map(|t| {
                let [a, b, c] = mesh.corners(t);
                0.5 * (b - a).cross(c - a).length() as f64
            })
            .sum()
    };
    assert!(area_slot(2) > 1.0);
    // The square alone: two triangles of area 1 in all, in the leaf slot.
    let sq = parse("#define angle 90\nAxiom: {.+f-f-f.}\nproduction:\nendlsystem\n");
    let (m, _) = turtle::interpret(&sq, sq.axiom(), &Detail::full()).unwrap();
    assert_eq!(m.triangles.len(), 2);
    let area: f32 = (0..m.triangles.len())
        .map(|t| {
            let [a, b, c] = m.corners(t);
            0.5 * (b - a).cross(c - a).length()
        })
        .sum();
    assert!((area - 1.0).abs() < 1e-5, "{area}");
    assert!(
        mesh.normals
            .iter()
            .all(|n| n.is_finite() && (n.length() - 1.0).abs() < 1e-3)
    );
    assert!(mesh.positions.iter().all(|p| p.is_finite()));
    assert_eq!(mesh.uvs.len(), mesh.positions.len());
}

#[test]
fn leaf_pruning_preserves_leaf_area() {
    let l = parse(
        "Axiom: A(0)\nproduction:\nA(n) : n < 2000 --> [~(leaf,1)]f(0.01)A(n+1)\nendlsystem\n",
    );
    let s = l.derive(Some(2000), 0).unwrap();
    let (full, fs) = l.mesh(&s, &Detail::full()).unwrap();
    let d = Detail {
        leaf_keep: 0.25,
        ..Detail::full()
    };
    let (pruned, ps) = l.mesh(&s, &d).unwrap();
    assert_eq!(fs.leaves, 2000);
    assert!((ps.leaves as f64 - 500.0).abs() < 70.0, "{}", ps.leaves);
    assert_eq!(ps.leaves + ps.leaves_pruned, 2000);
    let ratio = pruned.area() / full.area();
    assert!((ratio - 1.0).abs() < 0.15, "{ratio}");
    // Coarser presets give fewer triangles on a branching tree.
    let tree = parse(
        "#define angle 22.5\nAxiom: !(0.3)X\nproduction:\nX --> F[+X]F[-X]+X\nF --> FF\n!(w) --> !(w*0.8)\nendlsystem\n",
    );
    let s = tree.derive(Some(5), 0).unwrap();
    let mut last = usize::MAX;
    for level in 0..5 {
        let (_, st) = tree.mesh(&s, &Detail::level(level)).unwrap();
        assert!(
            st.triangles < last,
            "level {level}: {} >= {last}",
            st.triangles
        );
        last = st.triangles;
    }
    // Thin branches are pruned.
    let d = Detail {
        min_branch_width: 0.25,
        ..Detail::full()
    };
    let (_, st) = tree.mesh(&s, &d).unwrap();
    assert!(st.segments_pruned > 0);
}

#[test]
fn syntax_error_reports_line_column_and_text() {
    let e =
        LSystem::parse_str("Axiom: A(1)\nproduction:\nA(x) --> B(x + )\n", "bad.lsys").unwrap_err();
    match &e {
        Error::Syntax {
            line, column, text, ..
        } => {
            assert_eq!(*line, 3);
            assert_eq!(*column, 16);
            assert_eq!(text, ")");
        }
        other => panic!("{other}"),
    }
    let msg = e.to_string();
    assert!(msg.starts_with("bad.lsys:3:16:"), "{msg}");
    let e = LSystem::parse_str("Axiom: A\nproduction:\nA --> B(zz)\n", "bad.lsys").unwrap_err();
    assert!(
        matches!(&e, Error::Syntax { line: 3, column: 9, text, .. } if text == "zz"),
        "{e}"
    );
    let e = LSystem::parse_str("Axiom: A\nproduction:\nA B\n", "bad.lsys").unwrap_err();
    assert!(
        matches!(
            e,
            Error::Syntax {
                line: 3,
                column: 1,
                ..
            }
        ),
        "{e}"
    );
    let e = LSystem::parse_str("Axiom: A(\n", "bad.lsys").unwrap_err();
    assert!(
        matches!(
            e,
            Error::Syntax {
                line: 1,
                column: 9,
                ..
            }
        ),
        "{e}"
    );
    assert!(matches!(
        LSystem::parse_str("production:\nA --> B\n", "x"),
        Err(Error::Invalid { .. })
    ));
}

#[test]
fn unbalanced_bracket_names_the_production() {
    let e =
        LSystem::parse_str("Axiom: A\nproduction:\nB --> C\nA --> F]F\n", "b.lsys").unwrap_err();
    match &e {
        Error::Production {
            line,
            production,
            message,
            ..
        } => {
            assert_eq!(*line, 4);
            assert_eq!(production, "A --> F]F");
            assert!(message.contains("`]`"), "{message}");
        }
        other => panic!("{other}"),
    }
    assert!(LSystem::parse_str("Axiom: A]\n", "b.lsys").is_err());
    assert!(LSystem::parse_str("Axiom: A\nproduction:\nA --> [F\n", "b.lsys").is_err());
}

#[test]
fn wrong_parameter_count_names_the_production() {
    let e = LSystem::parse_str(
        "Axiom: A(1)\nproduction:\nA(x) --> A(x)B(1,2)\nB(x) --> B(x)\n",
        "p.lsys",
    )
    .unwrap_err();
    match &e {
        Error::Production {
            line,
            production,
            message,
            ..
        } => {
            assert_eq!(*line, 3);
            assert_eq!(production, "A(x) --> A(x)B(1,2)");
            assert!(
                message.contains("`B`") && message.contains('2'),
                "{message}"
            );
        }
        other => panic!("{other}"),
    }
    let e = LSystem::parse_str("Axiom: A\nproduction:\nA --> F(1,2)\n", "p.lsys").unwrap_err();
    assert!(matches!(&e, Error::Production { line: 3, .. }), "{e}");
}

#[test]
fn runaway_growth_stops_at_the_limit() {
    let mut l = parse("derivation length: 100\nAxiom: A\nproduction:\nA --> AA\nendlsystem\n");
    l.module_limit = 1000;
    match l.derive(None, 0).unwrap_err() {
        Error::TooManyModules {
            step, count, limit, ..
        } => {
            assert_eq!(step, 10);
            assert!(count > 1000 && count <= 1024, "{count}");
            assert_eq!(limit, 1000);
        }
        other => panic!("{other}"),
    }
    // The parallel path stops too.
    l.module_limit = 3_000_000;
    let e = l.derive(None, 0).unwrap_err();
    assert!(matches!(e, Error::TooManyModules { step: 22, .. }), "{e}");
}

/// A string that grows slowly over very many steps stays under the module
/// limit but would take quadratic time: the work limit stops it.
#[test]
fn slow_growth_over_many_steps_stops_at_the_work_limit() {
    let mut l =
        parse("derivation length: 1000000\nAxiom: A\nproduction:\nA --> [FA]\nendlsystem\n");
    l.module_limit = 1000;
    match l.derive(None, 0).unwrap_err() {
        Error::TooMuchWork {
            step,
            rewritten,
            limit,
            ..
        } => {
            // 3k - 2 modules before step k: the sum passes 20,000 at step 116.
            assert_eq!(limit, 20_000);
            assert_eq!(step, 116);
            assert!(rewritten > limit && rewritten < limit + 400, "{rewritten}");
        }
        other => panic!("{other}"),
    }
}

/// Issue 22 (found by the fuzz harness): `#ignore` or `#consider` of a
/// name no string holds is no panic.
#[test]
fn r22_ignore_of_an_unused_name() {
    for d in ["#ignore derivation length: 5", "#consider Q R"] {
        let l = parse(&format!(
            "{d}\nAxiom: F\nproduction:\nF < F --> FF\nendlsystem\n"
        ));
        assert_eq!(l.derive(Some(1), 0).unwrap().len(), 1);
    }
}

/// Issue 22: with `#ignore`d runs between a module and its context, every
/// module walks over all the modules before it (quadratic time in one
/// step): the walking counts as work and stops at the same limit.
#[test]
fn r22_far_contexts_stop_at_the_work_limit() {
    let axiom = format!("A{}", "FB".repeat(5000));
    let text = format!("#ignore F B\nAxiom: {axiom}\nproduction:\nA < B --> B\nendlsystem\n");
    let mut l = parse(&text);
    l.module_limit = 20_000;
    match l.derive(Some(1), 0).unwrap_err() {
        Error::TooFarContexts { step, walked, .. } => {
            assert_eq!(step, 1);
            assert!(walked > 20 * 20_000, "{walked}");
        }
        other => panic!("{other}"),
    }
    // The interpretation's passes share the same bound.
    let text = text.replace("production:", "interpretation:");
    let mut l = parse(&text);
    l.module_limit = 20_000;
    let s = l.derive(Some(1), 0).unwrap();
    let e = l.interpretation(&s).unwrap_err();
    assert!(matches!(e, Error::TooFarContexts { .. }), "{e}");
    // Near contexts are unaffected.
    l.module_limit = 1 << 30;
    assert!(l.interpretation(&s).is_ok());
}

/// A grammar under the module limit whose mesh would be huge stops at the
/// triangle limit, naming the module (2^17 segments of 64 sides each turn
/// at 90 degrees, so none merge: 2^24 triangles).
#[test]
fn a_huge_mesh_stops_at_the_triangle_limit() {
    let l =
        parse("derivation length: 18\nangle: 90\nAxiom: F\nproduction:\nF --> F+F\nendlsystem\n");
    let s = l.derive(None, 0).unwrap();
    let detail = Detail {
        sides: 64,
        ..Detail::full()
    };
    let e = l.mesh(&s, &detail).unwrap_err();
    assert!(matches!(e, Error::Turtle { .. }), "{e}");
    assert!(
        e.to_string().contains("grew past 16777216 triangles"),
        "{e}"
    );
}

#[test]
fn division_by_zero_and_nan_name_the_production() {
    let l = parse("Axiom: A(3)\nproduction:\nA(x) --> A(x-1)B(1/(x-1))\nendlsystem\n");
    match l.derive(Some(5), 0).unwrap_err() {
        Error::Arithmetic {
            line,
            production,
            step,
            message,
            ..
        } => {
            assert_eq!(line, 3);
            assert_eq!(production, "A(x) --> A(x-1)B(1/(x-1))");
            assert_eq!(step, 3);
            assert!(message.contains("division by zero"));
        }
        other => panic!("{other}"),
    }
    let l = parse("Axiom: A(1)\nproduction:\nA(x) : sqrt(x - 2) > 0 --> B\nendlsystem\n");
    let e = l.derive(Some(1), 0).unwrap_err();
    assert!(matches!(&e, Error::Arithmetic { line: 3, .. }), "{e}");
    assert!(e.to_string().contains("NaN"), "{e}");
    // Overflow to infinity in the turtle is an error, not a NaN mesh.
    let l = parse("Axiom: !(0.1)A(1)\nproduction:\nA(x) --> F(x)A(x*1e30)\nendlsystem\n");
    let r = l
        .derive(Some(5), 0)
        .and_then(|s| l.mesh(&s, &Detail::full()));
    assert!(r.is_err());
}

#[test]
fn species_library_parses_and_grows() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("ecosystems/plants");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "lsys") {
            continue;
        }
        n += 1;
        let l = LSystem::parse_file(&path).unwrap_or_else(|e| panic!("{e}"));
        let (mesh, stats) = l
            .grow(None, 1, &Detail::medium())
            .unwrap_or_else(|e| panic!("{e}"));
        // The single grass blade is 12 triangles (tests/lsystem_species.rs).
        let least = if path.ends_with("grass_blade.lsys") {
            12
        } else {
            100
        };
        assert!(stats.triangles >= least, "{}: {stats:?}", path.display());
        assert!(
            mesh.positions.iter().all(|p| p.is_finite()),
            "{}",
            path.display()
        );
        assert!(
            mesh.normals.iter().all(|v| v.is_finite()),
            "{}",
            path.display()
        );
    }
    assert!(n >= 19, "{n} grammars");
}

#[test]
fn bent_strip_polygons_are_cut_across_not_fanned() {
    // A grass blade drawn around its outline (ABOP fig. 1.27's technique),
    // bending 100 degrees: no triangle may chord along the blade.
    let l = parse(
        "module Edge\n#define segs 10\n#define angle 90\nAxiom: {.Edge(segs)}\nproduction:\n\
         Edge(k) : k > 0 --> &(10)G(0.1)[-f(0.01)+.][Edge(k-1)][+f(0.01)-.]\n\
         Edge(k) : k <= 0 --> G(0.05).\nendlsystem\n",
    );
    let s = l.derive(Some(12), 0).unwrap();
    let (mesh, stats) = l.mesh(&s, &Detail::full()).unwrap();
    assert_eq!(stats.leaves, 1);
    // 22 distinct outline points: 20 triangles.
    assert_eq!(mesh.triangles.len(), 20);
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(t);
        let longest = a.distance(b).max(b.distance(c)).max(c.distance(a));
        assert!(longest < 0.11, "triangle {t}: edge {longest}");
    }
}

/// The library's ABOP figures are the book's grammars: fig. 1.24a's first
/// step is its production and 5^5 = 3125 F at n = 5; fig. 1.24d at n = 7
/// holds 3^7 = 2187 X and 4118 F (F_n = 2 F_(n-1) + 2 X_(n-1)).
#[test]
fn abop_figure_files_derive_the_books_strings() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("ecosystems/plants");
    let count = |s: &str, c: char| s.chars().filter(|&x| x == c).count();
    let a = LSystem::parse_file(dir.join("abop_fig_1_24a.lsys")).unwrap();
    assert_eq!(a.derive(Some(1), 0).unwrap().to_string(), "F[+F]F[-F]F");
    assert_eq!(count(&a.derive(None, 0).unwrap().to_string(), 'F'), 3125);
    let d = LSystem::parse_file(dir.join("abop_fig_1_24d.lsys")).unwrap();
    assert_eq!(d.derive(Some(1), 0).unwrap().to_string(), "F[+X]F[-X]+X");
    let s = d.derive(None, 0).unwrap().to_string();
    assert_eq!((count(&s, 'X'), count(&s, 'F')), (2187, 4118));
}
