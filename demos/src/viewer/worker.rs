//! Refinement off the render thread. The worker owns the adaptive engine:
//! it opens the input (so the window appears at once, even while a volume
//! is being encoded), then answers refinement requests, always the newest
//! one — requests that queued up while it was busy are skipped, so the
//! engine never falls behind the camera by more than one update.
//!
//! A store opened from disk ([`Opened::Disk`]) is refined progressively:
//! an update never waits for chunks beyond the coarse prefix, and while a
//! frame reports pending chunks the worker, when no newer request comes
//! within [`PENDING_RETRY`], updates again for the same request, so finer
//! chunks appear as they arrive.

use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender, TryRecvError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;
use tetralod::adaptive::{AdaptiveEngine, FrameStats, VolumeSource};
use tetralod::camera::Camera;
use tetralod::diamond::bounds::DiamondMeta;
use tetralod::selection::SelectionParams;
use tetralod::store::disk_volume::DiskVolume;
use tetralod::{EncodedVolume, Mesh, Result};

/// What the viewer asks for: a mesh for this camera, isovalue, τ, budget.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Request {
    pub camera: Camera,
    pub params: SelectionParams,
}

/// The volume as the worker found it once opened.
#[derive(Clone, Copy, Debug)]
pub struct VolumeInfo {
    pub world_box: ([f64; 3], [f64; 3]),
    pub value_range: (f32, f32),
    pub dims: [usize; 3],
    pub levels: u32,
}

pub struct Refined {
    pub request: Request,
    pub mesh: Arc<Mesh>,
    pub stats: FrameStats,
}

pub enum Message {
    Opened(VolumeInfo),
    Failed(String),
    Refined(Box<Refined>),
}

/// The opened input: in memory, or a store read from disk chunk by chunk.
pub enum Opened {
    Memory(Box<(EncodedVolume, DiamondMeta)>),
    Disk(Arc<DiskVolume>),
}

pub type Opener = Box<dyn FnOnce() -> Result<Opened> + Send>;

/// How long the worker waits for a newer request before updating again a
/// frame that found chunks missing.
pub const PENDING_RETRY: Duration = Duration::from_millis(15);

pub struct RefineWorker {
    requests: Option<Sender<Request>>,
    messages: Receiver<Message>,
    thread: Option<JoinHandle<()>>,
}

impl RefineWorker {
    pub fn spawn(open: Opener, params: SelectionParams) -> RefineWorker {
        let (request_tx, request_rx) = channel::<Request>();
        let (message_tx, message_rx) = channel::<Message>();
        let thread = std::thread::Builder::new()
            .name("refinement".into())
            .spawn(move || serve(open, params, request_rx, message_tx))
            .expect("spawning the refinement thread");
        RefineWorker {
            requests: Some(request_tx),
            messages: message_rx,
            thread: Some(thread),
        }
    }

    pub fn request(&self, request: Request) {
        if let Some(tx) = &self.requests {
            // A closed channel means the worker failed; its message says why.
            let _ = tx.send(request);
        }
    }

    /// Every message that has arrived, without waiting.
    pub fn poll(&self) -> Vec<Message> {
        let mut out = Vec::new();
        loop {
            match self.messages.try_recv() {
                Ok(m) => out.push(m),
                Err(TryRecvError::Empty | TryRecvError::Disconnected) => return out,
            }
        }
    }

    /// Waits up to `timeout` for the next message.
    pub fn wait(&self, timeout: Duration) -> Option<Message> {
        self.messages.recv_timeout(timeout).ok()
    }
}

impl Drop for RefineWorker {
    fn drop(&mut self) {
        // Closing the request channel ends the worker's loop.
        self.requests = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn serve(open: Opener, params: SelectionParams, requests: Receiver<Request>, out: Sender<Message>) {
    let opened = match open() {
        Ok(x) => x,
        Err(e) => {
            let _ = out.send(Message::Failed(e.to_string()));
            return;
        }
    };
    match opened {
        Opened::Memory(volume) => {
            let (encoded, meta) = *volume;
            let info = VolumeInfo {
                world_box: encoded.world_box(),
                value_range: encoded.value_range,
                dims: encoded.lattice.dims,
                levels: encoded.lattice.finest_level(),
            };
            if out.send(Message::Opened(info)).is_ok() {
                let engine = AdaptiveEngine::new(Arc::new(encoded), Arc::new(meta), params);
                answer(engine, requests, out);
            }
        }
        Opened::Disk(disk) => {
            let info = VolumeInfo {
                world_box: disk.world_box(),
                value_range: disk.value_range(),
                dims: disk.lattice().dims,
                levels: disk.lattice().finest_level(),
            };
            if out.send(Message::Opened(info)).is_ok() {
                let mut engine = AdaptiveEngine::over(disk, params);
                engine.set_progressive(true);
                answer(engine, requests, out);
            }
        }
    }
}

/// Answers requests until the channel closes (or a frame fails).
fn answer<V: VolumeSource>(
    mut engine: AdaptiveEngine<V>,
    requests: Receiver<Request>,
    out: Sender<Message>,
) {
    let mut first = true;
    // The request whose last frame found chunks missing.
    let mut incomplete: Option<Request> = None;
    loop {
        let mut request = match incomplete {
            Some(r) => match requests.recv_timeout(PENDING_RETRY) {
                Ok(newer) => newer,
                Err(RecvTimeoutError::Timeout) => r,
                Err(RecvTimeoutError::Disconnected) => return,
            },
            None => match requests.recv() {
                Ok(r) => r,
                Err(_) => return,
            },
        };
        // Skip to the newest request.
        while let Ok(newer) = requests.try_recv() {
            request = newer;
        }
        if std::mem::take(&mut first) && request.params.tau < PREVIEW_TAU {
            // Something on screen within a second: a coarse mesh first; the
            // requested one follows incrementally from it.
            let preview = Request {
                params: SelectionParams {
                    tau: PREVIEW_TAU,
                    ..request.params
                },
                ..request
            };
            if send_update(&mut engine, preview, &out).is_none() {
                return;
            }
        }
        match send_update(&mut engine, request, &out) {
            None => return,
            Some(pending) => incomplete = (pending > 0).then_some(request),
        }
    }
}

/// τ of the first, quick mesh (pixels).
const PREVIEW_TAU: f64 = 8.0;

/// Updates and sends the mesh; the frame's pending chunks, `None` when the
/// viewer is gone or the frame failed (then the viewer is told why).
fn send_update<V: VolumeSource>(
    engine: &mut AdaptiveEngine<V>,
    request: Request,
    out: &Sender<Message>,
) -> Option<usize> {
    engine.set_params(request.params);
    let (mesh, stats) = match engine.try_update(&request.camera) {
        Ok(x) => x,
        Err(e) => {
            let _ = out.send(Message::Failed(e.to_string()));
            return None;
        }
    };
    let refined = Refined {
        request,
        mesh: Arc::new(mesh.clone()),
        stats,
    };
    out.send(Message::Refined(Box::new(refined)))
        .is_ok()
        .then_some(stats.pending_chunks)
}
