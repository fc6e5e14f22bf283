"""Tests of the tetralod Python package: round trips, meshes against the
analytic surface, axis order, cameras, stores on disk and errors."""

import os

import numpy as np
import pytest

import tetralod


def distance_field(shape, spacing=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0)):
    """The world distance of every sample from the box centre, indexed
    [z, y, x], with the centre (z, y, x)."""
    axes = [o + s * np.arange(n) for n, s, o in zip(shape, spacing, origin)]
    centre = np.array([(a[0] + a[-1]) / 2 for a in axes])
    z, y, x = np.meshgrid(*axes, indexing="ij")
    d = np.sqrt((z - centre[0]) ** 2 + (y - centre[1]) ** 2 + (x - centre[2]) ** 2)
    return d.astype(np.float32), centre


@pytest.fixture(scope="module")
def sphere():
    field, centre = distance_field((33, 33, 33))
    return tetralod.encode(field), centre


# Round trips of the samples.


@pytest.mark.parametrize("dtype", [np.uint8, np.int16, np.uint16])
def test_integer_transform_is_lossless(dtype):
    rng = np.random.default_rng(1)
    info = np.iinfo(dtype)
    a = rng.integers(info.min, info.max, size=(9, 12, 17), endpoint=True).astype(dtype)
    store = tetralod.encode(a, integer=True)
    assert store.transform == "integer"
    assert store.dtype == np.dtype(dtype).name
    back = store.volume()
    assert back.dtype == dtype
    assert back.shape == a.shape
    np.testing.assert_array_equal(back, a)


def test_f32_transform_round_trips_within_rounding():
    rng = np.random.default_rng(2)
    a = (rng.standard_normal((10, 11, 13)) * 100).astype(np.float32)
    store = tetralod.encode(a)
    assert store.transform == "f32" and store.dtype == "float32"
    assert store.value_range == (a.min(), a.max())
    back = store.volume()
    assert back.dtype == np.float32
    np.testing.assert_allclose(back, a, rtol=0, atol=1e-4 * np.abs(a).max())


def test_uint8_default_transform_rounds_back_exactly():
    a = np.random.default_rng(3).integers(0, 256, size=(8, 8, 8)).astype(np.uint8)
    store = tetralod.encode(a)
    assert store.transform == "f32"
    np.testing.assert_array_equal(store.volume(), a)


def test_non_contiguous_arrays_are_read_in_index_order():
    a = np.random.default_rng(4).random((12, 10, 14)).astype(np.float32)
    for view in (a[:, ::2, :], a.transpose(2, 0, 1), np.asfortranarray(a)):
        assert not view.flags.c_contiguous
        back = tetralod.encode(view).volume()
        np.testing.assert_allclose(back, view, atol=1e-5)


def test_float64_is_converted_to_float32():
    a = np.linspace(0, 1, 6 * 7 * 8).reshape(6, 7, 8)
    store = tetralod.encode(a)
    assert store.dtype == "float32"
    np.testing.assert_allclose(store.volume(), a, atol=1e-5)


def test_big_endian_samples_are_read():
    a = np.arange(5 * 6 * 7, dtype=">u2").reshape(5, 6, 7)
    np.testing.assert_array_equal(tetralod.encode(a, integer=True).volume(), a)


def test_coarse_levels_are_smoother_approximations():
    field, _ = distance_field((17, 17, 17))
    store = tetralod.encode(field, octaves=2)
    assert store.octaves == 2 and store.finest_level == 6
    errors = [np.abs(store.volume(level) - field).max() for level in range(7)]
    assert errors[-1] < 1e-4
    assert errors[0] > errors[-1]


# Meshes.


def test_uniform_mesh_lies_on_the_sphere(sphere):
    store, centre = sphere
    mesh = store.extract(10.0)
    v, f, n = mesh.vertices, mesh.faces, mesh.normals
    assert v.dtype == np.float32 and f.dtype == np.uint32 and n.dtype == np.float32
    assert v.ndim == 2 and v.shape[1] == 3 and f.shape[1] == 3 and n.shape == v.shape
    assert len(f) > 1000 and f.max() < len(v)
    r = np.linalg.norm(v - centre, axis=1)
    assert np.abs(r - 10.0).max() < 0.05
    assert mesh.stats["mode"] == "uniform"
    assert mesh.stats["level"] == store.finest_level
    assert mesh.stats["triangles"] == len(f) and mesh.stats["vertices"] == len(v)
    vertices, faces = mesh.surface()  # napari's (vertices, faces)
    assert vertices is v and faces is f
    assert repr(mesh) == f"Mesh({len(v)} vertices, {len(f)} faces)"


