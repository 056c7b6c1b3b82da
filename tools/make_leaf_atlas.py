#!/usr/bin/env python3
"""Draws the leaf and flower atlases of the generated plants.

Pure Python (zlib for PNG), deterministic. Each atlas is 2 x 2 cells of
128 x 128 texels, RGBA (sRGB colour, alpha = the cut-out). A cell's
rectangle in UV units is [u0, v0, u1, v1] with v up; cell k is at
u0 = 0.5 (k % 2), v0 = 0.5 (k // 2). A card's base is the cell's bottom
edge centre, its tip the top edge.

  ecosystems/textures/leaf_atlas.png    0 ovate, 1 lanceolate, 2 lobed, 3 a needle spray
  ecosystems/textures/flower_atlas.png  0 dark disc floret, 1 yellow ray petal,
                                        2 white ray petal, 3 yellow disc floret

  python3 tools/make_leaf_atlas.py
"""

import math
import os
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


CELL = 128


def ovate(x, y):
    """Inside an egg-shaped leaf on a short petiole; x in [-1, 1], y in [0, 1]."""
    if y < 0.1:
        return abs(x) < 0.04
    t = (y - 0.1) / 0.9
    half = 0.78 * math.sin(math.pi * t ** 0.8) * (1.0 - 0.2 * t)
    return abs(x) < half


def lanceolate(x, y):
    if y < 0.05:
        return abs(x) < 0.05
    t = (y - 0.05) / 0.95
    return abs(x) < 0.32 * math.sin(math.pi * t) ** 1.3


def lobed(x, y):
    """An oak leaf: an ovate outline with five rounded lobes a side."""
    if y < 0.08:
        return abs(x) < 0.04
    t = (y - 0.08) / 0.92
    half = 0.8 * math.sin(math.pi * t ** 0.9) * (0.72 + 0.28 * abs(math.sin(5.0 * math.pi * t)))
    return abs(x) < half


def needles(x, y):
    """A spray: a twig up the middle, needles angled off both sides."""
    if abs(x) < 0.05 and y < 0.97:
        return True
    for k in range(14):
        y0 = 0.06 + 0.065 * k
        for side in (-1, 1):
            # A needle from (0, y0) to (side 0.8 (1 - 0.5 y0), y0 + 0.22).
            ex, ey = side * 0.85 * (1.0 - 0.45 * y0), y0 + 0.2
            dx, dy = ex, ey - y0
            t = max(0.0, min(1.0, ((x) * dx + (y - y0) * dy) / (dx * dx + dy * dy)))
            px, py = t * dx, y0 + t * dy
            if (x - px) ** 2 + ((y - py) * 1.0) ** 2 < 0.016 ** 2:
                return True
    return False


def disc_floret(x, y):
    return x * x + (2 * y - 1) ** 2 < 0.95


def petal(x, y):
    if y < 0.02:
        return False
    t = (y - 0.02) / 0.98
    return abs(x) < 0.42 * math.sin(math.pi * min(1.0, 0.15 + 0.85 * t)) ** 0.6 * (1.0 - 0.15 * t)


LEAF_CELLS = [
    (ovate, (0.16, 0.36, 0.07), (0.05, 0.12, 0.02)),
    (lanceolate, (0.22, 0.40, 0.10), (0.05, 0.10, 0.02)),
    (lobed, (0.12, 0.28, 0.05), (0.05, 0.10, 0.02)),
    (needles, (0.05, 0.20, 0.07), (0.02, 0.06, 0.02)),
]

FLOWER_CELLS = [
    (disc_floret, (0.18, 0.08, 0.02), (0.08, 0.05, 0.01)),
    (petal, (0.95, 0.72, 0.05), (0.05, 0.05, 0.0)),
    (petal, (0.92, 0.92, 0.88), (0.05, 0.05, 0.05)),
    (disc_floret, (0.95, 0.70, 0.08), (0.08, 0.08, 0.0)),
]


def atlas(cells, name, seed):
    n = 2 * CELL
    rows = []
    for j in range(n):
        row = bytearray()
        v = 1.0 - (j + 0.5) / n
        for i in range(n):
            u = (i + 0.5) / n
            k = int(u * 2) + 2 * int(v * 2)
            shape, base, vary = cells[k]
            cover, col = 0, [0.0, 0.0, 0.0]
            for su, sv in ((0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)):
                uu, vv = (i + su) / n, 1.0 - (j + sv) / n
                x = (uu * 2 - int(u * 2)) * 2 - 1
                y = vv * 2 - int(v * 2)
                if shape(x, y):
                    vein = math.exp(-((x * 12.0) ** 2))
                    shade = fbm(seed + k, uu * 16, vv * 16, 16) - 0.5
                    for c in range(3):
                        col[c] += base[c] + vary[c] * (shade * 2 + 0.6 * vein)
                    cover += 1
            srgb = lambda c: int(round(255 * (max(0.0, min(1.0, c)) ** (1 / 2.2))))
            if cover:
                col = [c / cover for c in col]
            row += bytes((srgb(col[0]), srgb(col[1]), srgb(col[2]), int(round(255 * cover / 4.0))))
        rows.append(bytes(row))
    write_png(os.path.join(ROOT, "textures", name), n, n, 4, rows)


if __name__ == "__main__":
    os.makedirs(os.path.join(ROOT, "textures"), exist_ok=True)
    atlas(LEAF_CELLS, "leaf_atlas.png", 11)
    atlas(FLOWER_CELLS, "flower_atlas.png", 23)
