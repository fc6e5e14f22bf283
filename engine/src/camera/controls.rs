//! Camera controls of the viewer: orbit around a target (drag to turn,
//! wheel to zoom) and fly (WASD to move, drag to look). Pure state, no
//! window: the headless script drives the same code as the mouse. Whatever
//! it is fed, the camera it gives passes [`Camera::validate`].

use super::script::Action;
use super::Camera;
use crate::limits::MAX_CAMERA_COORDINATE;
use glam::DVec3;

/// What a drag and the wheel do.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Drag turns the eye around the target; the wheel zooms.
    Orbit,
    /// Drag looks around the eye; the wheel and WASD move.
    Fly,
}

/// Radians of turn per pixel dragged.
const TURN_PER_PIXEL: f64 = 0.005;
/// Zoom factor per wheel step.
const ZOOM_PER_STEP: f64 = 0.9;
/// The steepest pitch, short of the poles where `up` degenerates.
const MAX_PITCH: f64 = 1.54;
/// How far the target and the eye distance may go: the eye stays within
/// the camera's coordinate limit.
const MAX_REACH: f64 = MAX_CAMERA_COORDINATE / 4.0;
/// The shortest eye distance relative to the target's magnitude, so that
/// eye and target stay distinct in f64.
const MIN_RELATIVE_DISTANCE: f64 = 1e-9;

/// Orbit and fly share one parametrisation: the eye sits at `distance`
/// from `target` in the direction given by `yaw` (about +z) and `pitch`;
/// flying moves the target and the eye together, looking turns about the eye.
#[derive(Clone, Copy, Debug)]
pub struct CameraController {
    /// Orbit or fly.
    pub mode: Mode,
    target: DVec3,
    distance: f64,
    yaw: f64,
    pitch: f64,
    fovy_deg: f64,
    /// World units per second at full speed when flying.
    fly_speed: f64,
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

    /// The eye position.
    pub fn eye(&self) -> DVec3 {
        self.target + self.back() * self.distance
    }

    /// The camera for a `width × height` viewport (each side at least 1).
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

    /// Does what `action` asks of the camera (a drag, a zoom, a fly step, a
    /// mode); the other actions are the viewer's, not the camera's.
    pub fn act(&mut self, action: &Action) {
        match *action {
            Action::Drag([dx, dy]) => self.drag(dx, dy),
            Action::Zoom(s) => self.zoom(s),
            Action::Fly([f, r, u]) => self.fly(f, r, u),
            Action::Mode(m) => self.mode = m,
            Action::Iso(_) | Action::Tau(_) | Action::Wireframe(_) => {}
        }
    }

    /// A mouse drag of (dx, dy) pixels: orbit turns the eye around the
    /// target, fly turns the view around the eye.
    pub fn drag(&mut self, dx: f64, dy: f64) {
        if !(dx.is_finite() && dy.is_finite()) {
            return;
        }
        let eye = self.eye();
        self.yaw = (self.yaw - dx * TURN_PER_PIXEL).rem_euclid(std::f64::consts::TAU);
        self.pitch = (self.pitch + dy * TURN_PER_PIXEL).clamp(-MAX_PITCH, MAX_PITCH);
        if self.mode == Mode::Fly {
            // Keep the eye, move the target.
            self.target = eye - self.back() * self.distance;
        }
        self.keep_in_reach();
    }

    /// Wheel steps (positive: closer). Orbit shortens the distance to the
    /// target; fly moves forward.
    pub fn zoom(&mut self, steps: f64) {
        if !steps.is_finite() {
            return;
        }
        match self.mode {
            Mode::Orbit => self.distance *= ZOOM_PER_STEP.powf(steps),
            Mode::Fly => self.fly(steps * self.distance * 0.1, 0.0, 0.0),
        }
        self.keep_in_reach();
    }

    /// Move eye and target together by `forward`, `right`, `up` world units
    /// (forward along the view direction; up along +z).
    pub fn fly(&mut self, forward: f64, right: f64, up: f64) {
        let fwd = -self.back();
        let side = fwd.cross(DVec3::Z).normalize_or_zero();
        let step = fwd * forward + side * right + DVec3::Z * up;
        if step.is_finite() {
            self.target += step;
        }
        self.keep_in_reach();
    }

    /// Clamps the target to ±[`MAX_REACH`] and the distance to what keeps
    /// the eye within the coordinate limit and distinct from the target.
    fn keep_in_reach(&mut self) {
        self.target = self
            .target
            .clamp(DVec3::splat(-MAX_REACH), DVec3::splat(MAX_REACH));
        let shortest = 1e-6_f64.max(self.target.abs().max_element() * MIN_RELATIVE_DISTANCE);
        self.distance = self.distance.clamp(shortest, MAX_REACH);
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
    use crate::camera::View;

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
    fn extreme_moves_keep_a_valid_camera() {
        let moves: [fn(&mut CameraController); 8] = [
            |c| c.zoom(1e300),
            |c| c.zoom(-1e300),
            |c| c.fly(1e300, -1e300, 1e300),
            |c| c.fly(-1e16, 0.0, 0.0),
            |c| c.drag(1e300, -1e300),
            |c| c.drag(f64::NAN, 1.0),
            |c| c.zoom(f64::INFINITY),
            |c| c.fly_keys([1.0, 1.0, 1.0], 1e308),
        ];
        for mode in [Mode::Orbit, Mode::Fly] {
            let mut c = start();
            c.mode = mode;
            for (i, m) in moves.iter().cycle().take(40).enumerate() {
                m(&mut c);
                let cam = c.camera(640, 480);
                assert!(cam.validate().is_ok(), "{mode:?}, move {i}: {cam:?}");
                assert!(cam.view_matrix().is_finite());
            }
        }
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