def test_normals_point_to_lower_values_and_faces_turn_counter_clockwise(sphere):
    store, centre = sphere
    mesh = store.extract(10.0)
    v, f, n = mesh.vertices, mesh.faces, mesh.normals
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-4)
    # The distance grows outwards: lower values are inside.
    outward = (v - centre) / np.linalg.norm(v - centre, axis=1)[:, None]
    assert (np.einsum("ij,ij->i", n, outward) < -0.9).mean() > 0.99
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    face_normal = np.cross(b - a, c - a)
    vertex_normal = n[f[:, 0]] + n[f[:, 1]] + n[f[:, 2]]
    # Where the surface passes through samples, some triangles have no area.
    proper = np.linalg.norm(face_normal, axis=1) > 1e-6
    assert proper.mean() > 0.9
    turn = np.einsum("ij,ij->i", face_normal, vertex_normal)[proper]
    assert (turn > 0).mean() > 0.999


def test_anisotropic_spacing_and_origin_place_the_sphere_in_world_units():
    spacing, origin = (2.0, 1.0, 0.5), (100.0, -5.0, 3.0)
    field, centre = distance_field((17, 33, 65), spacing, origin)
    store = tetralod.encode(field, spacing=spacing, origin=origin)
    assert store.shape == (17, 33, 65)
    assert store.spacing == spacing and store.origin == origin
    lo, hi = store.world_box
    np.testing.assert_allclose(lo, origin)
    np.testing.assert_allclose(hi, np.array(origin) + np.array(spacing) * [16, 32, 64])
    v = store.extract(12.0).vertices
    r = np.linalg.norm(v - centre, axis=1)
    assert np.abs(r - 12.0).max() < 0.15
    np.testing.assert_allclose(v.min(axis=0), centre - 12.0, atol=0.5)


def test_vertices_are_in_z_y_x_order():
    a = np.zeros((8, 16, 32), dtype=np.uint8)
    a[2:6, 4:12, 8:24] = 200
    extents = tetralod.encode(a).extract(100.0).vertices
    np.testing.assert_allclose(extents.min(axis=0), [1.5, 3.5, 7.5], atol=1e-4)
    np.testing.assert_allclose(extents.max(axis=0), [5.5, 11.5, 23.5], atol=1e-4)
    scaled = tetralod.encode(a, spacing=(2.0, 1.0, 0.5)).extract(100.0).vertices
    np.testing.assert_allclose(scaled.min(axis=0), [3.0, 3.5, 3.75], atol=1e-4)
    np.testing.assert_allclose(scaled.max(axis=0), [11.0, 11.5, 11.75], atol=1e-4)


def test_coarser_levels_have_fewer_triangles(sphere):
    store, _ = sphere
    counts = [len(store.extract(10.0, level=l).faces) for l in (9, 12, 15)]
    assert counts[0] < counts[1] < counts[2]


def test_adaptive_mesh_at_zero_pixel_error_is_the_finest_mesh(sphere):
    store, _ = sphere
    uniform = store.extract(10.0)
    camera = tetralod.Camera.fit(store, width=800, height=600)
    full = store.extract(10.0, camera=camera, pixel_error=0.0)
    assert full.stats["mode"] == "adaptive" and not full.stats["budget_hit"]
    assert len(full.faces) == len(uniform.faces)
    assert len(full.vertices) == len(uniform.vertices)
    key = lambda v: np.round(v, 3)[np.lexsort(np.round(v, 3).T)]
    np.testing.assert_allclose(key(full.vertices), key(uniform.vertices), atol=2e-3)


