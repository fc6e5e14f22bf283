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

/// Answers requests until the channel closes; a frame that fails is told
/// to the viewer and the next request is answered.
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
            if let Update::ViewerGone = send_update(&mut engine, preview, &out) {
                return;
            }
        }
        match send_update(&mut engine, request, &out) {
            Update::ViewerGone => return,
            // Told to the viewer; the next request may need other chunks.
            Update::Failed => incomplete = None,
            Update::Sent { pending } => incomplete = (pending > 0).then_some(request),
        }
    }
}

/// τ of the first, quick mesh (pixels).
const PREVIEW_TAU: f64 = 8.0;

/// What became of one update.
enum Update {
    /// The mesh was sent; `pending` chunks were still missing.
    Sent { pending: usize },
    /// The frame failed and the viewer was told why; the engine keeps the
    /// mesh it had and takes the next request.
    Failed,
    /// The viewer is gone.
    ViewerGone,
}

/// Updates the engine for `request` and sends the mesh, or the error.
fn send_update<V: VolumeSource>(
    engine: &mut AdaptiveEngine<V>,
    request: Request,
    out: &Sender<Message>,
) -> Update {
    engine.set_params(request.params);
    let (message, pending) = match engine.try_update(&request.camera) {
        Ok((mesh, stats)) => {
            let refined = Refined {
                request,
                mesh: Arc::new(mesh.clone()),
                stats,
            };
            (
                Message::Refined(Box::new(refined)),
                Some(stats.pending_chunks),
            )
        }
        Err(e) => (Message::Failed(e.to_string()), None),
    };
    match (out.send(message), pending) {
        (Err(_), _) => Update::ViewerGone,
        (Ok(()), None) => Update::Failed,
        (Ok(()), Some(pending)) => Update::Sent { pending },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tetralod::camera::View;
    use tetralod::input::synthetic::{generate, Synthetic};

    /// A store cut after level 3, read from disk: a close view fails (its
    /// chunks are gone), a view the prefix covers is refined afterwards.
    #[test]
    fn a_failed_frame_is_told_and_the_next_request_is_refined() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.tlod");
        let encoded = EncodedVolume::encode(&generate(Synthetic::Sphere, 33), Some(3)).unwrap();
        let meta = DiamondMeta::compute(&encoded);
        tetralod::store::write_store(&path, &encoded, &meta).unwrap();
        tetralod_tests::cut_store_after(&path, 3);
        let store = path.clone();
        let open: Opener = Box::new(move || Ok(Opened::Disk(DiskVolume::open(&store, 1 << 20)?)));
        let params = |tau| SelectionParams {
            iso: 0.5,
            tau,
            budget: None,
        };
        let worker = RefineWorker::spawn(open, params(0.0));
        let (lo, hi) = encoded.world_box();
        let camera = Camera::fit(lo, hi, View::Iso, 200, 150, 45.0);
        let next = || loop {
            match worker
                .wait(Duration::from_secs(60))
                .expect("a message within a minute")
            {
                Message::Opened(_) => continue,
                m => return m,
            }
        };
        worker.request(Request {
            camera,
            params: params(0.0),
        });
        // Progressive refinement may send coarse meshes before it fails.
        let error = loop {
            match next() {
                Message::Failed(e) => break e,
                Message::Refined(_) => continue,
                Message::Opened(_) => unreachable!(),
            }
        };
        assert!(
            error.contains("s.tlod") && error.contains("truncated"),
            "{error}"
        );
        let coarse = Request {
            camera,
            params: params(f64::INFINITY),
        };
        worker.request(coarse);
        match next() {
            Message::Refined(r) => {
                assert_eq!(r.request, coarse);
                assert!(r.stats.triangles > 0);
            }
            Message::Failed(e) => panic!("the worker did not go on: {e}"),
            Message::Opened(_) => unreachable!(),
        }
    }
}
