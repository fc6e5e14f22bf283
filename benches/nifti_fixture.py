#!/usr/bin/env python3
"""NIfTI-1 and NIfTI-2 files and pairs written by nibabel, to cross-check tetralod's reader
against an independent writer (not run by CI).

    python3 -m venv /tmp/nv && /tmp/nv/bin/pip install nibabel numpy
    /tmp/nv/bin/python benches/nifti_fixture.py OUT_DIR [--tetralod PATH]

Writes, in OUT_DIR, `.nii` and `.nii.gz` files of u8, i8, i16, u16, i32,
u32, i64, u64, f32 and f64 samples with a spacing and an origin (the
affine's diagonal and translation), NIfTI-2 files and NIfTI-1 and NIfTI-2
`.hdr`/`.img` pairs (plain and gzipped) of some of them, and beside each the samples tetralod
must read as little-endian f32, x fastest (`NAME.f32`). With `--tetralod`,
each file is described (`info --json`), encoded losslessly (`--integer`,
or f32 for data read as float) in memory and streamed (which must write the
same store) and decoded, and the decoded samples are compared with those
nibabel wrote. Files tetralod must refuse (complex64, RGB, a 4-D series)
are checked to fail naming the file.
"""

import os
import sys

import nibabel as nib
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fixture_check import fixture_main, smooth_field  # noqa: E402

TYPE = {"uint8": "u8", "int8": "i16", "int16": "i16", "uint16": "u16", "int32": "f32",
        "uint32": "f32", "int64": "f32", "uint64": "f32", "float32": "f32", "float64": "f32"}


def save(data_zyx, spacing, origin, path, dtype=None, kind=nib.Nifti1Image):
    """`data` (z, y, x) as NIfTI's (x, y, z) array with that affine."""
    affine = np.diag(list(spacing) + [1.0])
    affine[:3, 3] = origin
    img = kind(np.ascontiguousarray(data_zyx.transpose(2, 1, 0)), affine,
               dtype=dtype or data_zyx.dtype)
    # No scaling: the samples stay those written.
    img.header.set_slope_inter(1.0, 0.0)
    nib.save(img, path)


def files(out):
    cases = []
    for i, dtype in enumerate(TYPE):
        data = smooth_field((7, 11, 13), dtype, i, bound=2**23)
        spacing, origin = [0.5 + i, 0.75, 2.0], [-10.0 * i, 2.5, 30.0]
        for ext in ("nii", "nii.gz"):
            name = f"{dtype}.{ext}"
            save(data, spacing, origin, os.path.join(out, name))
            cases.append((name, data, spacing, origin))
        if dtype in ("uint8", "int16", "float32", "float64"):
            kinds = [("two", "nii", nib.Nifti2Image), ("pair1", "img", nib.Nifti1Pair),
                     ("pair2", "hdr", nib.Nifti2Pair), ("pair1gz", "img.gz", nib.Nifti1Pair)]
            for tag, ext, kind in kinds:
                name = f"{dtype}_{tag}.{ext}"
                save(data, spacing, origin, os.path.join(out, name), kind=kind)
                cases.append((name, data, spacing, origin))
    return cases


def refused(out):
    data = smooth_field((3, 4, 5), "float32", 9)
    save(data.astype(np.complex64), [1, 1, 1], [0, 0, 0], os.path.join(out, "complex.nii"))
    rgb = np.zeros((5, 4, 3), dtype=[("R", "u1"), ("G", "u1"), ("B", "u1")])
    nib.save(nib.Nifti1Image(rgb, np.eye(4)), os.path.join(out, "rgb.nii"))
    series = np.zeros((5, 4, 3, 2), np.float32)
    nib.save(nib.Nifti1Image(series, np.eye(4)), os.path.join(out, "series.nii"))
    return ["complex.nii", "rgb.nii", "series.nii"]


if __name__ == "__main__":
    fixture_main(__doc__, files, refused, TYPE)
