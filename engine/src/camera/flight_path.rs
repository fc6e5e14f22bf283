//! Camera paths for flythroughs: keyframes interpolated smoothly in time.
//!
//! # JSON form
//!
//! ```json
//! {"keyframes": [
//!   {"time": 0.0, "eye": [x, y, z], "target": [x, y, z], "up": [0, 0, 1], "fovy_deg": 45},
//!   {"time": 2.5, "eye": [...], "target": [...], "up": [...]}
//! ]}
//! ```
//!
//! Times in seconds, strictly increasing; `fovy_deg` defaults to 45. The
//! image size is not part of a path (the command line gives it).
//!
//! # Interpolation
//!
//! - `eye` and `target`: a Catmull–Rom spline whose knots are the keyframe
//!   times (the non-uniform Catmull–Rom of Barry and Goldman, evaluated as
//!   a cubic Hermite with tangent at keyframe `i` equal to the time-weighted
//!   average of the slopes of its two neighbouring segments; the end
//!   keyframes use their one segment's slope). It passes through every
//!   keyframe and has a continuous velocity. The knots are the given times
//!   rather than centripetal (distance-based) knots, so the speed along the
//!   path follows the timing the path's author chose.
//! - `up`: the same spline, then re-orthonormalised against the view
//!   direction (Gram–Schmidt); where that degenerates (up along the view)
//!   the nearer keyframe's up is used.
//! - `fovy_deg`: linear between keyframes.

use crate::camera::Camera;
use crate::error::{Error, Result};
use std::path::Path;

/// One keyframe of a path: a camera pose at a time.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Keyframe {
    /// Time in seconds; strictly increasing along a path.
    pub time: f64,
    /// Eye position, world units.
    pub eye: [f64; 3],
    /// The point looked at, world units.
    pub target: [f64; 3],
    /// Up direction (re-orthonormalised when interpolated).
    pub up: [f64; 3],
    /// Vertical field of view in degrees (default 45).
    #[serde(default = "default_fovy")]
    pub fovy_deg: f64,
}

fn default_fovy() -> f64 {
    45.0
}

/// A camera path: keyframes interpolated as the module doc describes.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FlightPath {
    /// The keyframes, in time order (at least one).
    pub keyframes: Vec<Keyframe>,
}

impl Keyframe {
    fn camera(&self, width: u32, height: u32) -> Camera {
        Camera {
            eye: self.eye,
            target: self.target,
            up: self.up,
            fovy_deg: self.fovy_deg,
            width,
            height,
        }
    }
}

impl FlightPath {
    /// Reads a path from its JSON file and validates it.
    pub fn load(path: &Path) -> Result<FlightPath> {
        let text = crate::regular_file::read_to_string(path)?;
        FlightPath::from_json(&text).map_err(|e| Error::format(path, e.to_string()))
    }

    /// Parses a path from its JSON form and validates it.
    pub fn from_json(text: &str) -> Result<FlightPath> {
        let path: FlightPath = serde_json::from_str(text)
            .map_err(|e| Error::invalid(format!("flight path JSON: {e}")))?;
        path.validate()?;
        Ok(path)
    }

