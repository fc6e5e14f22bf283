#!/usr/bin/env python3
"""Blosc frames written by numcodecs (the C library, c-blosc 1.x), the
fixtures of tetralod's pure-Rust Blosc decoder (tests/input/blosc.rs).

    python3 -m venv /tmp/bv && /tmp/bv/bin/pip install numcodecs numpy
    /tmp/bv/bin/python benches/blosc_fixtures.py [OUT_DIR]

OUT_DIR defaults to tests/data/blosc. Writes one frame per case,
`CNAME-SHUFFLE-tTYPESIZE-bBLOCKSIZE.blosc`, and `cases.json` listing each
file with its compressor, shuffle, typesize, element count, blocksize asked
for and the header's flags. The decoded bytes are `n` little-endian
elements of `typesize` bytes, element i being `values(i, typesize)` below
(the Rust test computes the same values).
"""

import json
import os
import sys

import numpy as np
from numcodecs import Blosc


def values(n, typesize):
    """The elements: smooth enough to compress, every byte varying."""
    i = np.arange(n, dtype=np.uint64)
    if typesize == 1:
        return (i * 7 % 251).astype(np.uint8)
    if typesize == 2:
        return (i * 3 % 4099 + (i % 5) * 8192).astype("<u2")
    return (i * i % 1000003 + (i % 3) * 16777216).astype("<u4")


SHUFFLES = {"noshuffle": Blosc.NOSHUFFLE, "shuffle": Blosc.SHUFFLE,
            "bitshuffle": Blosc.BITSHUFFLE}


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(
        os.path.dirname(__file__), "..", "tests", "data", "blosc")
    os.makedirs(out, exist_ok=True)
    # 1003 elements: several blocks and a leftover block whose element
    # count is not a multiple of 8 (bitshuffle leaves those bytes as
    # they are). Blocks of 1024 bytes hold >= 128 elements of up to 4
    # bytes (split into typesize streams); blocks of 256 bytes hold fewer
    # than 128 elements of 4 or 2 bytes (one stream).
    cases = []
    for cname in ["lz4", "lz4hc", "zstd", "zlib"]:
        for sname, shuffle in SHUFFLES.items():
            for typesize in [1, 2, 4]:
                for blocksize in [256, 1024]:
                    if cname == "lz4hc" and blocksize == 256:
                        continue
                    cases.append((cname, sname, shuffle, typesize, 1003,
                                  blocksize, 5))
    # lz4 and zlib split blocks of at least 64 KB: two blocks of 2-byte
    # elements, the second one a leftover (one stream).
    for cname in ["lz4", "zlib"]:
        for sname in ["shuffle", "bitshuffle"]:
            cases.append((cname, sname, SHUFFLES[sname], 2, 40003, 8192, 5))
    # Level 0 and a tiny buffer: stored raw (the memcpyed flag).
    cases.append(("lz4", "shuffle", Blosc.SHUFFLE, 4, 300, 0, 0))
    cases.append(("zstd", "noshuffle", Blosc.NOSHUFFLE, 1, 100, 0, 5))
    # Blocksize chosen by the library: one large block.
    cases.append(("lz4", "shuffle", Blosc.SHUFFLE, 2, 20000, 0, 5))
    listing = []
    for cname, sname, shuffle, typesize, n, blocksize, clevel in cases:
        codec = Blosc(cname=cname, clevel=clevel, shuffle=shuffle,
                      blocksize=blocksize)
        data = values(n, typesize).tobytes()
        frame = codec.encode(np.frombuffer(data, dtype=f"<u{typesize}"))
        assert codec.decode(frame) == data
        name = f"{cname}-{sname}-t{typesize}-n{n}-b{blocksize}-c{clevel}.blosc"
        with open(os.path.join(out, name), "wb") as f:
            f.write(frame)
        listing.append({
            "file": name, "cname": cname, "shuffle": sname,
            "typesize": typesize, "n": n, "blocksize": blocksize,
            "clevel": clevel, "flags": frame[2],
            "header_blocksize": int.from_bytes(frame[8:12], "little"),
            "cbytes": len(frame),
        })
    with open(os.path.join(out, "cases.json"), "w") as f:
        json.dump(listing, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
