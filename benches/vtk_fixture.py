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

import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fixture_check import fixture_main, smooth_field  # noqa: E402
import vtk
from vtk.util.numpy_support import numpy_to_vtk

TYPE = {"uint8": "u8", "int8": "i16", "int16": "i16", "uint16": "u16", "int32": "f32",
        "uint32": "f32", "float32": "f32", "float64": "f32"}


def field(shape, dtype, seed):
    """The shared test field, within f32's exact integers."""
    return smooth_field(shape, dtype, seed, bound=2**23)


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


if __name__ == "__main__":
    fixture_main(__doc__, files, refused, TYPE)
