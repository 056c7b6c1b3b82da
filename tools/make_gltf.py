#!/usr/bin/env python3
"""Writes glTF 2.0 files for Sylva's glTF import (standard library only).

    tools/make_gltf.py fixtures DIR
        small.glb and small.gltf (the same scene, the .gltf with its buffer
        as a base64 data URI): a node hierarchy (TRS root with a matrix
        child and an EXT_mesh_gpu_instancing child of 3 instances, and a
        root without a transform), two meshes (an indexed quad with normals
        and UVs, a triangle without indices). tests/data/gltf/ holds them;
        tests/gltf.rs checks their transforms against hand-computed ones.

    tools/make_gltf.py instanced N OUT.glb [--side METRES] [--seed S]
        N instances of one small tree-like mesh (a 3-sided trunk and a
        cone of 12 triangles) through EXT_mesh_gpu_instancing on one node,
        random yaw and scale 0.7..1.3 over a square: the import benchmark.
"""

import base64
import json
import math
import random
import struct
import sys

FLOAT, USHORT = 5126, 5123
ARRAY, ELEMENTS = 34962, 34963


class Buffer:
    """One binary buffer with its views and accessors."""

    def __init__(self):
        self.data = bytearray()
        self.views = []
        self.accessors = []

    def add(self, fmt, rows, kind, component, target=None):
        while len(self.data) % 4:
            self.data.append(0)
        start = len(self.data)
        for r in rows:
            self.data += struct.pack("<" + fmt, *r)
        view = {"buffer": 0, "byteOffset": start, "byteLength": len(self.data) - start}
        if target:
            view["target"] = target
        self.views.append(view)
        acc = {"bufferView": len(self.views) - 1, "componentType": component,
               "count": len(rows), "type": kind}
        if kind == "VEC3" and component == FLOAT:
            acc["min"] = [min(r[k] for r in rows) for k in range(3)]
            acc["max"] = [max(r[k] for r in rows) for k in range(3)]
        self.accessors.append(acc)
        return len(self.accessors) - 1


def glb(doc, data):
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    data = bytes(data) + b"\0" * (-len(data) % 4)
    total = 12 + 8 + len(js) + 8 + len(data)
    return (struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<II", len(js), 0x4E4F534A)
            + js + struct.pack("<II", len(data), 0x004E4942) + data)


def small():
    b = Buffer()
    quad_p = b.add("3f", [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], "VEC3", FLOAT, ARRAY)
    quad_n = b.add("3f", [(0, 0, 1)] * 4, "VEC3", FLOAT, ARRAY)
    quad_uv = b.add("2f", [(0, 1), (1, 1), (1, 0), (0, 0)], "VEC2", FLOAT, ARRAY)
    quad_i = b.add("H", [(0,), (1,), (2,), (0,), (2,), (3,)], "SCALAR", USHORT, ELEMENTS)
    tri_p = b.add("3f", [(0, 0, 0), (0.5, 0, 0), (0, 0.5, 0.25)], "VEC3", FLOAT, ARRAY)
    inst_t = b.add("3f", [(0, 0, 0), (1, 0, 0), (2, 0, 0)], "VEC3", FLOAT)
    inst_r = b.add("4f", [(0, 0, 0, 1), (0, 0, 1, 0), (0, 0, 0, 1)], "VEC4", FLOAT)
    inst_s = b.add("3f", [(1, 1, 1), (1, 1, 1), (0.5, 0.5, 0.5)], "VEC3", FLOAT)
    h = math.sqrt(0.5)
    doc = {
        "asset": {"version": "2.0", "generator": "sylva tools/make_gltf.py"},
        "extensionsUsed": ["EXT_mesh_gpu_instancing"],
        "scene": 0,
        "scenes": [{"nodes": [0, 3]}],
        "nodes": [
            {"name": "root", "translation": [10, 0, 0], "rotation": [0, h, 0, h],
             "scale": [2, 2, 2], "children": [1, 2]},
            {"name": "matrix", "mesh": 0,
             "matrix": [3, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 1, 0, 1]},
            {"name": "gpu", "mesh": 1, "translation": [0, 0, 5],
             "extensions": {"EXT_mesh_gpu_instancing": {"attributes": {
                 "TRANSLATION": inst_t, "ROTATION": inst_r, "SCALE": inst_s}}}},
            {"name": "plain", "mesh": 0},
        ],
        "meshes": [
            {"name": "quad", "primitives": [{"attributes": {
                "POSITION": quad_p, "NORMAL": quad_n, "TEXCOORD_0": quad_uv},
                "indices": quad_i, "material": 0}]},
            {"name": "triangle", "primitives": [{"attributes": {"POSITION": tri_p},
                                                 "material": 0}]},
        ],
        "materials": [{"name": "bark"}],
        "accessors": b.accessors,
        "bufferViews": b.views,
        "buffers": [{"byteLength": len(b.data)}],
    }
    return doc, b.data


