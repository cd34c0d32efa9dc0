"""What the verbs share: the parser, error reporting, output checks, common options."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130

#: the one overwrite rule of every verb, said in its help
FILE_RULE = "Existing output files are overwritten."
OVERWRITE_RULE = (
    "Existing output files are overwritten; a non-empty output folder is refused unless --force."
)
TRAIN_RULE = "The model folder must be new or empty, unless --resume continues the model in it."


class HelpFormatter(argparse.HelpFormatter):
    """Adds ``(default: ...)`` to every option that has a default worth showing (not None, not
    an off switch), so that defaults are written once, in the code."""

    def _get_help_string(self, action) -> str:
        text = action.help or ""
        if (
            "%(default)" in text
            or not action.option_strings
            or any(action.default is v for v in (None, False, argparse.SUPPRESS))
        ):
            return text
        return f"{text} (default: %(default)s)"


class Parser(argparse.ArgumentParser):
    """argparse that reports a usage error in one line, exit status 2, and shows every
    option's default in its help."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def run_verb(args) -> int:
    """Run the parsed verb; report failures in one line and return the exit status."""
    from shapemetric.errors import InvalidInputError

    try:
        return args.run(args)
    except BrokenPipeError:  # e.g. piped into `head` or `true`: end quietly
        _silence_stdout()
        return 0
    except (InvalidInputError, ImportError) as exc:
        print(f"shapemetric: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # unwritable output, full disk, permission denied
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"shapemetric: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("shapemetric: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's last flush finds no closed pipe."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def emit(text: str) -> None:
    """Print a result line to stdout (a closed pipe ends the run quietly)."""
    print(text, flush=True)


def note(args, text: str) -> None:
    """A human-readable summary on stderr, unless ``--quiet`` or ``--json``."""
    if not (getattr(args, "quiet", False) or getattr(args, "json", False)):
        print(text, file=sys.stderr)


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


def progress(args) -> bool:
    """Whether to show progress: not with --quiet or --json."""
    return not (getattr(args, "quiet", False) or getattr(args, "json", False))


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


def output(path: str | None, suffix: str, option: str, inputs: list[Path]) -> Path | None:
    """The checked output file of ``option``: right suffix, existing writable folder, not an
    input. An existing file is overwritten."""
    from shapemetric.errors import InvalidInputError

    if path is None:
        return None
    out = Path(path)
    folder = out.parent if str(out.parent) else Path(".")
    if out.suffix.lower() != suffix:
        raise InvalidInputError(f"{option} {out}: the file name should end in {suffix}")
    if not folder.is_dir():
        raise InvalidInputError(f"{option} {out}: the folder {out.parent} does not exist")
    if out.exists() and not out.is_file():
        raise InvalidInputError(f"{option} {out}: exists and is not a file")
    if not os.access(folder, os.W_OK):
        raise InvalidInputError(f"{option} {out}: the folder {folder} is not writable")
    if any(out.resolve() == p.resolve() for p in inputs):
        raise InvalidInputError(f"{option} {out}: refusing to overwrite the input")
    _check_writable(folder, f"{option} {out}")
    return out


def out_folder(
    path: str, option: str = "--out", force: bool = False, hint: str = "--force"
) -> Path:
    """The checked output folder of ``option``: new or empty (any folder with ``force``), with
    an existing parent; ``hint`` names the option that allows a non-empty one."""
    from shapemetric.errors import InvalidInputError

    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"{option} {out}: exists and is not a folder")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise InvalidInputError(f"{option} {out}: the folder {out.parent} does not exist")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise InvalidInputError(f"{option} {out}: exists and is not empty (use {hint})")
    _check_writable(out if out.is_dir() else parent, f"{option} {out}")
    return out


def _check_writable(folder: Path, what: str) -> None:
    """Fail now, before any work, when nothing can be created in ``folder`` (a probe, since
    permission bits say nothing for root or for special file systems)."""
    import tempfile

    from shapemetric.errors import InvalidInputError

    try:
        Path(tempfile.mkdtemp(prefix=".shapemetric-probe-", dir=folder)).rmdir()
    except OSError as exc:
        raise InvalidInputError(f"{what}: cannot write there ({exc.strerror or exc})") from None


def check_dimension(m: int, path, n_vertices: int) -> None:
    """``--m`` eigenvectors need m + 2 vertices: say so in the option's name."""
    from shapemetric.errors import InvalidInputError

    if m + 2 > n_vertices:
        raise InvalidInputError(
            f"--m {m}: {path} has {n_vertices} vertices, too few for {m} eigenvectors "
            f"(--m is at most {max(n_vertices - 2, 0)} here)"
        )


def check_renderer(picture: Path | None) -> None:
    """Fail at once, before any work, when a picture is asked for and pyvista is missing."""
    if picture is not None:
        from shapemetric.viz.render import _import_pyvista

        _import_pyvista()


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


