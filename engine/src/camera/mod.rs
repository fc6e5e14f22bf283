//! Cameras: the view a selection is made for, in world units.
//!
//! JSON form (all fields required but `width`/`height`, which default to
//! 1920×1080, and `fovy_deg`, default 45):
//! `{"eye": [x, y, z], "target": [x, y, z], "up": [x, y, z], "fovy_deg": 45,
//!   "width": 1920, "height": 1080}`.

pub mod controls;
pub mod flight_path;
pub mod script;

use crate::error::{Error, Result};
use glam::{DMat4, DVec3};
use std::path::Path;

/// A pinhole camera: position, look-at point, up direction, vertical field
/// of view and viewport size (the JSON form above).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Camera {
    /// Eye position, world units.
    pub eye: [f64; 3],
    /// The point looked at, world units.
    pub target: [f64; 3],
    /// Up direction (any length, not parallel to the view direction).
    pub up: [f64; 3],
    /// Vertical field of view in degrees, in (0, 180).
    #[serde(default = "default_fovy")]
    pub fovy_deg: f64,
    /// Viewport width in pixels.
    #[serde(default = "default_width")]
    pub width: u32,
    /// Viewport height in pixels; the pixel tolerance is measured against it.
    #[serde(default = "default_height")]
    pub height: u32,
}

fn default_fovy() -> f64 {
    45.0
}
fn default_width() -> u32 {
    1920
}
fn default_height() -> u32 {
    1080
}

/// The standard views that fit a box.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum View {
    /// From −y, z up.
    Front,
    /// From +x, z up.
    Side,
    /// From +z (above), y up.
    Top,
    /// From the (+x, −y, +z) diagonal, z up.
    Iso,
}

impl View {
    /// Parses `front`, `side`, `top` or `iso`.
    pub fn parse(s: &str) -> Result<View> {
        match s {
            "front" => Ok(View::Front),
            "side" => Ok(View::Side),
            "top" => Ok(View::Top),
            "iso" => Ok(View::Iso),
            _ => Err(Error::invalid(format!(
                "--view {s}: use front, side, top or iso"
            ))),
        }
    }
}

/// A plane `n·x + d ≥ 0` on the inside.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Plane {
    /// Unit normal, pointing inside.
    pub(crate) normal: DVec3,
    /// Offset: `−normal·p` for a point `p` on the plane.
    pub(crate) d: f64,
}

/// The quantities a selection needs from a camera, precomputed.
#[derive(Clone, Debug)]
pub struct ViewParams {
    /// Eye position, world units.
    pub eye: DVec3,
    /// `viewport_height / (2·tan(fovy/2))`: pixels per unit of
    /// size/distance.
    pub lambda_px: f64,
    /// Left, right, bottom, top and near (at the eye) planes.
    pub(crate) planes: [Plane; 5],
}

impl Camera {
    /// Reads a camera from its JSON form and validates it.
    pub fn load(path: &Path) -> Result<Camera> {
        let text = crate::regular_file::read_to_string(path)?;
        let cam: Camera = serde_json::from_str(&text)
            .map_err(|e| Error::format(path, format!("camera JSON: {e}")))?;
        cam.validate()
            .map_err(|e| Error::format(path, e.to_string()))?;
        Ok(cam)
    }

    /// Finite coordinates, eye ≠ target, up not parallel to the view
    /// direction, `fovy_deg` in (0, 180) and a non-empty viewport.
    pub fn validate(&self) -> Result<()> {
        let f = DVec3::from(self.target) - DVec3::from(self.eye);
        let up = DVec3::from(self.up);
        let finite = self
            .eye
            .iter()
            .chain(&self.target)
            .chain(&self.up)
            .all(|c| c.is_finite());
        if !finite {
            return Err(Error::invalid("camera: coordinates must be finite"));
        }
        let max = crate::limits::MAX_CAMERA_COORDINATE;
        if let Some(c) = self.eye.iter().chain(&self.target).find(|c| c.abs() > max) {
            return Err(Error::invalid(format!(
                "camera: coordinate {c:e} is beyond ±{max:e}, the farthest a camera may be"
            )));
        }
        if f.length() == 0.0 {
            return Err(Error::invalid("camera: eye and target coincide"));
        }
        if f.cross(up).length() < 1e-12 * f.length() * up.length().max(1e-300) {
            return Err(Error::invalid(
                "camera: up is zero or parallel to the view direction",
            ));
        }
        if !(self.fovy_deg > 0.0 && self.fovy_deg < 180.0) {
            return Err(Error::invalid(format!(
                "camera: fovy_deg {} must be in (0, 180)",
                self.fovy_deg
            )));
        }
        crate::limits::check_image_side(self.width, self.height)
            .map_err(|e| Error::invalid(format!("camera: {e}")))
    }