def test_adaptive_mesh_meets_its_pixel_error_with_fewer_triangles(sphere):
    store, centre = sphere
    uniform = store.extract(10.0)
    near = tetralod.Camera.fit(store, width=320, height=240)
    far = tetralod.Camera(eye=centre + [400.0, -400.0, 400.0], target=centre, width=320, height=240)
    coarse = store.extract(10.0, camera=far, pixel_error=1.0)
    fine = store.extract(10.0, camera=near, pixel_error=1.0)
    assert len(coarse.faces) < len(fine.faces) <= len(uniform.faces)
    assert len(fine.vertices) <= len(uniform.vertices)
    for m in (coarse, fine):
        s = m.stats
        assert s["max_projected_error"] <= 1.0 and not s["budget_hit"]
        assert s["triangles"] == len(m.faces) and s["leaf_tetrahedra"] > 0
        assert s["selection_seconds"] >= 0 and s["extraction_seconds"] >= 0
        # From scratch: every part of the extraction timed, within it.
        parts = s["extraction_phases"]
        assert set(parts) == {"levels", "bulk_values", "march", "mesh"}
        assert all(parts[k] > 0 for k in ("levels", "march", "mesh")), parts
        assert sum(parts.values()) <= s["extraction_seconds"]
    default = store.extract(10.0, pixel_error=1.0)  # Camera.fit(store), 1920x1080
    assert default.stats["pixel_error"] == 1.0 and len(default.faces) > 0


def test_incremental_extraction_reaches_the_selection_from_scratch():
    field, centre = distance_field((33, 33, 33))
    store = tetralod.encode(field)  # its own: the kept engine is the store's
    cameras = [tetralod.Camera(eye=centre + d, target=centre, width=640, height=480)
               for d in ([60.0, -50.0, 40.0], [45.0, -30.0, 70.0], [90.0, 0.0, -80.0])]
    for camera in cameras:
        for iso in (10.0, 11.0):
            step = store.extract(iso, camera=camera, pixel_error=0.5, incremental=True)
            fresh = store.extract(iso, camera=camera, pixel_error=0.5)
            assert step.stats["incremental"] and not fresh.stats["incremental"]
            assert step.stats["leaf_tetrahedra"] == fresh.stats["leaf_tetrahedra"]
            assert len(step.faces) == len(fresh.faces)
            assert step.stats["max_projected_error"] <= 0.5


def test_budget_stops_refinement(sphere):
    store, _ = sphere
    mesh = store.extract(10.0, budget=200)
    assert mesh.stats["budget_hit"] and mesh.stats["budget"] == 200
    assert len(mesh.faces) < len(store.extract(10.0).faces)


def test_encoding_releases_the_gil():
    import threading
    import time

    field, _ = distance_field((129, 129, 129))
    done = {}

    def work():
        t = time.perf_counter()
        done["store"] = tetralod.encode(field)
        done["seconds"] = time.perf_counter() - t

    worker = threading.Thread(target=work)
    last, gap = time.perf_counter(), 0.0
    worker.start()
    while worker.is_alive():
        now = time.perf_counter()
        gap, last = max(gap, now - last), now
    worker.join()
    # Holding the GIL, the encoding would stall this loop throughout.
    assert gap < 0.5 * done["seconds"], (gap, done["seconds"])
    assert done["store"].shape == field.shape


# Cameras.


def test_camera_fit_looks_at_the_box_centre_from_the_iso_diagonal():
    store = tetralod.encode(np.zeros((8, 16, 32), np.float32), spacing=(1.0, 2.0, 3.0))
    cam = tetralod.Camera.fit(store, view="iso", width=640, height=480, fovy_deg=30)
    np.testing.assert_allclose(cam.target, [3.5, 15.0, 46.5])
    d = np.array(cam.eye) - cam.target
    assert d[0] > 0 and d[1] < 0 and d[2] > 0  # from (+x, -y, +z)
    assert cam.up == [1.0, 0.0, 0.0]  # z up
    assert (cam.width, cam.height, cam.fovy_deg) == (640, 480, 30)
    top = tetralod.Camera.fit(store, view="top")
    d = np.array(top.eye) - top.target
    assert d[0] > 0 and abs(d[1]) < 1e-9 and abs(d[2]) < 1e-9


def test_camera_keeps_z_y_x_positions():
    cam = tetralod.Camera((1.0, 2.0, 3.0), (4.0, 5.0, 7.0), up=(0.0, 1.0, 0.0), fovy_deg=50,
                          width=100, height=50)
    assert cam.eye == [1.0, 2.0, 3.0] and cam.target == [4.0, 5.0, 7.0]
    assert cam.up == [0.0, 1.0, 0.0]
    assert "Camera(" in repr(cam)