def learned_model(methods, folder, up: str | None = None):
    """The model that method 'learned' needs (None when no method asks for one), reading
    shapes as ``up``-up (None: the model's recorded up axis)."""
    from shapemetric.errors import InvalidInputError

    names = [methods] if isinstance(methods, str) else list(methods)
    if "learned" not in names:
        if folder is not None:
            raise InvalidInputError("--model is used by method 'learned' only")
        if up is not None:
            raise InvalidInputError("--up is used by method 'learned' only")
        return None
    try:
        import torch  # noqa: F401  (the store imports it only when a model is loaded)

        from shapemetric.learned.store import WEIGHTS, load_model
    except ImportError:
        raise InvalidInputError(
            "method 'learned' needs torch: pip install 'shapemetric[torch]'"
        ) from None
    found = Path(model_folder(folder, "learned", "--model")).resolve()
    weights = found / WEIGHTS
    key = (str(found), weights.stat().st_mtime_ns if weights.is_file() else None)
    if key not in _LOADED:  # a batch worker reads each model once, not once per input
        _LOADED.clear()
        _LOADED[key] = load_model(found)
    return _LOADED[key].with_up(up)


#: the last learned model read, by (folder, weights' modification time)
_LOADED: dict = {}


def model_folder(given: str | None, job: str, option: str) -> Path:
    """The folder or file a model option names: the user's path, or the bundled model of
    ``job`` when the option is not given or says ``default``."""
    from shapemetric import models
    from shapemetric.errors import InvalidInputError

    if given is not None and given != models.DEFAULT_NAME:
        return Path(given)
    name = models.DEFAULTS[job]
    if name not in {c.name for c in models.cards()}:
        raise InvalidInputError(
            f"no {name} model is bundled with this installation, so this needs {option} PATH"
        )
    return models.bundled(name)


def face_prior(given: str | None):
    """The face prior of --prior, or the bundled one."""
    from shapemetric.face.prior import FacePrior

    path = model_folder(given, "face", "--prior")
    if path.is_dir() and (path / "prior.npz").is_file():  # a model folder (bundled, exported)
        path = path / "prior.npz"
    return FacePrior.load(path)


def add_method_options(p) -> None:
    """Saliency method and its settings (saliency, features); defaults from the library."""
    from shapemetric.saliency.methods import METHODS
    from shapemetric.saliency.sparse_metric import SaliencyParameters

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
    p.add_argument("--grid", type=int, default=d.grid, help="distance-field resolution")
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
    from shapemetric.saliency.sparse_metric import SaliencyParameters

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


def checked_methods(names) -> list[str]:
    from shapemetric.saliency.methods import check_method

    return [check_method(name) for name in names]


def add_matching_options(p) -> None:
    """Embedding size and learned-metric options (match, evaluate matching)."""
    from shapemetric.learned.embedding import ALONE_THETA, LEARNED_THETA
    from shapemetric.matching.embedding import DEFAULT_DIMENSION
    from shapemetric.matching.joint import DEFAULT_WEIGHT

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
    add_up(p)
    add_memory_limit(p, "a learned embedding (its dense metric grows with the vertices squared)")


def theta(args, alone: bool) -> float:
    """--theta, or the default theta for learned embeddings used alone or beside others."""
    from shapemetric.learned.embedding import ALONE_THETA, LEARNED_THETA

    if args.theta is not None:
        return args.theta
    return ALONE_THETA if alone else LEARNED_THETA


def learned_embedder(args):
    """(shape, alone) -> the learned metric's Embedding at ``theta(args, alone)`` (computed
    once per shape and theta), after checking the options; None without --model."""
    from shapemetric.errors import InvalidInputError

    if args.theta is not None and not 0.0 <= args.theta <= 1.0:
        raise InvalidInputError(f"--theta should lie in [0, 1], is {args.theta}")
    if not 0.0 <= args.weight < float("inf"):
        raise InvalidInputError(f"--weight should be a number >= 0, is {args.weight}")
    if args.model is None:
        from shapemetric.matching.joint import DEFAULT_WEIGHT

        for given, option in (
            (args.learned_only, "--learned-only"),
            (args.theta is not None, "--theta"),
            (args.weight != DEFAULT_WEIGHT, "--weight"),
            (getattr(args, "up", None) is not None, "--up"),
            (getattr(args, "memory_limit", None) is not None, "--memory-limit"),
        ):
            if given:
                raise InvalidInputError(f"{option} needs --model (the learned embeddings)")
        return None
    from shapemetric.learned.embedding import learned_embedding

    model = learned_model("learned", args.model, getattr(args, "up", None))  # 'default': bundled
    computed = {}

    def embed(shape, alone: bool):
        value = theta(args, alone)
        key = (shape.vertices.tobytes(), shape.faces.tobytes(), value)
        if key not in computed:
            computed[key] = learned_embedding(
                shape,
                model,
                theta=value,
                m=args.m,
                memory_limit=getattr(args, "memory_limit", None),
            )
        return computed[key]

    return embed


