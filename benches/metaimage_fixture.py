#!/usr/bin/env python3
"""MetaImage files written by SimpleITK (ITK's MetaIO), to cross-check
tetralod's reader against an independent writer (not run by CI).

    python3 -m venv /tmp/mv && /tmp/mv/bin/pip install SimpleITK numpy
    /tmp/mv/bin/python benches/metaimage_fixture.py OUT_DIR [--tetralod PATH]

Writes, in OUT_DIR, `.mha` files (data attached, raw and zlib-compressed)
and `.mhd` headers with their `.raw` or `.zraw` data files, of u8, i16, u16
and f32 samples, and of i8, i32, u32, i64, u64 and f64 (read as i16 and
f32), with a spacing and an origin, and beside each the samples tetralod
must read as little-endian f32, x fastest (`NAME.f32`). With
`--tetralod`, each file is described (`info --json`: dims, spacing,
origin, sample type, which must be SimpleITK's), encoded losslessly
(`encode --integer`, or f32 for float data) in memory and streamed (which
must write the same store) and decoded, and the decoded samples are
compared with those SimpleITK wrote. Files tetralod must refuse (a vector
image, a complex image) are checked to fail naming the file.
"""

import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fixture_check import fixture_main, smooth_field as field  # noqa: E402
import SimpleITK as sitk

TYPE = {"uint8": "u8", "uint16": "u16", "int16": "i16", "float32": "f32", "int8": "i16",
        "int32": "f32", "uint32": "f32", "int64": "f32", "uint64": "f32", "float64": "f32"}


def images(out):
    """(name, samples, spacing, origin) of every file written."""
    cases = []
    shape = (9, 21, 23)
    types = ["uint8", "int16", "uint16", "float32", "int8", "int32", "uint32", "int64", "uint64",
             "float64"]
    for i, dtype in enumerate(types):
        data = field(shape, dtype, i)
        if dtype in ("int32", "uint32", "int64", "uint64"):
            # The 32-bit field shifted within f32's exact integers.
            narrow = dtype.replace("64", "32")
            data = (field(shape, narrow, i).astype(np.int64) >> 8).astype(dtype)
        spacing = [0.5 + i, 0.75, 2.0]
        origin = [-10.0 * i, 2.5, 30.0]
        img = sitk.GetImageFromArray(data)
        img.SetSpacing(spacing)
        img.SetOrigin(origin)
        for ext, compress in [(".mha", False), (".mha", True), (".mhd", False), (".mhd", True)]:
            name = f"{dtype}{'_zlib' if compress else ''}{ext}"
            sitk.WriteImage(img, os.path.join(out, name), useCompression=compress)
            cases.append((name, data, spacing, origin))
    return cases


def refused(out):
    """Files tetralod must refuse: a vector image and a complex one."""
    data = field((5, 6, 7), "uint8", 9)
    rgb = sitk.Compose([sitk.GetImageFromArray(data)] * 3)
    sitk.WriteImage(rgb, os.path.join(out, "rgb.mha"))
    sitk.WriteImage(sitk.GetImageFromArray(data.astype(np.complex64)), os.path.join(out, "c64.mha"))
    return ["rgb.mha", "c64.mha"]


if __name__ == "__main__":
    fixture_main(__doc__, images, refused, TYPE)
