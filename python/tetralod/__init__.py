"""tetralod: view-dependent adaptive isosurfaces of large volumes.

Encode a 3-D numpy array into a wavelet hierarchy (a ``Store``), then extract
its isosurface uniformly at a level or adapted to a camera with a bound on
the screen-space error in pixels::

    import numpy as np, tetralod
    z, y, x = np.mgrid[:64, :64, :64]
    field = np.sqrt((x - 32.0) ** 2 + (y - 32.0) ** 2 + (z - 32.0) ** 2)
    store = tetralod.encode(field.astype(np.float32), spacing=(1.0, 1.0, 1.0))
    mesh = store.extract(20.0, camera=tetralod.Camera.fit(store), pixel_error=1.0)
    mesh.vertices, mesh.faces, mesh.normals, mesh.stats

Axis order: (z, y, x) everywhere
--------------------------------
Arrays are indexed ``[z, y, x]`` as in napari and scikit-image (a C-ordered
array has x fastest, like a raw file). Every other triple in this API is in
the same order: ``spacing`` and ``origin`` (like napari's ``scale`` and
``translate``), ``Store.shape``, ``Store.spacing``, ``Store.world_box``, the
``eye``, ``target`` and ``up`` of a ``Camera``, and the columns of
``Mesh.vertices`` and ``Mesh.normals``. Positions are in world units:
``origin + spacing * index``. So ``viewer.add_surface((mesh.vertices,
mesh.faces))`` lines up with ``viewer.add_image(array, scale=spacing)``.

Extraction
----------
``store.extract(iso)`` is the uniform mesh at the finest level (``level=L``
for a coarser one, 0 … ``store.finest_level``). Giving ``camera``,
``pixel_error`` (default 1) or ``budget`` makes it view-dependent: refined
until every diamond in view projects to at most ``pixel_error`` pixels on
the camera's viewport (``Camera.fit(store)`` by default).
``incremental=True`` updates the store's previous incremental selection
instead of selecting from scratch (the same result, faster for the small
camera moves of a viewer). ``Mesh.stats`` reports triangles, vertices, leaf
tetrahedra, the largest projected error, whether a budget stopped the
refinement and the seconds spent (``extraction_phases``: the display
levels, the values decoded in bulk, the march and the mesh rebuild). ``Mesh.write(path)`` writes it as OBJ or
binary PLY in the engine's (x, y, z) order, as the command line does.
``store.engine(iso, pixel_error=1.0)`` gives an ``Engine`` whose
``update(camera)`` refines from the previous frame (a flythrough, a viewer).
``rms(array, octaves=None)`` is the paper's Table 1: per octave, the RMS
error of the coarse approximation without wavelets and with them.

Samples and transforms
----------------------
uint8, uint16, int16 and float32 arrays are encoded as they are; float64
arrays are converted to float32 (the engine's arithmetic); other dtypes are
refused with ``ValueError``. Arrays of any strides are copied in index
order. By default the f32 wavelet transform is used (as the command line
tool does); ``integer=True`` selects the lossless integer transform, for
integer samples only.

Errors
------
Invalid parameters and malformed files raise ``ValueError``; a file that
cannot be read or written raises ``OSError`` (``FileNotFoundError`` when it
is missing), with the file's name. Encoding and extraction release the GIL.
"""

import numpy as _np

from . import _tetralod
from ._tetralod import Camera, Engine, Mesh, Store, __version__, open, rms

__all__ = ["encode", "open", "rms", "Store", "Engine", "Mesh", "Camera", "__version__"]


def encode(array, spacing=(1.0, 1.0, 1.0), integer=None, path=None, octaves=None,
           origin=(0.0, 0.0, 0.0)):
    """Encodes a 3-D array indexed ``[z, y, x]`` into a ``Store``.

    Parameters
    ----------
    array : array_like, 3-D, uint8, uint16, int16 or float32
        The samples (float64 is converted to float32; others are refused).
    spacing : (z, y, x) floats
        World size of one voxel step per axis, like napari's ``scale``.
    integer : bool or None
        ``True``: the lossless integer transform (integer dtypes only).
        ``None`` or ``False``: the f32 transform, the engine's default.
    path : str or os.PathLike, optional
        Also write the store there (.tlod, written atomically).
    octaves : int, optional
        Octaves K of the hierarchy (levels 0 … 3K); default: chosen from
        the shape.
    origin : (z, y, x) floats
        World position of sample ``[0, 0, 0]``, like napari's ``translate``.
    """
    a = _np.asarray(array)
    if a.dtype == _np.float64:
        a = a.astype(_np.float32)
    elif a.dtype.kind in "uif" and not a.dtype.isnative:
        a = a.astype(a.dtype.newbyteorder("="))
    return _tetralod.encode(a, spacing, bool(integer), path, octaves, origin)
