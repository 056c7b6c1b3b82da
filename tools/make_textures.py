#!/usr/bin/env python3
"""Draws the textures and card meshes of ecosystems/textured.toml.

Pure Python (zlib for PNG), deterministic: running it again writes the same
bytes. Outputs:

  ecosystems/textures/twig.png          RGBA leaf twig atlas (alpha = leaves)
  ecosystems/textures/bark.png          RGB bark colour (sRGB)
  ecosystems/textures/bark_normal.png   RGB tangent-space normal map of the bark
  ecosystems/textures/soil.png          RGB ground colour over the terrain
  ecosystems/meshes/card_tree.obj       trunk + alpha-cut twig cards
  ecosystems/meshes/card_tree_polygons.obj  the same trunk, the twigs' leaves
                                        as polygons of the atlas's leaf shapes

  python3 tools/make_textures.py
"""

import math
import os
import random
import struct
import zlib

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "ecosystems")


def write_png(path, width, height, channels, rows):
    """rows: list of bytes objects, each width * channels long."""
    colour_type = {3: 2, 4: 6}[channels]
    raw = b"".join(b"\0" + r for r in rows)

    def chunk(kind, data):
        c = struct.pack(">I", len(data)) + kind + data
        return c + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, colour_type, 0, 0, 0)
    data = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(data)


def value_noise(seed, x, y, period):
    """Smooth periodic value noise in [0, 1]."""

    def lattice(i, j):
        h = (i % period) * 73856093 ^ (j % period) * 19349663 ^ seed * 83492791
        h = (h * 2654435761) & 0xFFFFFFFF
        return (h >> 8) / float(1 << 24)

    i, j = math.floor(x), math.floor(y)
    fx, fy = x - i, y - j
    sx, sy = fx * fx * (3 - 2 * fx), fy * fy * (3 - 2 * fy)
    a = lattice(i, j) * (1 - sx) + lattice(i + 1, j) * sx
    b = lattice(i, j + 1) * (1 - sx) + lattice(i + 1, j + 1) * sx
    return a * (1 - sy) + b * sy


def fbm(seed, x, y, period, octaves=4):
    total, amp, norm = 0.0, 1.0, 0.0
    for o in range(octaves):
        total += amp * value_noise(seed + o, x * 2**o, y * 2**o, period * 2**o)
        norm += amp
        amp *= 0.5
    return total / norm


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


def leaf_at(u, v):
    """(inside, distance along the leaf's axis in [-1, 1]) of the first leaf at (u, v)."""
    for cu, cv, a, b, ang in LEAVES:
        du, dv = u - cu, v - cv
        x = du * math.cos(ang) + dv * math.sin(ang)
        y = -du * math.sin(ang) + dv * math.cos(ang)
        if (x / a) ** 2 + (y / b) ** 2 <= 1.0:
            return True, x / a, y / b
    return False, 0.0, 0.0


def twig(n=256):
    rows = []
    for j in range(n):
        row = bytearray()
        for i in range(n):
            # Four samples per texel: soft-edged alpha.
            cover, r, g, b = 0, 0.0, 0.0, 0.0
            for su, sv in ((0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)):
                u, v = (i + su) / n, 1.0 - (j + sv) / n
                inside, x, y = leaf_at(u, v)
                stem = abs(u - 0.5) < STEM_HALF_WIDTH and 0.05 < v < 0.9
                if inside:
                    vein = math.exp(-((y * 9.0) ** 2))
                    shade = 0.75 + 0.25 * fbm(3, u * 8, v * 8, 8)
                    r += (0.10 + 0.05 * vein) * shade
                    g += (0.30 + 0.10 * vein - 0.05 * x) * shade
                    b += 0.06 * shade
                    cover += 1
                elif stem:
                    r, g, b = r + 0.25, g + 0.2, b + 0.08
                    cover += 1
            a = cover / 4.0
            if cover:
                r, g, b = r / cover, g / cover, b / cover
            srgb = lambda c: int(round(255 * (c ** (1 / 2.2))))
            row += bytes((srgb(r), srgb(g), srgb(b), int(round(255 * a))))
        rows.append(bytes(row))
    write_png(os.path.join(ROOT, "textures", "twig.png"), n, n, 4, rows)


def bark_height(u, v):
    """Ridged bark height in [0, 1], periodic in u (around the trunk)."""
    ridge = abs(math.sin(math.pi * (u * 12 + 0.6 * fbm(5, u * 4, v * 2, 4))))
    return 0.6 * ridge + 0.4 * fbm(9, u * 16, v * 8, 16)


def bark(w=128, h=256):
    colour, normal = [], []
    eps = 1.0 / w
    for j in range(h):
        crow, nrow = bytearray(), bytearray()
        for i in range(w):
            u, v = (i + 0.5) / w, 1.0 - (j + 0.5) / h
            z = bark_height(u, v)
            c = 0.35 + 0.65 * z
            srgb = lambda x: int(round(255 * (max(0.0, min(1.0, x)) ** (1 / 2.2))))
            crow += bytes((srgb(0.20 * c), srgb(0.13 * c), srgb(0.08 * c)))
            # Tangent-space normal from the height's slopes (x along +u, y along +v).
            dzu = (bark_height(u + eps, v) - bark_height(u - eps, v)) / (2 * eps)
            dzv = (bark_height(u, v + eps) - bark_height(u, v - eps)) / (2 * eps)
            n = (-dzu * 0.004 * w, -dzv * 0.004 * w, 1.0)
            l = math.sqrt(sum(x * x for x in n))
            nrow += bytes(int(round(255 * (x / l * 0.5 + 0.5))) for x in n)
        colour.append(bytes(crow))
        normal.append(bytes(nrow))
    write_png(os.path.join(ROOT, "textures", "bark.png"), w, h, 3, colour)
    write_png(os.path.join(ROOT, "textures", "bark_normal.png"), w, h, 3, normal)


def soil(n=512):
    rows = []
    for j in range(n):
        row = bytearray()
        for i in range(n):
            u, v = i / n, j / n
            grass = fbm(21, u * 16, v * 16, 16)
            grain = fbm(31, u * 128, v * 128, 128)
            t = max(0.0, min(1.0, (grass - 0.45) * 4))
            r = (0.30 * (1 - t) + 0.16 * t) * (0.8 + 0.4 * grain)
            g = (0.25 * (1 - t) + 0.26 * t) * (0.8 + 0.4 * grain)
            b = (0.17 * (1 - t) + 0.08 * t) * (0.8 + 0.4 * grain)
            srgb = lambda x: int(round(255 * (max(0.0, min(1.0, x)) ** (1 / 2.2))))
            row += bytes((srgb(r), srgb(g), srgb(b)))
        rows.append(bytes(row))
    write_png(os.path.join(ROOT, "textures", "soil.png"), n, n, 3, rows)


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

    header = ["# Written by tools/make_textures.py: a trunk (usemtl bark) and twigs (usemtl leaf)."]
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
    os.makedirs(os.path.join(ROOT, "textures"), exist_ok=True)
    twig()
    bark()
    soil()
    trees()
