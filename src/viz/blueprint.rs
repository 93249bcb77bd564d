//! The layout the viewer opens with, sent with the stream: the scene in 3-D, the B-mode
//! frame with the network's heatmap and the detected point, the force and deviation
//! plots, and the coronal reconstruction with its angles at the end.
//!
//! Every view names what it shows, so the viewer builds no views of its own (an image
//! in the 3-D view, for one, would be drawn without a camera and flagged as an error).

use rerun::blueprint::components::{PanelState, PlayState};
use rerun::blueprint::{
    Blueprint, BlueprintActivation, BlueprintPanel, Horizontal, SelectionPanel, Spatial2DView,
    Spatial3DView, TextDocumentView, TextLogView, TimePanel, TimeSeriesView, Vertical,
};

/// The timeline every entity is logged on.
pub const TIMELINE: &str = "scan_time";

/// The spinetwin layout. The time panel follows the newest data, so a live scan shows
/// the present and a finished recording opens on its last frame and its result.
pub fn layout() -> Blueprint {
    let scene = Spatial3DView::new("Robot, patient and probe plane")
        .with_origin("/")
        .with_contents(["+ /robot/**", "+ /patient/**", "+ /spine/**"]);
    let procedure = TextLogView::new("Procedure").with_origin("/procedure");
    let left = Vertical::new([scene.into(), procedure.into()]).with_row_shares([4.0, 1.0]);

    let bmode = Spatial2DView::new("B-mode: heatmap, detection, estimate").with_origin("/us");
    let coronal =
        Spatial2DView::new("Coronal reconstruction").with_origin("/reconstruction/coronal");
    let angles = TextDocumentView::new("Angles").with_origin("/reconstruction/angles");
    let result = Horizontal::new([coronal.into(), angles.into()]).with_column_shares([3.0, 2.0]);
    let middle = Vertical::new([bmode.into(), result.into()]).with_row_shares([1.0, 1.0]);

    let force = TimeSeriesView::new("Contact force (N)").with_origin("/force_n");
    let deviation =
        TimeSeriesView::new("Lateral deviation of the process (mm)").with_origin("/deviation_mm");
    let moment = TimeSeriesView::new("Moment at the probe (N m)").with_origin("/moment_nm");
    let command = TimeSeriesView::new("Commanded TCP speed (mm/s)").with_origin("/command_mm_s");
    let right = Vertical::new([
        force.into(),
        deviation.into(),
        moment.into(),
        command.into(),
    ]);

    Blueprint::new(
        Horizontal::new([left.into(), middle.into(), right.into()])
            .with_column_shares([3.0, 3.0, 2.0]),
    )
    .with_auto_views(false)
    .with_auto_layout(false)
    .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
    .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
    .with_time_panel(
        TimePanel::new()
            .with_state(PanelState::Collapsed)
            .with_timeline(TIMELINE)
            .with_play_state(PlayState::Following),
    )
}

/// Send the layout on `rec`, active at once and the default for this application.
pub fn send(rec: &rerun::RecordingStream) -> rerun::RecordingStreamResult<()> {
    layout().send(rec, BlueprintActivation::default())
}
