"""The result pages under ``docs/results/``: which make target writes which file, and how.

Results are generated, not edited. Every file under ``docs/results/`` is an output of one
make target, declared here (``PAGES``): a markdown page, the JSON it is rendered from, and
the few pictures it shows (under ``docs/results/<page>/``). Everything else a benchmark
writes (raw outputs, per-run folders, model folders) goes to ``benchmarks/out/<page>/``,
which git ignores. ``tests/test_results_pages.py`` checks the tree against ``PAGES``.

Every page opens with its title and two lines: the command (the make target, and the command
line it ran) and the machine (``machine.describe``). The JSON also records the commit (``git
rev-parse --short HEAD`` when the run started, "+ local changes" when the tree was dirty) and
the date, which a reader's page leaves out. The scripts build their parser with ``parser``,
read it with ``parse`` (the options every page's script has, and ``--page-only``'s
re-render), call ``provenance`` when they start and ``write`` when they are done; ``write``
writes the JSON, then the page, each atomically. Each script's ``--page-only`` re-renders its
page from its JSON, as does (running each script so)::

    python benchmarks/pages.py render [PAGE ...]    # (make pages: all of them)
    python benchmarks/pages.py list                 # the declared outputs, by make target

A page's text is a template, ``templates/<page>.md.j2`` (Jinja2), not strings in its script:
the script's ``markdown(report)`` prepares what the page shows from the JSON (the numbers, the
rows, anything computed: rankings, medians, verdicts' comparisons) and passes it to
``render_template(name, **context)``; the template holds the prose and the tables' layout. The
renderer is strict (a name the template uses and the context lacks is an error, not an empty
string), keeps the text's newlines, and drops the line of a block tag that stands alone
(``{% for %}``, ``{% if %}``); ``{%- ... %}`` joins a tag to the line before it, and
``... +%}`` keeps the newline after it. Its filters,
beside Jinja's own: ``fmt`` (a format spec, ``{{ x|fmt(".3f") }}``, ``fmt(",.0f")``,
``fmt("+.1f")``), ``plural`` ("1 sweep", "2 sweeps"), ``yesno`` and ``code`` (each value in
backticks, joined); ``NOT_RECORDED`` is a global. Tables a library function already writes
(``shapemetric.human.evaluation.markdown_table``, ``shapemetric.evaluate``'s saliency reports)
are passed in as text.
"""

from __future__ import annotations

import argparse
import datetime
import functools
import json
import re
import shlex
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from shapemetric.files import atomic_path

from . import machine

REPO = Path(__file__).resolve().parents[2]
#: the pages' templates, one a page: ``<page>.md.j2`` (``render_template``)
TEMPLATES = Path(__file__).resolve().parent / "templates"
#: where the pages, their JSON and their pictures go
RESULTS = REPO / "docs" / "results"
#: where everything else goes (git-ignored)
OUT = REPO / "benchmarks" / "out"
#: what a header says for a field the run did not record
NOT_RECORDED = "not recorded"
#: the header's fields, in order; each is a line "- field: value" (the JSON's provenance also
#: has the commit and the date)
FIELDS = ("command", "machine")
#: outputs of the make targets: a run that rewrites them does not make the tree "dirty"
OUTPUT_FOLDERS = ("docs/results", "docs/images")


