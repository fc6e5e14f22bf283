#!/usr/bin/env python3
"""Zarr fixtures written by zarr-python, to cross-check tetralod's reader
against the reference implementation (not run by CI).

    python3 -m venv /tmp/zv && /tmp/zv/bin/pip install "zarr>=3" numpy
    /tmp/zv/bin/python benches/zarr_fixture.py OUT_DIR [--tetralod PATH]

Writes, in OUT_DIR, Zarr v2 and v3 arrays and OME-NGFF 0.4/0.5 images
(every codec tetralod reads, edge chunks, chunks left out as fill values,
big-endian samples, sharded arrays, uint32/int32/float64 samples, a 5-D
image) and beside each the samples tetralod must
read, as little-endian f32, x fastest (`NAME.f32`). With `--tetralod`, each
fixture is encoded in memory and streamed (`--integer` for 8- and 16-bit
integers, f32 otherwise) into identical stores
and decoded, and the decoded samples are compared with those.
"""

import argparse
import json
import os
import sys

import numpy as np
import zarr

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fixture_check import round_trip  # noqa: E402
from zarr.codecs import BytesCodec, GzipCodec, ShardingCodec, TransposeCodec, ZstdCodec


def field(shape, dtype, seed):
    """Samples with structure, in range of `dtype`."""
    rng = np.random.default_rng(seed)
    idx = np.indices(shape).sum(axis=0).astype(np.float64)
    if np.dtype(dtype).kind == "f":
        return (np.sin(idx * 0.3) * 100 + rng.normal(size=shape)).astype(dtype)
    info = np.iinfo(dtype)
    v = rng.integers(info.min, info.max, size=shape, endpoint=True)
    return v.astype(dtype)


def blank_chunk(a, chunks, fill):
    """Sets the first chunk to the fill value: zarr-python leaves it out."""
    a[tuple(slice(0, c) for c in chunks)] = fill
    return a


def v2_arrays(out):
    cases = []
    for name, dtype, compressor, sep, order in [
        ("v2_u8_zlib", "|u1", {"id": "zlib", "level": 1}, ".", "C"),
        ("v2_u16be_gzip", ">u2", {"id": "gzip", "level": 1}, "/", "C"),
        ("v2_i16_zstd_f", "<i2", {"id": "zstd", "level": 1}, ".", "F"),
        ("v2_f32_raw", "<f4", None, "/", "C"),
    ]:
        shape, chunks = (11, 13, 17), (4, 5, 6)
        data = blank_chunk(field(shape, dtype, len(cases)), chunks, 7)
        a = zarr.create_array(
            os.path.join(out, name + ".zarr"),
            shape=shape,
            chunks=chunks,
            dtype=dtype,
            zarr_format=2,
            compressors=compressor and [compressor],
            filters=None,
            fill_value=7,
            order=order,
            chunk_key_encoding={"name": "v2", "separator": sep},
        )
        a[...] = data
        cases.append((name + ".zarr", data, []))
    return cases


def v3_arrays(out):
    cases = []
    for name, dtype, codecs, key in [
        ("v3_u16_zstd", "uint16", [BytesCodec(), ZstdCodec(level=1)], "/"),
        ("v3_i16be_gzip", "int16", [BytesCodec(endian="big"), GzipCodec(level=1)], "."),
        ("v3_u8_transpose", "uint8",
         [TransposeCodec(order=(2, 0, 1)), BytesCodec()], "/"),
        ("v3_f32_raw", "float32", [BytesCodec()], "."),
    ]:
        shape, chunks = (9, 14, 10), (4, 4, 3)
        data = blank_chunk(field(shape, dtype, 10 + len(cases)), chunks, 3)
        a = zarr.create_array(
            os.path.join(out, name + ".zarr"),
            shape=shape,
            chunks=chunks,
            dtype=dtype,
            zarr_format=3,
            serializer=[c for c in codecs if isinstance(c, BytesCodec)][0],
            filters=[c for c in codecs if isinstance(c, TransposeCodec)],
            compressors=[c for c in codecs if isinstance(c, (ZstdCodec, GzipCodec))],
            fill_value=3,
            chunk_key_encoding={"name": "default", "separator": key},
        )
        a[...] = data
        cases.append((name + ".zarr", data, []))
    return cases


def sharded_arrays(out):
    """v3 arrays of shards (zarr-python's default: index at the end with
    its CRC-32C; and at the start, without it), partial edge shards, a
    missing inner chunk."""
    cases = []
    for name, dtype, serializer in [
        ("v3_sharded_u16", "uint16", None),
        ("v3_sharded_i16_start", "int16", ShardingCodec(
            chunk_shape=(2, 3, 4),
            codecs=[TransposeCodec(order=(2, 0, 1)), BytesCodec(endian="big"),
                    GzipCodec(level=1)],
            index_codecs=[BytesCodec()], index_location="start")),
    ]:
        shape = (9, 14, 19)
        data = blank_chunk(field(shape, dtype, 30 + len(cases)), (2, 3, 4), 5)
        kwargs = ({"chunks": (2, 3, 4), "shards": (4, 6, 8)} if serializer is None
                  else {"chunks": (4, 6, 8), "serializer": serializer, "compressors": None})
        a = zarr.create_array(os.path.join(out, name + ".zarr"), shape=shape, dtype=dtype,
                              zarr_format=3, fill_value=5, **kwargs)
        a[...] = data
        cases.append((name + ".zarr", data, []))
    return cases


