"""Body data sets: realistic adult bodies sampled from the ``anny`` body model, in its rest pose.

A `BodySet` is what the shape prior trains on (thesis §6.2.3 used MPII Human Shape, 4,308
registered scans; here the open, parametric ``anny`` model stands in for the scans).

Coordinates are anny's own, unchanged: metres, **z up**, the body facing **-y**, its left
side at **+x** (Blender's convention). The rest pose is anny's template pose, an A-pose
(arms about 45 degrees down, feet near z = -0.82 m, pelvis near the origin).

Sampling uses anny's ``SimpleShapeDistribution`` (phenotypes drawn conditionally on age from
its calibration on WHO height and weight data), with the morphological age restricted to
adults: Uniform(18, 80) years instead of anny's default Uniform(0, 90), and gender
Uniform(0, 1) (anny: 0 male, 1 female). ``torch`` and ``anny`` are optional
(``pip install 'shapemetric[human]'``) and only imported by `sample_bodies`.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.files import atomic_path, read_npz
from shapemetric.progress import progress_bar

FORMAT_KIND = "shapemetric.bodies"
FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)
"""Version 1 stored float32 coordinates uncompressed; version 2 stores them on `GRID_STEP`."""

GRID_STEP = 1e-4
"""Metres between the grid points a body file stores coordinates on (0.1 mm).

Each vertex and bone-head coordinate is written as its nearest grid point, so it reads back
within ``GRID_STEP / 2`` (0.05 mm) of the written value, plus float32 rounding (under
0.0001 mm for coordinates within a few metres); a value on the grid reads back exactly."""

MAX_COORDINATE = 1e5
"""Largest coordinate magnitude (metres) a body file can store on `GRID_STEP` (int32 codes)."""

_DECODE_CHUNK = 256
"""Bodies encoded or decoded at a time (bounds the float64 working memory)."""

PIP_LINE = "pip install 'shapemetric[human]'"

UP_AXIS = 2
"""Index of the up axis (z) of body coordinates."""

ADULT_AGE_RANGE = (18.0, 80.0)
"""Default morphological age range of `sample_bodies`, years (anny's own default is 0-90)."""

ANNY_RIG = "anny"
ANNY_TOPOLOGY = "anny"
"""anny's default rig and topology (MakeHuman-derived; triangulated, with eyes and tongue)."""

_REQUIRED = (
    "kind",
    "format_version",
    "faces",
    "phenotypes",
    "phenotype_labels",
    "morphological_age",
    "provenance",
)
_BONES = ("bone_labels", "bone_parents")
_STORED = {
    1: {"vertices": ("vertices",), "bone_heads": ("bone_heads",)},
    2: {
        "vertices": ("grid_step", "vertices_origin", "vertices_codes"),
        "bone_heads": ("bone_heads_origin", "bone_heads_codes"),
    },
}
"""The entries that hold the vertices and the bone heads, by format version."""


@dataclass(eq=False)
class BodySet:
    """``n`` bodies on one mesh topology, in the rest pose.

    Attributes
    ----------
    vertices : (n, V, 3) float32, metres, z up, facing -y.
    faces : (F, 3) int64 triangles, indices into V.
    phenotypes : (n, P) float32, anny's phenotype parameters in [0, 1], one column per label.
    phenotype_labels : P names (anny: gender, age, muscle, weight, height, proportions).
    morphological_age : (n,) float32, years (the sampler's age, before anny's age mapping).
    provenance : JSON-serialisable dict: generator, versions, seed, sampler settings.
    bone_heads : (n, B, 3) float32 rest-pose joint positions (metres) or None.
    bone_labels : B bone names or () ; bone_parents : (B,) int64 parent index, -1 for the root.
    """

    vertices: np.ndarray
    faces: np.ndarray
    phenotypes: np.ndarray
    phenotype_labels: tuple[str, ...]
    morphological_age: np.ndarray
    provenance: dict = field(default_factory=dict)
    bone_heads: np.ndarray | None = None
    bone_labels: tuple[str, ...] = ()
    bone_parents: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float32)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int64)
        self.phenotypes = np.ascontiguousarray(self.phenotypes, dtype=np.float32)
        self.phenotype_labels = tuple(str(s) for s in self.phenotype_labels)
        self.morphological_age = np.ascontiguousarray(self.morphological_age, dtype=np.float32)
        self.provenance = dict(self.provenance)
        if self.bone_heads is not None:
            self.bone_heads = np.ascontiguousarray(self.bone_heads, dtype=np.float32)
        self.bone_labels = tuple(str(s) for s in self.bone_labels)
        if self.bone_parents is not None:
            self.bone_parents = np.ascontiguousarray(self.bone_parents, dtype=np.int64)
        _check(self, "body set")

    def __len__(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[1])

    def mean_shape(self) -> np.ndarray:
        """(V, 3) float32, the mean body (a template for `plausibility`), metres."""
        return self.vertices.mean(axis=0, dtype=np.float64).astype(np.float32)

    def subset(self, index) -> BodySet:
        """The bodies at ``index`` (an int array, a slice or a boolean mask), same topology."""
        index = np.arange(len(self))[index]
        return BodySet(
            vertices=self.vertices[index],
            faces=self.faces,
            phenotypes=self.phenotypes[index],
            phenotype_labels=self.phenotype_labels,
            morphological_age=self.morphological_age[index],
            provenance={**self.provenance, "subset_of": self.provenance.get("n", len(self))},
            bone_heads=None if self.bone_heads is None else self.bone_heads[index],
            bone_labels=self.bone_labels,
            bone_parents=self.bone_parents,
        )