@dataclass(frozen=True)
class Page:
    """One result page: its make target, the script that writes it and its pictures.

    ``pictures`` are paths relative to the results folder, each under ``<name>/``.
    """

    name: str
    title: str
    target: str
    script: str
    pictures: tuple[str, ...] = ()

    def markdown_path(self, folder: Path = RESULTS) -> Path:
        return Path(folder) / f"{self.name}.md"

    def json_path(self, folder: Path = RESULTS) -> Path:
        return Path(folder) / f"{self.name}.json"

    def picture(self, name: str, folder: Path = RESULTS) -> Path:
        """The path of one of ``pictures`` (by its file name), its folder created."""
        (relative,) = [p for p in self.pictures if Path(p).name == name]
        path = Path(folder) / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    @property
    def out(self) -> Path:
        """This page's folder for everything else (raw outputs, models), git-ignored."""
        return OUT / self.name

    def out_for(self, folder: Path = RESULTS) -> Path:
        """``out``, or for a trial run into another results folder, ``folder/out/<name>``
        (so that a trial run leaves the real run's raw outputs alone)."""
        if Path(folder).resolve() == RESULTS.resolve():
            return self.out
        return Path(folder) / "out" / self.name

    def outputs(self) -> tuple[str, ...]:
        """The repository paths this page's make target writes under docs/results."""
        base = RESULTS.relative_to(REPO).as_posix()
        files = (f"{self.name}.md", f"{self.name}.json", *self.pictures)
        return tuple(f"{base}/{f}" for f in files)


#: page name -> Page: the one list of what the make targets write under docs/results
PAGES = {
    page.name: page
    for page in (
        Page(
            "saliency-timing",
            "Saliency timing (thesis Table 3.3)",
            "bench",
            "benchmarks/saliency_timing.py",
        ),
        Page(
            "face-quality",
            "Face beautification: does it look right?",
            "face-quality",
            "benchmarks/face_quality.py",
        ),
        Page(
            "face-timing",
            "Face beautification timing (thesis Table 5.1)",
            "bench",
            "benchmarks/face_timing.py",
        ),
        Page(
            "face-detection",
            "Face detection: photos as shot, turned and shrunk",
            "face-detection",
            "benchmarks/face_detection.py",
        ),
        Page(
            "batch-throughput",
            "Batch runs: meshes a minute on local workers and a Dask cluster",
            "batch-bench",
            "benchmarks/batch_throughput.py",
        ),
        Page(
            "app-load",
            "The browser app under load",
            "app-bench",
            "benchmarks/app_load.py",
        ),
        Page(
            "saliency-vr-gaze",
            "Saliency on human eye-tracking data (thesis §3.4)",
            "report",
            "benchmarks/saliency_vr_gaze.py",
            ("saliency-vr-gaze/auc_vs_blur.png", "saliency-vr-gaze/lorenz.png"),
        ),
        Page("human-priors", "Human priors", "human-report", "benchmarks/human_priors.py"),
        Page(
            "learned-metric",
            "The learned metric (thesis ch. 4)",
            "learned-report",
            "benchmarks/learned_metric.py",
        ),
        Page(
            "per-point-baseline",
            "A per-point gradient-boosting baseline on the learned metric's inputs",
            "learned-report",
            "benchmarks/per_point_baseline.py",
        ),
        Page(
            "learned-cv",
            "Cross-validation of learned saliency by shape",
            "learned-cv",
            "benchmarks/learned_cv.py",
        ),
        Page(
            "learned-smoothness",
            "How rough learned saliency is, against where people looked",
            "learned-smoothness",
            "benchmarks/learned_smoothness.py",
        ),
        Page(
            "learned-timing",
            "Learned metric inference time",
            "learned-bench",
            "benchmarks/learned_timing.py",
        ),
        Page(
            "learned-bounded",
            "Bounded learned inference beside chapter 3",
            "learned-bounded",
            "benchmarks/learned_bounded.py",
        ),
        Page(
            "learned-memory",
            "Memory of learned work: estimated against measured",
            "learned-bounded",
            "benchmarks/learned_memory.py",
        ),
        Page(
            "matching-faust",
            "Matching: the spectral baseline on FAUST",
            "learned-bench",
            "benchmarks/matching_faust.py",
            ("matching-faust/curves.png",),
        ),
        Page(
            "matching-peers",
            "Matching against pyFM on held-out FAUST people",
            "matching-peers",
            "benchmarks/matching_peers.py",
        ),
        Page(
            "latency",
            "Latency on small inputs: each quick-start command against the floor",
            "latency",
            "benchmarks/latency.py",
        ),
        Page(
            "matching-protocol",
            "Matching on FAUST_r's test protocol, beside pyFM and the published figures",
            "matching-report",
            "benchmarks/matching_report.py",
        ),
        Page(
            "matching-large",
            "Matching a large mesh",
            "matching-peers",
            "benchmarks/matching_large.py",
        ),
        Page(
            "matching-bodies",
            "Matching against pyFM on non-isometric, re-meshed anny bodies",
            "matching-peers",
            "benchmarks/matching_bodies.py",
        ),
        Page(
            "matching-warps",
            "Matching against pyFM on warped shapes that are not people",
            "matching-peers",
            "benchmarks/matching_warps.py",
        ),
        Page(
            "human-posture",
            "How posed bodies look and stand: head tilt and torso lean on the written meshes",
            "human-posture",
            "benchmarks/human_posture.py",
        ),
        Page(
            "learned-matching",
            "A learned metric trained to match (thesis §4.3-4.4)",
            "learned-matching",
            "benchmarks/learned_matching.py",
        ),
        Page(
            "viewpoint",
            "Best views against human gaze",
            "viewpoint-report",
            "benchmarks/viewpoint.py",
        ),
        Page(
            "video-jitter",
            "Video that stays steady: landmark jitter on a moving face",
            "video-jitter",
            "benchmarks/video_jitter.py",
            ("video-jitter/sheet.jpg", "video-jitter/edit.png"),
        ),
        Page(
            "simplify",
            "Saliency-weighted simplification against human gaze",
            "simplify-report",
            "benchmarks/simplify.py",
        ),
    )
}


