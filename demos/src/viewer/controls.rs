//! Camera controls of the viewer: orbit around a target (drag to turn,
//! wheel to zoom) and fly (WASD to move, drag to look). Pure state, no
//! window: the headless script drives the same code as the mouse.

use glam::DVec3;
use tetralod::camera::Camera;

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    Orbit,
    Fly,
}

/// Radians of turn per pixel dragged.
const TURN_PER_PIXEL: f64 = 0.005;
/// Zoom factor per wheel step.
const ZOOM_PER_STEP: f64 = 0.9;
/// The steepest pitch, short of the poles where `up` degenerates.
const MAX_PITCH: f64 = 1.54;

/// Orbit and fly share one parametrisation: the eye sits at `distance`
/// from `target` in the direction given by `yaw` (about +z) and `pitch`;
/// flying moves the target and the eye together, looking turns about the eye.
#[derive(Clone, Copy, Debug)]
pub struct CameraController {
    pub mode: Mode,
    pub target: DVec3,
    pub distance: f64,
    pub yaw: f64,
    pub pitch: f64,
    pub fovy_deg: f64,
    /// World units per second at full speed when flying.
    pub fly_speed: f64,
}

impl CameraController {
    /// Starts from a camera (e.g. a fitted view), keeping what it sees.
    pub fn from_camera(camera: &Camera, scene_radius: f64) -> Self {
        let eye = DVec3::from(camera.eye);
        let target = DVec3::from(camera.target);
        let offset = eye - target;
        let distance = offset.length().max(1e-9);
        let dir = offset / distance;
        CameraController {
            mode: Mode::Orbit,
            target,
            distance,
            yaw: dir.y.atan2(dir.x),
            pitch: dir.z.clamp(-1.0, 1.0).asin().clamp(-MAX_PITCH, MAX_PITCH),
            fovy_deg: camera.fovy_deg,
            fly_speed: scene_radius.max(1e-9) * 0.5,
        }
    }

    /// Unit vector from the target to the eye.
    fn back(&self) -> DVec3 {
        DVec3::new(
            self.pitch.cos() * self.yaw.cos(),
            self.pitch.cos() * self.yaw.sin(),
            self.pitch.sin(),
        )
    }

    pub fn eye(&self) -> DVec3 {
        self.target + self.back() * self.distance
    }

    pub fn camera(&self, width: u32, height: u32) -> Camera {
        Camera {
            eye: self.eye().into(),
            target: self.target.into(),
            up: [0.0, 0.0, 1.0],
            fovy_deg: self.fovy_deg,
            width: width.max(1),
            height: height.max(1),
        }
    }

    /// A mouse drag of (dx, dy) pixels: orbit turns the eye around the
    /// target, fly turns the view around the eye.
    pub fn drag(&mut self, dx: f64, dy: f64) {
        let eye = self.eye();
        self.yaw -= dx * TURN_PER_PIXEL;
        self.pitch = (self.pitch + dy * TURN_PER_PIXEL).clamp(-MAX_PITCH, MAX_PITCH);
        if self.mode == Mode::Fly {
            // Keep the eye, move the target.
            self.target = eye - self.back() * self.distance;
        }
    }

    /// Wheel steps (positive: closer). Orbit shortens the distance to the
    /// target; fly moves forward.
    pub fn zoom(&mut self, steps: f64) {
        match self.mode {
            Mode::Orbit => self.distance = (self.distance * ZOOM_PER_STEP.powf(steps)).max(1e-6),
            Mode::Fly => self.fly(steps * self.distance * 0.1, 0.0, 0.0),
        }
    }

    /// Move eye and target together by `forward`, `right`, `up` world units
    /// (forward along the view direction; up along +z).
    pub fn fly(&mut self, forward: f64, right: f64, up: f64) {
        let fwd = -self.back();
        let side = fwd.cross(DVec3::Z).normalize_or_zero();
        self.target += fwd * forward + side * right + DVec3::Z * up;
    }

    /// WASD/QE held for `dt` seconds: `axes` = (forward, right, up) in −1…1.
    pub fn fly_keys(&mut self, axes: [f64; 3], dt: f64) {
        let s = self.fly_speed * dt;
        self.fly(axes[0] * s, axes[1] * s, axes[2] * s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tetralod::camera::View;

    fn start() -> CameraController {
        let cam = Camera::fit([0.0; 3], [10.0, 20.0, 30.0], View::Iso, 640, 480, 45.0);
        CameraController::from_camera(&cam, 18.7)
    }

    fn close(a: DVec3, b: DVec3) -> bool {
        (a - b).length() < 1e-9 * (1.0 + a.length())
    }

    #[test]
    fn from_camera_reproduces_the_camera() {
        let cam = Camera::fit([0.0; 3], [10.0, 20.0, 30.0], View::Iso, 640, 480, 45.0);
        let c = CameraController::from_camera(&cam, 18.7).camera(640, 480);
        assert!(close(DVec3::from(c.eye), DVec3::from(cam.eye)));
        assert!(close(DVec3::from(c.target), DVec3::from(cam.target)));
    }

    #[test]
    fn orbit_keeps_the_distance_and_the_target() {
        let mut c = start();
        let (t, d) = (c.target, c.distance);
        c.drag(123.0, -45.0);
        assert!(close(c.target, t));
        assert!(((c.eye() - c.target).length() - d).abs() < 1e-9 * d);
        c.drag(0.0, 1e6);
        assert!(c.pitch <= MAX_PITCH, "pitch stays short of the pole");
    }

    #[test]
    fn zoom_scales_the_distance() {
        let mut c = start();
        let d = c.distance;
        c.zoom(2.0);
        assert!((c.distance - d * 0.81).abs() < 1e-9 * d);
        c.zoom(-2.0);
        assert!((c.distance - d).abs() < 1e-9 * d);
    }

    #[test]
    fn fly_looks_around_the_eye_and_moves_along_the_view() {
        let mut c = start();
        c.mode = Mode::Fly;
        let eye = c.eye();
        c.drag(50.0, 20.0);
        assert!(close(c.eye(), eye), "looking keeps the eye");
        let fwd = (c.target - c.eye()).normalize();
        c.fly(2.5, 0.0, 0.0);
        assert!(close(c.eye(), eye + fwd * 2.5));
        let before = c.eye();
        c.fly_keys([0.0, 0.0, 1.0], 2.0);
        assert!(close(c.eye(), before + DVec3::Z * c.fly_speed * 2.0));
    }
}
