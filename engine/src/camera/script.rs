//! Viewer scripts: a recorded sequence of user actions (camera moves, the
//! isovalue, τ) that the viewer replays without a window, for tests and
//! reproducible sessions.
//!
//! JSON form, an array of steps: `{"drag": [dx, dy]}`, `{"zoom": steps}`,
//! `{"fly": [forward, right, up]}`, `{"mode": "orbit"|"fly"}`,
//! `{"iso": v}`, `{"tau": px}`, `{"wireframe": true}` — one action, then one
//! frame; `{"frames": n}` — n frames with no input; `{"settle": true}` —
//! wait for refinement to catch up, then one frame (`false`: one frame
//! without waiting).

use super::controls::Mode;
use crate::error::{Error, Result};

/// One thing a user (or a script) does.
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    /// Mouse drag by (dx, dy) pixels.
    Drag([f64; 2]),
    /// Wheel steps (positive: closer).
    Zoom(f64),
    /// Fly by (forward, right, up) world units.
    Fly([f64; 3]),
    /// Switch between orbit and fly controls.
    Mode(Mode),
    /// A new isovalue.
    Iso(f32),
    /// A new pixel tolerance τ.
    Tau(f64),
    /// Wireframe on or off.
    Wireframe(bool),
}

/// One step of a script.
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize)]
#[serde(untagged)]
pub enum Step {
    /// `frames` frames with no input.
    Frames {
        /// How many.
        frames: u32,
    },
    /// Wait for refinement (when `settle`), then one frame.
    Settle {
        /// Whether to wait.
        settle: bool,
    },
    /// One action, then one frame.
    Act(Action),
}

impl Step {
    /// Frames the step renders.
    pub fn frames(&self) -> u64 {
        match self {
            Step::Frames { frames } => *frames as u64,
            _ => 1,
        }
    }
}

/// Reads and parses the script file at `path`.
pub fn load(path: &std::path::Path) -> Result<Vec<Step>> {
    let text = crate::regular_file::read_to_string(path)?;
    parse(&text, &path.display().to_string())
}

/// Parses a script's JSON text; `what` (its file) names it in errors.
/// Refuses non-finite values, a negative τ, and
/// more frames in all than [`crate::limits::MAX_FRAMES`].
pub fn parse(text: &str, what: &str) -> Result<Vec<Step>> {
    let steps: Vec<Step> = serde_json::from_str(text).map_err(|e| {
        Error::invalid(format!(
            "{what}: not a viewer script ({e}); expected a JSON array of steps such as \
             {{\"drag\": [10, 0]}}, {{\"settle\": true}}"
        ))
    })?;
    for (i, step) in steps.iter().enumerate() {
        if let Step::Act(a) = step {
            check_action(a).map_err(|e| Error::invalid(format!("{what}: step {}: {e}", i + 1)))?;
        }
    }
    let frames: u64 = steps.iter().map(Step::frames).sum();
    crate::limits::check_frames(frames as f64, what)?;
    Ok(steps)
}

fn check_action(a: &Action) -> std::result::Result<(), String> {
    let finite = match a {
        Action::Drag(d) => d.iter().all(|v| v.is_finite()),
        Action::Zoom(s) => s.is_finite(),
        Action::Fly(f) => f.iter().all(|v| v.is_finite()),
        Action::Iso(v) => v.is_finite(),
        Action::Tau(t) => t.is_finite(),
        Action::Mode(_) | Action::Wireframe(_) => true,
    };
    if !finite {
        return Err(format!("{a:?} holds a value that is not a finite number"));
    }
    match a {
        Action::Tau(t) if *t < 0.0 => Err(format!("tau {t} must be at least 0")),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_kind_of_step() {
        let text = r#"[{"drag": [10, -2.5]}, {"zoom": 3}, {"fly": [1, 0, 0]},
            {"mode": "fly"}, {"iso": 80}, {"tau": 2}, {"wireframe": true},
            {"frames": 4}, {"settle": false}]"#;
        let steps = parse(text, "s.json").unwrap();
        assert_eq!(
            steps,
            vec![
                Step::Act(Action::Drag([10.0, -2.5])),
                Step::Act(Action::Zoom(3.0)),
                Step::Act(Action::Fly([1.0, 0.0, 0.0])),
                Step::Act(Action::Mode(Mode::Fly)),
                Step::Act(Action::Iso(80.0)),
                Step::Act(Action::Tau(2.0)),
                Step::Act(Action::Wireframe(true)),
                Step::Frames { frames: 4 },
                Step::Settle { settle: false },
            ]
        );
        assert_eq!(steps.iter().map(Step::frames).sum::<u64>(), 12);
    }

    #[test]
    fn refuses_what_the_viewer_cannot_do() {
        for (text, says) in [
            (r#"[{"iso": 1e39}]"#, "step 1"),
            (r#"[{"frames": 1}, {"tau": -1}]"#, "step 2: tau -1"),
            (r#"[{"frames": 4294967295}]"#, "frames"),
            (r#"[{"frames": 999999}, {"frames": 999999}]"#, "frames"),
            (r#"{"drag": [1, 2]}"#, "not a viewer script"),
            (r#"[{"spin": 3}]"#, "not a viewer script"),
        ] {
            let e = parse(text, "s.json").unwrap_err().to_string();
            assert!(e.contains("s.json") && e.contains(says), "{text}: {e}");
        }
    }
}
