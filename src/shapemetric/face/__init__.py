"""Metric-based face beautification (thesis chapter 5).

Imported here: the mathematical core, landmarks in and landmarks out, numpy and scipy only.
The photo-level names (``beautify_photo``, ``detect_faces``, ``read_image``,
``write_image``) are imported on first use. Photos are handled by the submodules ``image_io``
(reading with EXIF orientation, writing in the input's format), ``landmarks`` (dlib's
68-point detector), ``warp`` (moving least squares) and ``session`` (a photo's faces, cached,
re-rendered for new part weights); they need the ``face`` extra
(``pip install 'shapemetric[face]'``).

    prior = load_prior()                                       # the bundled prior
    pixels, session = beautify_photo(read_image("photo.jpg"), prior, {"jawline": 0.5})
    new = beautify_landmarks(landmarks, prior, part_weights({"jawline": 0.5}))
"""

from shapemetric._lazy import lazy_names
from shapemetric.datasets.pts import read_pts
from shapemetric.face.meanshift import (
    Beautified,
    ModeSeek,
    beautify_coefficients,
    beautify_metric,
    mean_shift,
)
from shapemetric.face.metric import projection_metric
from shapemetric.face.parts import ALIASES, N_LANDMARKS, PARTS, part_indices, part_weights
from shapemetric.face.prior import GAMMAS, FacePrior, build_prior, load_prior
from shapemetric.face.reshape import (
    average_shape,
    beautify_landmarks,
    reshape_landmarks,
    transfer_shape,
)

#: photo-level names, imported on first use (they need the face extra)
_PHOTO_NAMES = {
    "Photo": "image_io",
    "beautify_photo": "session",
    "detect_faces": "landmarks",
    "read_image": "image_io",
    "write_image": "image_io",
}
__getattr__, _dir = lazy_names(__name__, _PHOTO_NAMES)

__all__ = [
    "ALIASES",
    "GAMMAS",
    "N_LANDMARKS",
    "PARTS",
    "Beautified",
    "FacePrior",
    "ModeSeek",
    "average_shape",
    "beautify_coefficients",
    "beautify_landmarks",
    "beautify_metric",
    "build_prior",
    "load_prior",
    "mean_shift",
    "part_indices",
    "part_weights",
    "projection_metric",
    "read_pts",
    "reshape_landmarks",
    "transfer_shape",
    *sorted(_PHOTO_NAMES),
]


def __dir__() -> list[str]:
    return sorted(__all__)
