//! The native module `tetralod._tetralod`: thin bindings of the tetralod
//! engine for numpy arrays.
//!
//! Every position, shape and spacing crosses this boundary in numpy's axis
//! order (z, y, x); the engine works in (x, y, z). The reversal happens
//! here and nowhere else.

use numpy::ndarray::Array2;
use numpy::PyUntypedArrayMethods;
use numpy::{Element, IntoPyArray, PyArray2, PyArray3, PyArrayMethods, PyUntypedArray};
use pyo3::exceptions::{
    PyFileNotFoundError, PyOSError, PyPermissionError, PyTypeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use tetralod::surface::uniform::{extract_uniform, UniformStats};
use tetralod::{
    AdaptiveEngine, DiamondMeta, EncodedVolume, Error, FrameStats, SampleType, SelectionParams,
    Transform, View, Volume,
};

/// `v` in the other axis order: (x, y, z) ↔ (z, y, x).
fn swap<T: Copy>(v: [T; 3]) -> [T; 3] {
    [v[2], v[1], v[0]]
}

/// The engine's error as the Python exception of its kind: `OSError` (or
/// its subclass for the cause) for I/O, `ValueError` for the rest.
fn py_err(e: Error) -> PyErr {
    let message = e.to_string();
    match e {
        Error::Io { path, source } => {
            let kind = source.kind();
            // An operating system error: OSError(errno, strerror, filename),
            // which Python prints as "[Errno 2] No such file or directory:
            // 'path'"; other I/O errors keep the engine's message.
            let Some(errno) = source.raw_os_error() else {
                return os_error(kind, message);
            };
            let text = source.to_string();
            let strerror = match text.find(" (os error") {
                Some(i) => text[..i].to_string(),
                None => text,
            };
            os_error(kind, (errno, strerror, path.display().to_string()))
        }
        Error::Format { .. } | Error::Invalid(_) => PyValueError::new_err(message),
    }
}

/// The `OSError` subclass of `kind`, with `args`.
fn os_error<A>(kind: std::io::ErrorKind, args: A) -> PyErr
where
    A: pyo3::PyErrArguments + 'static,
{
    match kind {
        std::io::ErrorKind::NotFound => PyFileNotFoundError::new_err(args),
        std::io::ErrorKind::PermissionDenied => PyPermissionError::new_err(args),
        _ => PyOSError::new_err(args),
    }
}

fn invalid(message: impl Into<String>) -> PyErr {
    PyValueError::new_err(message.into())
}

/// The numpy name of a sample type.
fn dtype_name(t: SampleType) -> &'static str {
    match t {
        SampleType::U8 => "uint8",
        SampleType::U16 => "uint16",
        SampleType::I16 => "int16",
        SampleType::F32 => "float32",
    }
}

