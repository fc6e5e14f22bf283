#!/usr/bin/env python3
"""Legacy VTK files written by VTK itself (`vtkStructuredPointsWriter`), to
cross-check tetralod's reader against an independent writer (not run by CI).

    python3 -m venv /tmp/vv && /tmp/vv/bin/pip install vtk numpy
    /tmp/vv/bin/python benches/vtk_fixture.py OUT_DIR [--tetralod PATH]

Writes, in OUT_DIR, binary and ASCII `.vtk` structured points of u8, i8,
i16, u16, i32, u32, f32 and f64 samples with a spacing and an origin (a
second point array after the first, as VTK writes several), and beside
each the samples tetralod must read as little-endian f32, x fastest
(`NAME.f32`). With `--tetralod`, each file is described (`info --json`:
dims, spacing, origin, sample type), encoded losslessly (`encode
--integer`, or f32 for data read as float) in memory and streamed (which
must write the same store; ASCII files are read whole by both) and decoded,
and the decoded samples are compared with those VTK wrote. Files tetralod
must refuse (a polygon mesh, cell data first, a vector array) are checked
to fail naming the file.
"""

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fixture_check import round_trip, run  # noqa: E402
import vtk
from vtk.util.numpy_support import numpy_to_vtk

TYPE = {"uint8": "u8", "int8": "i16", "int16": "i16", "uint16": "u16", "int32": "f32",
        "uint32": "f32", "float32": "f32", "float64": "f32"}


def field(shape, dtype, seed):
    """Samples with structure, in range of `dtype` (shape z, y, x)."""
    rng = np.random.default_rng(seed)
    idx = np.indices(shape).sum(axis=0).astype(np.float64)
    if np.dtype(dtype).kind == "f":
        return (np.sin(idx * 0.3) * 100 + rng.normal(size=shape)).astype(dtype)
    info = np.iinfo(dtype)
    lo, hi = max(info.min, -2**23), min(info.max, 2**23)
    smooth = (np.sin(idx * 0.2) * 0.45 + 0.5) * (hi - lo) + lo
    return np.clip(smooth + rng.integers(-3, 4, size=shape), lo, hi).astype(dtype)


def image(data, spacing, origin, cell=False, components=1):
    img = vtk.vtkImageData()
    nz, ny, nx = data.shape[:3]
    img.SetDimensions(nx, ny, nz)
    img.SetSpacing(*spacing)
    img.SetOrigin(*origin)
    arr = numpy_to_vtk(data.reshape(-1, components), deep=True)
    arr.SetName("values")
    if cell:
        img.SetDimensions(nx + 1, ny + 1, nz + 1)
        img.GetCellData().SetScalars(arr)
        other = numpy_to_vtk(np.zeros((nx + 1) * (ny + 1) * (nz + 1), np.float32), deep=True)
        other.SetName("p")
        img.GetPointData().SetScalars(other)
    else:
        img.GetPointData().SetScalars(arr)
        extra = numpy_to_vtk(np.arange(data.size, dtype=np.float32), deep=True)
        extra.SetName("second")
        img.GetPointData().AddArray(extra)
    return img


def write(img, path, binary):
    w = vtk.vtkStructuredPointsWriter()
    w.SetInputData(img)
    w.SetFileName(path)
    w.SetFileTypeToBinary() if binary else w.SetFileTypeToASCII()
    w.Write()


def files(out):
    cases = []
    shape = (7, 11, 13)
    for i, dtype in enumerate(TYPE):
        data = field(shape, dtype, i)
        spacing, origin = [0.5 + i, 0.75, 2.0], [-10.0 * i, 2.5, 30.0]
        for binary in (True, False):
            name = f"{dtype}_{'binary' if binary else 'ascii'}.vtk"
            write(image(data, spacing, origin), os.path.join(out, name), binary)
            cases.append((name, data, spacing, origin))
    return cases


def refused(out):
    data = field((3, 4, 5), "float32", 9)
    mesh = vtk.vtkSphereSource()
    mesh.Update()
    w = vtk.vtkPolyDataWriter()
    w.SetInputData(mesh.GetOutput())
    w.SetFileName(os.path.join(out, "mesh.vtk"))
    w.Write()
    write(image(data, [1, 1, 1], [0, 0, 0], cell=True), os.path.join(out, "cells.vtk"), True)
    vectors = np.stack([data] * 3, axis=-1)
    write(image(vectors, [1, 1, 1], [0, 0, 0], components=3), os.path.join(out, "vectors.vtk"),
          True)
    return ["mesh.vtk", "cells.vtk", "vectors.vtk"]


def check(tetralod, out, name, data, spacing, origin):
    problems = []
    path = os.path.join(out, name)
    info = run([tetralod, "info", path, "--json"])
    if info.returncode != 0:
        problems.append("info failed: " + info.stderr.strip())
    else:
        got = json.loads(info.stdout)
        if got["dims"] != list(data.shape[::-1]):
            problems.append(f"dims {got['dims']}, want {list(data.shape[::-1])}")
        if not np.allclose(got["spacing"], spacing, rtol=1e-9):
            problems.append(f"spacing {got['spacing']}, want {spacing}")
        if not np.allclose(got["origin"], origin, rtol=1e-9):
            problems.append(f"origin {got['origin']}, want {origin}")
        if got["sample_type"] != TYPE[str(data.dtype)]:
            problems.append(f"sample type {got['sample_type']}, want {TYPE[str(data.dtype)]}")
    problems += round_trip(tetralod, path, data, TYPE[str(data.dtype)] == "f32")
    print(f"{'ok' if not problems else 'DIFFERS'}  {name}  {'; '.join(problems)}")
    return not problems


def check_refused(tetralod, out, name):
    r = run([tetralod, "info", os.path.join(out, name), "--json"])
    ok = r.returncode != 0 and name in r.stderr
    print(f"{'ok' if ok else 'NOT REFUSED'}  {name} refused: {r.stderr.strip()[:160]}")
    return ok


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out")
    p.add_argument("--tetralod", help="the tetralod binary to check")
    a = p.parse_args()
    os.makedirs(a.out, exist_ok=True)
    cases = files(a.out)
    bad = refused(a.out)
    for name, data, _, _ in cases:
        data.astype("<f4").tofile(os.path.join(a.out, name.replace(".", "_") + ".f32"))
    if a.tetralod:
        results = [check(a.tetralod, a.out, *c) for c in cases]
        results += [check_refused(a.tetralod, a.out, name) for name in bad]
        print(f"{sum(results)} passed, {len(results) - sum(results)} failed")
        sys.exit(0 if all(results) else 1)


if __name__ == "__main__":
    main()