def _check(b: BodySet, where: str) -> None:
    """Raise InvalidInputError naming ``where`` unless the arrays are consistent and finite."""

    def fail(problem: str) -> None:
        raise InvalidInputError(f"{where}: {problem}")

    v = b.vertices
    if v.ndim != 3 or v.shape[2] != 3 or v.shape[0] < 1 or v.shape[1] < 3:
        fail(f"vertices must be (n >= 1, V >= 3, 3), got {v.shape}")
    n, nv = v.shape[:2]
    if b.faces.ndim != 2 or b.faces.shape[1] != 3 or b.faces.shape[0] < 1:
        fail(f"faces must be (F >= 1, 3) triangles, got {b.faces.shape}")
    if b.faces.min() < 0 or b.faces.max() >= nv:
        fail(f"face indices must lie in [0, {nv}), got {b.faces.min()}..{b.faces.max()}")
    p = b.phenotypes
    if p.ndim != 2 or p.shape[0] != n or p.shape[1] != len(b.phenotype_labels):
        fail(
            f"phenotypes must be ({n}, {len(b.phenotype_labels)}) (one column per label), "
            f"got {p.shape}"
        )
    if b.morphological_age.shape != (n,):
        fail(f"morphological_age must be ({n},), got {b.morphological_age.shape}")
    if b.bone_heads is not None:
        nb = len(b.bone_labels)
        if b.bone_heads.shape != (n, nb, 3):
            fail(
                f"bone_heads must be ({n}, {nb}, 3) (one row per bone label), "
                f"got {b.bone_heads.shape}"
            )
        if b.bone_parents is None or b.bone_parents.shape != (nb,):
            fail(f"bone_parents must be ({nb},)")
        if np.any(b.bone_parents < -1) or np.any(b.bone_parents >= np.arange(nb)):
            fail("bone_parents must be -1 or the index of an earlier bone")
    for name in ("vertices", "phenotypes", "morphological_age", "bone_heads"):
        a = getattr(b, name)
        if a is not None and not np.all(np.isfinite(a)):
            fail(f"{name} hold NaN or inf values")