/// Three numbers (any iterable: tuple, list, numpy array), as given.
fn triple(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<[f64; 3]> {
    let values: PyResult<Vec<f64>> = obj
        .try_iter()
        .and_then(|items| items.map(|v| v?.extract::<f64>()).collect());
    match values {
        Ok(v) if v.len() == 3 => Ok([v[0], v[1], v[2]]),
        Ok(v) => Err(invalid(format!(
            "{what}: needs 3 numbers (z, y, x), got {}",
            v.len()
        ))),
        Err(_) => Err(PyTypeError::new_err(format!(
            "{what}: needs 3 numbers (z, y, x)"
        ))),
    }
}

/// Three positive finite numbers (z, y, x), as the engine's (x, y, z).
fn spacing_xyz(spacing: [f64; 3]) -> PyResult<[f64; 3]> {
    if spacing.iter().any(|s| !s.is_finite() || *s <= 0.0) {
        return Err(invalid(format!(
            "spacing {spacing:?}: every spacing must be a positive finite number"
        )));
    }
    Ok(swap(spacing))
}

/// Three finite numbers (z, y, x), as the engine's (x, y, z).
fn point_xyz(what: &str, p: [f64; 3]) -> PyResult<[f64; 3]> {
    if p.iter().any(|c| !c.is_finite()) {
        return Err(invalid(format!("{what} {p:?}: coordinates must be finite")));
    }
    Ok(swap(p))
}

/// The dims (x, y, z) and samples (x fastest) of a 3-D array of `T`
/// indexed [z, y, x]; `None` when the array holds another type.
fn samples_of<T: Element + Copy + Into<f32>>(
    array: &Bound<'_, PyAny>,
) -> Option<PyResult<([usize; 3], Vec<f32>)>> {
    let array = array.downcast::<PyArray3<T>>().ok()?;
    Some(read_samples(array))
}

fn read_samples<T: Element + Copy + Into<f32>>(
    array: &Bound<'_, PyArray3<T>>,
) -> PyResult<([usize; 3], Vec<f32>)> {
    let read = array.try_readonly().map_err(|e| invalid(e.to_string()))?;
    let view = read.as_array();
    let s = view.shape();
    let dims = [s[2], s[1], s[0]];
    // Logical (C) order is x fastest whatever the strides.
    let data = match view.as_slice() {
        Some(c) => c.iter().map(|&v| v.into()).collect(),
        None => view.iter().map(|&v| v.into()).collect(),
    };
    Ok((dims, data))
}

/// The volume of a numpy array indexed [z, y, x] of uint8, uint16, int16
/// or float32 samples.
fn volume_of(array: &Bound<'_, PyAny>, spacing: [f64; 3], origin: [f64; 3]) -> PyResult<Volume> {
    let untyped = array
        .downcast::<PyUntypedArray>()
        .map_err(|_| PyTypeError::new_err("expected a numpy array"))?;
    if untyped.ndim() != 3 {
        return Err(invalid(format!(
            "array of shape {:?}: a volume needs 3 dimensions indexed [z, y, x]",
            untyped.shape()
        )));
    }
    if untyped.shape().contains(&0) {
        return Err(invalid(format!(
            "array of shape {:?}: every axis needs at least one sample",
            untyped.shape()
        )));
    }
    let (sample_type, read) = if let Some(r) = samples_of::<u8>(array) {
        (SampleType::U8, r)
    } else if let Some(r) = samples_of::<u16>(array) {
        (SampleType::U16, r)
    } else if let Some(r) = samples_of::<i16>(array) {
        (SampleType::I16, r)
    } else if let Some(r) = samples_of::<f32>(array) {
        (SampleType::F32, r)
    } else {
        return Err(invalid(format!(
            "dtype {}: tetralod reads uint8, uint16, int16 and float32 samples",
            untyped.dtype()
        )));
    };
    let (dims, data) = read?;
    check_finite(dims, &data)?;
    let mut volume = Volume::new(dims, sample_type, data).map_err(py_err)?;
    volume.spacing = spacing_xyz(spacing)?;
    volume.origin = point_xyz("origin", origin)?;
    Ok(volume)
}

/// Refuses NaN and ±Inf samples, as the engine's file readers do, naming
/// the first one's [z, y, x] index.
fn check_finite(dims: [usize; 3], data: &[f32]) -> PyResult<()> {
    let Some(first) = data.iter().position(|v| !v.is_finite()) else {
        return Ok(());
    };
    let bad = data.iter().filter(|v| !v.is_finite()).count();
    let (x, y, z) = (
        first % dims[0],
        first / dims[0] % dims[1],
        first / (dims[0] * dims[1]),
    );
    Err(invalid(format!(
        "{bad} non-finite samples (NaN or Inf); the first is at [{z}, {y}, {x}] = {}; \
         non-finite data is refused",
        data[first]
    )))
}

/// An encoded volume: the wavelet hierarchy and the bounds of its diamonds,
/// in memory. Make one with `tetralod.encode(array)` or
/// `tetralod.open(path)`.
#[pyclass(frozen, module = "tetralod")]
pub struct Store {
    encoded: Arc<EncodedVolume>,
    meta: Arc<DiamondMeta>,
    /// The engine of the last incremental extraction, kept for the next.
    engine: Mutex<Option<AdaptiveEngine>>,
}

impl Store {
    fn new(encoded: EncodedVolume, meta: DiamondMeta) -> Self {
        Store {
            encoded: Arc::new(encoded),
            meta: Arc::new(meta),
            engine: Mutex::new(None),
        }
    }

    /// Encodes `volume` and computes its diamonds' bounds.
    fn encode(
        volume: &Volume,
        octaves: Option<u32>,
        transform: Transform,
    ) -> tetralod::Result<Self> {
        let encoded = EncodedVolume::encode_with_transform(volume, octaves, transform, |_, _| {})?;
        let meta = DiamondMeta::compute(&encoded);
        Ok(Store::new(encoded, meta))
    }

    fn finest(&self) -> u32 {
        self.encoded.lattice.finest_level()
    }
}

/// The vertices (z, y, x), faces and normals (z, y, x) of an engine mesh,
/// flat. Faces are reversed so that they stay counter-clockwise seen from
/// the side their normal points to after the axis swap (a reflection).
fn mesh_arrays(mesh: &tetralod::Mesh) -> (Vec<f32>, Vec<u32>, Vec<f32>) {
    let vertices = mesh.positions.iter().flat_map(|p| swap(*p)).collect();
    let faces = mesh
        .triangles
        .iter()
        .flat_map(|t| [t[0], t[2], t[1]])
        .collect();
    let normals = mesh.normals.iter().flat_map(|n| swap(*n)).collect();
    (vertices, faces, normals)
}

fn n_by_3<T: Element>(py: Python<'_>, flat: Vec<T>) -> Py<PyArray2<T>> {
    let rows = flat.len() / 3;
    Array2::from_shape_vec((rows, 3), flat)
        .expect("three components a row")
        .into_pyarray(py)
        .unbind()
}

fn uniform_stats<'py>(py: Python<'py>, s: &UniformStats) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("mode", "uniform")?;
    d.set_item("level", s.level)?;
    d.set_item("triangles", s.triangles)?;
    d.set_item("vertices", s.vertices)?;
    d.set_item("cells", s.cells)?;
    d.set_item("active_cells", s.active_cells)?;
    d.set_item("decode_seconds", s.decode_seconds)?;
    d.set_item("extraction_seconds", s.extract_seconds)?;
    Ok(d)
}

