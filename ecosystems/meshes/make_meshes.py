#!/usr/bin/env python3
"""Writes the small meshes the default still life uses (binary PLY).

torus.ply: a torus (R = 0.45, r = 0.18) with smooth normals and UVs.
vase.ply:  a surface of revolution (a vase profile) with smooth normals.
Run from this folder: python3 make_meshes.py
"""
import math
import struct


def write_ply(path, verts, normals, uvs, tris):
    with open(path, "wb") as f:
        header = (
            "ply\nformat binary_little_endian 1.0\ncomment made by make_meshes.py\n"
            f"element vertex {len(verts)}\n"
            "property float x\nproperty float y\nproperty float z\n"
            "property float nx\nproperty float ny\nproperty float nz\n"
            "property float u\nproperty float v\n"
            f"element face {len(tris)}\nproperty list uchar uint vertex_indices\nend_header\n"
        )
        f.write(header.encode())
        for p, n, t in zip(verts, normals, uvs):
            f.write(struct.pack("<8f", *p, *n, *t))
        for a, b, c in tris:
            f.write(struct.pack("<B3I", 3, a, b, c))


def grid(nu, nv, point_normal):
    verts, normals, uvs, tris = [], [], [], []
    for j in range(nv + 1):
        for i in range(nu + 1):
            u, v = i / nu, j / nv
            p, n = point_normal(u, v)
            verts.append(p)
            normals.append(n)
            uvs.append((u, v))
    for j in range(nv):
        for i in range(nu):
            a = j * (nu + 1) + i
            b, c, d = a + 1, a + nu + 1, a + nu + 2
            tris.append((a, c, b))
            tris.append((b, c, d))
    return verts, normals, uvs, tris


def torus(u, v, R=0.45, r=0.18):
    phi, theta = 2 * math.pi * u, 2 * math.pi * v
    n = (math.cos(phi) * math.cos(theta), math.sin(theta), math.sin(phi) * math.cos(theta))
    c = (R * math.cos(phi), 0.0, R * math.sin(phi))
    return (c[0] + r * n[0], c[1] + r * n[1], c[2] + r * n[2]), n


def vase_radius(t):
    return 0.22 + 0.16 * math.sin(math.pi * (t * 1.35 + 0.1)) + 0.05 * math.cos(6 * t)


def vase(u, v):
    # v runs up the profile (height 1), u around it.
    phi = 2 * math.pi * u
    t = v
    r = vase_radius(t)
    dt = 1e-4
    dr = (vase_radius(t + dt) - vase_radius(t - dt)) / (2 * dt)
    # Outward normal of the profile curve (r(t), t) rotated about y.
    nl = math.hypot(1.0, dr)
    nr, ny = 1.0 / nl, -dr / nl
    p = (r * math.cos(phi), t, r * math.sin(phi))
    return p, (nr * math.cos(phi), ny, nr * math.sin(phi))


if __name__ == "__main__":
    write_ply("torus.ply", *grid(96, 48, torus))
    write_ply("vase.ply", *grid(96, 64, vase))
