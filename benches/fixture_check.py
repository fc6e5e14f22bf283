"""What the fixture scripts (tiff, dicom, zarr, metaimage, vtk, vti, npy
and nifti_fixture.py) check of every file they write: the CLI describes it,
encodes it in memory and streamed into one store, and decodes it back to
the samples it was written from; and the parts they share (a test field,
the refusal check, the command line of the simpler ones)."""
import filecmp
import json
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


def smooth_field(shape, dtype, seed, bound=None):
    """Samples with structure (shape z, y, x): a sine over the grid with
    noise, in range of `dtype` (and within ±`bound` when given)."""
    rng = np.random.default_rng(seed)
    idx = np.indices(shape).sum(axis=0).astype(np.float64)
    if np.dtype(dtype).kind == "f":
        return (np.sin(idx * 0.3) * 100 + rng.normal(size=shape)).astype(dtype)
    info = np.iinfo(dtype)
    lo, hi = info.min, info.max
    if bound is not None:
        lo, hi = max(lo, -bound), min(hi, bound)
    smooth = (np.sin(idx * 0.2) * 0.45 + 0.5) * (hi - lo) + lo
    noise = rng.integers(-3, 4, size=shape)
    return np.clip(smooth + noise, lo, hi).astype(dtype)


def described_problems(tetralod, path, data, spacing, origin, sample_type):
    """What `info --json` gets wrong about `path`: dims (of `data`, shape
    z, y, x), spacing, origin, sample type."""
    info = run([tetralod, "info", path, "--json"])
    if info.returncode != 0:
        return ["info failed: " + info.stderr.strip()]
    got, problems = json.loads(info.stdout), []
    if got["dims"] != list(data.shape[::-1]):
        problems.append(f"dims {got['dims']}, want {list(data.shape[::-1])}")
    if not np.allclose(got["spacing"], spacing, rtol=1e-9):
        problems.append(f"spacing {got['spacing']}, want {spacing}")
    if not np.allclose(got["origin"], origin, rtol=1e-9):
        problems.append(f"origin {got['origin']}, want {origin}")
    if got["sample_type"] != sample_type:
        problems.append(f"sample type {got['sample_type']}, want {sample_type}")
    return problems


def check_refused(tetralod, out, name):
    """Whether tetralod refuses `out/name`, naming it."""
    r = run([tetralod, "info", os.path.join(out, name), "--json"])
    ok = r.returncode != 0 and name in r.stderr
    print(f"{'ok' if ok else 'NOT REFUSED'}  {name} refused: {r.stderr.strip()[:160]}")
    return ok


def fixture_main(doc, write_cases, write_refused, types):
    """A fixture script's command line: writes the cases (`write_cases(out)`:
    name, samples, spacing, origin) and the files to refuse into OUT, the
    samples beside each as `NAME.f32`, and with `--tetralod` checks every
    one (`types` maps a numpy type to the sample type tetralod reports;
    f32 ones are compared as floats)."""
    import argparse
    import sys
    p = argparse.ArgumentParser(description=doc.splitlines()[0])
    p.add_argument("out")
    p.add_argument("--tetralod", help="the tetralod binary to check")
    a = p.parse_args()
    os.makedirs(a.out, exist_ok=True)
    cases = write_cases(a.out)
    bad = write_refused(a.out)
    for name, data, _, _ in cases:
        data.astype("<f4").tofile(os.path.join(a.out, name.replace(".", "_") + ".f32"))
    if not a.tetralod:
        return
    results = []
    for name, data, spacing, origin in cases:
        path = os.path.join(a.out, name)
        ty = types[str(data.dtype)]
        problems = described_problems(a.tetralod, path, data, spacing, origin, ty)
        problems += round_trip(a.tetralod, path, data, ty == "f32")
        print(f"{'ok' if not problems else 'DIFFERS'}  {name}  {'; '.join(problems)}")
        results.append(not problems)
    results += [check_refused(a.tetralod, a.out, name) for name in bad]
    print(f"{sum(results)} passed, {len(results) - sum(results)} failed")
    sys.exit(0 if all(results) else 1)
