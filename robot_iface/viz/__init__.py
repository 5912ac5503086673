"""rerun visualisation: a ``Recorder`` hook (no-op by default), the shipped blueprint, and
the viewer process a recorder spawned (``ViewerProcess``)."""

from robot_iface.viz._blueprint import default_blueprint
from robot_iface.viz._learning import replay_learning
from robot_iface.viz._paths import entity_name, object_path
from robot_iface.viz._recorder import NullRecorder, Recorder, RerunRecorder, sample_model
from robot_iface.viz._setup import add_rerun_options, recorder_from_args, render_map
from robot_iface.viz._viewer import ViewerProcess

__all__ = [
    "NullRecorder",
    "Recorder",
    "RerunRecorder",
    "ViewerProcess",
    "add_rerun_options",
    "default_blueprint",
    "entity_name",
    "object_path",
    "recorder_from_args",
    "render_map",
    "replay_learning",
    "sample_model",
]
