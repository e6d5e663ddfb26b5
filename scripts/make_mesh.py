"""Write a torus as a binary PLY (float32 positions and exact unit normals, int32 faces).

    python -m scripts.make_mesh --out scenes/torus.ply [--major 0.5] [--minor 0.2]
                               [--segments 96] [--rings 48]

The torus lies in the z = 0 plane around the origin: the tube's centre circle has radius
``major``, the tube radius ``minor``; vertex (i, j) is at angle 2 pi i / segments around the
z axis and 2 pi j / rings around the tube, so its lowest point is at z = -minor (a scene
places it with ``translate``). Normals are the torus's own (not averaged). Deterministic: the
same arguments give the same bytes (``tests/test_shapes_mesh.py`` regenerates the committed
file). Exit 2 with one line naming the argument on bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from core.ply import write_ply

MAX_BYTES = 1 << 20


def torus(major: float, minor: float, segments: int, rings: int):
    """(vertices (S*R, 3), faces (2*S*R, 3) int32, normals (S*R, 3)), all float64 but faces."""
    u = 2.0 * np.pi * np.arange(segments) / segments
    w = 2.0 * np.pi * np.arange(rings) / rings
    U, W = np.meshgrid(u, w, indexing="ij")  # (S, R)
    n = np.stack([np.cos(W) * np.cos(U), np.cos(W) * np.sin(U), np.sin(W)], axis=-1)
    centre = np.stack([major * np.cos(U), major * np.sin(U), np.zeros_like(U)], axis=-1)
    v = centre + minor * n
    i, j = np.meshgrid(np.arange(segments), np.arange(rings), indexing="ij")
    a = i * rings + j
    b = ((i + 1) % segments) * rings + j
    c = ((i + 1) % segments) * rings + (j + 1) % rings
    d = i * rings + (j + 1) % rings
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)]).astype(np.int32)
    return v.reshape(-1, 3), faces, n.reshape(-1, 3)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--major", type=float, default=0.5)
    p.add_argument("--minor", type=float, default=0.2)
    p.add_argument("--segments", type=int, default=96)
    p.add_argument("--rings", type=int, default=48)
    a = p.parse_args(argv)
    if not 0.0 < a.minor < a.major or not np.isfinite(a.major):
        print(f"--minor: expected 0 < minor < major, got minor {a.minor}, major {a.major}",
              file=sys.stderr)
        return 2
    for name in ("segments", "rings"):
        if not 3 <= getattr(a, name) <= 4096:
            print(f"--{name}: expected an integer in [3, 4096], got {getattr(a, name)}",
                  file=sys.stderr)
            return 2
    size = a.segments * a.rings * (24 + 2 * 13) + 300
    if size > MAX_BYTES:
        print(f"--segments: the mesh would take about {size} bytes (> {MAX_BYTES}); use fewer "
              f"segments or rings", file=sys.stderr)
        return 2
    if not a.out.parent.is_dir():
        print(f"--out: folder not found: {a.out.parent}", file=sys.stderr)
        return 2
    v, f, n = torus(a.major, a.minor, a.segments, a.rings)
    data = write_ply(a.out, v, f, n)
    print(f"{a.out}: {len(v)} vertices, {len(f)} triangles, {len(data)} bytes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
