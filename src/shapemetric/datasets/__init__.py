"""Readers of public data set formats: human saliency and interest points (VR gaze, Schelling,
Dutagaci) and correspondence (FAUST). A leaf: nothing here imports a job. Each module names its
source."""

from shapemetric.datasets.dutagaci import (
    DutagaciModel,
    read_dutagaci,
    read_model,
    read_point_ids,
)
from shapemetric.datasets.schelling import (
    SchellingShape,
    read_pid,
    read_schelling,
    read_val,
)
from shapemetric.datasets.vr_gaze import GazeShape, read_vr_gaze

__all__ = [
    "DutagaciModel",
    "GazeShape",
    "SchellingShape",
    "read_dutagaci",
    "read_model",
    "read_pid",
    "read_point_ids",
    "read_schelling",
    "read_val",
    "read_vr_gaze",
]
