//! The viewer without a window: a scripted sequence of user actions (the
//! format of [`tetralod::camera::script`]) runs through the same update
//! loop ([`ViewerState`]) and every frame is rendered offscreen and written
//! as a PNG — for tests, and to record a session reproducibly.

use super::state::ViewerState;
use std::time::Duration;
pub use tetralod::camera::script::Step;
use tetralod::{Error, Result};

pub use tetralod::camera::script::load;

/// One frame the script produced.
#[derive(Clone, Debug, serde::Serialize)]
pub struct FrameRecord {
    pub frame: usize,
    pub triangles: usize,
    pub iso: f32,
    pub tau: f64,
    /// Whether the mesh shown was made for this frame's camera and settings.
    pub settled: bool,
    pub selection_ms: f64,
    pub extraction_ms: f64,
    pub render_ms: f64,
}

/// Runs `steps`, calling `render(state, frame_index)` for every frame;
/// returns the frame records.
pub fn run(
    state: &mut ViewerState,
    steps: &[Step],
    timeout: Duration,
    mut render: impl FnMut(&ViewerState, usize) -> Result<f64>,
) -> Result<Vec<FrameRecord>> {
    // The first view needs the volume open.
    if !state.settle(timeout) {
        return Err(failure(state, "the first view"));
    }
    let mut records = Vec::new();
    let mut frame = |state: &mut ViewerState, records: &mut Vec<FrameRecord>| -> Result<()> {
        state.step();
        let render_ms = render(state, records.len())?;
        let stats = state.shown.map(|(_, s)| s).unwrap_or_default();
        records.push(FrameRecord {
            frame: records.len(),
            triangles: state.mesh.triangle_count(),
            iso: state.params.iso,
            tau: state.params.tau,
            settled: state.settled(),
            selection_ms: stats.selection_seconds * 1e3,
            extraction_ms: stats.extraction_seconds * 1e3,
            render_ms,
        });
        Ok(())
    };
    for step in steps {
        match *step {
            Step::Act(a) => {
                state.apply(a);
                frame(state, &mut records)?;
            }
            Step::Frames { frames } => {
                for _ in 0..frames {
                    frame(state, &mut records)?;
                }
            }
            Step::Settle { settle } => {
                state.step();
                if settle && !state.settle(timeout) {
                    return Err(failure(state, "a settle step"));
                }
                frame(state, &mut records)?;
            }
        }
    }
    Ok(records)
}

fn failure(state: &ViewerState, what: &str) -> Error {
    match &state.error {
        Some(e) => Error::invalid(e.clone()),
        None => Error::invalid(format!("refinement did not finish {what} in time")),
    }
}
