"""Where one command's time goes: imports, loading, compilation and work, measured.

Run as a script in a new process, the way a user runs the command::

    python benchmarks/_bench/breakdown.py OUT.json saliency bunny.ply -o s.ply

It wraps the functions that import modules, read inputs and models, and compile numba
kernels with clocks that count *exclusive* time (an import inside a load counts as import,
not as loading; each thread keeps its own clocks), runs ``shapemetric.cli.main`` on the
remaining arguments, and writes the seconds of each category to OUT.json, with ``work`` the
rest of the time inside the command. Start-up and exit (the interpreter and this script
before the command, shutdown after it) is the process' wall time less ``total``, which the
caller measures. "Compilation" counts numba's dispatcher, loading cached kernels included.
"""

from __future__ import annotations

import builtins
import functools
import importlib
import json
import sys
import threading
import time

#: category -> (module, attribute path) of the functions whose time it counts
WRAPPED = {
    "loading": [
        ("shapemetric.mesh.io", "load_shape"),
        ("shapemetric.face.image_io", "read_image"),
        ("shapemetric.face.landmarks", "load_detector"),
        ("shapemetric.face.prior", "load_prior"),
        ("shapemetric.learned.store", "read_model"),
        ("shapemetric.human.prior", "read_prior"),
    ],
    "compilation": [("numba.core.dispatcher", "Dispatcher._compile_for_args")],
}

seconds = {"imports": 0.0, "loading": 0.0, "compilation": 0.0}
_local = threading.local()  # per thread, its open clocks: [time spent in nested clocks] each


def _stack() -> list[list[float]]:
    if not hasattr(_local, "stack"):
        _local.stack = []
    return _local.stack


def _timed(category: str, function):
    @functools.wraps(function)
    def clocked(*args, **kwargs):
        stack = _stack()
        start = time.perf_counter()
        stack.append([0.0])
        try:
            return function(*args, **kwargs)
        finally:
            nested = stack.pop()[0]
            elapsed = time.perf_counter() - start
            seconds[category] += elapsed - nested
            if stack:
                stack[-1][0] += elapsed

    return clocked


def _wrap_when_imported(module_name: str, path: str, category: str) -> bool:
    module = sys.modules.get(module_name)
    if module is None:
        return False
    *owners, name = path.split(".")
    owner = module
    for part in owners:
        owner = getattr(owner, part)
    function = getattr(owner, name)
    if not getattr(function, "_clocked", False):
        clocked = _timed(category, function)
        clocked._clocked = True
        setattr(owner, name, clocked)
        # names already imported elsewhere with ``from module import name``
        for other in list(sys.modules.values()):
            if getattr(other, name, None) is function and other is not owner:
                setattr(other, name, clocked)
    return True


_pending = [(m, p, c) for c, items in WRAPPED.items() for m, p in items]


def _after_import() -> None:
    _pending[:] = [(m, p, c) for m, p, c in _pending if not _wrap_when_imported(m, p, c)]


def install() -> None:
    """Clock imports (``import`` statements and ``importlib.import_module``) and wrap the
    loaders and numba's compiler as soon as their modules are imported."""
    plain_import = builtins.__import__
    plain_import_module = importlib.import_module

    def counted(function):
        timed = _timed("imports", function)

        @functools.wraps(function)
        def importing(*args, **kwargs):
            try:
                return timed(*args, **kwargs)
            finally:
                if not _stack():
                    _after_import()

        return importing

    builtins.__import__ = counted(plain_import)
    importlib.import_module = counted(plain_import_module)


def main(argv: list[str]) -> int:
    out, command = argv[0], argv[1:]
    install()
    start = time.perf_counter()
    from shapemetric.cli import main as shapemetric

    _after_import()
    try:
        shapemetric(command)
    except SystemExit as exit:
        if exit.code:
            raise
    total = time.perf_counter() - start
    record = {key: round(value, 4) for key, value in seconds.items()}
    record["work"] = round(total - sum(seconds.values()), 4)
    record["total"] = round(total, 4)
    with open(out, "w") as handle:
        json.dump(record, handle)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
