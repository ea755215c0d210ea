//! Text fields that change what they edit when the user commits (Enter, or the focus
//! leaves the field), never on a keystroke: a partial path or number is not checked,
//! so no message appears or moves the field while the user types. Each field has an
//! id of its own, so that a message appearing elsewhere does not take its focus.

use std::hash::Hash;
use std::path::PathBuf;

use egui::{Id, Response, Ui};

/// A single-line field showing `value`; the text the user committed, when it differs.
/// `label` is its accessible name (the field's hover text too).
pub fn committed_text(
    ui: &mut Ui,
    id: impl Hash + std::fmt::Debug,
    value: &str,
    (hint, width): (&str, f32),
    label: &str,
) -> (Response, Option<String>) {
    let rect_id = Id::unique(("oscilens field rect", &id));
    let id = Id::unique(("oscilens field", id));
    let mut text = ui
        .data(|d| d.get_temp::<String>(id))
        .unwrap_or_else(|| value.to_string());
    let response = ui.add(
        egui::TextEdit::singleline(&mut text)
            .id(id)
            .hint_text(hint)
            .desired_width(width),
    );
    let response = response.on_hover_text(label);
    ui.data_mut(|d| d.insert_temp(rect_id, response.rect));
    ui.ctx()
        .accesskit_node_builder(response.id, |node| node.set_label(label));
    let mut committed = None;
    if response.lost_focus() {
        ui.data_mut(|d| d.remove::<String>(id));
        if text != value {
            committed = Some(text);
        }
    } else if response.has_focus() {
        ui.data_mut(|d| d.insert_temp(id, text));
    } else {
        ui.data_mut(|d| d.remove::<String>(id));
    }
    (response, committed)
}

/// Where the field `id` was drawn last (points): a drop on it goes to it.
pub fn field_rect(ctx: &egui::Context, id: impl Hash + std::fmt::Debug) -> Option<egui::Rect> {
    ctx.data(|d| d.get_temp(Id::unique(("oscilens field rect", &id))))
}

/// A committed field for an optional path (empty: None); true when it changed.
pub fn path_field(
    ui: &mut Ui,
    id: impl Hash + std::fmt::Debug,
    path: &mut Option<PathBuf>,
    (hint, width): (&str, f32),
    label: &str,
) -> bool {
    let shown = path
        .as_ref()
        .map_or(String::new(), |p| p.display().to_string());
    let (_, committed) = committed_text(ui, id, &shown, (hint, width), label);
    match committed {
        Some(text) => {
            let text = text.trim();
            *path = (!text.is_empty()).then(|| PathBuf::from(text));
            true
        }
        None => false,
    }
}

/// A committed number field: `value` changes when the text committed parses as a
/// number that `check` accepts (empty: None); otherwise the field keeps the value and
/// [`field_error`] says why. True when the value changed.
pub fn number_field(
    ui: &mut Ui,
    id: impl Hash + std::fmt::Debug + Clone,
    value: &mut Option<f64>,
    (hint, width): (&str, f32),
    label: &str,
    check: impl Fn(f64) -> Result<(), String>,
) -> bool {
    let shown = value.map_or(String::new(), |v| v.to_string());
    let (_, committed) = committed_text(ui, id.clone(), &shown, (hint, width), label);
    let error_id = Id::unique(("oscilens field error", id));
    let Some(text) = committed else {
        return false;
    };
    let text = text.trim();
    let parsed = if text.is_empty() {
        Ok(None)
    } else {
        text.parse::<f64>()
            .map_err(|_| format!("{label}: {text:?} is not a number"))
            .and_then(|v| check(v).map(|()| Some(v)))
    };
    match parsed {
        Ok(v) => {
            ui.data_mut(|d| d.remove::<String>(error_id));
            let changed = *value != v;
            *value = v;
            changed
        }
        Err(e) => {
            ui.data_mut(|d| d.insert_temp(error_id, e));
            false
        }
    }
}

/// Draws why the number field `id` refused its last text, if it did (below the field's
/// row, so the field does not move).
pub fn field_error(ui: &mut Ui, id: impl Hash + std::fmt::Debug) {
    let error_id = Id::unique(("oscilens field error", id));
    if let Some(e) = ui.data(|d| d.get_temp::<String>(error_id)) {
        ui.colored_label(ui.visuals().error_fg_color, e);
    }
}

/// A small "…" button that opens a chooser; `label` is what it chooses (its hover
/// text and accessible name).
pub fn browse_button(ui: &mut Ui, label: &str) -> bool {
    let response = ui.button("…").on_hover_text(label);
    ui.ctx()
        .accesskit_node_builder(response.id, |node| node.set_label(label));
    response.clicked()
}