def save_bodies(path: str | os.PathLike[str], bodies: BodySet) -> None:
    """Write ``bodies`` as a compressed ``.npz`` file, atomically (temporary file, rename).

    Vertex and bone-head coordinates are stored on a grid of `GRID_STEP` (0.1 mm): each reads
    back within 0.05 mm (plus float32 rounding); a 4,000-body anny set takes 122 MB
    instead of 658 MB as float32. The file holds ``kind`` and ``format_version`` so that
    `load_bodies` can reject others.

    Raises
    ------
    InvalidInputError
        inconsistent or non-finite arrays, a coordinate beyond `MAX_COORDINATE` metres, or a
        folder that does not exist.
    """
    _check(bodies, str(path))
    arrays = dict(
        kind=np.array(FORMAT_KIND),
        format_version=np.array(FORMAT_VERSION),
        grid_step=np.array(GRID_STEP),
        faces=bodies.faces.astype(np.int32),
        phenotypes=bodies.phenotypes,
        phenotype_labels=np.array(bodies.phenotype_labels, dtype=str),
        morphological_age=bodies.morphological_age,
        provenance=np.array(json.dumps(bodies.provenance, sort_keys=True)),
    )
    origin, codes = _encode(bodies.vertices, f"{path}: vertices")
    arrays.update(vertices_origin=origin, vertices_codes=codes)
    if bodies.bone_heads is not None:
        origin, codes = _encode(bodies.bone_heads, f"{path}: bone_heads")
        arrays.update(
            bone_heads_origin=origin,
            bone_heads_codes=codes,
            bone_labels=np.array(bodies.bone_labels, dtype=str),
            bone_parents=bodies.bone_parents,
        )
    try:
        with atomic_path(path) as temporary, open(temporary, "wb") as fh:
            np.savez_compressed(fh, **arrays)
    except FileNotFoundError as exc:
        raise InvalidInputError(str(exc).splitlines()[0]) from None


def _encode(points: np.ndarray, where: str) -> tuple[np.ndarray, np.ndarray]:
    """(n, K, 3) coordinates as grid codes: ``origin`` (K, 3) int32 and ``codes`` (n, 3, K).

    A coordinate's grid point is ``rint(x / GRID_STEP)``; ``origin`` is the grid point of the
    mean over the n bodies and ``codes`` the offsets from it (int16 when they fit, else int32),
    axis-major, so that zlib finds the small, smooth offsets of similar bodies.
    """
    largest = float(np.abs(points).max())
    if largest > MAX_COORDINATE:
        raise InvalidInputError(
            f"{where} reach {largest:.3g} m; a body file stores coordinates within "
            f"±{MAX_COORDINATE:g} m"
        )
    origin = np.rint(points.mean(axis=0, dtype=np.float64) / GRID_STEP).astype(np.int32)
    # rint(x / step) is monotonic in x: the extreme coordinates give the extreme codes
    low = np.rint(points.min(axis=0).astype(np.float64) / GRID_STEP) - origin
    high = np.rint(points.max(axis=0).astype(np.float64) / GRID_STEP) - origin
    small = np.iinfo(np.int16)
    dtype = np.int16 if low.min() >= small.min and high.max() <= small.max else np.int32
    codes = np.empty((points.shape[0], 3, points.shape[1]), dtype=dtype)
    for start in range(0, len(points), _DECODE_CHUNK):
        chunk = points[start : start + _DECODE_CHUNK].astype(np.float64)
        grid = np.rint(chunk / GRID_STEP) - origin
        codes[start : start + _DECODE_CHUNK] = grid.transpose(0, 2, 1)
    return origin, codes