@pytest.mark.parametrize("kwargs", [
    dict(eye=(1, 1, 1), target=(1, 1, 1)),
    dict(eye=(0, 0, 0), target=(1, 0, 0), up=(1, 0, 0)),
    dict(eye=(0, 0, 0), target=(0, 0, 1), fovy_deg=180),
    dict(eye=(0, 0, 0), target=(0, 0, 1), width=0),
    dict(eye=(float("nan"), 0, 0), target=(0, 0, 1)),
])
def test_invalid_cameras_are_refused(kwargs):
    with pytest.raises(ValueError):
        tetralod.Camera(**kwargs)


def test_unknown_view_is_refused(sphere):
    with pytest.raises(ValueError, match="sideways"):
        tetralod.Camera.fit(sphere[0], view="sideways")


# Stores on disk and other files.


def test_path_writes_a_store_that_opens_to_the_same_volume(tmp_path):
    field, _ = distance_field((9, 17, 33), (1.5, 1.0, 0.25))
    path = tmp_path / "field.tlod"
    store = tetralod.encode(field, spacing=(1.5, 1.0, 0.25), path=path)
    assert path.is_file()
    assert not [p for p in os.listdir(tmp_path) if p != "field.tlod"]
    back = tetralod.open(str(path))
    assert back.shape == store.shape == (9, 17, 33)
    assert back.spacing == store.spacing == (1.5, 1.0, 0.25)
    assert (back.dtype, back.octaves, back.value_range) == (store.dtype, store.octaves,
                                                            store.value_range)
    np.testing.assert_array_equal(back.extract(3.0).vertices, store.extract(3.0).vertices)
    copy = tmp_path / "copy.tlod"
    back.write(copy)
    np.testing.assert_array_equal(tetralod.open(copy).volume(), store.volume())


def test_open_reads_volume_files(tmp_path):
    a = np.arange(8 * 16 * 32, dtype=np.uint16).reshape(8, 16, 32)
    path = tmp_path / "ramp.nrrd"
    header = ("NRRD0004\ntype: uint16\ndimension: 3\nsizes: 32 16 8\n"
              "spacings: 0.5 1 2\nendian: little\nencoding: raw\n\n")
    path.write_bytes(header.encode() + a.astype("<u2").tobytes())
    store = tetralod.open(path)
    assert store.shape == (8, 16, 32) and store.spacing == (2.0, 1.0, 0.5)
    assert store.dtype == "uint16"
    np.testing.assert_array_equal(store.volume(), a)
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no note for samples kept as they are
        tetralod.open(path)


def test_open_reads_metaimage_files(tmp_path):
    import zlib
    a = (np.arange(6 * 7 * 9, dtype=np.int16) * 37 - 900).reshape(6, 7, 9)
    head = ("ObjectType = Image\nNDims = 3\nDimSize = 9 7 6\nElementType = MET_SHORT\n"
            "ElementSpacing = 0.5 1 2\nOffset = 1 2 3\nBinaryDataByteOrderMSB = True\n")
    mha = tmp_path / "ramp.mha"
    mha.write_bytes((head + "CompressedData = True\nElementDataFile = LOCAL\n").encode()
                    + zlib.compress(a.astype(">i2").tobytes()))
    (tmp_path / "ramp.raw").write_bytes(a.astype(">i2").tobytes())
    mhd = tmp_path / "ramp.mhd"
    mhd.write_text(head + "ElementDataFile = ramp.raw\n")
    for path in (mha, mhd):
        store = tetralod.open(path)
        assert store.shape == (6, 7, 9) and store.spacing == (2.0, 1.0, 0.5)
        assert store.dtype == "int16"
        np.testing.assert_array_equal(store.volume(), a)
    d = tmp_path / "d.mha"
    d.write_bytes(b"NDims = 3\nDimSize = 9 7 6\nElementType = MET_DOUBLE\n"
                  b"ElementDataFile = LOCAL\n" + (a * 0.25).astype("<f8").tobytes())
    with pytest.warns(UserWarning, match="MET_DOUBLE samples are read as float32"):
        store = tetralod.open(d)
    assert store.dtype == "float32"
    np.testing.assert_allclose(store.volume(), a * 0.25, atol=1e-3)