def fixtures(out):
    doc, data = small()
    with open(f"{out}/small.glb", "wb") as f:
        f.write(glb(doc, data))
    doc["buffers"][0]["uri"] = ("data:application/octet-stream;base64,"
                                + base64.b64encode(bytes(data)).decode())
    with open(f"{out}/small.gltf", "w") as f:
        json.dump(doc, f, indent=1)
        f.write("\n")


def tree():
    """A 3-sided trunk (6 triangles) and a 6-sided cone (6 triangles)."""
    pos, idx = [], []
    for k in range(3):
        a = 2 * math.pi * k / 3
        pos += [(0.1 * math.cos(a), 0, 0.1 * math.sin(a)), (0.1 * math.cos(a), 1.5, 0.1 * math.sin(a))]
    for k in range(3):
        i, j = 2 * k, 2 * ((k + 1) % 3)
        idx += [i, j, i + 1, j, j + 1, i + 1]
    base = len(pos)
    pos.append((0, 5, 0))
    for k in range(6):
        a = 2 * math.pi * k / 6
        pos.append((1.2 * math.cos(a), 1.2, 1.2 * math.sin(a)))
    for k in range(6):
        idx += [base, base + 1 + (k + 1) % 6, base + 1 + k]
    return pos, idx


def instanced(n, out, side, seed):
    rng = random.Random(seed)
    b = Buffer()
    pos, idx = tree()
    p = b.add("3f", pos, "VEC3", FLOAT, ARRAY)
    i = b.add("H", [(v,) for v in idx], "SCALAR", USHORT, ELEMENTS)
    t, r, s = [], [], []
    for _ in range(n):
        t.append((rng.uniform(-side / 2, side / 2), 0.0, rng.uniform(-side / 2, side / 2)))
        yaw = rng.uniform(0, 2 * math.pi)
        r.append((0.0, math.sin(yaw / 2), 0.0, math.cos(yaw / 2)))
        k = rng.uniform(0.7, 1.3)
        s.append((k, k, k))
    ta = b.add("3f", t, "VEC3", FLOAT)
    ra = b.add("4f", r, "VEC4", FLOAT)
    sa = b.add("3f", s, "VEC3", FLOAT)
    doc = {
        "asset": {"version": "2.0", "generator": "sylva tools/make_gltf.py"},
        "extensionsUsed": ["EXT_mesh_gpu_instancing"],
        "extensionsRequired": ["EXT_mesh_gpu_instancing"],
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "extensions": {"EXT_mesh_gpu_instancing": {"attributes": {
            "TRANSLATION": ta, "ROTATION": ra, "SCALE": sa}}}}],
        "meshes": [{"name": "tree", "primitives": [{"attributes": {"POSITION": p}, "indices": i}]}],
        "accessors": b.accessors,
        "bufferViews": b.views,
        "buffers": [{"byteLength": len(b.data)}],
    }
    with open(out, "wb") as f:
        f.write(glb(doc, b.data))


def main(argv):
    if len(argv) == 3 and argv[1] == "fixtures":
        fixtures(argv[2])
    elif len(argv) >= 4 and argv[1] == "instanced":
        opts = dict(zip(argv[4::2], argv[5::2]))
        instanced(int(float(argv[2])), argv[3], float(opts.get("--side", 1000)),
                  int(opts.get("--seed", 1)))
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main(sys.argv)