def wide_arrays(out):
    """uint32, int32 and float64 arrays, which tetralod reads as float32."""
    cases = []
    idx = np.indices((7, 12, 10)).sum(axis=0)
    for name, dtype, zarr_format, values in [
        ("v2_u32", "<u4", 2, (np.sin(idx * 0.3) + 1.5) * 1.0e9),
        ("v3_i32", "int32", 3, np.sin(idx * 0.2) * 2.0e9),
        ("v3_f64", "float64", 3, np.cos(idx * 0.25) * 1.0e5 + 0.1),
    ]:
        data = values.astype(dtype)
        a = zarr.create_array(os.path.join(out, name + ".zarr"), shape=data.shape,
                              chunks=(4, 5, 6), dtype=dtype, zarr_format=zarr_format)
        a[...] = data
        cases.append((name + ".zarr", data, []))
    return cases


def ngff_images(out):
    """NGFF 0.4 (v2, z y x, two levels) and 0.5 (v3, t c z y x)."""
    cases = []
    path = os.path.join(out, "ngff04.zarr")
    root = zarr.open_group(path, mode="w", zarr_format=2)
    full = field((12, 20, 18), "uint16", 20)
    half = full[::2, ::2, ::2].copy()
    for level, data in [("0", full), ("1", half)]:
        a = root.create_array(level, shape=data.shape, chunks=(5, 8, 8), dtype="uint16",
                              compressors=[{"id": "zlib", "level": 1}])
        a[...] = data
    axes = [{"name": n, "type": "space", "unit": "micrometer"} for n in "zyx"]
    root.attrs["multiscales"] = [{
        "version": "0.4",
        "axes": axes,
        "datasets": [
            {"path": "0", "coordinateTransformations": [
                {"type": "scale", "scale": [2.0, 0.5, 0.5]},
                {"type": "translation", "translation": [1.0, 2.0, 3.0]}]},
            {"path": "1", "coordinateTransformations": [
                {"type": "scale", "scale": [4.0, 1.0, 1.0]}]},
        ],
    }]
    cases.append(("ngff04.zarr", full, []))
    cases.append(("ngff04.zarr", half, ["--dataset", "1"]))

    path = os.path.join(out, "ngff05.zarr")
    root = zarr.open_group(path, mode="w", zarr_format=3)
    movie = field((2, 3, 7, 9, 11), "int16", 21)
    a = root.create_array("0", shape=movie.shape, chunks=(1, 2, 4, 4, 4), dtype="int16",
                          compressors=[ZstdCodec(level=1)],
                          dimension_names=["t", "c", "z", "y", "x"])
    a[...] = movie
    root.attrs["ome"] = {"version": "0.5", "multiscales": [{
        "axes": [{"name": "t", "type": "time"}, {"name": "c", "type": "channel"}]
        + [{"name": n, "type": "space"} for n in "zyx"],
        "datasets": [{"path": "0", "coordinateTransformations": [
            {"type": "scale", "scale": [1.0, 1.0, 3.0, 1.0, 1.0]}]}],
    }]}
    for t in range(2):
        for c in range(3):
            cases.append(("ngff05.zarr", movie[t, c],
                          ["--timepoint", str(t), "--channel", str(c)]))
    return cases


def check(tetralod, out, name, data, args):
    """Encodes in memory and streamed (lossless for the 16-bit integer types,
    f32 otherwise), compares the stores, decodes and compares with `data`."""
    float_data = not (data.dtype.itemsize <= 2 and data.dtype.kind != "f")
    # The f32 transform's rounding, relative to the data's range.
    atol = 1e-6 * float(np.abs(data.astype(np.float64)).max()) + 1e-3
    problems = round_trip(tetralod, os.path.join(out, name), data, float_data, args, atol)
    print(f"{'ok' if not problems else 'DIFFERS'}  {name} {' '.join(args)} {'; '.join(problems)}")
    return not problems


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out")
    p.add_argument("--tetralod", help="the tetralod binary to check")
    a = p.parse_args()
    os.makedirs(a.out, exist_ok=True)
    cases = (v2_arrays(a.out) + v3_arrays(a.out) + sharded_arrays(a.out) + wide_arrays(a.out)
             + ngff_images(a.out))
    for i, (name, data, args) in enumerate(cases):
        stem = name.removesuffix(".zarr") + "".join(args).replace("--", "_")
        data.astype("<f4").tofile(os.path.join(a.out, stem + ".f32"))
        with open(os.path.join(a.out, stem + ".json"), "w") as f:
            json.dump({"input": name, "args": args, "dims": data.shape[::-1]}, f)
    if a.tetralod:
        results = [check(a.tetralod, a.out, *c) for c in cases]
        print(f"{sum(results)} passed, {len(results) - sum(results)} failed")
        sys.exit(0 if all(results) else 1)


if __name__ == "__main__":
    main()