# ------------------------------------------------------------------ many inputs (batch)

#: the batch contract, said in the help of every verb that takes many inputs
BATCH_RULE = (
    "Many inputs: give a folder (searched recursively), a glob or a .txt list of files, and "
    "-o OUT_DIR; outputs mirror the inputs' relative paths, OUT_DIR/results.csv has a row per "
    "input, a rerun skips inputs done with the same content and settings (--force redoes "
    "them), and the exit status is 2 when any failed."
)


def add_batch_options(p, force: bool = True) -> None:
    """--workers, --scheduler, --send-bytes (and --force) of a verb that takes many inputs."""
    g = p.add_argument_group("many inputs")
    g.add_argument(
        "--workers",
        type=positive,
        default=None,
        help="local worker processes, each running one input at a time on one thread "
        "(default: the number of cores; 1 runs in this process)",
    )
    g.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the inputs on a Dask cluster, e.g. tcp://HOST:8786 (pip install "
        "'shapemetric[cluster]' on every machine); workers read and write the paths",
    )
    g.add_argument(
        "--send-bytes",
        action="store_true",
        help="send each input's bytes with its task and the outputs' bytes back, for cluster "
        "workers that cannot see these paths",
    )
    if force:
        g.add_argument(
            "--force",
            action="store_true",
            help="redo inputs an earlier run into OUT_DIR finished, and write into a non-empty "
            "folder that no batch run made",
        )


def batch_out_folder(path: str | None, force: bool) -> Path:
    """The checked output folder of a batch run: new, empty, one an earlier batch run wrote
    (it is resumed), or any folder with ``force``."""
    from shapemetric.batch.record import is_batch_folder
    from shapemetric.errors import InvalidInputError

    if path is None:
        raise InvalidInputError("many inputs need -o OUT_DIR, the output folder")
    out = Path(path)
    resumable = out.is_dir() and is_batch_folder(out)
    return out_folder(path, "-o", force=force or resumable)


def batch_inputs(spec: str, suffixes: tuple[str, ...], what: str, out: Path):
    """The inputs of ``spec`` (a folder, glob or list), checked against the output folder."""
    from shapemetric.batch.inputs import check_out_folder, collect_inputs

    inputs = collect_inputs(spec, suffixes, what)
    check_out_folder(out, inputs, spec)
    return inputs


def check_unique_outputs(tasks) -> None:
    """Two inputs that would write the same output file are refused before any work."""
    from shapemetric.errors import InvalidInputError

    seen: dict[str, str] = {}
    for task in tasks:
        for path in task.outputs.values():
            if path in seen:
                raise InvalidInputError(f"{seen[path]} and {task.key} would both write {path}")
            seen[path] = task.key


def run_many(args, tasks, job, unit: str) -> int:
    """Run a verb's tasks as a batch; summary on stderr, failures listed, exit 2 if any."""
    from shapemetric.batch.execute import default_workers
    from shapemetric.batch.run import plural, run_batch

    check_unique_outputs(tasks)
    if getattr(args, "send_bytes", False) and not getattr(args, "scheduler", None):
        note(args, "--send-bytes without --scheduler: local workers read the paths anyway")
    report = run_batch(
        tasks,
        job,
        args.output,
        workers=getattr(args, "workers", None) or default_workers(),
        scheduler=getattr(args, "scheduler", None),
        send_bytes=bool(getattr(args, "send_bytes", False) and getattr(args, "scheduler", None)),
        force=getattr(args, "force", False),
        progress=progress(args),
        unit=unit,
    )
    counts = report.counts
    done = counts["done"]
    rate = 60.0 * done / report.seconds if report.seconds > 0 else 0.0
    if args.json:
        import json

        emit(
            json.dumps(
                {
                    "results": str(report.results),
                    "inputs": len(tasks),
                    **counts,
                    "interrupted": report.interrupted,
                    "seconds": round(report.seconds, 3),
                    "failures": [{"input": r["input"], "error": r["error"]} for r in report.failed],
                }
            )
        )
    note(
        args,
        f"{done} done, {counts['skipped']} skipped, {counts['failed']} failed of {len(tasks)} "
        f"{plural(unit)} in {report.seconds:.1f} s ({rate:.1f} {plural(unit)}/min); "
        f"{report.results}",
    )
    for row in report.failed:
        print(f"shapemetric: failed: {row['input']}: {row['error']}", file=sys.stderr)
    if report.interrupted:
        print("shapemetric: interrupted; finished work kept (rerun to resume)", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_BAD_INPUT if report.failed else 0


def warn(args, warnings) -> None:
    """One ``shapemetric: warning:`` line per warning on stderr, unless ``--quiet``."""
    if not getattr(args, "quiet", False):
        for text in warnings:
            print(f"shapemetric: warning: {text}", file=sys.stderr)