fn adaptive_stats<'py>(
    py: Python<'py>,
    s: &FrameStats,
    params: &SelectionParams,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("mode", "adaptive")?;
    d.set_item("pixel_error", params.tau)?;
    d.set_item("budget", params.budget)?;
    d.set_item("triangles", s.triangles)?;
    d.set_item("vertices", s.vertices)?;
    d.set_item("leaf_tetrahedra", s.selection.leaf_tetrahedra)?;
    d.set_item("active_leaves", s.active_leaves)?;
    d.set_item("splits", s.selection.splits)?;
    d.set_item("split_diamonds", s.selection.split_diamonds)?;
    d.set_item("budget_hit", s.selection.budget_hit)?;
    d.set_item("incremental", s.selection.incremental)?;
    d.set_item("coefficient_reads", s.coefficient_reads)?;
    d.set_item("max_projected_error", s.max_projected_error)?;
    d.set_item("selection_seconds", s.selection_seconds)?;
    d.set_item("extraction_seconds", s.extraction_seconds)?;
    let p = &s.extraction_phases;
    let phases = PyDict::new(py);
    phases.set_item("levels", p.levels)?;
    phases.set_item("bulk_values", p.bulk_values)?;
    phases.set_item("march", p.march)?;
    phases.set_item("mesh", p.mesh)?;
    d.set_item("extraction_phases", phases)?;
    Ok(d)
}

#[pymethods]
impl Store {
    /// Samples per axis, (z, y, x) like the array encoded.
    #[getter]
    fn shape(&self) -> (usize, usize, usize) {
        let [x, y, z] = self.encoded.lattice.dims;
        (z, y, x)
    }

    /// World size of one voxel step per axis, (z, y, x).
    #[getter]
    fn spacing(&self) -> (f64, f64, f64) {
        let [x, y, z] = self.encoded.spacing;
        (z, y, x)
    }

    /// World position of sample [0, 0, 0], (z, y, x).
    #[getter]
    fn origin(&self) -> (f64, f64, f64) {
        let [x, y, z] = self.encoded.origin;
        (z, y, x)
    }

