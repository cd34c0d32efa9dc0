"""The options verbs share, and their checks: numbers, data sets, saliency methods, the
learned metric and matching settings. Each adds or checks options only; the library decides."""

from __future__ import annotations

import argparse
from pathlib import Path


def float_list(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None
    if not values:
        raise argparse.ArgumentTypeError("expected at least one number")
    return values


def name_list(text: str) -> tuple[str, ...]:
    names = tuple(part.strip() for part in text.split(",") if part.strip())
    if not names:
        raise argparse.ArgumentTypeError("expected at least one name")
    return names


def positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {value}")
    return value


def non_negative(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def megabytes(text: str) -> float:
    """A memory size in megabytes, > 0 (--memory-limit)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of megabytes, got {text!r}") from None
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a number of megabytes > 0, got {text}")
    return value


def add_memory_limit(p, work: str) -> None:
    """--memory-limit MB: ``work`` (the learned steps) that would need more is refused."""
    p.add_argument(
        "--memory-limit",
        type=megabytes,
        metavar="MB",
        default=None,
        help=f"megabytes this command may hold in memory: {work} that would need more is "
        "refused before it starts, in one line (default: no limit)",
    )


def check_memory_option(args, uses: bool, needs: str) -> None:
    """--memory-limit given where nothing it bounds runs: one line naming what it needs."""
    from shapemetric.errors import InvalidInputError

    if getattr(args, "memory_limit", None) is not None and not uses:
        raise InvalidInputError(
            f"--memory-limit bounds the learned metric's work; it needs {needs}"
        )


def add_quiet(p) -> None:
    p.add_argument("--quiet", action="store_true", help="no progress and no summary on stderr")


def add_json(p) -> None:
    p.add_argument(
        "--json", action="store_true", help="print one JSON object to stdout (and no progress)"
    )


def add_force(p, what: str = "the output folder") -> None:
    """``--force``: write into a non-empty output folder."""
    action = "write into " + what
    p.add_argument(
        "--force",
        action="store_true",
        help=f"{action} even when it is not empty (files are always overwritten)",
    )


def add_out_folder(p, what: str, flags=("-o", "--out")) -> None:
    """The output folder option, which must be new or empty unless ``--force``."""
    p.add_argument(
        *flags, required=True, help=f"{what} (created if missing; new or empty unless --force)"
    )


#: data set name -> what it holds; every verb names a data set as ``--dataset NAME DIR``
DATASETS = {
    "vr-gaze": "saliency: VR gaze fixations on meshes (the folder holding the .npz files)",
    "faust": "matching: FAUST in the BCICP layout (the folder holding vtx_5k/)",
}


def add_dataset(p, kinds: tuple[str, ...], repeat: bool = False, required: bool = True) -> None:
    names = ", ".join(f"{k} ({DATASETS[k]})" for k in kinds)
    p.add_argument(
        "--dataset",
        nargs=2,
        metavar=("NAME", "DIR"),
        action="append" if repeat else "store",
        required=required,
        help=f"data set and its folder: {names}" + ("; repeat for several" if repeat else ""),
    )


def datasets(given, kinds: tuple[str, ...]) -> dict[str, Path]:
    """``--dataset`` values -> {name: folder}, checked: known names, existing folders."""
    from shapemetric.errors import InvalidInputError

    pairs = [given] if given and isinstance(given[0], str) else list(given or [])
    found: dict[str, Path] = {}
    for name, folder in pairs:
        if name not in kinds:
            raise InvalidInputError(
                f"--dataset {name}: unknown dataset; choose from {', '.join(kinds)}"
            )
        if name in found:
            raise InvalidInputError(f"--dataset {name}: given twice")
        path = Path(folder)
        if not path.is_dir():
            raise InvalidInputError(f"--dataset {name} {folder}: no such folder")
        found[name] = path
    return found


def up_axis(text: str) -> str:
    """--up: a signed input axis or 'auto' (``learned.up``, numpy only)."""
    from shapemetric.errors import InvalidInputError
    from shapemetric.learned.up import check_up

    try:
        return check_up(text)
    except InvalidInputError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def add_up(p) -> None:
    """--up of the commands that use the learned metric."""
    from shapemetric.learned.up import AUTO, AXES

    p.add_argument(
        "--up",
        type=up_axis,
        default=None,
        help=f"the input's up axis for the learned metric's height, normal and visibility "
        f"inputs: {', '.join(AXES)}, or {AUTO} (a guess from the shape's base, right for about "
        "half the training shapes); default: the model's recorded one, y (the gaze and FAUST "
        "data's) for the bundled model",
    )


def add_method_options(p) -> None:
    """Saliency method and its settings (saliency, features); defaults from the library."""
    from shapemetric.saliency.parameters import METHODS, SaliencyParameters

    d = SaliencyParameters()
    p.add_argument(
        "--method",
        choices=tuple(METHODS),
        default="ours",
        help="saliency method: " + "; ".join(f"{k}: {v}" for k, v in METHODS.items()),
    )
    p.add_argument(
        "--model",
        help="model folder of method 'learned' (shapemetric learn train); the bundled "
        "learned-metric when not given",
    )
    p.add_argument(
        "--samples",
        type=int,
        default=None,
        help=f"surface samples N of 'ours' (default: {d.n_samples}); for 'learned', the points of "
        "each draw its metric is built on (default: the model's)",
    )
    p.add_argument("--seed", type=non_negative, default=d.seed, help="random seed")
    p.add_argument(
        "--sparsity", type=float, default=d.sparsity, help="mu, the fraction of salient samples"
    )
    p.add_argument(
        "--scales",
        type=float_list,
        default=",".join(f"{s:g}" for s in d.scales),
        help="region radii, normalised units, comma-separated",
    )
    p.add_argument("--sigma", type=float, default=d.sigma, help="vertex interpolation width")
    p.add_argument(
        "--grid",
        type=int,
        default=d.grid,
        help="distance-field voxels along the longest side (default: chosen from the mesh, "
        "at most 256)",
    )
    add_up(p)
    add_memory_limit(p, "method 'learned' on draws of --samples points")
    p.add_argument(
        "--continuation",
        type=float,
        default=0.0,
        help="support shrink factor in (0, 1) for the truncated power method; 0 truncates at "
        "once as the thesis does",
    )


#: SaliencyParameters fields -> the options that set them, for messages
_SALIENCY_OPTIONS = {
    "n_samples": "--samples",
    "sparsity": "--sparsity",
    "scales": "--scales",
    "sigma": "--sigma",
    "grid": "--grid",
    "continuation": "--continuation",
    "seed": "--seed",
}


def saliency_parameters(args):
    """SaliencyParameters of the method options. The library checks the values; its message
    is given back naming the option (``_SALIENCY_OPTIONS``)."""
    from shapemetric.errors import InvalidInputError
    from shapemetric.saliency.parameters import SaliencyParameters

    scales = args.scales if isinstance(args.scales, tuple) else float_list(args.scales)
    if not (args.continuation == 0 or 0 < args.continuation < 1):  # 0 is the library's None
        raise InvalidInputError(
            f"--continuation should be 0 or lie in (0, 1), is {args.continuation}"
        )
    overrides = {} if args.samples is None else {"n_samples": args.samples}
    try:
        return SaliencyParameters(
            seed=args.seed,
            sparsity=args.sparsity,
            sigma=args.sigma,
            grid=args.grid,
            continuation=args.continuation or None,
            scales=scales,
            **overrides,
        )
    except InvalidInputError as error:
        message = str(error)
        for field, option in _SALIENCY_OPTIONS.items():
            if message.startswith(field + " "):
                message = option + message[len(field) :]
                break
        raise InvalidInputError(message) from None


def learned_for(methods, model: str | None, up: str | None = None):
    """The learned metric that method 'learned' among ``methods`` reads (``--model``, the
    bundled one by default), reading shapes as ``up``-up; None when no method asks for one."""
    from shapemetric.errors import InvalidInputError

    names = [methods] if isinstance(methods, str) else list(methods)
    if "learned" not in names:
        if model is not None:
            raise InvalidInputError("--model is used by method 'learned' only")
        if up is not None:
            raise InvalidInputError("--up is used by method 'learned' only")
        return None
    from shapemetric.cli._common import resolve_model
    from shapemetric.learned import load_model

    return load_model(resolve_model(model, "learned"), up)


def checked_methods(names) -> list[str]:
    from shapemetric.saliency.parameters import check_method

    return [check_method(name) for name in names]


def add_matching_options(p) -> None:
    """Embedding size and learned-metric options (match, evaluate matching)."""
    from shapemetric.matching.settings import (
        ALONE_THETA,
        DEFAULT_DIMENSION,
        DEFAULT_WEIGHT,
        LEARNED_THETA,
    )

    p.add_argument(
        "--m", type=positive, default=DEFAULT_DIMENSION, help="embedding size (as thesis §4.4.5)"
    )
    p.add_argument(
        "--model",
        help="learned-metric model folder (shapemetric learn train), or 'default' for the "
        "bundled one; without it the embeddings are spectral only",
    )
    p.add_argument(
        "--theta",
        type=float,
        default=None,
        help="weight of the learned affinity in A = (1-theta) C + theta S (default: "
        f"{LEARNED_THETA:g} beside the spectral embeddings, {ALONE_THETA:g} alone: each the "
        "best on FAUST training people; the thesis uses 0.1)",
    )
    p.add_argument(
        "--weight",
        type=float,
        default=DEFAULT_WEIGHT,
        help="weight of the learned embeddings beside the spectral ones (chosen on FAUST "
        "training people)",
    )
    p.add_argument(
        "--learned-only",
        action="store_true",
        help="match with the learned embeddings alone, without the spectral ones "
        "(evaluate matching: no spectral + learned row)",
    )
    p.add_argument(
        "--intrinsic",
        action="store_true",
        help="ignore the surfaces' orientation: a bilaterally symmetric shape may then be "
        "matched to its mirror image",
    )
    p.add_argument(
        "--descriptors",
        choices=("learned", "wks"),
        default="learned",
        help="point descriptors: the bundled network learned on FAUST's training people "
        "(default; tells a body's front from its back), or the wave kernel signature alone",
    )
    add_up(p)
    add_memory_limit(p, "a learned embedding (its dense metric grows with the vertices squared)")


def match_settings(args) -> dict:
    """The settings of the matching options (match, evaluate matching), checked, as plain
    values (they travel to batch workers): the learned model as a resolved folder, or None."""
    from shapemetric.cli._common import resolve_model
    from shapemetric.errors import InvalidInputError
    from shapemetric.matching.settings import DEFAULT_WEIGHT

    if args.theta is not None and not 0.0 <= args.theta <= 1.0:
        raise InvalidInputError(f"--theta should lie in [0, 1], is {args.theta}")
    if not 0.0 <= args.weight < float("inf"):
        raise InvalidInputError(f"--weight should be a number >= 0, is {args.weight}")
    model = None
    if args.model is None:
        for given, option in (
            (args.learned_only, "--learned-only"),
            (args.theta is not None, "--theta"),
            (args.weight != DEFAULT_WEIGHT, "--weight"),
            (args.up is not None, "--up"),
            (args.memory_limit is not None, "--memory-limit"),
        ):
            if given:
                raise InvalidInputError(f"{option} needs --model (the learned embeddings)")
    else:
        from shapemetric.learned import load_model

        folder = resolve_model(args.model, "learned")
        load_model(folder, args.up)  # a wrong model fails now, before any work
        model = str(folder.resolve())
    return {
        "m": args.m,
        "model": model,
        "theta": args.theta,
        "weight": args.weight,
        "learned_only": args.learned_only,
        "intrinsic": args.intrinsic,
        "descriptors": args.descriptors,
        "up": args.up,
        "memory_limit": args.memory_limit,
    }


def vertex_values(path: Path, n_vertices: int, option: str, non_negative: bool = False):
    """(n_vertices,) float64 the per-vertex map in the .npy file ``path`` given to ``option``
    (as `saliency --values` writes it), checked: the file exists, holds numbers, one a vertex,
    all finite (and >= 0 when ``non_negative``); else one line naming the option."""
    import numpy as np

    from shapemetric.errors import InvalidInputError

    if not path.is_file():
        raise InvalidInputError(f"{option} {path}: no such file")
    try:
        values = np.asarray(np.load(path, allow_pickle=False), dtype=np.float64).ravel()
    except Exception:
        raise InvalidInputError(f"{option} {path}: not a .npy array of numbers") from None
    if values.size != n_vertices:
        raise InvalidInputError(
            f"{option} {path}: {values.size} values but the mesh has {n_vertices} vertices"
        )
    if not np.all(np.isfinite(values)):
        raise InvalidInputError(f"{option} {path}: has NaN or inf values")
    if non_negative and values.min() < 0:
        raise InvalidInputError(
            f"{option} {path}: values should be >= 0, the least is {values.min():g}"
        )
    return values