    /// Viewport aspect ratio, width / height.
    pub(crate) fn aspect(&self) -> f64 {
        self.width as f64 / self.height as f64
    }

    /// World-to-view matrix (right-handed, looking down −z).
    pub fn view_matrix(&self) -> DMat4 {
        DMat4::look_at_rh(
            DVec3::from(self.eye),
            DVec3::from(self.target),
            DVec3::from(self.up),
        )
    }

    /// Perspective projection (depth 0..1) with the given clip range.
    pub fn projection_matrix(&self, near: f64, far: f64) -> DMat4 {
        DMat4::perspective_rh(self.fovy_deg.to_radians(), self.aspect(), near, far)
    }

    /// The frustum planes and pixel scale of this camera, for selection.
    pub fn view_params(&self) -> ViewParams {
        let eye = DVec3::from(self.eye);
        let fwd = (DVec3::from(self.target) - eye).normalize();
        let right = fwd.cross(DVec3::from(self.up)).normalize();
        let up = right.cross(fwd);
        let ty = (self.fovy_deg.to_radians() / 2.0).tan();
        let tx = ty * self.aspect();
        // Side planes through the eye, normals pointing inward.
        let plane = |n: DVec3| {
            let n = n.normalize();
            Plane {
                normal: n,
                d: -n.dot(eye),
            }
        };
        let planes = [
            plane(fwd * tx + right), // left
            plane(fwd * tx - right), // right
            plane(fwd * ty + up),    // bottom
            plane(fwd * ty - up),    // top
            plane(fwd),              // behind the eye
        ];
        ViewParams {
            eye,
            lambda_px: self.height as f64 / (2.0 * ty),
            planes,
        }
    }

    /// A camera looking at the box `[lo, hi]` (world units) from a standard
    /// direction, far enough that the whole box is in view.
    pub fn fit(
        lo: [f64; 3],
        hi: [f64; 3],
        view: View,
        width: u32,
        height: u32,
        fovy_deg: f64,
    ) -> Camera {
        let lo = DVec3::from(lo);
        let hi = DVec3::from(hi);
        let centre = (lo + hi) / 2.0;
        let radius = (hi - lo).length() / 2.0;
        let (dir, up) = match view {
            View::Front => (DVec3::new(0.0, -1.0, 0.0), DVec3::Z),
            View::Side => (DVec3::new(1.0, 0.0, 0.0), DVec3::Z),
            View::Top => (DVec3::new(0.0, 0.0, 1.0), DVec3::Y),
            View::Iso => (DVec3::new(1.0, -1.0, 1.0).normalize(), DVec3::Z),
        };
        let ty = (fovy_deg.to_radians() / 2.0).tan();
        let tx = ty * width as f64 / height as f64;
        // The bounding sphere fits the narrower half-angle.
        let half = ty.min(tx).atan();
        let distance = radius / half.sin() * 1.02;
        let eye = centre + dir * distance;
        Camera {
            eye: eye.into(),
            target: centre.into(),
            up: up.into(),
            fovy_deg,
            width,
            height,
        }
    }
}

impl Camera {
    /// Frame `frame` of an `frames`-frame orbit around the box `[lo, hi]`:
    /// the eye circles the box centre about the z axis at the fitting
    /// distance, 25° above the equator, always looking at the centre.
    pub fn orbit(
        lo: [f64; 3],
        hi: [f64; 3],
        frame: usize,
        frames: usize,
        width: u32,
        height: u32,
        fovy_deg: f64,
    ) -> Camera {
        let fit = Camera::fit(lo, hi, View::Front, width, height, fovy_deg);
        let centre = DVec3::from(fit.target);
        let distance = (DVec3::from(fit.eye) - centre).length();
        let angle = std::f64::consts::TAU * frame as f64 / frames.max(1) as f64;
        let elevation = 25f64.to_radians();
        let dir = DVec3::new(
            elevation.cos() * angle.sin(),
            -elevation.cos() * angle.cos(),
            elevation.sin(),
        );
        Camera {
            eye: (centre + dir * distance).into(),
            target: centre.into(),
            up: [0.0, 0.0, 1.0],
            fovy_deg,
            width,
            height,
        }
    }
}

impl ViewParams {
    /// Whether a sphere meets the view frustum (conservatively: planes only).
    pub fn sphere_visible(&self, centre: DVec3, radius: f64) -> bool {
        self.planes
            .iter()
            .all(|p| p.normal.dot(centre) + p.d >= -radius)
    }

    /// Projected size in pixels of a length `e` at the sphere's nearest
    /// point; infinite when the eye is inside the sphere.
    pub fn projected(&self, e: f64, centre: DVec3, radius: f64) -> f64 {
        let dist = (centre - self.eye).length() - radius;
        if dist <= 0.0 {
            f64::INFINITY
        } else {
            self.lambda_px * e / dist
        }
    }
}