def _decode(path: Path, name: str, arrays: dict, step: float) -> np.ndarray:
    """The (n, K, 3) float32 coordinates of entry ``name`` of a version-2 body file."""
    origin, codes = arrays[f"{name}_origin"], arrays[f"{name}_codes"]
    for key, a in ((f"{name}_origin", origin), (f"{name}_codes", codes)):
        if a.dtype.kind not in "iu":
            raise InvalidInputError(f"{path}: {key} has dtype {a.dtype}, not integers")
    if origin.ndim != 2 or origin.shape[1] != 3:
        raise InvalidInputError(f"{path}: {name}_origin must be (K, 3), got {origin.shape}")
    if codes.ndim != 3 or codes.shape[1:] != (3, origin.shape[0]):
        raise InvalidInputError(
            f"{path}: {name}_codes must be (n, 3, {origin.shape[0]}), got {codes.shape}"
        )
    points = np.empty((codes.shape[0], codes.shape[2], 3), dtype=np.float32)
    base = origin.T.astype(np.int64)
    for start in range(0, len(codes), _DECODE_CHUNK):
        grid = codes[start : start + _DECODE_CHUNK].astype(np.int64) + base
        points[start : start + _DECODE_CHUNK] = (grid * step).transpose(0, 2, 1)
    return points


def load_bodies(
    path: str | os.PathLike[str],
    faces: np.ndarray | None = None,
    n_vertices: int | None = None,
) -> BodySet:
    """Read a body file written by `save_bodies` (this version or version 1), checking it.

    Coordinates come back as float32 metres whatever the version. ``faces`` ((F, 3) ints)
    and ``n_vertices``, when given, are the topology a model expects; a file on another
    topology is rejected.

    Raises
    ------
    InvalidInputError
        (one line naming the file) a missing or unreadable file, another kind of file or
        format version, missing entries, wrong dtypes or shapes, NaN/inf, another topology.
    """
    path = Path(path)
    arrays = read_npz(path, "body")
    if "kind" not in arrays:
        raise InvalidInputError(
            f"{path}: not a body file: an .npz archive of other arrays (no 'kind' entry)"
        )
    if str(arrays["kind"]) != FORMAT_KIND:
        raise InvalidInputError(
            f"{path}: not a body file: it holds {str(arrays['kind'])!r}, not {FORMAT_KIND!r}"
        )
    try:
        version = int(arrays.get("format_version", -1))
    except (TypeError, ValueError):
        version = -1
    if version not in READABLE_VERSIONS:
        readable = " and ".join(str(v) for v in READABLE_VERSIONS)
        raise InvalidInputError(
            f"{path}: body file format version {version}; this shapemetric reads "
            f"versions {readable}"
        )
    stored = _STORED[version]
    missing = [k for k in _REQUIRED + stored["vertices"] if k not in arrays]
    bones = _BONES + stored["bone_heads"]
    present_bones = [k for k in bones if k in arrays]
    if present_bones and len(present_bones) != len(bones):
        missing += [k for k in bones if k not in arrays]
    if missing:
        raise InvalidInputError(f"{path}: body file lacks {', '.join(missing)}")
    if version >= 2:
        step = arrays["grid_step"]
        if step.shape != () or step.dtype.kind != "f" or not 0 < float(step) < np.inf:
            raise InvalidInputError(f"{path}: grid_step must be one positive number of metres")
        arrays["vertices"] = _decode(path, "vertices", arrays, float(step))
        if present_bones:
            arrays["bone_heads"] = _decode(path, "bone_heads", arrays, float(step))
    kinds = dict(
        vertices="f",
        phenotypes="f",
        morphological_age="f",
        bone_heads="f",
        faces="iu",
        bone_parents="iu",
        phenotype_labels="U",
        bone_labels="U",
        provenance="U",
    )
    for key, allowed in kinds.items():
        if key in arrays and arrays[key].dtype.kind not in allowed:
            raise InvalidInputError(f"{path}: {key} has dtype {arrays[key].dtype}")
    labels = arrays["phenotype_labels"]
    if labels.ndim != 1:
        raise InvalidInputError(f"{path}: phenotype_labels must be 1-D, got {labels.shape}")
    try:
        provenance = json.loads(str(arrays["provenance"]))
        if not isinstance(provenance, dict):
            raise ValueError
    except ValueError:
        raise InvalidInputError(f"{path}: provenance is not a JSON object") from None
    if faces is not None or n_vertices is not None:
        _check_topology(path, arrays["vertices"], arrays["faces"], faces, n_vertices)
    try:
        return BodySet(
            vertices=arrays["vertices"],
            faces=arrays["faces"],
            phenotypes=arrays["phenotypes"],
            phenotype_labels=tuple(labels.tolist()),
            morphological_age=arrays["morphological_age"],
            provenance=provenance,
            bone_heads=arrays.get("bone_heads"),
            bone_labels=tuple(arrays["bone_labels"].tolist()) if "bone_labels" in arrays else (),
            bone_parents=arrays.get("bone_parents"),
        )
    except InvalidInputError as exc:
        raise InvalidInputError(f"{path}: {str(exc).split(': ', 1)[1]}") from None


