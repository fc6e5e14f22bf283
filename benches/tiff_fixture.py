#!/usr/bin/env python3
"""TIFF stacks written by tifffile, to cross-check tetralod's reader
against an independent writer (not run by CI).

    python3 -m venv /tmp/tv && /tmp/tv/bin/pip install tifffile imagecodecs numpy
    /tmp/tv/bin/python benches/tiff_fixture.py OUT_DIR [--tetralod PATH]

Writes, in OUT_DIR, multi-page TIFF and BigTIFF files and folders of
single-page slices (u8, u16, i16 and f32; uncompressed, LZW, Deflate and
PackBits; strips and tiles; the horizontal and floating-point predictors;
big-endian files; ImageJ spacing and resolution tags; WhiteIsZero) and
beside each the samples tetralod must read, as little-endian f32, x
fastest (`NAME.f32`), with the spacing and sample type it must report
(`NAME.json`). With `--tetralod`, each fixture is described (`info
--json`: dims, spacing, origin, sample type), encoded losslessly (`encode
--integer`, or f32 for float data) in memory and streamed (`--streaming`,
which must write the same store) and decoded, and the decoded samples are
compared with those. Files tetralod must refuse (RGB, an ImageJ
hyperstack) are checked to fail naming the file.
"""

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fixture_check import check_refused, round_trip, run, smooth_field as field  # noqa: E402
import tifffile


def stacks(out):
    """Multi-page files: (name, samples read, spacing, sample type)."""
    cases = []

    def add(name, data, spacing, want=None, **kw):
        tifffile.imwrite(os.path.join(out, name), data, **kw)
        cases.append((name, data if want is None else want, spacing, data.dtype))

    shape = (9, 21, 23)
    # ImageJ hyperstack layout with one channel and frame: z from spacing=,
    # x and y from the resolution tags.
    add("imagej_u16.tif", field(shape, "uint16", 1), [0.25, 0.5, 2.0], imagej=True,
        resolution=(4.0, 2.0), metadata={"spacing": 2.0, "unit": "um", "axes": "ZYX"})
    add("bigtiff_f32.tif", field(shape, "float32", 2), [0.5, 0.5, 0.5], bigtiff=True,
        resolution=(2.0, 2.0))
    add("plain_u8.tif", field(shape, "uint8", 3), [1.0, 1.0, 1.0])
    add("i16_lzw.tif", field(shape, "int16", 4), [1.0, 1.0, 1.0], compression="lzw")
    add("u16_deflate.tif", field(shape, "uint16", 5), [1.0, 1.0, 1.0],
        compression="zlib")
    add("u8_packbits.tif", field(shape, "uint8", 6), [1.0, 1.0, 1.0],
        compression="packbits")
    add("u16_deflate_predictor.tif", field(shape, "uint16", 7), [1.0, 1.0, 1.0],
        compression="zlib", predictor=True)
    add("u16_lzw_tiles.tif", field((5, 40, 37), "uint16", 8), [1.0, 1.0, 1.0],
        compression="lzw", tile=(16, 16))
    add("big_u16_lzw_strips.tif", field((6, 33, 31), "uint16", 9), [1.0, 1.0, 1.0],
        bigtiff=True, compression="lzw", rowsperstrip=5)
    add("f32_deflate_tiles.tif", field((4, 32, 48), "float32", 10), [1.0, 1.0, 1.0],
        compression="zlib", tile=(16, 32), photometric="minisblack")
    # LZW tiles and strips through every path of the LZW decoding: the
    # floating-point predictor, big-endian files, signed samples, WhiteIsZero.
    add("f32_lzw_fpredictor_tiles.tif", field((3, 40, 37), "float32", 13), [1.0, 1.0, 1.0],
        compression="lzw", predictor=3, tile=(16, 16), photometric="minisblack")
    add("u16be_lzw_predictor_tiles.tif", field((3, 40, 37), ">u2", 14), [1.0, 1.0, 1.0],
        compression="lzw", predictor=True, tile=(16, 16), photometric="minisblack",
        byteorder=">")
    add("i16_lzw_predictor_strips.tif", field(shape, "int16", 15), [1.0, 1.0, 1.0],
        compression="lzw", predictor=True, rowsperstrip=4)
    white16 = field((3, 40, 37), "uint16", 16)
    add("u16_lzw_miniswhite_tiles.tif", white16, [1.0, 1.0, 1.0], want=65535 - white16,
        compression="lzw", tile=(16, 16), photometric="miniswhite")
    white = field(shape, "uint8", 11)
    add("u8_miniswhite.tif", white, [1.0, 1.0, 1.0], want=255 - white,
        photometric="miniswhite")
    return cases


def folders(out):
    """Folders of single-page files, named so that natural order matters."""
    cases = []
    for name, dtype, kw, spacing in [
        ("slices_u8", "uint8", {}, [1.0, 1.0, 1.0]),
        ("slices_u16_lzw", "uint16", {"compression": "lzw", "resolution": (2.0, 2.0)},
         [0.5, 0.5, 0.5]),
        ("slices_f32_deflate", "float32", {"compression": "zlib"}, [1.0, 1.0, 1.0]),
    ]:
        data = field((12, 17, 19), dtype, len(name))
        d = os.path.join(out, name)
        os.makedirs(d, exist_ok=True)
        for z in reversed(range(data.shape[0])):
            tifffile.imwrite(os.path.join(d, f"slice_{z + 1}.tif"), data[z], **kw)
        cases.append((name, data, spacing, data.dtype))
    return cases


def refused(out):
    """Files that must be refused, naming them."""
    rgb = np.zeros((4, 10, 10, 3), np.uint8)
    tifffile.imwrite(os.path.join(out, "rgb.tif"), rgb, photometric="rgb")
    hyper = field((3, 2, 10, 10), "uint16", 12)
    tifffile.imwrite(os.path.join(out, "hyperstack.tif"), hyper, imagej=True,
                     metadata={"axes": "ZCYX"})
    return ["rgb.tif", "hyperstack.tif"]


TYPE = {"uint8": "u8", "uint16": "u16", "int16": "i16", "float32": "f32", ">u2": "u16"}


def check(tetralod, out, name, data, spacing, dtype):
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
        if got["origin"] != [0.0, 0.0, 0.0]:
            problems.append(f"origin {got['origin']}, want 0")
        if got["sample_type"] != TYPE[str(dtype)]:
            problems.append(f"sample type {got['sample_type']}, want {TYPE[str(dtype)]}")
    problems += round_trip(tetralod, path, data, data.dtype.kind == "f")
    print(f"{'ok' if not problems else 'DIFFERS'}  {name}  {'; '.join(problems)}")
    return not problems


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out")
    p.add_argument("--tetralod", help="the tetralod binary to check")
    a = p.parse_args()
    os.makedirs(a.out, exist_ok=True)
    cases = stacks(a.out) + folders(a.out)
    bad = refused(a.out)
    for name, data, spacing, dtype in cases:
        stem = name.removesuffix(".tif")
        data.astype("<f4").tofile(os.path.join(a.out, stem + ".f32"))
        with open(os.path.join(a.out, stem + ".json"), "w") as f:
            json.dump({"input": name, "dims": data.shape[::-1], "spacing": spacing,
                       "sample_type": TYPE[str(dtype)]}, f)
    if a.tetralod:
        results = [check(a.tetralod, a.out, *c) for c in cases]
        results += [check_refused(a.tetralod, a.out, name) for name in bad]
        print(f"{sum(results)} passed, {len(results) - sum(results)} failed")
        sys.exit(0 if all(results) else 1)


if __name__ == "__main__":
    main()
