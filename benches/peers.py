#!/usr/bin/env python3
"""Peer timings for docs/BENCHMARKS.md: PyWavelets and VTK Flying Edges on the same
volumes tetralod's benchmarks use. `pip install vtk PyWavelets numpy nibabel`
is not needed beyond vtk, PyWavelets and numpy: the MNI template is read with
gzip + numpy from its NIfTI-1 header.

Usage: python3 benches/peers.py [--json] [--raw FILE --dims X,Y,Z --iso V]

`--raw` adds VTK Flying Edges on a u8 raw volume (x fastest), e.g. the
1024³ mixing layer of `tetralod synth mixing`, three runs (it is large).
"""
import gzip, json, struct, sys, time
from pathlib import Path

import numpy as np


def marschner_lobb(n=256, alpha=0.25, fm=6.0):
    u = np.linspace(-1.0, 1.0, n)
    z, y, x = np.meshgrid(u, u, u, indexing="ij")  # array [z, y, x], x fastest
    r = np.sqrt(x * x + y * y)
    rho_r = np.cos(2 * np.pi * fm * np.cos(np.pi * r / 2))
    v = (1 - np.sin(np.pi * z / 2) + alpha * (1 + rho_r)) / (2 * (1 + alpha))
    return v.astype(np.float32)


def mni():
    path = Path(__file__).resolve().parent.parent / "tests/data/mni152_t1_2009a_1mm.nii.gz"
    raw = gzip.decompress(path.read_bytes())
    dims = struct.unpack("<8h", raw[40:56])
    offset = int(struct.unpack("<f", raw[108:112])[0])
    nx, ny, nz = dims[1], dims[2], dims[3]
    data = np.frombuffer(raw, dtype=np.uint8, count=nx * ny * nz, offset=offset)
    return data.reshape(nz, ny, nx).astype(np.float32)


def raw_u8(path, dims):
    nx, ny, nz = dims
    data = np.fromfile(path, dtype=np.uint8, count=nx * ny * nz)
    if data.size != nx * ny * nz:
        sys.exit(f"{path}: holds {data.size} bytes, not {nx}x{ny}x{nz}")
    return data.reshape(nz, ny, nx)


def arg(name):
    if name not in sys.argv:
        return None
    i = sys.argv.index(name)
    if i + 1 >= len(sys.argv):
        sys.exit(f"{name} needs a value")
    return sys.argv[i + 1]


def best_of(f, runs=5):
    times = []
    out = None
    for _ in range(runs):
        t = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t)
    return sorted(times)[len(times) // 2], out


def pywt_time(vol):
    import pywt
    t, _ = best_of(lambda: pywt.wavedecn(vol, "bior2.2", level=3))
    return t


def flying_edges(vol, iso, runs=5):
    import vtk
    from vtk.util import numpy_support
    nz, ny, nx = vol.shape
    img = vtk.vtkImageData()
    img.SetDimensions(nx, ny, nz)
    arr = numpy_support.numpy_to_vtk(vol.ravel(order="C"), deep=True)
    img.GetPointData().SetScalars(arr)

    def run():
        fe = vtk.vtkFlyingEdges3D()
        fe.SetInputData(img)
        fe.SetValue(0, iso)
        fe.ComputeNormalsOn()
        fe.Update()
        return fe.GetOutput().GetNumberOfPolys()

    t, tris = best_of(run, runs)
    return t, tris


def nifti_read_and_contour(iso, runs=5):
    """VTK from the MNI file: vtkNIFTIImageReader, then Flying Edges with
    normals, in process (the file to a full-resolution surface)."""
    import vtk
    path = Path(__file__).resolve().parent.parent / "tests/data/mni152_t1_2009a_1mm.nii.gz"

    def run():
        reader = vtk.vtkNIFTIImageReader()
        reader.SetFileName(str(path))
        fe = vtk.vtkFlyingEdges3D()
        fe.SetInputConnection(reader.GetOutputPort())
        fe.SetValue(0, iso)
        fe.ComputeNormalsOn()
        fe.Update()
        return fe.GetOutput().GetNumberOfPolys()

    t, tris = best_of(run, runs)
    return {"seconds": t, "triangles": tris}


def main():
    rows = {}
    ml = marschner_lobb()
    rows["marschner_lobb_256_f32"] = {
        "pywt_wavedecn_bior2.2_level3_s": pywt_time(ml),
        "vtk_flying_edges_iso0.5": dict(zip(("seconds", "triangles"), flying_edges(ml, 0.5))),
    }
    m = mni()
    rows["mni152_u8"] = {
        "pywt_wavedecn_bior2.2_level3_s": pywt_time(m),
        "vtk_flying_edges_iso80": dict(zip(("seconds", "triangles"), flying_edges(m, 80.0))),
        "vtk_nifti_read_and_flying_edges_iso80": nifti_read_and_contour(80.0),
    }
    raw = arg("--raw")
    if raw is not None:
        dims = tuple(int(d) for d in (arg("--dims") or "").split(","))
        if len(dims) != 3:
            sys.exit("--raw needs --dims X,Y,Z")
        iso = float(arg("--iso") or 127.5)
        vol = raw_u8(raw, dims)
        seconds, tris = flying_edges(vol, iso, runs=3)
        rows[Path(raw).name] = {
            f"vtk_flying_edges_iso{iso:g}": {"seconds": seconds, "triangles": tris}
        }
    if "--json" in sys.argv:
        print(json.dumps(rows, indent=2))
    else:
        for name, r in rows.items():
            print(name, r)


if __name__ == "__main__":
    main()
