#!/usr/bin/env python3
"""DICOM series written by pydicom, to cross-check tetralod's reader
against an independent writer (not run by CI).

    python3 -m venv /tmp/dv && /tmp/dv/bin/pip install pydicom numpy
    /tmp/dv/bin/python benches/dicom_fixture.py OUT_DIR [--tetralod PATH]

Writes, in OUT_DIR, folders of single-frame images (one series each unless
said otherwise): a CT-like series of 12-bit unsigned samples with
RescaleIntercept -1024 in explicit VR little endian, a signed one in
implicit VR, one in explicit VR big endian, one with a fractional
RescaleSlope (read as f32), an 8-bit one, an oblique series whose instance
numbers run against its positions, a folder of two series, and series
in RLE Lossless (pydicom's encoder), Deflated Explicit VR Little Endian
and JPEG Lossless (selection value 1, encoded by this script and, with
`pip install pylibjpeg pylibjpeg-libjpeg`, checked by decoding it with
pydicom and libjpeg); file names
are random and written in shuffled order. Beside each folder go the
rescaled samples tetralod must read, as little-endian f32, x fastest, z
along the slice normal (`NAME.f32`), with the spacing, origin and sample
type it must report (`NAME.json`). Also a series of uneven slice spacing,
which tetralod must refuse. With `--tetralod`, each series is described
(`info --json`), encoded losslessly (`encode --integer`, or f32 for
float data) in memory and streamed (`--streaming`, which must write the
same store) and decoded, and the decoded samples are compared with those.
"""

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fixture_check import round_trip, run  # noqa: E402
from pydicom.dataset import Dataset, FileMetaDataset
from pydicom.encaps import encapsulate
from pydicom.uid import (
    CTImageStorage,
    DeflatedExplicitVRLittleEndian,
    ExplicitVRBigEndian,
    ExplicitVRLittleEndian,
    ImplicitVRLittleEndian,
    JPEGLosslessSV1,
    RLELossless,
    generate_uid,
)

AXIAL = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0]


def series_spec(**kw):
    spec = dict(
        syntax=ExplicitVRLittleEndian, shape=(10, 18, 22), bits=16, stored_bits=12,
        signed=False, slope=1.0, intercept=-1024.0, pixel_spacing=(0.8, 0.7),
        orientation=AXIAL, first=(-120.5, -100.25, -50.0), step=2.5,
        instances_descending=False, gaps=None, uid=None, description=None,
        seed=0,
    )
    spec.update(kw)
    return spec


def stored_values(spec):
    """Stored samples (z, y, x) with structure, in range of the bits stored."""
    rng = np.random.default_rng(spec["seed"])
    shape = spec["shape"]
    bits = spec["stored_bits"]
    lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if spec["signed"] else (0, (1 << bits) - 1)
    idx = np.indices(shape).sum(axis=0).astype(np.float64)
    smooth = (np.sin(idx * 0.25) * 0.45 + 0.5) * (hi - lo) + lo
    v = np.clip(np.round(smooth) + rng.integers(-5, 6, size=shape), lo, hi)
    return v.astype(np.int64)


def jpeg_lossless(values, precision):
    """A JPEG Lossless stream (process 14, selection value 1, no point
    transform) of the 2-D `values`, of `precision` bits (two's complement
    bit patterns for signed data); one Huffman table giving each difference
    category a 5-bit code. pydicom has no JPEG Lossless encoder."""
    px = (values.astype(np.int64) & ((1 << precision) - 1)).astype(np.int64)
    h, w = px.shape
    pred = np.empty_like(px)
    pred[:, 1:] = px[:, :-1]
    pred[1:, 0] = px[:-1, 0]
    pred[0, 0] = 1 << (precision - 1)
    diff = (px - pred) % 65536
    diff[diff > 32768] -= 65536

    def seg(marker, body):
        return bytes([0xFF, marker]) + (len(body) + 2).to_bytes(2, "big") + bytes(body)

    out = bytearray([0xFF, 0xD8])
    out += seg(0xC3, [precision, h >> 8, h & 255, w >> 8, w & 255, 1, 1, 0x11, 0])
    out += seg(0xC4, [0] + [0, 0, 0, 0, 17] + [0] * 11 + list(range(17)))
    out += seg(0xDA, [1, 1, 0, 1, 0, 0])
    bits = []
    for d in diff.ravel():
        d = int(d)
        cat = abs(d).bit_length()
        bits.append(format(cat, "05b"))
        if 0 < cat < 16:
            bits.append(format((d - 1 if d < 0 else d) & ((1 << cat) - 1), f"0{cat}b"))
    s = "".join(bits)
    s += "1" * (-len(s) % 8)
    for i in range(0, len(s), 8):
        b = int(s[i:i + 8], 2)
        out.append(b)
        if b == 0xFF:
            out.append(0)
    return bytes(out + b"\xff\xd9")


