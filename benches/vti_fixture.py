#!/usr/bin/env python3
"""VTK XML images written by VTK itself (`vtkXMLImageDataWriter`), to
cross-check tetralod's `.vti` reader against an independent writer (not
run by CI).

    python3 -m venv /tmp/vv && /tmp/vv/bin/pip install vtk numpy
    /tmp/vv/bin/python benches/vti_fixture.py OUT_DIR [--tetralod PATH]

Writes, in OUT_DIR, `.vti` images of u8, i8, i16, u16, i32, u32, i64, u64,
f32 and f64 point scalars with a spacing and an origin (an extent not
starting at 0, a second point array and cell data beside them) in every
mode the writer has: ASCII, inline binary, appended raw and appended
base64; uncompressed, zlib and LZ4 (blocks of 32 KiB, so that the larger
images span several); UInt32 and UInt64 headers; little- and big-endian;
and `.pvti` images of VTK's analytic wavelet in 4 and 8 pieces with
ghost points (`vtkXMLPImageDataWriter`).
Beside each, the samples tetralod must read as little-endian f32, x fastest
(`NAME.f32`). With `--tetralod`, each file is described (`info --json`),
encoded losslessly (`--integer`, or f32 for data read as float) in memory
and streamed (which must write the same store; ASCII files are read whole
by both) and decoded, and the decoded samples are compared with those VTK
wrote. Files tetralod must refuse (LZMA compression, cell data only, a
vector array, a polygon mesh named .vti) are checked to fail naming the
file.
"""

import itertools
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fixture_check import fixture_main, smooth_field  # noqa: E402
import vtk
from vtk.util.numpy_support import numpy_to_vtk

TYPE = {"uint8": "u8", "int8": "i16", "int16": "i16", "uint16": "u16", "int32": "f32",
        "uint32": "f32", "int64": "f32", "uint64": "f32", "float32": "f32", "float64": "f32"}
START = (3, -2, 5)


def field(shape, dtype, seed):
    """The shared test field, within f32's exact integers."""
    return smooth_field(shape, dtype, seed, bound=2**23)


