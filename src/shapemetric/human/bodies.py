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
FORMAT_VERSION = 1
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
    "vertices",
    "faces",
    "phenotypes",
    "phenotype_labels",
    "morphological_age",
    "provenance",
)
_BONES = ("bone_heads", "bone_labels", "bone_parents")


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
    """Write ``bodies`` as an uncompressed ``.npz`` file, atomically (temporary file, rename).

    The file holds ``kind`` and ``format_version`` so that `load_bodies` can reject others.
    """
    _check(bodies, str(path))
    arrays = dict(
        kind=np.array(FORMAT_KIND),
        format_version=np.array(FORMAT_VERSION),
        vertices=bodies.vertices,
        faces=bodies.faces.astype(np.int32),
        phenotypes=bodies.phenotypes,
        phenotype_labels=np.array(bodies.phenotype_labels, dtype=str),
        morphological_age=bodies.morphological_age,
        provenance=np.array(json.dumps(bodies.provenance, sort_keys=True)),
    )
    if bodies.bone_heads is not None:
        arrays.update(
            bone_heads=bodies.bone_heads,
            bone_labels=np.array(bodies.bone_labels, dtype=str),
            bone_parents=bodies.bone_parents,
        )
    try:
        with atomic_path(path) as temporary, open(temporary, "wb") as fh:
            np.savez(fh, **arrays)
    except FileNotFoundError as exc:
        raise InvalidInputError(str(exc).splitlines()[0]) from None


def load_bodies(
    path: str | os.PathLike[str],
    faces: np.ndarray | None = None,
    n_vertices: int | None = None,
) -> BodySet:
    """Read a body file written by `save_bodies`, checking it thoroughly.

    ``faces`` ((F, 3) ints) and ``n_vertices``, when given, are the topology a model expects;
    a file on another topology is rejected.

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
    if version != FORMAT_VERSION:
        raise InvalidInputError(
            f"{path}: body file format version {version}; this shapemetric reads "
            f"version {FORMAT_VERSION}"
        )
    missing = [k for k in _REQUIRED if k not in arrays]
    present_bones = [k for k in _BONES if k in arrays]
    if present_bones and len(present_bones) != len(_BONES):
        missing += [k for k in _BONES if k not in arrays]
    if missing:
        raise InvalidInputError(f"{path}: body file lacks {', '.join(missing)}")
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
