#!/usr/bin/env python3
"""NumPy arrays written by NumPy itself (`numpy.save`), to cross-check
tetralod's `.npy` reader against an independent writer (not run by CI).

    python3 -m venv /tmp/nv && /tmp/nv/bin/pip install numpy
    /tmp/nv/bin/python benches/npy_fixture.py OUT_DIR [--tetralod PATH]

Writes, in OUT_DIR, `.npy` files of bool, u8, i8, i16, u16, i32, u32, i64,
u64, f16, f32 and f64 samples: `volume[z, y, x]` in C order, its transpose in Fortran
order, both byte orders, one with a leading axis of size 1; and beside
each the samples tetralod must read as little-endian f32, x fastest
(`NAME.f32`). With `--tetralod`, each file is described (`info --json`),
encoded losslessly (`--integer`, or f32 for data read as float) in memory
and streamed (which must write the same store) and decoded, and the
decoded samples are compared with those NumPy wrote. Files tetralod must
refuse (an `.npz` archive, complex, 128-bit floats, a 2-D array, a
structured array) are checked to fail naming the file.
"""

import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fixture_check import fixture_main, smooth_field  # noqa: E402

TYPE = {"bool": "u8", "uint8": "u8", "int8": "i16", "int16": "i16", "uint16": "u16",
        "int32": "f32", "uint32": "f32", "int64": "f32", "uint64": "f32", "float16": "f32",
        "float32": "f32", "float64": "f32"}


def field(shape, dtype, seed):
    """The shared test field (a mask for bool), within f32's exact integers."""
    if dtype == "bool":
        return smooth_field(shape, "uint8", seed) > 127
    if dtype == "float16":
        return smooth_field(shape, "float32", seed).astype(np.float16)
    return smooth_field(shape, dtype, seed, bound=2**23)


def files(out):
    cases = []
    shape = (7, 11, 13)
    for i, dtype in enumerate(TYPE):
        data = field(shape, dtype, i)
        orders = ["<", ">"] if data.dtype.itemsize > 1 else ["|"]
        for order in orders:
            d = data.astype(data.dtype.newbyteorder(order))
            tag = {"<": "le", ">": "be", "|": "byte"}[order]
            for layout, array in [("c", d), ("fortran", d.T), ("batch", d[np.newaxis])]:
                name = f"{dtype}_{tag}_{layout}.npy"
                np.save(os.path.join(out, name), array)
                cases.append((name, data, [1.0, 1.0, 1.0], [0.0, 0.0, 0.0]))
    assert np.load(os.path.join(out, "float64_be_fortran.npy")).flags.f_contiguous
    return cases


def refused(out):
    data = field((3, 4, 5), "float32", 9)
    np.savez(os.path.join(out, "arrays.npz"), a=data)
    np.save(os.path.join(out, "complex.npy"), data.astype(np.complex64))
    np.save(os.path.join(out, "long.npy"), data.astype(np.longdouble))
    np.save(os.path.join(out, "image.npy"), data[0])
    pairs = np.zeros((3, 4, 5), dtype=[("a", "<f4"), ("b", "<f4")])
    np.save(os.path.join(out, "structured.npy"), pairs)
    return ["arrays.npz", "complex.npy", "long.npy", "image.npy",
            "structured.npy"]


if __name__ == "__main__":
    fixture_main(__doc__, files, refused, TYPE)
