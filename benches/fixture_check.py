"""What the fixture scripts (tiff, dicom and zarr_fixture.py) check of
every file they write: the CLI encodes it in memory and streamed into one
store, and decodes it back to the samples it was written from."""
import filecmp
import os
import subprocess
import tempfile

import numpy as np


def run(args):
    return subprocess.run(args, capture_output=True, text=True)


def round_trip(tetralod, path, data, float_data, args=(), atol=1e-3):
    """The problems found encoding `path` (lossless unless `float_data`)
    in memory and streamed, comparing the stores and decoding to `data`
    (float data within `atol` plus 1e-5 of each value)."""
    problems = []
    with tempfile.TemporaryDirectory() as tmp:
        stores = [os.path.join(tmp, "m.tlod"), os.path.join(tmp, "s.tlod")]
        decoded = os.path.join(tmp, "d.raw")
        integer = [] if float_data else ["--integer"]
        for store, streaming in zip(stores, [[], ["--streaming"]]):
            r = run([tetralod, "encode", path, "-o", store] + integer + streaming + list(args))
            if r.returncode != 0:
                problems.append(f"encode {' '.join(streaming)} failed: {r.stderr.strip()}")
        if problems:
            return problems
        if not filecmp.cmp(stores[0], stores[1], shallow=False):
            problems.append("streamed store differs from the in-memory one")
        r = run([tetralod, "decode", stores[1], "-o", decoded])
        if r.returncode != 0:
            return problems + ["decode failed: " + r.stderr.strip()]
        got = np.fromfile(decoded, dtype="<f4")
        want = data.astype(np.float32).ravel()
        if got.shape != want.shape:
            problems.append(f"{got.size} samples decoded, want {want.size}")
        elif float_data:
            if not np.allclose(got, want, rtol=1e-5, atol=atol):
                problems.append(f"samples differ by {np.abs(got - want).max()}")
        elif not np.array_equal(got, want):
            n = int((got != want).sum())
            problems.append(f"{n} samples differ, first at {np.argmax(got != want)}")
    return problems
