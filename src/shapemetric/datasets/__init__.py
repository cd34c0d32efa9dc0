"""Readers of public data set formats: human saliency and interest points (VR gaze, Schelling,
Dutagaci), correspondence (FAUST) and face landmarks (the iBUG/300-W ``.pts`` format). A leaf:
nothing here imports a job. Each module names its source.

Names are imported on first use, so that one light module of this package does not pull in
its heavy siblings.
"""

from shapemetric._lazy import lazy_names

#: public name -> submodule that defines it
_NAMES = {
    "DutagaciModel": "dutagaci",
    "GazeShape": "vr_gaze",
    "SchellingShape": "schelling",
    "read_dutagaci": "dutagaci",
    "read_model": "dutagaci",
    "read_pid": "schelling",
    "read_point_ids": "dutagaci",
    "read_pts": "pts",
    "read_schelling": "schelling",
    "read_val": "schelling",
    "read_vr_gaze": "vr_gaze",
}

__getattr__, __dir__ = lazy_names(__name__, _NAMES)
__all__ = sorted(_NAMES)