def test_open_reads_legacy_vtk_files(tmp_path):
    a = (np.arange(4 * 5 * 6, dtype=np.float64) * 0.5 - 7).reshape(4, 5, 6)
    path = tmp_path / "grid.vtk"
    path.write_bytes(b"# vtk DataFile Version 3.0\ngrid\nBINARY\nDATASET STRUCTURED_POINTS\n"
                     b"DIMENSIONS 6 5 4\nSPACING 0.5 1 2\nORIGIN 0 0 0\nPOINT_DATA 120\n"
                     b"SCALARS v double 1\nLOOKUP_TABLE default\n" + a.astype(">f8").tobytes())
    with pytest.warns(UserWarning, match="double samples are read as float32"):
        store = tetralod.open(path)
    assert store.shape == (4, 5, 6) and store.spacing == (2.0, 1.0, 0.5)
    np.testing.assert_allclose(store.volume(), a, atol=1e-3)


def test_open_reads_vtk_xml_images(tmp_path):
    import base64
    import zlib
    a = (np.arange(4 * 5 * 6, dtype=np.uint16) * 97).reshape(4, 5, 6)
    packed = zlib.compress(a.tobytes())
    header = np.array([1, 32768, a.nbytes, len(packed)], "<u8").tobytes()
    path = tmp_path / "image.vti"
    path.write_bytes(
        b'<?xml version="1.0"?>\n<VTKFile type="ImageData" version="1.0" '
        b'byte_order="LittleEndian" header_type="UInt64" compressor="vtkZLibDataCompressor">\n'
        b'<ImageData WholeExtent="1 6 0 4 0 3" Origin="0 0 0" Spacing="0.5 1 2">\n'
        b'<Piece Extent="1 6 0 4 0 3"><PointData Scalars="v">\n'
        b'<DataArray type="UInt16" Name="v" format="binary">'
        + base64.b64encode(header) + base64.b64encode(packed)
        + b"</DataArray></PointData></Piece></ImageData></VTKFile>\n")
    store = tetralod.open(path)
    assert store.shape == (4, 5, 6) and store.dtype == "uint16"
    assert store.spacing == (2.0, 1.0, 0.5) and store.origin == (0.0, 0.0, 0.5)
    np.testing.assert_array_equal(store.volume(), a)


def test_open_reads_vtk_xml_images_in_pieces(tmp_path):
    a = (np.arange(3 * 4 * 6, dtype=np.int16) * 11 - 300).reshape(3, 4, 6)

    def piece(x0, x1):
        part = np.ascontiguousarray(a[:, :, x0:x1 + 1])
        extent = f"{x0} {x1} 0 3 0 2".encode()
        return (b'<VTKFile type="ImageData" byte_order="LittleEndian"><ImageData WholeExtent="'
                + extent + b'"><Piece Extent="' + extent + b'"><PointData Scalars="v">'
                b'<DataArray type="Int16" Name="v" format="appended" offset="0"/></PointData>'
                b'</Piece></ImageData><AppendedData encoding="raw">_'
                + np.uint32(part.nbytes).tobytes() + part.tobytes()
                + b"</AppendedData></VTKFile>")
    (tmp_path / "left.vti").write_bytes(piece(0, 3))  # x 3 is a ghost point
    (tmp_path / "right.vti").write_bytes(piece(3, 5))
    path = tmp_path / "image.pvti"
    path.write_text('<VTKFile type="PImageData"><PImageData WholeExtent="0 5 0 3 0 2" '
                    'Origin="0 0 0" Spacing="1 1 1">'
                    '<Piece Extent="0 3 0 3 0 2" Source="left.vti"/>'
                    '<Piece Extent="3 5 0 3 0 2" Source="right.vti"/></PImageData></VTKFile>')
    store = tetralod.open(path)
    assert store.shape == (3, 4, 6) and store.dtype == "int16"
    np.testing.assert_array_equal(store.volume(), a)


def test_open_reads_mrc_maps(tmp_path):
    import gzip
    a = (np.arange(4 * 5 * 6, dtype=np.float32) * 0.25 - 3).reshape(4, 5, 6)
    header = np.zeros(256, "<i4")
    header[0:4] = [6, 5, 4, 2]  # columns, rows, sections; mode 2 (float32)
    header[7:10] = [6, 5, 4]  # sampling
    header[10:13] = np.array([3.0, 5.0, 8.0], "<f4").view("<i4")  # cell (Å)
    header[16:19] = [1, 2, 3]
    header[49:52] = np.array([1.0, 2.0, 3.0], "<f4").view("<i4")  # origin
    head = bytearray(header.tobytes())
    head[208:212], head[212] = b"MAP ", 0x44
    path = tmp_path / "map.mrc.gz"
    path.write_bytes(gzip.compress(bytes(head) + a.tobytes()))
    store = tetralod.open(path)
    assert store.shape == (4, 5, 6) and store.dtype == "float32"
    assert store.spacing == (2.0, 1.0, 0.5) and store.origin == (3.0, 2.0, 1.0)
    np.testing.assert_allclose(store.volume(), a, atol=1e-5)


