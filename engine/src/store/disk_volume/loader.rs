//! The background loader of progressive refinement: a bounded queue of
//! chunk requests, newest first (a frame's missing chunks go in front,
//! prefetches at the back, and past [`super::LOADER_QUEUE`] the oldest are
//! dropped: the camera has moved on), served by one thread that reads each
//! chunk into the volume's cache.
//!
//! The thread holds the volume weakly, so dropping the last handle ends it
//! (the volume's `Drop` also wakes it to stop).

use super::DiskVolume;
use crate::store::chunk_cache::ChunkKey;
use hashbrown::HashSet;
use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex, Weak};

#[derive(Default)]
pub(super) struct QueueState {
    pub(super) keys: VecDeque<ChunkKey>,
    pub(super) queued: HashSet<ChunkKey>,
    /// Distinct chunks found missing since the last
    /// [`DiskVolume::begin_frame`].
    pub(super) missing: HashSet<ChunkKey>,
    pub(super) stop: bool,
}

#[derive(Default)]
pub(super) struct LoaderQueue {
    state: Mutex<QueueState>,
    pub(super) wake: Condvar,
}

impl LoaderQueue {
    pub(super) fn lock(&self) -> std::sync::MutexGuard<'_, QueueState> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

pub(super) fn loader_loop(volume: Weak<DiskVolume>, queue: Arc<LoaderQueue>) {
    loop {
        let key = {
            let mut q = queue.lock();
            loop {
                if q.stop {
                    return;
                }
                if let Some(k) = q.keys.pop_front() {
                    break k;
                }
                // Wake now and then to notice a dropped volume.
                let (guard, _) = queue
                    .wake
                    .wait_timeout(q, std::time::Duration::from_millis(200))
                    .unwrap_or_else(|e| e.into_inner());
                q = guard;
                if volume.strong_count() == 0 {
                    return;
                }
            }
        };
        let Some(v) = volume.upgrade() else {
            return;
        };
        if !v.cache.contains(&key) {
            if let Err(e) = v.chunk(&key) {
                v.record(e);
            }
        }
        queue.lock().queued.remove(&key);
    }
}
