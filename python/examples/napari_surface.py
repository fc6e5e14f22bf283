"""Shows the adaptive isosurface of a volume as a napari Surface layer over
the volume itself.

    pip install ./python napari[all]
    python python/examples/napari_surface.py [VOLUME] [ISO]

VOLUME is a .tlod store or any volume file tetralod reads (NRRD, NIfTI,
MetaImage, legacy VTK, VTK XML, NumPy .npy, MRC, TIFF, Zarr, DICOM);
without it a noisy sphere is made. The mesh is refined for a camera fitted to the volume at
one pixel of screen-space error. Vertices come in (z, y, x) world units,
the order and units of napari's data coordinates with ``scale=spacing`` and
``translate=origin``, so the surface lies on the image. Not run by the tests.
"""

import sys

import numpy as np

import tetralod


def demo_volume(n=128):
    z, y, x = np.mgrid[:n, :n, :n].astype(np.float32)
    c = (n - 1) / 2
    r = np.sqrt((x - c) ** 2 + (y - c) ** 2 + (z - c) ** 2)
    noise = np.random.default_rng(0).normal(0, 0.5, r.shape).astype(np.float32)
    return (n / 3 - r + noise).astype(np.float32)


def main():
    import napari

    if len(sys.argv) > 1:
        store = tetralod.open(sys.argv[1])
        lo, hi = store.value_range
        iso = float(sys.argv[2]) if len(sys.argv) > 2 else (lo + hi) / 2
    else:
        store = tetralod.encode(demo_volume(), spacing=(1.0, 1.0, 1.0))
        iso = 0.0
    camera = tetralod.Camera.fit(store, view="iso", width=1920, height=1080)
    mesh = store.extract(iso, camera=camera, pixel_error=1.0)
    print(f"{len(mesh.faces)} triangles, {mesh.stats['leaf_tetrahedra']} leaf tetrahedra, "
          f"max projected error {mesh.stats['max_projected_error']:.2f} px")

    viewer = napari.Viewer(ndisplay=3)
    viewer.add_image(store.volume(), scale=store.spacing, translate=store.origin,
                     name="volume", rendering="attenuated_mip", visible=False)
    viewer.add_surface((mesh.vertices, mesh.faces), name=f"iso {iso:g}", shading="smooth")
    napari.run()


if __name__ == "__main__":
    main()