def test_open_reads_numpy_files(tmp_path):
    a = (np.arange(4 * 5 * 6, dtype=np.int16) * 41 - 1000).reshape(4, 5, 6)
    for name, array in [("c.npy", a), ("f.npy", a.T), ("be.npy", a.astype(">i2"))]:
        np.save(tmp_path / name, array)
        store = tetralod.open(tmp_path / name)
        assert store.shape == (4, 5, 6) and store.dtype == "int16"
        assert store.spacing == (1.0, 1.0, 1.0)
        np.testing.assert_array_equal(store.volume(), a)
    np.save(tmp_path / "d.npy", a * 0.25)
    with pytest.warns(UserWarning, match="float64 samples are read as float32"):
        store = tetralod.open(tmp_path / "d.npy")
    np.testing.assert_allclose(store.volume(), a * 0.25, atol=1e-3)
    np.savez(tmp_path / "a.npz", a=a)
    with pytest.raises(ValueError, match="a.npz: a NumPy .npz archive"):
        tetralod.open(tmp_path / "a.npz")


def test_wide_zarr_samples_are_read_as_float32_with_a_warning(tmp_path):
    import json
    a = (np.arange(4 * 5 * 6, dtype=np.uint32) * 1_000_003 + 16_777_217).reshape(4, 5, 6)
    path = tmp_path / "wide.zarr"
    path.mkdir()
    (path / ".zarray").write_text(json.dumps({
        "zarr_format": 2, "shape": [4, 5, 6], "chunks": [4, 5, 6], "dtype": "<u4",
        "compressor": None, "fill_value": 0, "order": "C", "filters": None}))
    (path / "0.0.0").write_bytes(a.astype("<u4").tobytes())
    with pytest.warns(UserWarning, match="uint32 samples are read as float32"):
        store = tetralod.open(path)
    assert store.dtype == "float32" and store.shape == (4, 5, 6)
    # The f32 transform's rounding, relative to values near 1.4e8.
    np.testing.assert_allclose(store.volume(), a.astype(np.float32), rtol=1e-6)


# Errors.


def test_missing_file_is_file_not_found(tmp_path):
    missing = tmp_path / "missing.tlod"
    with pytest.raises(FileNotFoundError) as e:
        tetralod.open(missing)
    assert e.value.filename == str(missing) and str(missing) in str(e.value)
    assert e.value.strerror == "No such file or directory"


@pytest.mark.parametrize("name", ["garbage.tlod", "garbage.nrrd", "garbage.bin"])
def test_garbage_files_are_value_errors_naming_them(tmp_path, name):
    path = tmp_path / name
    path.write_bytes(np.random.default_rng(5).bytes(4096))
    with pytest.raises(ValueError) as e:
        tetralod.open(path)
    assert str(path) in str(e.value)


def test_unwritable_path_is_os_error(tmp_path):
    with pytest.raises(OSError) as e:
        tetralod.encode(np.zeros((4, 4, 4), np.uint8), path=tmp_path / "no" / "such" / "x.tlod")
    assert "x.tlod" in str(e.value)


@pytest.mark.parametrize("array, match", [
    (np.zeros((4, 4), np.float32), "3 dimensions"),
    (np.zeros((2, 3, 4, 5), np.float32), "3 dimensions"),
    (np.zeros((0, 4, 4), np.float32), "at least one sample"),
    (np.zeros((4, 4, 4), np.int32), "int32"),
    (np.zeros((4, 4, 4), np.bool_), "bool"),
    (np.zeros((4, 4, 4), np.complex64), "complex64"),
])
def test_unsupported_arrays_are_refused(array, match):
    with pytest.raises(ValueError, match=match):
        tetralod.encode(array)


def test_integer_transform_refuses_float_data():
    with pytest.raises(ValueError, match="integer"):
        tetralod.encode(np.zeros((4, 4, 4), np.float32), integer=True)


