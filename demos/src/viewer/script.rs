//! The viewer without a window: a scripted sequence of user actions runs
//! through the same update loop ([`ViewerState`]) and every frame is
//! rendered offscreen and written as a PNG — for tests, and to record a
//! session reproducibly.
//!
//! Script (JSON array; each step renders at least one frame):
//! `{"drag": [dx, dy]}`, `{"zoom": steps}`, `{"fly": [forward, right, up]}`,
//! `{"mode": "orbit"|"fly"}`, `{"iso": v}`, `{"tau": px}`,
//! `{"wireframe": true}` — one action, then one frame;
//! `{"frames": n}` — n frames with no input (refinement may land meanwhile);
//! `{"settle": true}` — wait for refinement to catch up, then one frame
//! (`false`: one frame without waiting).

use super::state::{Action, ViewerState};
use std::path::Path;
use std::time::Duration;
use tetralod::{Error, Result};

#[derive(Clone, Copy, Debug, serde::Deserialize)]
#[serde(untagged)]
pub enum Step {
    Frames { frames: u32 },
    Settle { settle: bool },
    Act(Action),
}

pub fn load(path: &Path) -> Result<Vec<Step>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::invalid(format!("{}: {e}", path.display())))?;
    let steps: Vec<Step> = serde_json::from_str(&text).map_err(|e| {
        Error::invalid(format!(
            "{}: not a viewer script ({e}); expected a JSON array of steps such as {{\"drag\": [10, 0]}}, {{\"settle\": true}}",
            path.display()
        ))
    })?;
    let frames: f64 = steps
        .iter()
        .map(|s| match s {
            Step::Frames { frames } => *frames as f64,
            _ => 1.0,
        })
        .sum();
    tetralod::limits::check_frames(frames, &format!("{}", path.display()))?;
    Ok(steps)
}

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