    /// The numpy name of the samples' type: uint8, uint16, int16 or float32.
    #[getter]
    fn dtype(&self) -> &'static str {
        dtype_name(self.encoded.sample_type)
    }

    /// The octaves K of the wavelet hierarchy; its levels are 0 … 3K.
    #[getter]
    fn octaves(&self) -> u32 {
        self.encoded.lattice.octaves
    }

    /// The finest level, 3K: the full resolution.
    #[getter]
    fn finest_level(&self) -> u32 {
        self.finest()
    }

    /// (min, max) of the samples.
    #[getter]
    fn value_range(&self) -> (f32, f32) {
        self.encoded.value_range
    }

    /// The lifting arithmetic: "f32", or "integer" (lossless).
    #[getter]
    fn transform(&self) -> &'static str {
        self.encoded.transform.name()
    }

    /// The world box of the samples, ((z, y, x) low corner, (z, y, x) high
    /// corner).
    #[getter]
    fn world_box(&self) -> ((f64, f64, f64), (f64, f64, f64)) {
        let (lo, hi) = self.encoded.world_box();
        ((lo[2], lo[1], lo[0]), (hi[2], hi[1], hi[0]))
    }

    /// The volume decoded, indexed [z, y, x]. Without `level`: the volume
    /// encoded, in its own dtype (exactly the input for integer=True,
    /// within f32 rounding otherwise). With `level` (0 … 3K): the level's
    /// approximation interpolated at full resolution, as float32.
    #[pyo3(signature = (level=None))]
    fn volume<'py>(&self, py: Python<'py>, level: Option<u32>) -> PyResult<Bound<'py, PyAny>> {
        if let Some(l) = level {
            self.check_level(l)?;
        }
        let encoded = &self.encoded;
        let v = py.allow_threads(|| match level {
            None => encoded.input_volume(),
            Some(l) => encoded.reconstruct(l),
        });
        let [x, y, z] = v.dims;
        let shape = (z, y, x);
        let array = |data: Vec<f32>| numpy::ndarray::Array3::from_shape_vec(shape, data);
        let out = match (level, v.sample_type) {
            (None, SampleType::U8) => {
                array(v.data).map(|a| a.mapv(|s| s as u8).into_pyarray(py).into_any())
            }
            (None, SampleType::U16) => {
                array(v.data).map(|a| a.mapv(|s| s as u16).into_pyarray(py).into_any())
            }
            (None, SampleType::I16) => {
                array(v.data).map(|a| a.mapv(|s| s as i16).into_pyarray(py).into_any())
            }
            _ => array(v.data).map(|a| a.into_pyarray(py).into_any()),
        };
        Ok(out.expect("the volume holds its dims' samples"))
    }

    /// The isosurface `value = iso` (inside: value ≥ iso) as a `Mesh`.
    ///
    /// Uniform: at `level` (default: the finest, 3K). Adaptive (when
    /// `camera`, `pixel_error` or `budget` is given): refined for `camera`
    /// (default `Camera.fit(store)`) until every diamond's projected error
    /// is at most `pixel_error` pixels (default 1; 0 refines fully wherever
    /// the surface can pass), or until `budget` leaf tetrahedra. Each call
    /// selects from scratch unless `incremental=True`: then the selection
    /// of the store's previous incremental call is split and merged to the
    /// new camera and parameters and only the parts of the mesh that
    /// changed are re-marched (the same selection, much faster for small
    /// camera moves, as in a viewer).
    #[pyo3(signature = (iso, level=None, camera=None, pixel_error=None, budget=None, incremental=false))]
    #[allow(clippy::too_many_arguments)]
    fn extract(
        &self,
        py: Python<'_>,
        iso: f64,
        level: Option<u32>,
        camera: Option<PyRef<'_, Camera>>,
        pixel_error: Option<f64>,
        budget: Option<usize>,
        incremental: bool,
    ) -> PyResult<Mesh> {
        let iso32 = iso as f32;
        if !iso32.is_finite() {
            return Err(invalid(format!("iso {iso}: must be a finite float32")));
        }
        let adaptive = camera.is_some() || pixel_error.is_some() || budget.is_some() || incremental;
        if adaptive {
            if level.is_some() {
                return Err(invalid(
                    "level is for uniform extraction; camera, pixel_error, budget and \
                     incremental for adaptive",
                ));
            }
            let camera = match camera {
                Some(c) => c.inner,
                None => fit_camera(&self.encoded, "iso", 1920, 1080, 45.0)?,
            };
            let params = selection_params(iso, pixel_error.unwrap_or(1.0), budget)?;
            self.extract_adaptive(py, params, camera, incremental)
        } else {
            let level = level.unwrap_or(self.finest());
            self.check_level(level)?;
            let encoded = &self.encoded;
            let ((v, f, n), stats) = py.allow_threads(|| {
                let (mesh, stats) = extract_uniform(encoded, level, iso32);
                (mesh_arrays(&mesh), stats)
            });
            Mesh::new(py, v, f, n, uniform_stats(py, &stats)?)
        }
    }

    /// A view-dependent engine over this store for frame-to-frame
    /// refinement: `engine.update(camera)` splits and merges from the
    /// previous frame's selection instead of starting afresh.
    #[pyo3(signature = (iso, pixel_error=1.0, budget=None))]
    fn engine(&self, iso: f64, pixel_error: f64, budget: Option<usize>) -> PyResult<Engine> {
        let params = selection_params(iso, pixel_error, budget)?;
        let (encoded, meta) = (Arc::clone(&self.encoded), Arc::clone(&self.meta));
        Ok(Engine {
            engine: Mutex::new(AdaptiveEngine::new(encoded, meta, params)),
            params: Mutex::new(params),
        })
    }

    /// Writes the store to `path` (a .tlod file; written atomically: a
    /// temporary file renamed into place).
    fn write(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let (encoded, meta) = (&self.encoded, &self.meta);
        py.allow_threads(|| tetralod::write_store(&path, encoded, meta))
            .map(|_| ())
            .map_err(py_err)
    }

    fn __repr__(&self) -> String {
        let (z, y, x) = self.shape();
        let (sz, sy, sx) = self.spacing();
        format!(
            "Store(shape=({z}, {y}, {x}), spacing=({sz}, {sy}, {sx}), dtype={}, octaves={}, transform={})",
            self.dtype(),
            self.octaves(),
            self.transform()
        )
    }
}

