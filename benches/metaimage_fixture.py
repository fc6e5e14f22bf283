#!/usr/bin/env python3
"""MetaImage files written by SimpleITK (ITK's MetaIO), to cross-check
tetralod's reader against an independent writer (not run by CI).

    python3 -m venv /tmp/mv && /tmp/mv/bin/pip install SimpleITK numpy
    /tmp/mv/bin/python benches/metaimage_fixture.py OUT_DIR [--tetralod PATH]

Writes, in OUT_DIR, `.mha` files (data attached, raw and zlib-compressed)
and `.mhd` headers with their `.raw` or `.zraw` data files, of u8, i16, u16
and f32 samples, and of i8, i32, u32 and f64 (read as i16 and f32), with a
spacing and an origin, and beside each the samples
tetralod must read as little-endian f32, x fastest (`NAME.f32`). With
`--tetralod`, each file is described (`info --json`: dims, spacing,
origin, sample type, which must be SimpleITK's), encoded losslessly
(`encode --integer`, or f32 for float data) in memory and streamed (which
must write the same store) and decoded, and the decoded samples are
compared with those SimpleITK wrote. Files tetralod must refuse (a vector
image, a 64-bit integer image) are checked to fail naming the file.
"""

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fixture_check import round_trip, run  # noqa: E402
import SimpleITK as sitk

TYPE = {"uint8": "u8", "uint16": "u16", "int16": "i16", "float32": "f32", "int8": "i16",
        "int32": "f32", "uint32": "f32", "float64": "f32"}


def field(shape, dtype, seed):
    """Samples with structure, in range of `dtype` (shape z, y, x)."""
    rng = np.random.default_rng(seed)
    idx = np.indices(shape).sum(axis=0).astype(np.float64)
    if np.dtype(dtype).kind == "f":
        return (np.sin(idx * 0.3) * 100 + rng.normal(size=shape)).astype(dtype)
    info = np.iinfo(dtype)
    smooth = (np.sin(idx * 0.2) * 0.45 + 0.5) * (info.max - info.min) + info.min
    noise = rng.integers(-3, 4, size=shape)
    return np.clip(smooth + noise, info.min, info.max).astype(dtype)


def images(out):
    """(name, samples, spacing, origin) of every file written."""
    cases = []
    shape = (9, 21, 23)
    types = ["uint8", "int16", "uint16", "float32", "int8", "int32", "uint32", "float64"]
    for i, dtype in enumerate(types):
        data = field(shape, dtype, i)
        if dtype in ("int32", "uint32"):
            # Within f32's exact integers.
            data = (data.astype(np.int64) >> 8).astype(dtype)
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
    """Files tetralod must refuse: a vector image and a 64-bit integer one."""
    data = field((5, 6, 7), "uint8", 9)
    rgb = sitk.Compose([sitk.GetImageFromArray(data)] * 3)
    sitk.WriteImage(rgb, os.path.join(out, "rgb.mha"))
    sitk.WriteImage(sitk.GetImageFromArray(data.astype(np.int64)), os.path.join(out, "i64.mha"))
    return ["rgb.mha", "i64.mha"]


def check(tetralod, out, name, data, spacing, origin):
    """Describes, encodes (in memory and streamed), decodes, compares."""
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
    cases = images(a.out)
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
