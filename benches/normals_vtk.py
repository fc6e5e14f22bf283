#!/usr/bin/env python3
"""tetralod's vertex normals against VTK's: Flying Edges with ComputeNormals
on the same volume and isovalue. Every Flying Edges vertex lies on an axis
edge of the grid, which is also an edge of tetralod's full-resolution
tetrahedra, so it is one of tetralod's vertices; the script matches them by
position and reports the angle between the two normals.

Usage: python3 benches/normals_vtk.py TETRALOD [--json]
(needs `pip install vtk numpy`; runs on the MNI template at iso 80 and on
Marschner–Lobb 64³ at iso 0.5, anisotropic spacing 1, 0.5, 2)
"""
import json, subprocess, sys, tempfile
from pathlib import Path

import numpy as np
import vtk
from vtk.util.numpy_support import numpy_to_vtk, vtk_to_numpy

from peers import marschner_lobb, mni


def flying_edges(values, spacing, iso):
    """Vertices and unit normals of Flying Edges on `values` ([z, y, x])."""
    img = vtk.vtkImageData()
    nz, ny, nx = values.shape
    img.SetDimensions(nx, ny, nz)
    img.SetSpacing(*spacing)
    img.GetPointData().SetScalars(numpy_to_vtk(values.ravel(), deep=True))
    fe = vtk.vtkFlyingEdges3D()
    fe.SetInputData(img)
    fe.SetValue(0, iso)
    fe.ComputeNormalsOn()
    fe.Update()
    out = fe.GetOutput()
    p = vtk_to_numpy(out.GetPoints().GetData()).astype(np.float64)
    n = vtk_to_numpy(out.GetPointData().GetNormals()).astype(np.float64)
    return p, n / np.linalg.norm(n, axis=1, keepdims=True)


def tetralod_mesh(binary, values, spacing, iso, work):
    """Vertices (origin 0) and normals of tetralod's full-resolution mesh."""
    nz, ny, nx = values.shape
    raw, ply = work / "v.raw", work / "m.ply"
    values.astype(np.float32).tofile(raw)
    subprocess.run(
        [binary, "extract", str(raw), "--dims", f"{nx},{ny},{nz}", "--type", "f32",
         "--spacing", ",".join(map(str, spacing)), "--iso", str(iso), "-o", str(ply)],
        check=True, capture_output=True)
    r = vtk.vtkPLYReader()
    r.SetFileName(str(ply))
    r.Update()
    m = r.GetOutput()
    return (vtk_to_numpy(m.GetPoints().GetData()).astype(np.float64),
            vtk_to_numpy(m.GetPointData().GetNormals()).astype(np.float64))


def compare(binary, name, values, spacing, iso, work):
    p, n = flying_edges(values, spacing, iso)
    q, m = tetralod_mesh(binary, values, spacing, iso, work)
    key = lambda a: map(tuple, np.round(a * 1000).astype(np.int64))
    at = dict(zip(key(q), range(len(q))))
    idx = np.array([at.get(k, -1) for k in key(p)])
    ok = idx >= 0
    cos = np.einsum("ij,ij->i", n[ok], m[idx[ok]])
    angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    return {
        "volume": name, "iso": iso,
        "vtk_vertices": int(len(p)), "matched": float(ok.mean()),
        "angle_deg_median": float(np.median(angle)),
        "angle_deg_p99": float(np.percentile(angle, 99)),
        "angle_deg_max": float(angle.max()),
    }


def main():
    binary = sys.argv[1]
    with tempfile.TemporaryDirectory() as d:
        work = Path(d)
        rows = [
            compare(binary, "MNI template", mni(), (1.0, 1.0, 1.0), 80.0, work),
            compare(binary, "Marschner-Lobb 64", marschner_lobb(64), (1.0, 0.5, 2.0), 0.5, work),
        ]
    if "--json" in sys.argv:
        print(json.dumps(rows, indent=1))
        return
    for r in rows:
        print(f"{r['volume']}, iso {r['iso']}: {r['vtk_vertices']} VTK vertices, "
              f"{100 * r['matched']:.2f}% matched; angle median {r['angle_deg_median']:.4f}°, "
              f"p99 {r['angle_deg_p99']:.4f}°, max {r['angle_deg_max']:.4f}°")


if __name__ == "__main__":
    main()
