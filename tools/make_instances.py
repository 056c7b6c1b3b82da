#!/usr/bin/env python3
"""A binary instance file (`.instb`, see src/geometry/instance_file.rs) of N
instances of the prototypes "torus" and "vase" at random positions over a
square, with random yaw and scale 0.7..1.3 (fixed seed).

    tools/make_instances.py N OUT.instb [SIDE_M]

Used by benches/inputs/bench_instances_1m.toml (10^6 instances from a file to
the first pixel).
"""
import math
import random
import struct
import sys


def main() -> None:
    if len(sys.argv) not in (3, 4):
        sys.exit(__doc__)
    n, out = int(sys.argv[1]), sys.argv[2]
    side = float(sys.argv[3]) if len(sys.argv) == 4 else math.sqrt(n / 0.1)
    names = [b"torus", b"vase"]
    rng = random.Random(42)
    tmp = out + ".tmp"
    with open(tmp, "wb") as o:
        o.write(b"SYLVINST" + struct.pack("<II", 1, len(names)))
        for name in names:
            o.write(struct.pack("<I", len(name)) + name)
        o.write(struct.pack("<Q", n))
        rec = struct.Struct("<I12f")
        for _ in range(n):
            x, z = rng.uniform(0, side), rng.uniform(0, side)
            yaw, s = rng.uniform(0, 2 * math.pi), rng.uniform(0.7, 1.3)
            c, si = math.cos(yaw) * s, math.sin(yaw) * s
            # row-major 3x4 object-to-world: rotation about y, uniform scale
            o.write(rec.pack(rng.randrange(2), c, 0, si, x, 0, s, 0, 0, -si, 0, c, z))
    import os

    os.replace(tmp, out)


if __name__ == "__main__":
    main()