impl Store {
    fn check_level(&self, level: u32) -> PyResult<()> {
        let finest = self.finest();
        if level > finest {
            return Err(invalid(format!(
                "level {level}: this volume has levels 0 … {finest}"
            )));
        }
        Ok(())
    }

    fn extract_adaptive(
        &self,
        py: Python<'_>,
        params: SelectionParams,
        camera: tetralod::Camera,
        incremental: bool,
    ) -> PyResult<Mesh> {
        let ((v, f, n), stats) = py.allow_threads(|| {
            let new_engine = || {
                let (encoded, meta) = (Arc::clone(&self.encoded), Arc::clone(&self.meta));
                AdaptiveEngine::new(encoded, meta, params)
            };
            if !incremental {
                let mut engine = new_engine();
                let (mesh, stats) = engine.update_from_scratch(&camera);
                return (mesh_arrays(mesh), stats);
            }
            let mut kept = self.engine.lock().unwrap_or_else(|poisoned| {
                // A panic left the engine half updated: start afresh.
                self.engine.clear_poison();
                let mut kept = poisoned.into_inner();
                *kept = None;
                kept
            });
            let engine = kept.get_or_insert_with(new_engine);
            engine.set_params(params);
            let (mesh, stats) = engine.update(&camera);
            (mesh_arrays(mesh), stats)
        });
        Mesh::new(py, v, f, n, adaptive_stats(py, &stats, &params)?)
    }
}

/// Checked selection parameters: a finite float32 isovalue, `τ ≥ 0`.
fn selection_params(iso: f64, tau: f64, budget: Option<usize>) -> PyResult<SelectionParams> {
    let iso32 = iso as f32;
    if !iso32.is_finite() {
        return Err(invalid(format!("iso {iso}: must be a finite float32")));
    }
    if tau.is_nan() || tau < 0.0 {
        return Err(invalid(format!("pixel_error {tau}: must be ≥ 0")));
    }
    Ok(SelectionParams {
        iso: iso32,
        tau,
        budget,
    })
}

/// A view-dependent engine refining one store frame to frame (from
/// `Store.engine`): each `update` starts from the previous selection.
#[pyclass(frozen, module = "tetralod")]
pub struct Engine {
    engine: Mutex<AdaptiveEngine>,
    params: Mutex<SelectionParams>,
}

#[pymethods]
impl Engine {
    /// The mesh for `camera`, refined from the previous frame; `iso` and
    /// `pixel_error` change the selection's parameters from this frame on.
    #[pyo3(signature = (camera, iso=None, pixel_error=None))]
    fn update(
        &self,
        py: Python<'_>,
        camera: PyRef<'_, Camera>,
        iso: Option<f64>,
        pixel_error: Option<f64>,
    ) -> PyResult<Mesh> {
        let camera = camera.inner;
        let params = {
            let mut p = self.params.lock().unwrap_or_else(|e| e.into_inner());
            *p = selection_params(
                iso.unwrap_or(p.iso as f64),
                pixel_error.unwrap_or(p.tau),
                p.budget,
            )?;
            *p
        };
        let ((v, f, n), stats) = py.allow_threads(|| {
            let mut engine = self.engine.lock().unwrap_or_else(|e| e.into_inner());
            engine.set_params(params);
            let (mesh, stats) = engine.update(&camera);
            (mesh_arrays(mesh), stats)
        });
        Mesh::new(py, v, f, n, adaptive_stats(py, &stats, &params)?)
    }
}

