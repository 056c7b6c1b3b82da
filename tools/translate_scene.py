#!/usr/bin/env python3
"""Move a whole Sylva scene (camera, look-at, ground, point lights, shapes and
every instance) by an offset, for translation-invariance checks.

  python3 tools/translate_scene.py SCENE.toml DX DY DZ OUT.toml

Instance files (`.inst` text or `.instb` binary) named by `[[instances]] file`
are rewritten beside OUT.toml with the translated rows (text at full f32
precision). Other files (meshes) are referred to by absolute paths. Needs
Python 3.11 (tomllib) and numpy.
"""
import os
import re
import struct
import sys
import tomllib

import numpy as np


def move_inst_text(src, dst, off):
    with open(src) as fi, open(dst, "w") as fo:
        for line in fi:
            parts = line.split()
            if not parts or parts[0].startswith("#"):
                fo.write(line)
                continue
            vals = [float(x) for x in parts[1:13]]
            for r in range(3):
                vals[r * 4 + 3] += off[r]
            fo.write(parts[0] + " " + " ".join(repr(float(np.float32(v))) for v in vals) + "\n")


def move_inst_binary(src, dst, off):
    data = open(src, "rb").read()
    magic, (version, nprotos) = data[:8], struct.unpack_from("<II", data, 8)
    pos = 16
    for _ in range(nprotos):
        (n,) = struct.unpack_from("<I", data, pos)
        pos += 4 + n
    (count,) = struct.unpack_from("<Q", data, pos)
    pos += 8
    rec = np.frombuffer(data, dtype=[("p", "<u4"), ("m", "<f4", (12,))], count=count, offset=pos).copy()
    m = rec["m"].astype(np.float64)
    for r in range(3):
        m[:, r * 4 + 3] += off[r]
    rec["m"] = m.astype("<f4")
    with open(dst, "wb") as fo:
        fo.write(data[:pos])
        fo.write(rec.tobytes())


def vec(v):
    return "[" + ", ".join(repr(float(x)) for x in v) + "]"


def main():
    if len(sys.argv) != 6 or sys.argv[1] in ("-h", "--help"):
        print(__doc__.strip(), file=sys.stderr if len(sys.argv) != 2 else sys.stdout)
        sys.exit(0 if len(sys.argv) == 2 and sys.argv[1] in ("-h", "--help") else 2)
    try:
        dx, dy, dz = map(float, sys.argv[2:5])
    except ValueError:
        sys.exit(f"translate_scene.py: DX DY DZ must be numbers, got {' '.join(sys.argv[2:5])}")
    src, dst = sys.argv[1], sys.argv[5]
    off = (dx, dy, dz)
    base, out_dir = os.path.dirname(os.path.abspath(src)), os.path.dirname(os.path.abspath(dst))
    text = open(src).read()
    scene = tomllib.loads(text)
    lines = text.splitlines()
    out, table = [], ""
    for line in lines:
        m = re.match(r"^\s*\[+\s*([A-Za-z_.]+)\s*\]+", line)
        if m:
            table = m.group(1)
            out.append(line)
            if table == "ground" and "center" not in scene.get("ground", {}):
                out.append(f"center = {vec([dx, dz])}")
            continue
        kv = re.match(r"^\s*([A-Za-z_]+)\s*=\s*(.*)$", line)
        if kv:
            key, val = kv.groups()
            moved = {("camera", "position"), ("camera", "look_at"), ("point_light", "position"),
                     ("sphere", "center"), ("box", "min"), ("box", "max"), ("quad", "origin")}
            if (table, key) in moved:
                v = [a + b for a, b in zip(tomllib.loads(f"v = {val}")["v"], off)]
                line = f"{key} = {vec(v)}"
            elif table == "ground" and key == "height":
                line = f"height = {float(tomllib.loads(f'v = {val}')['v']) + dy!r}"
            elif table == "ground" and key == "center":
                c = tomllib.loads(f"v = {val}")["v"]
                line = f"center = {vec([c[0] + dx, c[1] + dz])}"
            elif table == "instances" and key == "file":
                name = tomllib.loads(f"v = {val}")["v"]
                srcf = os.path.join(base, name)
                dstf = os.path.join(out_dir, os.path.splitext(os.path.basename(dst))[0] + "_" + os.path.basename(name))
                (move_inst_binary if name.endswith(".instb") else move_inst_text)(srcf, dstf, off)
                line = f'file = "{os.path.basename(dstf)}"'
            elif table == "mesh" and key == "file":
                name = tomllib.loads(f"v = {val}")["v"]
                line = f'file = "{os.path.join(base, name)}"'
        out.append(line)
    with open(dst, "w") as fo:
        fo.write("\n".join(out) + "\n")
    print(dst)


if __name__ == "__main__":
    main()
