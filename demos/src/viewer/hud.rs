//! The heads-up display (egui): figures of the frame and the controls for
//! the isovalue, τ and the wireframe.

use super::state::{Action, ViewerState};

/// egui ships no fonts here: the viewer loads a system font. Without one
/// the HUD is skipped (the window still works) and the reason is printed.
pub fn load_fonts(ctx: &egui::Context) -> Result<(), String> {
    const CANDIDATES: [&str; 3] = [
        "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
        "/usr/share/fonts/TTF/DejaVuSans.ttf",
        "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    ];
    let path = std::env::var("TETRALOD_FONT")
        .ok()
        .into_iter()
        .chain(CANDIDATES.iter().map(|s| s.to_string()))
        .find(|p| std::path::Path::new(p).is_file())
        .ok_or_else(|| {
            format!(
                "no HUD font: none of {} exists (install fonts-dejavu-core or set TETRALOD_FONT)",
                CANDIDATES.join(", ")
            )
        })?;
    let bytes = std::fs::read(&path).map_err(|e| format!("{path}: {e}"))?;
    let mut fonts = egui::FontDefinitions::empty();
    fonts.font_data.insert(
        "hud".into(),
        std::sync::Arc::new(egui::FontData::from_owned(bytes)),
    );
    for family in [egui::FontFamily::Proportional, egui::FontFamily::Monospace] {
        fonts.families.insert(family, vec!["hud".into()]);
    }
    ctx.set_fonts(fonts);
    Ok(())
}

/// Draws the HUD; returns the actions its controls asked for.
pub fn draw(ctx: &egui::Context, state: &ViewerState) -> Vec<Action> {
    let mut actions = Vec::new();
    egui::Window::new("tetralod")
        .default_pos([10.0, 10.0])
        .resizable(false)
        .show(ctx, |ui| {
            if let Some(e) = &state.error {
                ui.colored_label(egui::Color32::RED, e);
                return;
            }
            let Some(info) = state.info else {
                ui.label("opening the volume…");
                return;
            };
            let [x, y, z] = info.dims;
            ui.label(format!("{x}×{y}×{z} samples, levels 0…{}", info.levels));
            ui.label(format!("{:.0} fps", state.fps));
            if let Some((_, s)) = state.shown {
                ui.label(format!(
                    "{} triangles, {} leaves",
                    s.triangles, s.selection.leaf_tetrahedra
                ));
                ui.label(format!(
                    "selection {:.1} ms, extraction {:.1} ms",
                    s.selection_seconds * 1e3,
                    s.extraction_seconds * 1e3
                ));
                ui.label(format!(
                    "max projected error {:.2} px",
                    s.max_projected_error
                ));
                if s.selection.budget_hit {
                    ui.colored_label(egui::Color32::YELLOW, "budget reached: τ not met");
                }
            }
            if !state.settled() {
                ui.label("refining…");
            }
            let mut iso = state.params.iso;
            let (lo, hi) = info.value_range;
            if ui
                .add(egui::Slider::new(&mut iso, lo..=hi).text("isovalue"))
                .changed()
            {
                actions.push(Action::Iso(iso));
            }
            let mut tau = state.params.tau;
            if ui
                .add(
                    egui::Slider::new(&mut tau, 0.25..=64.0)
                        .logarithmic(true)
                        .text("τ (px)"),
                )
                .changed()
            {
                actions.push(Action::Tau(tau));
            }
            let mut wire = state.wireframe;
            if ui.checkbox(&mut wire, "wireframe").changed() {
                actions.push(Action::Wireframe(wire));
            }
            ui.separator();
            let mode = state.controller.map(|c| c.mode);
            ui.label(format!(
                "{:?} mode (Tab switches) · drag: turn · wheel: zoom",
                mode.unwrap_or(super::state::Mode::Orbit)
            ));
            ui.label("WASD/QE: fly · [ ]: τ · +/−: isovalue · F: wireframe · Esc: quit");
        });
    actions
}