def check_jpeg(ds, values):
    """Decodes the JPEG Lossless frame with pydicom's plugins (pylibjpeg's
    libjpeg), when installed, and fails unless it gives `values`."""
    try:
        got = ds.pixel_array
    except (RuntimeError, NotImplementedError, ValueError) as e:
        if not hasattr(check_jpeg, "said"):
            print(f"note: JPEG Lossless fixtures not decoded by pydicom ({e})".splitlines()[0])
            check_jpeg.said = True
        return
    if not np.array_equal(got.astype(np.int64), values):
        sys.exit("the JPEG Lossless encoder of this script is wrong: pydicom decodes otherwise")
    check_jpeg.checked = getattr(check_jpeg, "checked", 0) + 1


def normal(orientation):
    return np.cross(orientation[:3], orientation[3:])


def write_series(d, spec, rng):
    """Writes one series into folder `d`; returns (rescaled samples z, y, x,
    origin, z spacing, series UID)."""
    os.makedirs(d, exist_ok=True)
    stored = stored_values(spec)
    nz, ny, nx = stored.shape
    n = normal(spec["orientation"])
    steps = spec["gaps"] or [spec["step"]] * (nz - 1)
    offsets = np.concatenate([[0.0], np.cumsum(steps)])
    positions = [np.asarray(spec["first"]) + o * n for o in offsets]
    uid = spec["uid"] or generate_uid()
    study = generate_uid()
    big = spec["syntax"] == ExplicitVRBigEndian
    dtype = {(8, False): "u1", (8, True): "i1", (16, False): "u2", (16, True): "i2"}[
        (spec["bits"], spec["signed"])]
    dtype = np.dtype(dtype).newbyteorder(">" if big else "<")
    for z in rng.permutation(nz):
        meta = FileMetaDataset()
        meta.MediaStorageSOPClassUID = CTImageStorage
        meta.MediaStorageSOPInstanceUID = generate_uid()
        meta.TransferSyntaxUID = spec["syntax"]
        ds = Dataset()
        ds.file_meta = meta
        ds.SOPClassUID = CTImageStorage
        ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
        ds.Modality = "CT"
        ds.StudyInstanceUID = study
        ds.SeriesInstanceUID = uid
        if spec["description"]:
            ds.SeriesDescription = spec["description"]
        ds.InstanceNumber = int(nz - z if spec["instances_descending"] else z + 1)
        ds.ImagePositionPatient = [float(f"{c:.6f}") for c in positions[z]]
        ds.ImageOrientationPatient = [float(f"{c:.8f}") for c in spec["orientation"]]
        ds.PixelSpacing = list(spec["pixel_spacing"])
        ds.SliceThickness = spec["step"]
        ds.SamplesPerPixel = 1
        ds.PhotometricInterpretation = "MONOCHROME2"
        ds.Rows, ds.Columns = ny, nx
        ds.BitsAllocated = spec["bits"]
        ds.BitsStored = spec["stored_bits"]
        ds.HighBit = spec["stored_bits"] - 1
        ds.PixelRepresentation = int(spec["signed"])
        ds.RescaleSlope = spec["slope"]
        ds.RescaleIntercept = spec["intercept"]
        ds.PixelData = stored[z].astype(dtype).tobytes()
        ds["PixelData"].VR = "OB" if spec["bits"] == 8 else "OW"
        if spec["syntax"] == RLELossless:
            # pydicom's own RLE encoder.
            meta.TransferSyntaxUID = ExplicitVRLittleEndian
            ds.compress(RLELossless, stored[z].astype(dtype), generate_instance_uid=False)
        elif spec["syntax"] == JPEGLosslessSV1:
            ds.PixelData = encapsulate([jpeg_lossless(stored[z], spec["stored_bits"])])
            ds["PixelData"].VR = "OB"
            ds["PixelData"].is_undefined_length = True
            check_jpeg(ds, stored[z])
        name = "".join(rng.choice(list("ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789"), 10))
        ds.save_as(os.path.join(d, name), enforce_file_format=True)
    rescaled = stored * spec["slope"] + spec["intercept"]
    return rescaled, positions[0], spec["step"], uid


