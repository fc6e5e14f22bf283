//! The viewer's update loop without a window: camera controls, the
//! isovalue and τ, the refinement worker and the mesh on show. The window
//! (`window.rs`) and the headless script (`script.rs`) both drive this.

use super::worker::{Message, Opener, RefineWorker, Request, VolumeInfo};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tetralod::adaptive::FrameStats;
pub use tetralod::camera::controls::{CameraController, Mode};
pub use tetralod::camera::script::Action;
use tetralod::camera::{Camera, View};
use tetralod::selection::SelectionParams;
use tetralod::Mesh;

pub struct ViewerState {
    worker: RefineWorker,
    pub info: Option<VolumeInfo>,
    pub controller: Option<CameraController>,
    pub params: SelectionParams,
    pub size: (u32, u32),
    pub wireframe: bool,
    /// The mesh on show and the request and statistics it came from.
    pub mesh: Arc<Mesh>,
    pub shown: Option<(Request, FrameStats)>,
    /// The last request sent to the worker.
    sent: Option<Request>,
    pub error: Option<String>,
    last_frame: Option<Instant>,
    /// Smoothed frames per second of the caller's loop.
    pub fps: f64,
}

impl ViewerState {
    pub fn new(open: Opener, params: SelectionParams, size: (u32, u32)) -> ViewerState {
        ViewerState {
            worker: RefineWorker::spawn(open, params),
            info: None,
            controller: None,
            params,
            size,
            wireframe: false,
            mesh: Arc::new(Mesh::default()),
            shown: None,
            sent: None,
            error: None,
            last_frame: None,
            fps: 0.0,
        }
    }

    pub fn apply(&mut self, action: Action) {
        match action {
            Action::Iso(v) => self.params.iso = v,
            Action::Tau(t) => self.params.tau = t.max(0.0),
            Action::Wireframe(w) => self.wireframe = w,
            _ => {}
        }
        if let Some(c) = self.controller.as_mut() {
            c.act(&action);
        }
    }

    pub fn camera(&self) -> Option<Camera> {
        self.controller.map(|c| c.camera(self.size.0, self.size.1))
    }

    /// The request the current camera and settings call for.
    pub fn wanted(&self) -> Option<Request> {
        Some(Request {
            camera: self.camera()?,
            params: self.params,
        })
    }

    /// Whether the mesh on show was made for the current camera and settings
    /// (and, refining from disk, with every chunk it needed).
    pub fn settled(&self) -> bool {
        self.wanted().is_some()
            && self
                .shown
                .is_some_and(|(r, s)| Some(r) == self.wanted() && s.pending_chunks == 0)
    }

    /// One frame of the loop: take what the worker finished, ask it for the
    /// current view if that changed. Returns whether a new mesh arrived.
    pub fn step(&mut self) -> bool {
        let mut fresh = false;
        for message in self.worker.poll() {
            fresh |= self.receive(message);
        }
        self.send_wanted();
        fresh
    }

    /// Counts a drawn frame for the frame rate (smoothed; idle gaps, when
    /// nothing asks for frames, are left out).
    pub fn frame_drawn(&mut self) {
        let now = Instant::now();
        if let Some(last) = self.last_frame {
            let dt = (now - last).as_secs_f64().max(1e-6);
            if dt < 0.5 {
                self.fps = if self.fps == 0.0 {
                    1.0 / dt
                } else {
                    0.9 * self.fps + 0.1 / dt
                };
            }
        }
        self.last_frame = Some(now);
    }

    fn receive(&mut self, message: Message) -> bool {
        match message {
            Message::Opened(info) => {
                let (lo, hi) = info.world_box;
                let fit = Camera::fit(lo, hi, View::Iso, self.size.0, self.size.1, 45.0);
                let radius = (0..3).map(|i| (hi[i] - lo[i]).powi(2)).sum::<f64>().sqrt() / 2.0;
                self.controller = Some(CameraController::from_camera(&fit, radius));
                self.info = Some(info);
                false
            }
            Message::Failed(e) => {
                self.error = Some(e);
                false
            }
            Message::Refined(r) => {
                // A view that could be refined again: the last failure
                // (shown in the HUD) is over.
                self.error = None;
                self.mesh = r.mesh;
                self.shown = Some((r.request, r.stats));
                true
            }
        }
    }

    fn send_wanted(&mut self) {
        if let Some(w) = self.wanted() {
            if self.sent != Some(w) {
                self.worker.request(w);
                self.sent = Some(w);
            }
        }
    }

    /// Blocks until the mesh on show matches the current view (or the worker
    /// failed, or `timeout` passed). For scripts and tests.
    pub fn settle(&mut self, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        loop {
            self.send_wanted();
            if self.settled() {
                return true;
            }
            if self.error.is_some() {
                return false;
            }
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return false;
            }
            match self.worker.wait(left.min(Duration::from_millis(100))) {
                Some(m) => {
                    self.receive(m);
                }
                None => continue,
            }
        }
    }
}
