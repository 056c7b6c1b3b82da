#!/usr/bin/env python3
"""Writes the meadow's small meshes (text OBJ), the leaves of its groups.

grass_blade.obj: one curved grass blade, 0.42 m tall, 9 mm wide at the
    base narrowing to a point, bent forward along +x by a quadratic arc;
    5 segments, 9 triangles; UVs along (v) and across (u).
flower.obj: a meadow flower, 0.5 m tall: a four-sided stem (usemtl stem),
    a head of 10 ray petals (usemtl petal) round a yellow disc (usemtl
    disc), facing up and a little to +z; 50 triangles.
Run from this folder: python3 make_meadow_meshes.py
"""
import math


def write_obj(path, groups, comment):
    """groups: [(material, verts, uvs, tris)]; tris index the group's verts."""
    with open(path, "w") as f:
        f.write(f"# {comment}\n")
        base = 1
        for mat, verts, uvs, tris in groups:
            for x, y, z in verts:
                f.write(f"v {x:.6f} {y:.6f} {z:.6f}\n")
            for u, v in uvs:
                f.write(f"vt {u:.6f} {v:.6f}\n")
            f.write(f"usemtl {mat}\n")
            for a, b, c in tris:
                a, b, c = a + base, b + base, c + base
                f.write(f"f {a}/{a} {b}/{b} {c}/{c}\n")
            base += len(verts)


def blade(height=0.42, width=0.009, bend=0.12, segments=5):
    verts, uvs, tris = [], [], []
    for s in range(segments + 1):
        t = s / segments
        x = bend * t * t
        y = height * (t - 0.25 * bend / height * t * t)
        w = 0.5 * width * (1.0 - t) ** 0.8
        if s == segments:
            verts.append((x, y, 0.0))
            uvs.append((0.5, 1.0))
            break
        verts.append((x, y, -w))
        verts.append((x, y, w))
        uvs.append((0.0, t))
        uvs.append((1.0, t))
    for s in range(segments - 1):
        a = 2 * s
        tris.append((a, a + 2, a + 1))
        tris.append((a + 1, a + 2, a + 3))
    a = 2 * (segments - 1)
    tris.append((a, a + 2, a + 1))
    return [("grass", verts, uvs, tris)]


def flower(height=0.5, petals=10):
    groups = []
    # Stem: a thin four-sided prism, leaning to +z at the top.
    r, lean = 0.003, 0.04
    verts, uvs, tris = [], [], []
    for j, y in enumerate((0.0, height)):
        dz = lean * (y / height) ** 2
        for k in range(4):
            a = k * math.pi / 2
            verts.append((r * math.cos(a), y, r * math.sin(a) + dz))
            uvs.append((k / 4, j))
    for k in range(4):
        a, b = k, (k + 1) % 4
        tris.append((a, b, 4 + a))
        tris.append((b, 4 + b, 4 + a))
    groups.append(("stem", verts, uvs, tris))
    top = (0.0, height, lean)
    tilt = 0.25  # the head faces up and a little toward +z
    def head(x, z, lift=0.0):
        return (top[0] + x, top[1] + lift - tilt * z, top[2] + z)
    # Disc: a 12-sided fan.
    rd = 0.009
    verts = [head(0.0, 0.0, 0.003)]
    uvs = [(0.5, 0.5)]
    for k in range(12):
        a = 2 * math.pi * k / 12
        verts.append(head(rd * math.cos(a), rd * math.sin(a), 0.002))
        uvs.append((0.5 + 0.5 * math.cos(a), 0.5 + 0.5 * math.sin(a)))
    tris = [(0, 1 + (k + 1) % 12, 1 + k) for k in range(12)]
    groups.append(("disc", verts, uvs, tris))
    # Petals: a quad and a tip triangle each, from the disc's rim outward.
    verts, uvs, tris = [], [], []
    length, half = 0.03, 0.004
    for k in range(petals):
        a = 2 * math.pi * (k + 0.5) / petals
        c, s = math.cos(a), math.sin(a)
        px, pz = -s, c
        base = len(verts)
        for (d, w, v) in ((rd * 0.8, half, 0.0), (rd + 0.6 * length, half, 0.6), (rd + length, 0.0, 1.0)):
            for side in ((-1, 0.0),) if w == 0.0 else ((-1, 0.0), (1, 1.0)):
                x = c * d + px * w * side[0]
                z = s * d + pz * w * side[0]
                verts.append(head(x, z, -0.002 * (d / (rd + length))))
                uvs.append((side[1] if w else 0.5, v))
        tris += [(base, base + 1, base + 2), (base + 1, base + 3, base + 2), (base + 2, base + 3, base + 4)]
    groups.append(("petal", verts, uvs, tris))
    return groups


if __name__ == "__main__":
    write_obj("grass_blade.obj", blade(), "a curved grass blade, made by make_meadow_meshes.py")
    write_obj("flower.obj", flower(), "a meadow flower, made by make_meadow_meshes.py")