def cases(out):
    """(folder, rescaled samples, spacing, origin, sample type, extra args)."""
    rng = np.random.default_rng(42)
    found = []

    def add(name, spec, ty, args=(), folder=None):
        data, origin, dz, uid = write_series(os.path.join(out, folder or name), spec, rng)
        px = spec["pixel_spacing"]
        found.append((folder or name, name, data, [px[1], px[0], dz], list(origin), ty,
                      list(args)))
        return uid

    add("ct_explicit", series_spec(seed=1), "i16")
    add("ct_implicit", series_spec(syntax=ImplicitVRLittleEndian, signed=True,
                                   intercept=0.0, seed=2, step=1.25), "i16")
    add("ct_big_endian", series_spec(syntax=ExplicitVRBigEndian, seed=3), "i16")
    add("pet_slope", series_spec(slope=0.25, intercept=-10.5, stored_bits=16, seed=4),
        "f32")
    add("mr_u8", series_spec(bits=8, stored_bits=8, intercept=0.0, seed=5,
                             pixel_spacing=(1.5, 1.5), step=3.0), "u8")
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    add("oblique", series_spec(orientation=[1.0, 0.0, 0.0, 0.0, c, s], step=2.0,
                               instances_descending=True, seed=6, shape=(7, 16, 14)),
        "i16")
    one = generate_uid()
    two = generate_uid()
    add("two_series_a", series_spec(uid=one, description="first", seed=7, shape=(5, 8, 9)),
        "i16", ["--series", one], folder="two_series")
    add("two_series_b", series_spec(uid=two, description="second", seed=8, shape=(6, 8, 9),
                                    intercept=0.0), "u16", ["--series", two],
        folder="two_series")
    add("ct_rle", series_spec(syntax=RLELossless, seed=9), "i16")
    add("ct_rle_signed", series_spec(syntax=RLELossless, signed=True, stored_bits=16,
                                     intercept=0.0, seed=10), "i16")
    add("mr_rle_u8", series_spec(syntax=RLELossless, bits=8, stored_bits=8, intercept=0.0,
                                 seed=11, shape=(6, 15, 13)), "u8")
    add("ct_deflated", series_spec(syntax=DeflatedExplicitVRLittleEndian, seed=12), "i16")
    add("pet_deflated", series_spec(syntax=DeflatedExplicitVRLittleEndian, slope=0.25,
                                    intercept=-10.5, stored_bits=16, seed=13), "f32")
    add("ct_jpeg_lossless", series_spec(syntax=JPEGLosslessSV1, seed=14), "i16")
    add("ct_jpeg_lossless_16", series_spec(syntax=JPEGLosslessSV1, stored_bits=16,
                                           intercept=0.0, seed=15), "u16")
    add("ct_jpeg_lossless_signed", series_spec(syntax=JPEGLosslessSV1, signed=True,
                                               stored_bits=16, intercept=0.0, seed=16), "i16")
    return found


def refused(out):
    """Series that must be refused: (folder, words the refusal must hold, whether it
    must name one of the files)."""
    rng = np.random.default_rng(7)
    write_series(os.path.join(out, "uneven"),
                 series_spec(gaps=[2.5, 2.5, 2.5, 3.5, 2.5, 2.5], shape=(7, 8, 9)), rng)
    return [("uneven", ["uneven slice spacing"], True),
            ("two_series", ["holds 2 series", "--series", '"first"', '"second"'], False)]


def check(tetralod, out, folder, name, data, spacing, origin, ty, args):
    """Describes, encodes (in memory and streamed), decodes, compares."""
    problems = []
    path = os.path.join(out, folder)
    info = run([tetralod, "info", path, "--json"] + args)
    if info.returncode != 0:
        problems.append("info failed: " + info.stderr.strip())
    else:
        got = json.loads(info.stdout)
        if got["dims"] != list(data.shape[::-1]):
            problems.append(f"dims {got['dims']}, want {list(data.shape[::-1])}")
        if not np.allclose(got["spacing"], spacing, rtol=1e-6, atol=1e-5):
            problems.append(f"spacing {got['spacing']}, want {spacing}")
        if not np.allclose(got["origin"], origin, rtol=1e-6, atol=1e-5):
            problems.append(f"origin {got['origin']}, want {origin}")
        if got["sample_type"] != ty:
            problems.append(f"sample type {got['sample_type']}, want {ty}")
    problems += round_trip(tetralod, path, data, ty == "f32", args)
    print(f"{'ok' if not problems else 'DIFFERS'}  {name} {' '.join(args)}  "
          f"{'; '.join(problems)}")
    return not problems


def check_refused(tetralod, out, folder, words, names_file):
    path = os.path.join(out, folder)
    r = run([tetralod, "info", path, "--json"])
    named = any(n in r.stderr for n in os.listdir(path)) or not names_file
    ok = r.returncode != 0 and all(w in r.stderr for w in words) and named
    print(f"{'ok' if ok else 'NOT REFUSED'}  {folder} refused: {r.stderr.strip()[:200]}")
    return ok


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out")
    p.add_argument("--tetralod", help="the tetralod binary to check")
    a = p.parse_args()
    os.makedirs(a.out, exist_ok=True)
    found = cases(a.out)
    if getattr(check_jpeg, "checked", 0):
        print(f"{check_jpeg.checked} JPEG Lossless frames decoded by pydicom to their samples")
    bad = refused(a.out)
    for folder, name, data, spacing, origin, ty, args in found:
        data.astype("<f4").tofile(os.path.join(a.out, name + ".f32"))
        with open(os.path.join(a.out, name + ".json"), "w") as f:
            json.dump({"input": folder, "args": args, "dims": data.shape[::-1],
                       "spacing": spacing, "origin": origin, "sample_type": ty}, f)
    if a.tetralod:
        results = [check(a.tetralod, a.out, *c) for c in found]
        results += [check_refused(a.tetralod, a.out, *b) for b in bad]
        print(f"{sum(results)} passed, {len(results) - sum(results)} failed")
        sys.exit(0 if all(results) else 1)


if __name__ == "__main__":
    main()