    /// The path's JSON form, pretty-printed.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("paths serialise")
    }

    /// At least one keyframe, strictly increasing finite times, and every
    /// keyframe a valid camera.
    pub fn validate(&self) -> Result<()> {
        if self.keyframes.is_empty() {
            return Err(Error::invalid("flight path: no keyframes"));
        }
        for (i, k) in self.keyframes.iter().enumerate() {
            if !k.time.is_finite() {
                return Err(Error::invalid(format!(
                    "flight path: keyframe {i} has time {}",
                    k.time
                )));
            }
            if i > 0 && k.time <= self.keyframes[i - 1].time {
                return Err(Error::invalid(format!(
                    "flight path: keyframe {i} time {} is not after keyframe {}'s {}",
                    k.time,
                    i - 1,
                    self.keyframes[i - 1].time
                )));
            }
            k.camera(1, 1)
                .validate()
                .map_err(|e| Error::invalid(format!("flight path: keyframe {i}: {e}")))?;
        }
        Ok(())
    }

    /// From the first keyframe's time to the last's.
    pub fn duration(&self) -> f64 {
        self.keyframes.last().map_or(0.0, |k| k.time)
            - self.keyframes.first().map_or(0.0, |k| k.time)
    }

    /// The camera at time `t` (clamped to the path's time span).
    pub fn camera_at(&self, t: f64, width: u32, height: u32) -> Camera {
        let ks = &self.keyframes;
        let n = ks.len();
        let t = t.clamp(ks[0].time, ks[n - 1].time);
        if n == 1 {
            let k = ks[0];
            let up = orthonormal_up(k.up, k.eye, k.target).unwrap_or(k.up);
            return Camera {
                up,
                ..k.camera(width, height)
            };
        }
        // The segment [i, i+1] holding t.
        let i = ks.partition_point(|k| k.time <= t).clamp(1, n - 1) - 1;
        let (t0, t1) = (ks[i].time, ks[i + 1].time);
        let s = (t - t0) / (t1 - t0);
        let spline = |get: fn(&Keyframe) -> [f64; 3]| -> [f64; 3] {
            let m0 = tangent(ks, i, get);
            let m1 = tangent(ks, i + 1, get);
            hermite(get(&ks[i]), get(&ks[i + 1]), m0, m1, t1 - t0, s)
        };
        let eye = spline(|k| k.eye);
        let target = spline(|k| k.target);
        let nearer = if s < 0.5 { &ks[i] } else { &ks[i + 1] };
        let up = orthonormal_up(spline(|k| k.up), eye, target)
            .or_else(|| orthonormal_up(nearer.up, eye, target))
            .unwrap_or(nearer.up);
        Camera {
            eye,
            target,
            up,
            fovy_deg: ks[i].fovy_deg + s * (ks[i + 1].fovy_deg - ks[i].fovy_deg),
            width,
            height,
        }
    }

    /// Frames at `fps` from the first keyframe's time through the last's:
    /// `(time, camera)` for `t = t0 + k/fps`, `k = 0 … ⌊duration·fps⌋`.
    /// Fails when that is more than [`crate::limits::MAX_FRAMES`] frames, or
    /// naming the first frame (and its time) whose camera is invalid (the
    /// path passes its eye through its target, say).
    pub fn sample(&self, fps: f64, width: u32, height: u32) -> Result<Vec<(f64, Camera)>> {
        let t0 = self.keyframes[0].time;
        // A small slack so a duration of exactly k/fps yields frame k.
        let last = crate::limits::check_frames(
            (self.duration() * fps + 1e-6).floor(),
            &format!("a path of {} s at {fps} fps", self.duration()),
        )?;
        (0..=last)
            .map(|k| {
                let t = t0 + k as f64 / fps;
                let camera = self.camera_at(t, width, height);
                camera.validate().map_err(|e| {
                    Error::invalid(format!("frame {k} (t = {:.6} s of the path): {e}", t - t0))
                })?;
                Ok((t - t0, camera))
            })
            .collect()
    }

    /// An orbit of `frames` keyframes, one per frame at `fps`, each the
    /// [`Camera::orbit`] view of the box `[lo, hi]` for a `width × height`
    /// image (the fitting distance depends on the aspect): sampled at the
    /// same `fps` and size it gives back exactly those cameras, which keep
    /// the box in view.
    pub fn orbit(
        lo: [f64; 3],
        hi: [f64; 3],
        frames: usize,
        fps: f64,
        (width, height): (u32, u32),
        fovy_deg: f64,
    ) -> FlightPath {
        FlightPath {
            keyframes: (0..frames)
                .map(|f| {
                    let c = Camera::orbit(lo, hi, f, frames, width, height, fovy_deg);
                    Keyframe {
                        time: f as f64 / fps,
                        eye: c.eye,
                        target: c.target,
                        up: c.up,
                        fovy_deg: c.fovy_deg,
                    }
                })
                .collect(),
        }
    }
}

/// The Catmull–Rom tangent (units per second) at keyframe `i`.
fn tangent(ks: &[Keyframe], i: usize, get: fn(&Keyframe) -> [f64; 3]) -> [f64; 3] {
    let slope = |a: usize, b: usize| -> [f64; 3] {
        let (pa, pb) = (get(&ks[a]), get(&ks[b]));
        let dt = ks[b].time - ks[a].time;
        std::array::from_fn(|k| (pb[k] - pa[k]) / dt)
    };
    let n = ks.len();
    if i == 0 {
        return slope(0, 1);
    }
    if i == n - 1 {
        return slope(n - 2, n - 1);
    }
    let (before, after) = (slope(i - 1, i), slope(i, i + 1));
    let (h0, h1) = (ks[i].time - ks[i - 1].time, ks[i + 1].time - ks[i].time);
    // Barry–Goldman with knots at the times: each side's slope weighted by
    // the other side's interval.
    std::array::from_fn(|k| (before[k] * h1 + after[k] * h0) / (h0 + h1))
}

/// Cubic Hermite on an interval of length `h`, at fraction `s`.
fn hermite(p0: [f64; 3], p1: [f64; 3], m0: [f64; 3], m1: [f64; 3], h: f64, s: f64) -> [f64; 3] {
    let (s2, s3) = (s * s, s * s * s);
    let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
    let h10 = s3 - 2.0 * s2 + s;
    let h01 = -2.0 * s3 + 3.0 * s2;
    let h11 = s3 - s2;
    std::array::from_fn(|k| h00 * p0[k] + h10 * h * m0[k] + h01 * p1[k] + h11 * h * m1[k])
}

/// `up` made perpendicular to the view direction and unit length; `None`
/// when it is (nearly) parallel to it.
pub fn orthonormal_up(up: [f64; 3], eye: [f64; 3], target: [f64; 3]) -> Option<[f64; 3]> {
    let f: [f64; 3] = std::array::from_fn(|k| target[k] - eye[k]);
    let fl = (f.iter().map(|c| c * c).sum::<f64>()).sqrt();
    let ul = (up.iter().map(|c| c * c).sum::<f64>()).sqrt();
    if fl == 0.0 || ul == 0.0 {
        return None;
    }
    let f = f.map(|c| c / fl);
    let along: f64 = (0..3).map(|k| up[k] * f[k]).sum();
    let u: [f64; 3] = std::array::from_fn(|k| up[k] - along * f[k]);
    let l = (u.iter().map(|c| c * c).sum::<f64>()).sqrt();
    (l > 1e-6 * ul).then(|| u.map(|c| c / l))
}
