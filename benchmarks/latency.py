"""Latency on small inputs: each quick-start command, whole process, against the floor.

Run from the repository root (``make latency``)::

    python benchmarks/latency.py [--repeats 5] [--page-only]

Each command of the README's quick start runs on its bundled input as a user runs it (a new
process, start-up, imports and loading included), ``--repeats`` times, one after the other;
the page gives the median. Beside each, in the same run, its floor: the cost of merely reading
the same input from Python (start Python, import numpy and trimesh, load the mesh; for the
photo, numpy and Pillow, decode it; for the human and learned jobs also ``import torch``). The
ratio of the two is what a user waits for beyond reading the input.

Where the time goes: each command once more under ``_bench/breakdown.py``, which clocks its
imports, its loading of inputs and models, numba's compilation and the rest (work), each
exclusive of the others; start-up and exit is that run's wall time less the time inside the
command.

The first run after a fresh install: the project's wheel is built (``pip wheel``) and
installed into a new virtual environment whose dependencies are those of the development
environment (a path file, so that nothing is downloaded), then each command
runs there once (an empty numba cache and an empty ``SHAPEMETRIC_CACHE``, bytecode compiled by
pip as on any install; other caches outside the environment, such as warp's kernels for the
human job, stay as they are) and then
``--repeats`` times more; the page gives the first run over the median of the others.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from _bench import machine, pages, runs

REPO = Path(__file__).resolve().parent.parent
PAGE = pages.PAGES["latency"]
DATA = REPO / "src" / "shapemetric" / "data"
BUNNY = DATA / "bunny.ply"
ASTRONAUT = DATA / "astronaut.jpg"
#: the floors: the cost of reading each kind of input from Python
FLOORS = {
    "mesh": f"import numpy, trimesh; trimesh.load({str(BUNNY)!r}, process=False)",
    "mesh + torch": (f"import numpy, trimesh, torch; trimesh.load({str(BUNNY)!r}, process=False)"),
    "photo": f"import numpy; from PIL import Image; numpy.asarray(Image.open({str(ASTRONAUT)!r}))",
    "torch": "import numpy, torch",
}


def _commands(folder: Path) -> list[tuple[str, list[str], str]]:
    """(name, shapemetric arguments, floor) of each quick-start command."""
    bent = folder / "bent.ply"
    return [
        ("saliency bunny", ["saliency", str(BUNNY), "-o", str(folder / "s.ply")], "mesh"),
        ("features bunny", ["features", str(BUNNY), "-o", str(folder / "p.json")], "mesh"),
        (
            "learned saliency bunny",
            ["saliency", str(BUNNY), "--method", "learned", "-o", str(folder / "l.ply")],
            "mesh + torch",
        ),
        (
            "match bunny, bent copy",
            ["match", str(BUNNY), str(bent), "-o", str(folder / "m.txt")],
            "mesh",
        ),
        ("beautify astronaut", ["beautify", str(ASTRONAUT), "-o", str(folder / "a.jpg")], "photo"),
        (
            "human sample --n 8",
            ["human", "sample", "--n", "8", "-o", str(folder / "h"), "--force"],
            "torch",
        ),
    ]


def _bent_copy(path: Path) -> None:
    """The bunny bent about its vertical axis and its vertices shuffled (seeded)."""
    import trimesh

    mesh = trimesh.load(BUNNY, process=False)
    v = np.asarray(mesh.vertices, dtype=np.float64)
    angle = 0.6 * (v[:, 1] - v[:, 1].min()) / np.ptp(v[:, 1])
    bent = v.copy()
    bent[:, 0] = v[:, 0] * np.cos(angle) - v[:, 2] * np.sin(angle)
    bent[:, 2] = v[:, 0] * np.sin(angle) + v[:, 2] * np.cos(angle)
    order = np.random.default_rng(0).permutation(len(v))
    inverse = np.argsort(order)
    trimesh.Trimesh(bent[order], inverse[np.asarray(mesh.faces)], process=False).export(path)


def _seconds(argv: list[str], env: dict | None = None) -> float:
    return runs.timed(argv, env)[0]


def _breakdown(arguments: list[str], folder: Path) -> dict:
    """Seconds of start-up and exit, imports, loading, compilation and work of one run."""
    out = folder / "breakdown.json"
    script = Path(__file__).resolve().parent / "_bench" / "breakdown.py"
    wall = _seconds([sys.executable, str(script), str(out), *arguments, "--quiet"])
    record = json.loads(out.read_text())
    record["start-up and exit"] = round(wall - record["total"], 4)
    record["wall"] = round(wall, 4)
    return record


def _fresh_install(folder: Path) -> Path:
    """The python of a new virtual environment holding the project's wheel, its
    dependencies taken from this environment (a path file; nothing is downloaded)."""
    wheels = folder / "wheels"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(wheels),
            str(REPO),
        ],
        check=True,
        capture_output=True,
    )
    venv = folder / "fresh"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    site = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    Path(site, "_development_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    wheel = next(wheels.glob("shapemetric-*.whl"))
    if not any("mesh/_field." in n for n in zipfile.ZipFile(wheel).namelist()):
        raise SystemExit("the wheel holds no compiled distance field: is a C compiler missing?")
    subprocess.run(
        [str(python), "-m", "pip", "install", "--quiet", "--no-deps", "--no-index", str(wheel)],
        check=True,
        capture_output=True,
    )
    return python


#: the parts of a command's time, in the order of the breakdown's table
PARTS = ("start-up and exit", "imports", "loading", "compilation", "work")


def markdown(report: dict) -> str:
    """The page's body from the report (``templates/latency.md.j2``)."""
    return pages.render_template("latency", report=report, parts=PARTS)


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--repeats", type=int, default=5, help="runs of each command (5)")
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    import platform

    record = pages.provenance(PAGE, argv)
    load_start = machine.load_average()
    shapemetric = [sys.executable, "-m", "shapemetric"]
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        _bent_copy(folder / "bent.ply")
        commands = _commands(folder)
        floors = {name: [] for name in FLOORS}
        times = {name: [] for name, _, _ in commands}
        for _ in range(args.repeats):  # interleaved, so that both see the same machine
            for name, code in FLOORS.items():
                floors[name].append(_seconds([sys.executable, "-c", code]))
            for name, arguments, _ in commands:
                times[name].append(_seconds([*shapemetric, *arguments, "--quiet"]))
        breakdowns = {name: _breakdown(arguments, folder) for name, arguments, _ in commands}
        python = _fresh_install(folder)
        fresh = {}
        for name, arguments, _ in commands:
            run = [str(python), "-m", "shapemetric", *arguments, "--quiet"]
            # shapemetric's own cache (the sphere rules) as empty as a new machine's
            env = {**os.environ, "SHAPEMETRIC_CACHE": str(folder / f"cache-{len(fresh)}")}
            first = _seconds(run, env)
            warm = statistics.median(_seconds(run, env) for _ in range(args.repeats))
            fresh[name] = {"first": first, "warm": warm, "ratio": first / warm}
    floor = {name: statistics.median(values) for name, values in floors.items()}
    rows = []
    for name, _, kind in commands:
        seconds = statistics.median(times[name])
        rows.append(
            {
                "command": name,
                "seconds": seconds,
                "all": times[name],
                "floor": kind,
                "ratio": seconds / floor[kind],
                "breakdown": breakdowns[name],
                "fresh_install": fresh[name],
            }
        )
    report = {
        "provenance": record,
        "platform": f"{platform.platform()}; Python {platform.python_version()}",
        "repeats": args.repeats,
        "floors": floor,
        "floor_runs": floors,
        "rows": rows,
        "load_start": load_start,
        "load_end": machine.load_average(),
    }
    pages.write(PAGE, report, markdown(report), args.results)
    print(markdown(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