/// An isosurface mesh in world units (origin and spacing applied).
///
/// `vertices` (N×3 float32) and `normals` (N×3 float32, unit, pointing to
/// lower values) are in (z, y, x) order like numpy's axes and napari's;
/// `faces` (M×3 uint32) index `vertices`, counter-clockwise seen from the
/// side the normals point to. `stats` tells how the mesh was made.
#[pyclass(frozen, module = "tetralod")]
pub struct Mesh {
    /// Vertex positions, N×3 float32, (z, y, x) world units.
    #[pyo3(get)]
    vertices: Py<PyArray2<f32>>,
    /// Triangles, M×3 uint32 indices into `vertices`.
    #[pyo3(get)]
    faces: Py<PyArray2<u32>>,
    /// Unit normals, N×3 float32, (z, y, x).
    #[pyo3(get)]
    normals: Py<PyArray2<f32>>,
    /// How the mesh was made: mode, counts, seconds, errors.
    #[pyo3(get)]
    stats: Py<PyDict>,
}

impl Mesh {
    fn new(
        py: Python<'_>,
        vertices: Vec<f32>,
        faces: Vec<u32>,
        normals: Vec<f32>,
        stats: Bound<'_, PyDict>,
    ) -> PyResult<Self> {
        Ok(Mesh {
            vertices: n_by_3(py, vertices),
            faces: n_by_3(py, faces),
            normals: n_by_3(py, normals),
            stats: stats.unbind(),
        })
    }
}

#[pymethods]
impl Mesh {
    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "Mesh({} vertices, {} faces)",
            self.vertices.bind(py).shape()[0],
            self.faces.bind(py).shape()[0]
        )
    }

    /// `(vertices, faces)`: the tuple napari's `add_surface` takes.
    fn surface<'py>(&self, py: Python<'py>) -> (Py<PyArray2<f32>>, Py<PyArray2<u32>>) {
        (self.vertices.clone_ref(py), self.faces.clone_ref(py))
    }

    /// Writes the mesh as OBJ or binary PLY (by `path`'s extension), in
    /// the engine's (x, y, z) order as the CLI writes meshes, atomically.
    fn write(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let mesh = self.engine_mesh(py)?;
        py.allow_threads(|| tetralod::write_mesh(&path, &mesh))
            .map_err(py_err)
    }
}

impl Mesh {
    /// The engine's mesh these arrays show: (x, y, z) again, and the
    /// winding the axis swap reversed turned back (see `mesh_arrays`).
    fn engine_mesh(&self, py: Python<'_>) -> PyResult<tetralod::Mesh> {
        let rows = |a: &Py<PyArray2<f32>>| -> PyResult<Vec<[f32; 3]>> {
            let a = a.bind(py).readonly();
            let a = a.as_array();
            Ok(a.rows()
                .into_iter()
                .map(|r| swap([r[0], r[1], r[2]]))
                .collect())
        };
        let faces = self.faces.bind(py).readonly();
        let triangles = faces
            .as_array()
            .rows()
            .into_iter()
            .map(|t| [t[0], t[2], t[1]])
            .collect();
        Ok(tetralod::Mesh {
            positions: rows(&self.vertices)?,
            normals: rows(&self.normals)?,
            colors: None,
            triangles,
        })
    }
}

/// The camera of `view` fitted to the encoded volume's box.
fn fit_camera(
    encoded: &EncodedVolume,
    view: &str,
    width: u32,
    height: u32,
    fovy_deg: f64,
) -> PyResult<tetralod::Camera> {
    let view = View::parse(view)
        .map_err(|_| invalid(format!("view {view:?}: use front, side, top or iso")))?;
    check_fovy(fovy_deg)?;
    let (lo, hi) = encoded.world_box();
    let camera = tetralod::Camera::fit(lo, hi, view, width, height, fovy_deg);
    camera.validate().map_err(py_err)?;
    Ok(camera)
}

