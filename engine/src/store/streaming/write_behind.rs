//! Writes of a spill file done by a background thread (write-behind), so
//! that a sweep's compute overlaps the kernel's copies into the page cache.
//! A read of a plane first waits for that plane's writes; a failed write
//! fails every later write and wait, so no read sees data that did not
//! reach the file.

use std::fs::File;
use std::io;
use std::ops::Range;
use std::os::unix::fs::FileExt;
use std::sync::mpsc::{sync_channel, SyncSender};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;

/// Writes handed over but not yet done, at most this many (with the one
/// being written).
const QUEUED: usize = 2;

/// The most plane buffers a writer's file has at once: those queued and
/// the one being filled.
pub(crate) const BUFFERS: usize = QUEUED + 1;

/// One plane's writes: `(wide, file offset, bytes of the buffer)` each.
struct Job {
    plane: usize,
    bytes: Vec<u8>,
    writes: Vec<(bool, u64, Range<usize>)>,
}

#[derive(Default)]
struct State {
    /// Writes queued or in progress, per plane.
    pending: Vec<u32>,
    /// The first failed write's error.
    error: Option<(io::ErrorKind, String)>,
    /// Buffers of finished writes, for the next ones.
    free: Vec<Vec<u8>>,
}

struct Shared {
    state: Mutex<State>,
    changed: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic elsewhere cannot leave the counts half-updated.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The writer of one spill file's narrow and wide parts.
pub(crate) struct WriteBehind {
    queue: Option<SyncSender<Job>>,
    thread: Option<JoinHandle<()>>,
    shared: Arc<Shared>,
}

impl WriteBehind {
    /// A writer of `planes` planes into `narrow` and `wide` (handles of
    /// their own, so the reader's stay free).
    pub(crate) fn new(narrow: &File, wide: &File, planes: usize) -> io::Result<Self> {
        let (narrow, wide) = (narrow.try_clone()?, wide.try_clone()?);
        let shared = Arc::new(Shared {
            state: Mutex::new(State {
                pending: vec![0; planes],
                ..State::default()
            }),
            changed: Condvar::new(),
        });
        let (queue, jobs) = sync_channel::<Job>(QUEUED.saturating_sub(1));
        let thread_shared = shared.clone();
        let thread = std::thread::Builder::new()
            .name("spill-writer".into())
            .spawn(move || {
                for job in jobs {
                    // A panic while writing counts as a failed write, so
                    // that no wait for the plane is left hanging.
                    let written = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        for (wide_part, offset, range) in &job.writes {
                            let file = if *wide_part { &wide } else { &narrow };
                            file.write_all_at(&job.bytes[range.clone()], *offset)?;
                        }
                        Ok::<(), io::Error>(())
                    }));
                    let failed = match written {
                        Ok(Ok(())) => None,
                        Ok(Err(e)) => Some((e.kind(), e.to_string())),
                        Err(_) => Some((io::ErrorKind::Other, "the spill writer failed".into())),
                    };
                    let mut state = thread_shared.lock();
                    if state.error.is_none() {
                        state.error = failed;
                    }
                    state.pending[job.plane] -= 1;
                    if state.free.len() < 2 {
                        state.free.push(job.bytes);
                    }
                    drop(state);
                    thread_shared.changed.notify_all();
                }
            })?;
        Ok(WriteBehind {
            queue: Some(queue),
            thread: Some(thread),
            shared,
        })
    }

    /// An empty buffer for the next plane's bytes (a finished write's when
    /// there is one).
    pub(crate) fn buffer(&self) -> Vec<u8> {
        let mut b = self.shared.lock().free.pop().unwrap_or_default();
        b.clear();
        b
    }

    /// Queues `writes` (`(wide, offset, range of bytes)`) of `plane`,
    /// waiting while the queue is full; fails if an earlier write failed.
    pub(crate) fn submit(
        &self,
        plane: usize,
        bytes: Vec<u8>,
        writes: Vec<(bool, u64, Range<usize>)>,
    ) -> io::Result<()> {
        {
            let mut state = self.shared.lock();
            failure(&state)?;
            state.pending[plane] += 1;
        }
        let job = Job {
            plane,
            bytes,
            writes,
        };
        let sent = self.queue.as_ref().map(|q| q.send(job));
        if !matches!(sent, Some(Ok(()))) {
            self.shared.lock().pending[plane] -= 1;
            return Err(io::Error::other("the spill writer stopped"));
        }
        Ok(())
    }

    /// Waits until every write of `plane` is done; fails if a write
    /// failed.
    pub(crate) fn wait(&self, plane: usize) -> io::Result<()> {
        let mut state = self.shared.lock();
        while state.pending[plane] > 0 {
            state = self
                .shared
                .changed
                .wait(state)
                .unwrap_or_else(|e| e.into_inner());
        }
        failure(&state)
    }
}

/// The first failed write's error, again.
fn failure(state: &State) -> io::Result<()> {
    match &state.error {
        Some((kind, message)) => Err(io::Error::new(*kind, message.clone())),
        None => Ok(()),
    }
}

impl Drop for WriteBehind {
    fn drop(&mut self) {
        // Closing the queue ends the thread once it has written the rest.
        self.queue = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wait_returns_once_the_plane_is_in_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f");
        let file = crate::store::streaming::planes::create_spill_file(&path).unwrap();
        let w = WriteBehind::new(&file, &file, 4).unwrap();
        for plane in 0..4u8 {
            let mut b = w.buffer();
            b.extend_from_slice(&[plane; 100]);
            b.extend_from_slice(&[plane + 10; 50]);
            let at = 150 * plane as u64;
            w.submit(
                plane as usize,
                b,
                vec![(false, at, 0..100), (true, at + 100, 100..150)],
            )
            .unwrap();
        }
        for plane in 0..4u8 {
            w.wait(plane as usize).unwrap();
            let mut got = [0u8; 150];
            file.read_exact_at(&mut got, 150 * plane as u64).unwrap();
            assert!(got[..100].iter().all(|&v| v == plane));
            assert!(got[100..].iter().all(|&v| v == plane + 10));
        }
    }

    #[test]
    fn a_failed_write_fails_the_waits_and_writes_after_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f");
        std::fs::write(&path, [0u8; 16]).unwrap();
        // A handle that cannot write.
        let file = File::open(&path).unwrap();
        let w = WriteBehind::new(&file, &file, 2).unwrap();
        let mut b = w.buffer();
        b.extend_from_slice(&[1; 8]);
        w.submit(0, b, vec![(false, 0, 0..8)]).unwrap();
        assert!(w.wait(0).is_err());
        // Another plane's wait and any later write fail too.
        assert!(w.wait(1).is_err());
        assert!(w.submit(1, w.buffer(), Vec::new()).is_err());
        assert_eq!(std::fs::read(&path).unwrap(), [0u8; 16]);
    }
}