def _check_topology(path, vertices, file_faces, faces, n_vertices) -> None:
    """Reject a body file whose vertex count or faces differ from the expected topology."""
    nv = int(vertices.shape[1]) if vertices.ndim == 3 else -1
    nf = int(file_faces.shape[0]) if file_faces.ndim == 2 else -1
    if faces is not None:
        faces = np.asarray(faces)
        expected_nv = int(n_vertices) if n_vertices is not None else int(faces.max()) + 1
        expected = f"{expected_nv} vertices/{len(faces)} faces"
    else:
        expected_nv = int(n_vertices)
        expected = f"{expected_nv} vertices"
    counts_differ = nv != expected_nv or (faces is not None and nf != len(faces))
    if counts_differ:
        raise InvalidInputError(
            f"{path}: body file has {nv} vertices/{nf} faces, the model expects {expected}"
        )
    if faces is not None and not np.array_equal(file_faces, faces):
        raise InvalidInputError(
            f"{path}: body file's faces differ from the model's topology ({expected})"
        )


def _anny():
    """Import torch and anny, or raise ImportError naming the extra to install."""
    try:
        import torch

        _quiet_warp()
        import anny
    except ImportError as exc:
        raise ImportError(
            f"sampling bodies needs torch and anny ({exc.name} is missing): {PIP_LINE}"
        ) from None
    return torch, anny


def _quiet_warp() -> None:
    """Start NVIDIA Warp (anny's skinning kernels) without its banners.

    Warp prints a greeting on stdout when it starts, its C library a "CUDA driver not found"
    warning on stderr on a machine without a GPU, and a line per kernel module it loads:
    none is ours to show. Its log level is raised to warnings, and both file descriptors are
    pointed at the null device while it initialises (Python errors still propagate).
    """
    try:
        import warp
    except ImportError:
        return
    warp.config.log_level = warp.LOG_WARNING
    global _WARP_STARTED
    if _WARP_STARTED:
        return
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        warp.init()
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, null):
            os.close(fd)
    _WARP_STARTED = True


_WARP_STARTED = False


def anny_model():
    """anny's default model (rig and topology ``anny``), float64 on the CPU.

    The first construction on a machine takes minutes and writes a cache under
    ``~/.cache/anny`` (or ``$ANNY_CACHE_DIR``); later ones take well under a second.
    """
    import warnings

    _, anny = _anny()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Warp.*")
        return anny.Anny(rig=ANNY_RIG, topology=ANNY_TOPOLOGY)