fn check_fovy(fovy_deg: f64) -> PyResult<()> {
    if fovy_deg > 0.0 && fovy_deg < 180.0 {
        Ok(())
    } else {
        Err(invalid(format!("fovy_deg {fovy_deg}: must be in (0, 180)")))
    }
}

/// A pinhole camera: eye, target and up in (z, y, x) world units, the
/// vertical field of view in degrees and the viewport in pixels (the pixel
/// error is measured against its height).
#[pyclass(frozen, module = "tetralod")]
pub struct Camera {
    inner: tetralod::Camera,
}

#[pymethods]
impl Camera {
    #[new]
    #[pyo3(signature = (eye, target, up=None, fovy_deg=45.0, width=1920, height=1080))]
    fn new(
        eye: &Bound<'_, PyAny>,
        target: &Bound<'_, PyAny>,
        up: Option<&Bound<'_, PyAny>>,
        fovy_deg: f64,
        width: u32,
        height: u32,
    ) -> PyResult<Self> {
        check_fovy(fovy_deg)?;
        // Default: z up, the engine's convention (the array's first axis).
        let up = match up {
            Some(u) => triple("up", u)?,
            None => [1.0, 0.0, 0.0],
        };
        let inner = tetralod::Camera {
            eye: point_xyz("eye", triple("eye", eye)?)?,
            target: point_xyz("target", triple("target", target)?)?,
            up: point_xyz("up", up)?,
            fovy_deg,
            width,
            height,
        };
        inner.validate().map_err(py_err)?;
        Ok(Camera { inner })
    }

    /// A camera seeing the whole of `store` from a standard direction,
    /// named in the engine's (x, y, z) terms: "front" (from −y, z up),
    /// "side" (from +x, z up), "top" (from +z, y up) or "iso" (from the
    /// (+x, −y, +z) diagonal, z up). z is the array's first axis.
    #[staticmethod]
    #[pyo3(signature = (store, view="iso", width=1920, height=1080, fovy_deg=45.0))]
    fn fit(
        store: PyRef<'_, Store>,
        view: &str,
        width: u32,
        height: u32,
        fovy_deg: f64,
    ) -> PyResult<Self> {
        Ok(Camera {
            inner: fit_camera(&store.encoded, view, width, height, fovy_deg)?,
        })
    }

    /// Eye position, (z, y, x) world units.
    #[getter]
    fn eye(&self) -> [f64; 3] {
        swap(self.inner.eye)
    }

    /// The point looked at, (z, y, x) world units.
    #[getter]
    fn target(&self) -> [f64; 3] {
        swap(self.inner.target)
    }

    /// Up direction, (z, y, x).
    #[getter]
    fn up(&self) -> [f64; 3] {
        swap(self.inner.up)
    }

    /// Vertical field of view, degrees.
    #[getter]
    fn fovy_deg(&self) -> f64 {
        self.inner.fovy_deg
    }

    /// Viewport width, pixels.
    #[getter]
    fn width(&self) -> u32 {
        self.inner.width
    }

    /// Viewport height, pixels.
    #[getter]
    fn height(&self) -> u32 {
        self.inner.height
    }

    fn __repr__(&self) -> String {
        format!(
            "Camera(eye={:?}, target={:?}, up={:?}, fovy_deg={}, width={}, height={})",
            self.eye(),
            self.target(),
            self.up(),
            self.inner.fovy_deg,
            self.inner.width,
            self.inner.height
        )
    }
}

/// Encodes a 3-D numpy array indexed [z, y, x] (uint8, uint16, int16 or
/// float32) into a `Store`; with `path`, also writes it there.
#[pyfunction]
#[pyo3(signature = (array, spacing=None, integer=false, path=None, octaves=None, origin=None))]
fn encode(
    py: Python<'_>,
    array: &Bound<'_, PyAny>,
    spacing: Option<&Bound<'_, PyAny>>,
    integer: bool,
    path: Option<PathBuf>,
    octaves: Option<u32>,
    origin: Option<&Bound<'_, PyAny>>,
) -> PyResult<Store> {
    let spacing = spacing.map_or(Ok([1.0; 3]), |s| triple("spacing", s))?;
    let origin = origin.map_or(Ok([0.0; 3]), |o| triple("origin", o))?;
    let volume = volume_of(array, spacing, origin)?;
    let transform = if integer {
        Transform::Integer
    } else {
        Transform::F32
    };
    py.allow_threads(|| {
        let store = Store::encode(&volume, octaves, transform)?;
        if let Some(path) = &path {
            tetralod::write_store(path, &store.encoded, &store.meta)?;
        }
        Ok(store)
    })
    .map_err(py_err)
}

