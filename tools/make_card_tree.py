#!/usr/bin/env python3
"""Writes the card tree of ecosystems/textured.toml.

Pure Python, deterministic: running it again writes the same bytes.

  ecosystems/meshes/card_tree.obj           trunk + alpha-cut twig cards
  ecosystems/meshes/card_tree_polygons.obj  the same trunk, the twigs' leaves
                                            as polygons of the atlas's leaf shapes

The twig atlas itself is drawn by Sylva (`sylva texture twig`, or the
scene's `[[texture]]` table with `procedural = "twig"`): its leaves are the
ellipses listed here (src/texgen/twig.rs), so the polygons match the
cut-outs' leaf area.

  python3 tools/make_card_tree.py
"""

import math
import os
import random

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "ecosystems")


# Leaves of the twig atlas in UV units: (centre u, centre v, half length,
# half width, angle in radians). The stem runs up the middle.
LEAVES = []
for k in range(7):
    v = 0.18 + 0.11 * k
    side = 1 if k % 2 == 0 else -1
    length = 0.2 - 0.012 * k
    angle = math.pi / 2 - side * 0.9
    LEAVES.append((0.5 + side * 0.55 * length, v + 0.35 * length, length, 0.42 * length, angle))
LEAVES.append((0.5, 0.93, 0.07, 0.035, math.pi / 2))
STEM_HALF_WIDTH = 0.012


def trees():
    """A trunk of 8 sides and 48 twig cards, as cards and as polygons."""
    rng = random.Random(4)
    verts, uvs, trunk_faces = [], [], []
    sides, height, radius = 8, 4.0, 0.14
    for k in range(sides + 1):
        a = 2 * math.pi * k / sides
        for y, r in ((0.0, radius), (height, radius * 0.4)):
            verts.append((r * math.cos(a), y, r * math.sin(a)))
            uvs.append((k / sides, y / (2 * math.pi * radius)))
    for k in range(sides):
        a, b, c, d = 2 * k, 2 * k + 2, 2 * k + 3, 2 * k + 1
        trunk_faces += [(a, c, b), (a, d, c)]
    cards = []
    for _ in range(48):
        y = rng.uniform(1.8, 4.4)
        spread = 1.6 * math.sin(math.pi * (y - 1.4) / 3.4)
        phi = rng.uniform(0, 2 * math.pi)
        dist = rng.uniform(0.2, spread)
        base = (dist * math.cos(phi), y, dist * math.sin(phi))
        out = (math.cos(phi), 0.0, math.sin(phi))
        droop = rng.uniform(-0.35, 0.25)
        axis = (out[0] * math.cos(droop), math.sin(droop), out[2] * math.cos(droop))
        side = (-math.sin(phi) * math.cos(rng.uniform(-0.6, 0.6)), rng.uniform(-0.3, 0.3), math.cos(phi))
        sl = math.sqrt(sum(s * s for s in side))
        side = tuple(s / sl for s in side)
        size = rng.uniform(0.9, 1.3)
        cards.append((base, axis, side, size))

    def card_point(card, u, v):
        base, axis, side, size = card
        return tuple(base[i] + size * ((u - 0.5) * side[i] + v * axis[i]) for i in range(3))

    def write(path, lines):
        with open(path, "w") as f:
            f.write("\n".join(lines) + "\n")

    header = ["# Written by tools/make_card_tree.py: a trunk (usemtl bark) and twigs (usemtl leaf)."]
    head = [f"v {x:.5f} {y:.5f} {z:.5f}" for x, y, z in verts] + [f"vt {u:.5f} {v:.5f}" for u, v in uvs]
    trunk = ["usemtl bark"] + [f"f {a+1}/{a+1} {b+1}/{b+1} {c+1}/{c+1}" for a, b, c in trunk_faces]
    # Cards: two triangles each over the whole atlas.
    lines = header + head + trunk + ["usemtl leaf"]
    vcount = len(verts)
    card_v, card_vt, card_f = [], [], []
    for card in cards:
        for u, v in ((0, 0), (1, 0), (1, 1), (0, 1)):
            card_v.append("v %.5f %.5f %.5f" % card_point(card, u, v))
            card_vt.append(f"vt {u} {v}")
        a = vcount + len(card_v) - 4 + 1
        card_f += [f"f {a}/{a} {a+1}/{a+1} {a+2}/{a+2}", f"f {a}/{a} {a+2}/{a+2} {a+3}/{a+3}"]
    write(os.path.join(ROOT, "meshes", "card_tree.obj"), header + head + card_v + card_vt + trunk + ["usemtl leaf"] + card_f)
    # Polygons: each atlas leaf an ellipse of 12 sides, the stem a thin quad.
    poly_v, poly_vt, poly_f = [], [], []

    def add(u, v):
        poly_v.append("v %.5f %.5f %.5f" % card_point(card, u, v))
        poly_vt.append(f"vt {u:.5f} {v:.5f}")
        return vcount + len(poly_v)

    for card in cards:
        for cu, cv, a, b, ang in LEAVES:
            centre = add(cu, cv)
            ring = []
            for k in range(12):
                t = 2 * math.pi * k / 12
                x, y = a * math.cos(t), b * math.sin(t)
                ring.append(add(cu + x * math.cos(ang) - y * math.sin(ang), cv + x * math.sin(ang) + y * math.cos(ang)))
            for k in range(12):
                p, q = ring[k], ring[(k + 1) % 12]
                poly_f.append(f"f {centre}/{centre} {p}/{p} {q}/{q}")
        s = [add(0.5 - STEM_HALF_WIDTH, 0.05), add(0.5 + STEM_HALF_WIDTH, 0.05), add(0.5 + STEM_HALF_WIDTH, 0.9), add(0.5 - STEM_HALF_WIDTH, 0.9)]
        poly_f += [f"f {s[0]}/{s[0]} {s[1]}/{s[1]} {s[2]}/{s[2]}", f"f {s[0]}/{s[0]} {s[2]}/{s[2]} {s[3]}/{s[3]}"]
    write(os.path.join(ROOT, "meshes", "card_tree_polygons.obj"), header + head + poly_v + poly_vt + trunk + ["usemtl leaf"] + poly_f)


if __name__ == "__main__":
    import sys

    if len(sys.argv) > 1:
        print(__doc__.strip(), file=sys.stdout if sys.argv[1] in ("-h", "--help") else sys.stderr)
        sys.exit(0 if sys.argv[1] in ("-h", "--help") else 2)
    trees()
