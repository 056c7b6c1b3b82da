#!/usr/bin/env python3
"""Pinhole camera rays in the `sylva trace` format (raw little-endian f32,
six per ray: origin xyz, direction xyz), in a fixed random order.

    tools/camera_rays.py EYE_X EYE_Y EYE_Z AT_X AT_Y AT_Z FOV_DEG W H OUT.f32 [--scanline]

The camera has y up and a vertical field of view, as in scene files; the
rays are shuffled with a fixed seed so that runs are comparable, or with
--scanline left in scanline order (neighbouring rays are adjacent pixels,
which `sylva trace` traces two at a time).
"""
import math
import random
import struct
import sys


def main() -> None:
    a = sys.argv[1:]
    scanline = a[10:] == ["--scanline"]
    if len(a) != 10 + scanline:
        sys.exit(__doc__)
    eye = [float(x) for x in a[0:3]]
    at = [float(x) for x in a[3:6]]
    fov, w, h, out = float(a[6]), int(a[7]), int(a[8]), a[9]
    f = [at[i] - eye[i] for i in range(3)]
    n = math.sqrt(sum(x * x for x in f))
    f = [x / n for x in f]
    r = [f[1] * 0 - f[2] * 1, f[2] * 0 - f[0] * 0, f[0] * 1 - f[1] * 0]  # f x y
    n = math.sqrt(sum(x * x for x in r))
    r = [x / n for x in r]
    u = [r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]]
    th = math.tan(math.radians(fov) / 2)
    tw = th * w / h
    order = list(range(w * h))
    if not scanline:
        random.Random(7).shuffle(order)
    with open(out, "wb") as o:
        for i in order:
            x, y = i % w, i // w
            sx = (2 * (x + 0.5) / w - 1) * tw
            sy = (1 - 2 * (y + 0.5) / h) * th
            d = [f[k] + r[k] * sx + u[k] * sy for k in range(3)]
            o.write(struct.pack("<6f", *eye, *d))


if __name__ == "__main__":
    main()