/// The paper's Table 1 for `array`: per octave (ratios `2^3 … 2^{3K}`),
/// the RMS error of the coarse approximation without wavelets (subsampling)
/// and with them, as fractions of the value range; one dict a row.
#[pyfunction]
#[pyo3(signature = (array, octaves=None))]
fn rms<'py>(
    py: Python<'py>,
    array: &Bound<'py, PyAny>,
    octaves: Option<u32>,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let volume = volume_of(array, [1.0; 3], [0.0; 3])?;
    let rows = py
        .allow_threads(|| {
            let encoded = EncodedVolume::encode(&volume, octaves)?;
            Ok(tetralod::wavelet::reconstruct::table1(&volume, &encoded))
        })
        .map_err(py_err)?;
    rows.iter()
        .map(|r| {
            let d = PyDict::new(py);
            d.set_item("ratio_log2", r.ratio_log2)?;
            d.set_item("rms_without", r.rms_without)?;
            d.set_item("rms_with", r.rms_with)?;
            d.set_item("improvement", r.improvement)?;
            Ok(d)
        })
        .collect()
}

/// Opens `path`: a tetralod store (.tlod), or a volume file the engine
/// reads (NRRD, NIfTI, MetaImage, legacy VTK, VTK XML .vti and .pvti,
/// NumPy .npy, MRC, TIFF, Zarr, DICOM), encoded in memory; samples converted on the way (32- and 64-bit
/// integers, float16 and float64 as float32, int8 as int16) raise a
/// `UserWarning` saying so.
#[pyfunction]
fn open(py: Python<'_>, path: PathBuf) -> PyResult<Store> {
    let (store, note) = py.allow_threads(|| open_path(&path)).map_err(py_err)?;
    if let Some(note) = note {
        // A conversion of the file's samples (a Zarr array of uint32, int32
        // or float64 read as float32) is said as a UserWarning.
        let message = std::ffi::CString::new(format!("{}: {note}", path.display()))
            .unwrap_or_else(|_| c"the file's samples were converted to float32".into());
        let category = py.get_type::<pyo3::exceptions::PyUserWarning>();
        PyErr::warn(py, &category, &message, 1)?;
    }
    Ok(store)
}

/// The store at `path`, or the volume file there encoded, with the note on
/// how its samples were converted, if they were.
fn open_path(path: &Path) -> tetralod::Result<(Store, Option<String>)> {
    std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if tetralod::store::is_store(path) {
        let (encoded, meta) = tetralod::store::read_store_with_meta(path)?;
        return Ok((Store::new(encoded, meta), None));
    }
    if tetralod::input::Format::from_path(path).is_none() {
        return Err(Error::Format {
            path: path.to_path_buf(),
            message: "neither a tetralod store nor a volume file tetralod reads \
                      (.nrrd, .nhdr, .nii, .nii.gz, .hdr/.img, .mha, .mhd, .vtk, .vti, .pvti, .npy, .mrc, .map, .tif, .tiff, .dcm, a folder of TIFF or DICOM \
                      slices, Zarr); \
                      read raw samples with numpy and pass the array to tetralod.encode"
                .into(),
        });
    }
    let volume = tetralod::open_volume(path, None)?;
    // What encoding refuses of the samples is a fault of the file.
    let store = Store::encode(&volume, None, Transform::F32).map_err(|e| match e {
        Error::Invalid(message) => Error::Format {
            path: path.to_path_buf(),
            message,
        },
        other => other,
    })?;
    Ok((store, volume.conversion))
}

/// The native part of the `tetralod` package.
#[pymodule]
fn _tetralod(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Store>()?;
    m.add_class::<Mesh>()?;
    m.add_class::<Camera>()?;
    m.add_class::<Engine>()?;
    m.add_function(wrap_pyfunction!(encode, m)?)?;
    m.add_function(wrap_pyfunction!(open, m)?)?;
    m.add_function(wrap_pyfunction!(rms, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