def image(data, spacing, origin, cell=False, components=1):
    img = vtk.vtkImageData()
    nz, ny, nx = data.shape[:3]
    img.SetExtent(START[0], START[0] + nx - 1, START[1], START[1] + ny - 1,
                  START[2], START[2] + nz - 1)
    img.SetSpacing(*spacing)
    img.SetOrigin(*origin)
    arr = numpy_to_vtk(data.reshape(-1, components), deep=True)
    arr.SetName("values")
    if cell:
        img.SetExtent(0, nx, 0, ny, 0, nz)
        img.GetCellData().SetScalars(arr)
        return img
    extra = numpy_to_vtk(np.arange(data.size // components, dtype=np.float32), deep=True)
    extra.SetName("first")
    img.GetPointData().AddArray(extra)
    img.GetPointData().SetScalars(arr)
    cells = numpy_to_vtk(np.zeros((nx - 1) * (ny - 1) * (nz - 1), np.float64), deep=True)
    cells.SetName("cells")
    img.GetCellData().AddArray(cells)
    return img


def write(img, path, mode="Appended", encode=False, compressor=None, wide=False, big=False):
    w = vtk.vtkXMLImageDataWriter()
    w.SetInputData(img)
    w.SetFileName(path)
    getattr(w, "SetDataModeTo" + mode)()
    w.SetEncodeAppendedData(encode)
    if compressor:
        getattr(w, "SetCompressorTypeTo" + compressor)()
    else:
        w.SetCompressorTypeToNone()
    w.SetHeaderTypeToUInt64() if wide else w.SetHeaderTypeToUInt32()
    w.SetByteOrderToBigEndian() if big else w.SetByteOrderToLittleEndian()
    assert w.Write() == 1, path


MODES = [("ascii", "Ascii", False), ("binary", "Binary", False),
         ("raw", "Appended", False), ("base64", "Appended", True)]


def files(out):
    cases = []
    for i, dtype in enumerate(TYPE):
        # Larger images of the wider types: several 32 KiB blocks.
        shape = (7, 11, 13) if i % 2 == 0 else (17, 23, 29)
        data = field(shape, dtype, i)
        spacing, origin = [0.5 + i, 0.75, 2.0], [-10.0 * i, 2.5, 30.0]
        # Where VTK puts the first sample: Origin + extent start · Spacing.
        first = [o + s * k for o, s, k in zip(origin, spacing, START)]
        combos = itertools.product(MODES, [None, "ZLib", "LZ4"], [False, True], [False, True])
        for (tag, mode, encode), compressor, wide, big in combos:
            if tag == "ascii" and (compressor or wide or big):
                continue
            name = f"{dtype}_{tag}_{compressor or 'none'}_{64 if wide else 32}_{'be' if big else 'le'}.vti"
            write(image(data, spacing, origin), os.path.join(out, name), mode, encode,
                  compressor, wide, big)
            cases.append((name, data, spacing, first))
    return cases + piece_files(out)


def write_pieces(source, path, pieces, encode, compressor):
    w = vtk.vtkXMLPImageDataWriter()
    w.SetInputConnection(source.GetOutputPort())
    w.SetFileName(path)
    w.SetNumberOfPieces(pieces)
    w.SetStartPiece(0)
    w.SetEndPiece(pieces - 1)
    w.SetGhostLevel(1)
    w.SetEncodeAppendedData(encode)
    getattr(w, "SetCompressorTypeTo" + compressor)()
    assert w.Write() == 1, path


def piece_files(out):
    """`.pvti` images of 4 and 8 pieces (ghost level 1), appended raw and
    base64, zlib and LZ4, of VTK's analytic wavelet (float32, spacing 1,
    origin 0): a source that makes each piece's extent on request, so the
    pieces are parts of the image, not copies of it."""
    from vtk.util.numpy_support import vtk_to_numpy
    cases = []
    extent = (START[0], START[0] + 28, START[1], START[1] + 22, START[2], START[2] + 16)
    wavelet = vtk.vtkRTAnalyticSource()
    wavelet.SetWholeExtent(*extent)
    wavelet.Update()
    whole = wavelet.GetOutput().GetPointData().GetScalars()
    data = vtk_to_numpy(whole).reshape(17, 23, 29).astype(np.float32)
    for pieces, encode, compressor in [(4, False, "ZLib"), (8, True, "LZ4")]:
        name = f"wavelet_{pieces}.pvti"
        write_pieces(wavelet, os.path.join(out, name), pieces, encode, compressor)
        with open(os.path.join(out, name)) as f:
            whole_extent = f'<Piece Extent="{" ".join(map(str, extent))}"'
            assert whole_extent not in f.read(), f"{name}: a piece is the whole image"
        cases.append((name, data, [1.0, 1.0, 1.0], [float(k) for k in START]))
    return cases


def refused(out):
    data = field((3, 4, 5), "float32", 9)
    write(image(data, [1, 1, 1], [0, 0, 0]), os.path.join(out, "lzma.vti"), compressor="LZMA")
    write(image(data, [1, 1, 1], [0, 0, 0], cell=True), os.path.join(out, "cells.vti"))
    vectors = np.stack([data] * 3, axis=-1)
    write(image(vectors, [1, 1, 1], [0, 0, 0], components=3), os.path.join(out, "vectors.vti"))
    mesh = vtk.vtkSphereSource()
    mesh.Update()
    w = vtk.vtkXMLPolyDataWriter()
    w.SetInputData(mesh.GetOutput())
    w.SetFileName(os.path.join(out, "mesh.vti"))
    w.Write()
    return ["lzma.vti", "cells.vti", "vectors.vti", "mesh.vti"]


if __name__ == "__main__":
    fixture_main(__doc__, files, refused, TYPE)
