//! OME-NGFF image metadata: the `multiscales` of a group (0.4 in `.zattrs`,
//! 0.5 under `attributes.ome` of `zarr.json`): its datasets, axes and
//! coordinate transformations.

use super::super::quoted;
use crate::error::{Error, Result};
use serde_json::{Map, Value};
use std::path::Path;

/// What an axis is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum AxisKind {
    Space,
    Channel,
    Time,
    Other,
}

#[derive(Clone, Debug)]
pub(super) struct Axis {
    pub name: String,
    pub kind: AxisKind,
    pub unit: Option<String>,
}

impl Axis {
    /// An axis known by its name only (`x`, `c`, `t`, …).
    pub(super) fn named(name: &str) -> Axis {
        let kind = match name.to_ascii_lowercase().as_str() {
            "x" | "y" | "z" => AxisKind::Space,
            "c" | "ch" | "channel" | "channels" => AxisKind::Channel,
            "t" | "time" => AxisKind::Time,
            _ => AxisKind::Other,
        };
        Axis {
            name: name.to_string(),
            kind,
            unit: None,
        }
    }
}

/// A chain of scales and translations, as one per-axis scale and
/// translation: `world = scale · index + translation`.
#[derive(Clone, Debug)]
pub(super) struct Affine {
    pub scale: Vec<f64>,
    pub translation: Vec<f64>,
}

impl Affine {
    pub(super) fn identity(axes: usize) -> Affine {
        Affine {
            scale: vec![1.0; axes],
            translation: vec![0.0; axes],
        }
    }

    /// `self` followed by the transformations `list` (of `file`).
    fn then(mut self, file: &Path, list: Option<&Value>) -> Result<Affine> {
        let Some(list) = list else { return Ok(self) };
        let Some(list) = list.as_array() else {
            return Err(Error::format(
                file,
                "coordinateTransformations must be a list",
            ));
        };
        let n = self.scale.len();
        for t in list {
            let ty = t.get("type").and_then(Value::as_str).unwrap_or("");
            let values = |key: &str| -> Result<Vec<f64>> {
                if t.get("path").is_some() {
                    return Err(Error::format(
                        file,
                        format!(
                            "a {ty} transformation stored in a file (\"path\") is not supported"
                        ),
                    ));
                }
                let v = t.get(key).and_then(Value::as_array).ok_or_else(|| {
                    Error::format(file, format!("a {ty} transformation without \"{key}\""))
                })?;
                let v: Option<Vec<f64>> = v.iter().map(Value::as_f64).collect();
                match v {
                    Some(v) if v.len() == n && v.iter().all(|x| x.is_finite()) => Ok(v),
                    _ => Err(Error::format(
                        file,
                        format!(
                            "{key} {} must be {n} finite numbers, one an axis",
                            quoted(&t[key].to_string())
                        ),
                    )),
                }
            };
            match ty {
                "identity" => {}
                "scale" => {
                    let s = values("scale")?;
                    for a in 0..n {
                        self.scale[a] *= s[a];
                        self.translation[a] *= s[a];
                    }
                }
                "translation" => {
                    let s = values("translation")?;
                    for a in 0..n {
                        self.translation[a] += s[a];
                    }
                }
                other => {
                    return Err(Error::format(
                        file,
                        format!(
                            "coordinate transformation {} is not supported (scale and \
                             translation are)",
                            quoted(other)
                        ),
                    ))
                }
            }
        }
        Ok(self)
    }
}

/// One multiscale image of a group.
pub(super) struct Multiscale {
    /// The axes, when the metadata lists them (0.4 and later).
    pub axes: Option<Vec<Axis>>,
    /// The dataset paths, finest first, with their transformations (the
    /// multiscale's own applied after each dataset's).
    pub datasets: Vec<(String, Value)>,
    /// The multiscale-level transformations.
    pub global: Option<Value>,
}

impl Multiscale {
    /// The transformation of the dataset `index` for an array of `axes`
    /// axes.
    pub(super) fn affine(&self, file: &Path, index: usize, axes: usize) -> Result<Affine> {
        Affine::identity(axes)
            .then(
                file,
                self.datasets[index].1.get("coordinateTransformations"),
            )?
            .then(file, self.global.as_ref())
    }
}

/// The multiscales of a group's attributes (`file` holds them), if any.
pub(super) fn multiscales(file: &Path, attributes: &Map<String, Value>) -> Result<Vec<Multiscale>> {
    let list = attributes
        .get("ome")
        .and_then(|ome| ome.get("multiscales"))
        .or_else(|| attributes.get("multiscales"));
    let Some(list) = list else {
        return Ok(Vec::new());
    };
    let Some(list) = list.as_array() else {
        return Err(Error::format(file, "multiscales must be a list"));
    };
    list.iter().map(|m| multiscale(file, m)).collect()
}

fn multiscale(file: &Path, m: &Value) -> Result<Multiscale> {
    let axes = match m.get("axes") {
        None => None,
        Some(Value::Array(list)) => Some(
            list.iter()
                .map(|a| axis(file, a))
                .collect::<Result<Vec<_>>>()?,
        ),
        Some(_) => return Err(Error::format(file, "a multiscale's axes must be a list")),
    };
    let datasets = m
        .get("datasets")
        .and_then(Value::as_array)
        .filter(|d| !d.is_empty())
        .ok_or_else(|| Error::format(file, "a multiscale without datasets"))?;
    let datasets = datasets
        .iter()
        .map(|d| {
            let path = d
                .get("path")
                .and_then(Value::as_str)
                .ok_or_else(|| Error::format(file, "a multiscale dataset without a \"path\""))?;
            Ok((path.trim_matches('/').to_string(), d.clone()))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Multiscale {
        axes,
        datasets,
        global: m.get("coordinateTransformations").cloned(),
    })
}

/// An axis: an object `{name, type, unit}` (0.4) or a name (0.3).
fn axis(file: &Path, a: &Value) -> Result<Axis> {
    if let Some(name) = a.as_str() {
        return Ok(Axis::named(name));
    }
    let name = a.get("name").and_then(Value::as_str).ok_or_else(|| {
        Error::format(file, format!("axis {} has no name", quoted(&a.to_string())))
    })?;
    let mut axis = Axis::named(name);
    if let Some(ty) = a.get("type").and_then(Value::as_str) {
        axis.kind = match ty {
            "space" => AxisKind::Space,
            "channel" => AxisKind::Channel,
            "time" => AxisKind::Time,
            _ => AxisKind::Other,
        };
    }
    axis.unit = a.get("unit").and_then(Value::as_str).map(str::to_string);
    Ok(axis)
}