def test_nan_samples_are_refused():
    a = np.zeros((4, 4, 4), np.float32)
    a[1, 2, 3] = np.nan
    a[3, 0, 0] = np.inf
    with pytest.raises(ValueError, match=r"2 non-finite samples .* \[1, 2, 3\]"):
        tetralod.encode(a)


@pytest.mark.parametrize("spacing", [(1, 0, 1), (1, 1, -2), (float("inf"), 1, 1)])
def test_invalid_spacing_is_refused(spacing):
    with pytest.raises(ValueError, match="spacing"):
        tetralod.encode(np.zeros((4, 4, 4), np.float32), spacing=spacing)


def test_invalid_extraction_parameters_are_refused(sphere):
    store, _ = sphere
    with pytest.raises(ValueError, match="iso"):
        store.extract(float("nan"))
    with pytest.raises(ValueError, match="iso"):
        store.extract(1e40)
    with pytest.raises(ValueError, match="level"):
        store.extract(10.0, level=store.finest_level + 1)
    with pytest.raises(ValueError, match="level"):
        store.extract(10.0, level=3, pixel_error=1.0)
    with pytest.raises(ValueError, match="pixel_error"):
        store.extract(10.0, pixel_error=-1.0)
    with pytest.raises(ValueError, match="level"):
        store.volume(store.finest_level + 1)


def test_too_many_octaves_are_refused():
    with pytest.raises(ValueError):
        tetralod.encode(np.zeros((4, 4, 4), np.float32), octaves=40)


def test_a_mesh_written_as_obj_holds_its_vertices_in_x_y_z_order(sphere, tmp_path):
    store, _ = sphere
    mesh = store.extract(10.0)
    path = tmp_path / "m.obj"
    mesh.write(str(path))
    lines = path.read_text().splitlines()
    v = np.array([[float(c) for c in l.split()[1:4]] for l in lines if l.startswith("v ")])
    f = [l.split()[1:] for l in lines if l.startswith("f ")]
    assert v.shape == mesh.vertices.shape
    np.testing.assert_allclose(v, mesh.vertices[:, ::-1], rtol=1e-6, atol=1e-5)
    # OBJ indices are 1-based, the winding is the engine's (x, y, z) one:
    # the reverse of the (z, y, x) faces.
    first = [int(c.split("/")[0]) - 1 for c in f[0]]
    assert len(f) == len(mesh.faces)
    assert first == [int(mesh.faces[0][0]), int(mesh.faces[0][2]), int(mesh.faces[0][1])]
    ply = tmp_path / "m.ply"
    mesh.write(str(ply))
    assert ply.read_bytes().startswith(b"ply\n")
    with pytest.raises(ValueError):
        mesh.write(str(tmp_path / "m.stl"))


def test_table1_rows_follow_the_octaves_and_wavelets_beat_subsampling():
    field, _ = distance_field((33, 33, 33))
    rng = np.random.default_rng(5)
    rough = (field + rng.normal(0.0, 0.5, field.shape)).astype(np.float32)
    rows = tetralod.rms(rough, octaves=3)
    assert [r["ratio_log2"] for r in rows] == [3, 6, 9]
    for r in rows:
        assert 0.0 < r["rms_with"] < r["rms_without"] < 1.0, r
        assert abs(r["improvement"] - (1 - r["rms_with"] / r["rms_without"])) < 1e-12
    # Coarser approximations are worse.
    assert rows[0]["rms_with"] < rows[1]["rms_with"] < rows[2]["rms_with"]
    # A constant volume is approximated exactly at every ratio.
    flat = tetralod.rms(np.full((17, 17, 17), 3.0, np.float32), octaves=2)
    assert all(r["rms_with"] == 0.0 and r["rms_without"] == 0.0 for r in flat)
    with pytest.raises(ValueError):
        tetralod.rms(np.zeros((4, 4), np.float32))


