"""Re-render the result pages from their JSON (``make pages``), or list what each target writes.

Run from the repository root::

    python benchmarks/pages.py render [PAGE ...]    # all of them by default; nothing is rerun
    python benchmarks/pages.py list                 # the declared outputs, by make target

The pages are declared in ``_bench.pages`` (``PAGES``). ``render`` runs each page's script
with ``--page-only`` (so a script's ``markdown(report)`` is its own, and no script imports
another); a page with no JSON yet is reported at the end and the others are still rendered.
"""

from __future__ import annotations

import subprocess
import sys

from _bench import pages


def render(names: list[str]) -> int:
    """Re-render the named pages (all by default); exit status 1 when a page has no JSON yet
    or its script failed, after the others are rendered."""
    names = names or list(pages.PAGES)
    for name in names:
        if name not in pages.PAGES:
            raise SystemExit(f"unknown page {name!r}; choose from {', '.join(pages.PAGES)}")
    missing, failed = [], []
    for name in names:
        page = pages.PAGES[name]
        if not page.json_path().is_file():
            missing.append(f"{name} (make {page.target})")
            continue
        script = pages.REPO / page.script
        done = subprocess.run([sys.executable, str(script), "--page-only"], cwd=pages.REPO)
        if done.returncode != 0:
            failed.append(f"{name} ({page.script} exited with {done.returncode})")
    if missing:
        print(f"no results yet, not rendered: {', '.join(missing)}", file=sys.stderr)
    if failed:
        print(f"not rendered: {', '.join(failed)}", file=sys.stderr)
    return 1 if missing or failed else 0


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    chosen = commands.add_parser("render", help="re-render pages from their JSON")
    chosen.add_argument("pages", nargs="*", help=f"default all: {', '.join(pages.PAGES)}")
    commands.add_parser("list", help="the declared outputs, by make target")
    args = parser.parse_args(argv)
    if args.command == "render":
        return render(args.pages)
    for page in pages.PAGES.values():
        print(f"make {page.target}: {page.script} -> {', '.join(page.outputs())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
