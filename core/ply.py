"""A small PLY reader and writer (numpy only): triangle meshes, ASCII or binary.

    >>> vertices, faces, normals = read_ply("torus.ply")   # (V, 3) f64, (F, 3) i64, (V, 3)|None
    >>> write_ply("out.ply", vertices, faces, normals)      # binary little endian, float32

Reads ``format ascii 1.0``, ``binary_little_endian 1.0`` and ``binary_big_endian 1.0``; the
``vertex`` element's ``x, y, z`` (and ``nx, ny, nz`` when all three are present) and the
``face`` element's ``vertex_indices`` (or ``vertex_index``) list; polygons are split into
triangle fans; every other element and property is read past. Anything else is a `PlyError`
with a one-line message.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2",
          "int16": "i2", "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4",
          "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4", "double": "f8",
          "float64": "f8"}
_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}


class PlyError(ValueError):
    """A PLY file that cannot be read as a triangle mesh; one line saying why."""


def _header(data: bytes) -> tuple[str, list, int]:
    """(format, [(element, count, [(name, type, list count type | None)])], body offset)."""
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise PlyError("not a PLY file (no 'ply' magic or no 'end_header')")
    body = data.find(b"\n", end) + 1
    if body == 0:
        raise PlyError("header ends without a newline")
    fmt, elements = None, []
    for raw in data[:end].decode("ascii", "replace").splitlines()[1:]:
        words = raw.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format":
            if len(words) != 3 or words[1] not in _FORMATS or words[2] != "1.0":
                raise PlyError(f"unsupported format line {raw.strip()!r}")
            fmt = words[1]
        elif words[0] == "element" and len(words) == 3 and words[2].isdigit():
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property" and elements:
            if words[1] == "list" and len(words) == 5 and words[2] in _TYPES \
                    and words[3] in _TYPES:
                elements[-1][2].append((words[4], _TYPES[words[3]], _TYPES[words[2]]))
            elif len(words) == 3 and words[1] in _TYPES:
                elements[-1][2].append((words[2], _TYPES[words[1]], None))
            else:
                raise PlyError(f"unsupported property line {raw.strip()!r}")
        else:
            raise PlyError(f"unexpected header line {raw.strip()!r}")
    if fmt is None:
        raise PlyError("no format line in the header")
    return fmt, elements, body


def _read_binary(buf: memoryview, pos: int, bo: str, count: int, props: list) -> tuple:
    """Columns of one binary element: ({name: array or list of arrays}, new position)."""
    if all(lt is None for _, _, lt in props):
        dt = np.dtype([(n, bo + t) for n, t, _ in props])
        if pos + dt.itemsize * count > len(buf):
            raise PlyError("file ends inside the data")
        rec = np.frombuffer(buf, dt, count, pos)
        return {n: rec[n] for n, _, _ in props}, pos + dt.itemsize * count
    if len(props) == 1:  # the common face layout: one list; try "every polygon has 3"
        name, t, lt = props[0]
        dt = np.dtype([("n", bo + lt), ("i", bo + t, 3)])
        if pos + dt.itemsize * count <= len(buf):
            rec = np.frombuffer(buf, dt, count, pos)
            if np.all(rec["n"] == 3):
                return {name: rec["i"]}, pos + dt.itemsize * count
    cols: dict[str, list] = {n: [] for n, _, _ in props}
    for _ in range(count):
        for n, t, lt in props:
            if lt is None:
                size = np.dtype(t).itemsize
                if pos + size > len(buf):
                    raise PlyError("file ends inside the data")
                cols[n].append(np.frombuffer(buf, bo + t, 1, pos)[0])
                pos += size
            else:
                ls, size = np.dtype(lt).itemsize, np.dtype(t).itemsize
                if pos + ls > len(buf):
                    raise PlyError("file ends inside the data")
                m = int(np.frombuffer(buf, bo + lt, 1, pos)[0])
                if pos + ls + m * size > len(buf):
                    raise PlyError("file ends inside the data")
                cols[n].append(np.frombuffer(buf, bo + t, m, pos + ls))
                pos += ls + m * size
    return cols, pos


def _read_ascii(lines: list[bytes], start: int, count: int, props: list) -> tuple:
    cols: dict[str, list] = {n: [] for n, _, _ in props}
    if start + count > len(lines):
        raise PlyError("file ends inside the data")
    for line in lines[start:start + count]:
        words, i = line.split(), 0
        try:
            for n, _, lt in props:
                if lt is None:
                    cols[n].append(float(words[i]))
                    i += 1
                else:
                    m = int(words[i])
                    cols[n].append(np.array([int(w) for w in words[i + 1:i + 1 + m]]))
                    if len(cols[n][-1]) != m:
                        raise IndexError
                    i += 1 + m
        except (IndexError, ValueError):
            raise PlyError(f"malformed data line {line[:60]!r}") from None
    return cols, start + count


def _triangles(polys) -> np.ndarray:
    if isinstance(polys, np.ndarray) and polys.ndim == 2 and polys.shape[1] == 3:
        return polys.astype(np.int64)
    tris = []
    for p in polys:
        if len(p) < 3:
            raise PlyError(f"a face with {len(p)} vertices (expected at least 3)")
        tris += [(p[0], p[j], p[j + 1]) for j in range(1, len(p) - 1)]
    return np.asarray(tris, dtype=np.int64).reshape(-1, 3)


def read_ply(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(vertices (V, 3) float64, faces (F, 3) int64, normals (V, 3) float64 or None)."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise PlyError(f"file not found: {path}") from None
    except OSError as e:
        raise PlyError(f"cannot read {path}: {e.strerror}") from None
    fmt, elements, body = _header(data)
    got: dict[str, dict] = {}
    if fmt == "ascii":
        lines = [ln for ln in data[body:].splitlines() if ln.strip()]
        pos = 0
        for name, count, props in elements:
            got[name], pos = _read_ascii(lines, pos, count, props)
    else:
        buf, pos = memoryview(data), body
        for name, count, props in elements:
            got[name], pos = _read_binary(buf, pos, _FORMATS[fmt], count, props)
    vert = got.get("vertex")
    if vert is None or not all(c in vert for c in "xyz"):
        raise PlyError("no vertex element with x, y, z")
    v = np.stack([np.asarray(vert[c], dtype=np.float64) for c in "xyz"], axis=-1)
    normals = None
    if all(c in vert for c in ("nx", "ny", "nz")):
        normals = np.stack([np.asarray(vert[c], dtype=np.float64)
                            for c in ("nx", "ny", "nz")], axis=-1)
    face = got.get("face", {})
    polys = face.get("vertex_indices", face.get("vertex_index"))
    if polys is None:
        raise PlyError("no face element with a vertex_indices list")
    f = _triangles(polys)
    if len(f) == 0:
        raise PlyError("no faces")
    if not np.all(np.isfinite(v)) or (normals is not None and not np.all(np.isfinite(normals))):
        raise PlyError("non-finite vertex values")
    if f.min() < 0 or f.max() >= len(v):
        raise PlyError(f"face index out of range (vertices 0..{len(v) - 1}, got "
                       f"{f.min()}..{f.max()})")
    return v, f, normals


def write_ply(path: str | Path, vertices: np.ndarray, faces: np.ndarray,
              normals: np.ndarray | None = None) -> bytes:
    """Write a binary little-endian PLY (float32 positions and normals, uchar + int32 faces);
    returns the bytes written. Deterministic: the same arrays give the same bytes."""
    v = np.asarray(vertices, dtype="<f4")
    cols = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if normals is not None:
        cols += [("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4")]
    rec = np.zeros(len(v), dtype=cols)
    for i, c in enumerate("xyz"):
        rec[c] = v[:, i]
    if normals is not None:
        for i, c in enumerate(("nx", "ny", "nz")):
            rec[c] = np.asarray(normals, dtype="<f4")[:, i]
    frec = np.zeros(len(faces), dtype=[("n", "u1"), ("i", "<i4", 3)])
    frec["n"] = 3
    frec["i"] = np.asarray(faces, dtype="<i4")
    head = ["ply", "format binary_little_endian 1.0", f"element vertex {len(v)}"]
    head += [f"property float {c}" for c, _ in cols]
    head += [f"element face {len(frec)}", "property list uchar int vertex_indices",
             "end_header"]
    data = ("\n".join(head) + "\n").encode("ascii") + rec.tobytes() + frec.tobytes()
    Path(path).write_bytes(data)
    return data