def sample_bodies(
    n: int,
    seed: int = 0,
    progress: bool = False,
    batch: int = 256,
    age_range: tuple[float, float] = ADULT_AGE_RANGE,
    model=None,
) -> BodySet:
    """Sample ``n`` realistic adult bodies from anny in the rest pose.

    Phenotypes for all ``n`` bodies are drawn first, in one call, from anny's
    ``SimpleShapeDistribution`` under ``torch.manual_seed(seed)`` (inside ``fork_rng``, so
    the caller's RNG is untouched); the mesh is then evaluated ``batch`` bodies at a time.
    The same ``seed`` and ``n`` give the same phenotypes whatever ``batch``, and the same
    vertices to float32 round-off. ``age_range`` is the Uniform morphological age in years.
    ``model`` is an `anny_model()` to reuse (built here when None).

    Returns a `BodySet` with bone heads; provenance records versions and settings.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InvalidInputError(f"the number of bodies must be a positive integer, got {n!r}")
    if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
        raise InvalidInputError(f"the batch size must be a positive integer, got {batch!r}")
    lo, hi = (float(a) for a in age_range)
    if not (0.0 <= lo < hi <= 110.0):
        raise InvalidInputError(f"age_range must satisfy 0 <= low < high <= 110, got {age_range}")
    torch, anny = _anny()
    import importlib.metadata

    if model is None:
        model = anny_model()
    dtype, device = model.dtype, model.device
    ages = torch.distributions.Uniform(
        torch.tensor(lo, dtype=dtype, device=device), torch.tensor(hi, dtype=dtype, device=device)
    )
    sampler = anny.shape_distribution.SimpleShapeDistribution(
        model, morphological_age_distribution=ages
    )
    labels = tuple(model.phenotype_labels)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(seed))
        morphological_age, kwargs = sampler.sample(int(n))
    phenotypes = torch.stack([kwargs[k] for k in labels], dim=1)

    vertices = np.empty((n, model.template_vertices.shape[0], 3), dtype=np.float32)
    bone_heads = np.empty((n, model.bone_count, 3), dtype=np.float32)
    with torch.no_grad(), progress_bar(n, "bodies", progress, unit="body") as bar:
        for start in range(0, n, batch):
            stop = min(start + batch, n)
            chunk = {k: phenotypes[start:stop, i] for i, k in enumerate(labels)}
            out = _rest_model(model, chunk)
            vertices[start:stop] = out["rest_vertices"].cpu().numpy()
            bone_heads[start:stop] = out["rest_bone_heads"].cpu().numpy()
            bar.update(stop - start)

    provenance = {
        "generator": "anny",
        "anny_version": importlib.metadata.version("anny"),
        "torch_version": torch.__version__,
        "rig": ANNY_RIG,
        "topology": ANNY_TOPOLOGY,
        "pose": "rest (anny template A-pose)",
        "seed": int(seed),
        "n": int(n),
        "sampler": "anny.shape_distribution.SimpleShapeDistribution (WHO-calibrated)",
        "morphological_age": {"distribution": "uniform", "low": lo, "high": hi, "unit": "years"},
        "gender": {"distribution": "uniform", "low": 0.0, "high": 1.0, "0": "male", "1": "female"},
        "units": "m",
        "axes": {"up": "+z", "front": "-y", "left": "+x"},
        "model_dtype": str(dtype).replace("torch.", ""),
    }
    return BodySet(
        vertices=vertices,
        faces=model.get_triangular_faces().cpu().numpy(),
        phenotypes=phenotypes.cpu().numpy(),
        phenotype_labels=labels,
        morphological_age=morphological_age.cpu().numpy(),
        provenance=provenance,
        bone_heads=bone_heads,
        bone_labels=tuple(model.bone_labels),
        bone_parents=np.asarray(model.bone_parents, dtype=np.int64),
    )


def _rest_model(model, phenotype_kwargs):
    """anny's rest-pose outputs for a dict of (b,) phenotype tensors.

    Goes through the blend-shape coefficients and ``get_rest_model`` (3x faster than the
    full forward pass, which also skins a pose), falling back to the forward pass on an
    anny whose internals differ; both give the same rest vertices and bone heads.
    """
    try:
        parameters = model.get_tensor_inputs(None, phenotype_kwargs, None, None)[1:]
        coefficients = model._get_phenotype_blendshape_coefficients(*parameters)
        return model.get_rest_model(coefficients)
    except (AttributeError, TypeError):
        return model(phenotype_kwargs=phenotype_kwargs)