def test_an_engine_refines_frame_to_frame_to_the_selection_from_scratch():
    field, centre = distance_field((33, 33, 33))
    store = tetralod.encode(field)
    engine = store.engine(10.0, pixel_error=0.5)
    cameras = [tetralod.Camera(eye=centre + d, target=centre, width=640, height=480)
               for d in ([60.0, -50.0, 40.0], [45.0, -30.0, 70.0], [90.0, 0.0, -80.0])]
    for k, camera in enumerate(cameras):
        step = engine.update(camera)
        fresh = store.extract(10.0, camera=camera, pixel_error=0.5)
        assert step.stats["leaf_tetrahedra"] == fresh.stats["leaf_tetrahedra"]
        assert len(step.faces) == len(fresh.faces)
        assert step.stats["max_projected_error"] <= 0.5
        if k > 0:
            assert step.stats["incremental"]
    # A new isovalue and τ apply from the next frame on.
    moved = engine.update(cameras[0], iso=11.0, pixel_error=2.0)
    fresh = store.extract(11.0, camera=cameras[0], pixel_error=2.0)
    assert len(moved.faces) == len(fresh.faces)
    with pytest.raises(ValueError):
        engine.update(cameras[0], iso=float("nan"))
    with pytest.raises(ValueError):
        store.engine(10.0, pixel_error=-1.0)


# The same meshes as the command line's.


def cli():
    """The tetralod binary `python/test.sh` names (TETRALOD_CLI)."""
    path = os.environ.get("TETRALOD_CLI")
    if not path:
        pytest.skip("TETRALOD_CLI is not set (python/test.sh sets it)")
    return path


def run_cli(*args):
    import subprocess
    r = subprocess.run([cli(), *map(str, args)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return r


@pytest.fixture(scope="module")
def torus_store(tmp_path_factory):
    """A store written by the package: an anisotropic torus field with an
    origin, so that axis order and spacing matter."""
    shape, spacing = (21, 34, 47), (1.5, 1.0, 0.75)
    axes = [s * np.arange(n) for n, s in zip(shape, spacing)]
    z, y, x = np.meshgrid(*axes, indexing="ij")
    cz, cy, cx = (a[-1] / 2 for a in axes)
    ring = np.sqrt((x - cx) ** 2 + (y - cy) ** 2) - 11.0
    field = np.sqrt(ring ** 2 + (z - cz) ** 2).astype(np.float32)
    path = tmp_path_factory.mktemp("cli") / "torus.tlod"
    return tetralod.encode(field, spacing=spacing, path=path), path


def test_uniform_meshes_equal_the_cli_ones_byte_for_byte(torus_store, tmp_path):
    store, path = torus_store
    for level in (None, store.octaves * 3 - 2):
        args = [] if level is None else ["--level", level]
        run_cli("extract", path, "--iso", 4.0, *args, "-o", tmp_path / "cli.ply")
        store.extract(4.0, level=level).write(str(tmp_path / "py.ply"))
        a, b = (tmp_path / "cli.ply").read_bytes(), (tmp_path / "py.ply").read_bytes()
        assert len(a) > 1000 and a == b, f"level {level}"


def test_adaptive_meshes_equal_the_cli_ones_for_the_same_camera(torus_store, tmp_path):
    import json
    store, path = torus_store
    # The fitted view: the CLI's --view iso is 1920x1080 at 45 degrees.
    fitted = tetralod.Camera.fit(store, view="iso", width=1920, height=1080)
    run_cli("extract", path, "--iso", 4.0, "--view", "iso", "--pixel-error", 2,
            "-o", tmp_path / "cli.ply")
    store.extract(4.0, camera=fitted, pixel_error=2.0).write(str(tmp_path / "py.ply"))
    assert (tmp_path / "cli.ply").read_bytes() == (tmp_path / "py.ply").read_bytes()
    # A close camera given as JSON, which is in x, y, z order.
    centre = np.array(fitted.target)
    close = tetralod.Camera(eye=centre + [30.0, -25.0, 5.0], target=centre + [0.0, 0.0, 10.0],
                            up=(1.0, 0.0, 0.0), width=800, height=600, fovy_deg=40)
    (tmp_path / "cam.json").write_text(json.dumps({
        "eye": close.eye[::-1], "target": close.target[::-1], "up": close.up[::-1],
        "fovy_deg": 40, "width": 800, "height": 600}))
    r = run_cli("extract", path, "--iso", 4.0, "--camera", tmp_path / "cam.json",
                "--pixel-error", 1, "-o", tmp_path / "cli.ply", "--json")
    mesh = store.extract(4.0, camera=close, pixel_error=1.0)
    mesh.write(str(tmp_path / "py.ply"))
    assert (tmp_path / "cli.ply").read_bytes() == (tmp_path / "py.ply").read_bytes()
    assert json.loads(r.stdout)["triangles"] == len(mesh.faces) > 0