def _git(*args: str) -> str:
    return subprocess.run(
        ["git", *args], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout.strip()


def commit() -> str:
    """``git rev-parse --short HEAD``, with " + local changes" when the tree differs from it
    (outside the make targets' own outputs); NOT_RECORDED outside a git checkout."""
    try:
        head = _git("rev-parse", "--short", "HEAD")
        excluded = [f":(exclude){folder}" for folder in OUTPUT_FOLDERS]
        dirty = _git("status", "--porcelain", "--", ".", *excluded)
    except (OSError, subprocess.CalledProcessError):
        return f"{NOT_RECORDED} (not a git checkout)"
    return head + (" + local changes" if dirty else "")


def provenance(page: Page, argv: list[str] | None = None) -> dict:
    """What a page's header says, taken when its run starts: the make target, the command
    line the script ran with, the commit, the machine and the date (UTC)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    return {
        "command": f"make {page.target}",
        "ran": shlex.join(["python", page.script, *argv]),
        "commit": commit(),
        "machine": machine.describe(),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def header(record: dict) -> list[str]:
    """The header lines of a page (and a note, where the record has one)."""
    command = f"`{record['command']}`"
    ran = record.get("ran")
    if ran:
        command += f" (ran as `{ran}`)"
    else:
        command += f" (the run's own command line: {NOT_RECORDED})"
    lines = [f"- command: {command}"]
    lines += [f"- {field}: {record.get(field) or NOT_RECORDED}" for field in FIELDS[1:]]
    if record.get("note"):
        lines.append(f"- note: {record['note']}")
    return lines


def compose(page: Page, report: dict, body: str) -> str:
    """The page: title, header, then the script's body."""
    text = "\n".join([f"# {page.title}", "", *header(report["provenance"]), "", body.strip()])
    return text + "\n"


def fmt(value, spec: str = "") -> str:
    """``format(value, spec)``: the template filter for numbers, ``{{ x|fmt(".3f") }}``."""
    return format(value, spec)


def plural(count: int, noun: str, many: str | None = None) -> str:
    """'1 sweep', '2 sweeps' (``many`` for an irregular plural): ``{{ n|plural("sweep") }}``."""
    return f"{count} {noun if count == 1 else (many or noun + 's')}"


def yesno(value) -> str:
    """'yes' or 'no': ``{{ row.scaled|yesno }}``."""
    return "yes" if value else "no"


def code(values, separator: str = ", ") -> str:
    """Each value in backticks, joined: ``{{ keys|code }}`` gives "`a`, `b`"."""
    if isinstance(values, str):
        return f"`{values}`"
    return separator.join(f"`{v}`" for v in values)


#: the filters every template has, beside Jinja's own
FILTERS = {"fmt": fmt, "plural": plural, "yesno": yesno, "code": code}


@functools.cache
def _templates():
    import jinja2

    environment = jinja2.Environment(
        loader=jinja2.FileSystemLoader(TEMPLATES),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
        autoescape=False,
    )
    environment.filters.update(FILTERS)
    environment.globals["NOT_RECORDED"] = NOT_RECORDED
    return environment


def render_template(name: str, **context) -> str:
    """A page's body from its template ``templates/<name>.md.j2`` and the numbers and rows the
    script prepared (``context``). A name the template uses but ``context`` lacks is an error
    (StrictUndefined), never an empty string; block tags on lines of their own leave no line."""
    return _templates().get_template(f"{name}.md.j2").render(**context)


def write_markdown(page: Page, report: dict, body: str, folder: Path = RESULTS) -> Path:
    path = page.markdown_path(folder)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as temporary:
        temporary.write_text(compose(page, report, body))
    return path


def write(page: Page, report: dict, body: str, folder: Path = RESULTS) -> Path:
    """Write ``report`` (with its "provenance") as the page's JSON, then the page; each
    atomically, so that a reader never sees half a file. Returns the page's path."""
    if "provenance" not in report:
        raise ValueError(f"{page.name}: the report has no provenance")
    path = page.json_path(folder)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as temporary:
        temporary.write_text(json.dumps(report, indent=1) + "\n")
    return write_markdown(page, report, body, folder)


def read(page: Page, folder: Path = RESULTS) -> dict:
    """The page's JSON."""
    path = page.json_path(folder)
    if not path.is_file():
        raise SystemExit(f"{path}: no results yet (make {page.target})")
    return json.loads(path.read_text())


def rerender(page: Page, markdown: Callable[[dict], str], folder: Path = RESULTS) -> Path:
    """Re-render the page from its JSON with the script's ``markdown(report) -> body``."""
    report = read(page, folder)
    path = write_markdown(page, report, markdown(report), folder)
    print(f"wrote {path}", file=sys.stderr)
    return path


def chosen_stages(parser: argparse.ArgumentParser, text: str, stages) -> list[str]:
    """The stages a comma-separated ``--stages`` names, in ``stages``' order; an unknown
    one is the parser's usage error."""
    named = {x.strip() for x in text.split(",") if x.strip()}
    unknown = named - set(stages)
    if unknown:
        parser.error(
            f"--stages: unknown {', '.join(sorted(unknown))}; choose from {', '.join(stages)}"
        )
    return [stage for stage in stages if stage in named]


def parser(doc: str) -> argparse.ArgumentParser:
    """A script's parser, described by the first paragraph of its docstring (``__doc__``)."""
    first = doc.strip().split("\n\n", 1)[0]
    return argparse.ArgumentParser(description=" ".join(first.split()))


def parse(
    parser: argparse.ArgumentParser,
    page: Page,
    markdown: Callable[[dict], str],
    argv: list[str] | None = None,
) -> argparse.Namespace | None:
    """The script's arguments, with the options every page's script has (`add_arguments`);
    None when ``--page-only`` asked for the page to be re-rendered from its JSON (done here)."""
    add_arguments(parser)
    args = parser.parse_args(argv)
    if args.page_only:
        rerender(page, markdown, args.results)
        return None
    return args


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options every page's script has: --page-only and --results."""
    parser.add_argument(
        "--page-only",
        action="store_true",
        help="run nothing: re-render the markdown page from its JSON",
    )
    parser.add_argument(
        "--results",
        type=Path,
        default=RESULTS,
        help="folder for the page, its JSON and its pictures (default docs/results; another "
        "folder for a trial run, whose other outputs then go to RESULTS/out/)",
    )


#: a markdown link or picture: [text](target) or ![text](target)
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def links(text: str) -> list[str]:
    """The targets of the markdown links and pictures in ``text``."""
    return LINK.findall(text)
