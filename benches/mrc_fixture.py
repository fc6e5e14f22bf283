#!/usr/bin/env python3
"""MRC maps written by `mrcfile` (the CCP-EM reference library), to
cross-check tetralod's MRC reader against an independent writer (not run
by CI).

    python3 -m venv /tmp/mv && /tmp/mv/bin/pip install mrcfile numpy
    /tmp/mv/bin/python benches/mrc_fixture.py OUT_DIR [--tetralod PATH]

Writes, in OUT_DIR, maps of i8, i16, u16, f16 and f32 samples (modes 0,
1, 6, 12, 2) with a voxel size and an origin, plain (`.mrc`) and gzipped
(`.map.gz`), one with an extended header, one with axes permuted (MAPC
MAPR MAPS 3 1 2), and beside each the samples tetralod must read as
little-endian f32 in the file's order (`NAME.f32`). With `--tetralod`, each
file is described (`info --json`), encoded losslessly (`--integer`, or f32
for data read as float) in memory and streamed (which must write the same
store) and decoded, and the decoded samples are compared with those
mrcfile wrote. Files tetralod must refuse (complex samples, a file cut
short) are checked to fail naming the file.
"""

import gzip
import os
import shutil
import sys

import mrcfile
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fixture_check import fixture_main, smooth_field  # noqa: E402

TYPE = {"int8": "i16", "int16": "i16", "uint16": "u16", "float16": "f32", "float32": "f32"}


def field(shape, dtype, seed):
    if dtype == "float16":
        return smooth_field(shape, "float32", seed).astype(np.float16)
    return smooth_field(shape, dtype, seed)


def write(path, data, voxel, origin, extended=None, axes=None):
    with mrcfile.new(path, overwrite=True, compression="gzip" if path.endswith(".gz") else None) as m:
        m.set_data(data)
        m.voxel_size = voxel
        m.header.origin = tuple(origin)
        if extended is not None:
            m.set_extended_header(extended)
        if axes:
            m.header.mapc, m.header.mapr, m.header.maps = axes


def files(out):
    cases = []
    for i, dtype in enumerate(TYPE):
        data = field((7, 11, 13), dtype, i)
        voxel, origin = (0.5 + i, 0.75, 2.0), [-10.0 * i, 2.5, 30.0]
        for ext in ("mrc", "map.gz"):
            name = f"{dtype}.{ext}"
            write(os.path.join(out, name), data, voxel, origin)
            cases.append((name, data, list(voxel), origin))
    data = field((5, 6, 7), "float32", 7)
    extended = np.zeros(3, dtype=[("a", "<i4"), ("b", "<f4")])
    write(os.path.join(out, "extended.mrc"), data, (1.0, 1.0, 1.0), [0, 0, 0], extended)
    cases.append(("extended.mrc", data, [1.0, 1.0, 1.0], [0.0, 0.0, 0.0]))
    # Columns along Z, rows along X, sections along Y: the file's axes get
    # the spacing and origin of those physical axes.
    write(os.path.join(out, "permuted.mrc"), data, (1.0, 2.0, 3.0), [10, 20, 30], axes=(3, 1, 2))
    cases.append(("permuted.mrc", data, [3.0, 1.0, 2.0], [30.0, 10.0, 20.0]))
    return cases


def refused(out):
    data = field((3, 4, 5), "float32", 9)
    write(os.path.join(out, "complex.mrc"), data.astype(np.complex64), (1, 1, 1), [0, 0, 0])
    write(os.path.join(out, "whole.mrc"), data, (1, 1, 1), [0, 0, 0])
    with open(os.path.join(out, "whole.mrc"), "rb") as f:
        cut = f.read()[:-5]
    with open(os.path.join(out, "cut.mrc"), "wb") as f:
        f.write(cut)
    os.remove(os.path.join(out, "whole.mrc"))
    return ["complex.mrc", "cut.mrc"]


if __name__ == "__main__":
    fixture_main(__doc__, files, refused, TYPE)
