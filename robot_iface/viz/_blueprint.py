"""The layout a recording opens with."""

from __future__ import annotations

from typing import Any

__all__ = ["default_blueprint"]


def default_blueprint() -> Any:
    """A 3D view of map, robot and learning; camera images; posterior and force plots."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(
                name="kitchen",
                origin="/",
                contents=["map/**", "robot/**", "learning/**", "detections/**"],
            ),
            rrb.Vertical(
                rrb.Spatial2DView(name="camera", origin="robot/camera"),
                rrb.TimeSeriesView(name="posterior over models", origin="plots/posterior"),
                rrb.TimeSeriesView(name="pulling force (N)", origin="plots/force"),
                rrb.TextLogView(name="log", origin="log"),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(state="collapsed"),
        collapse_panels=False,
    )
