"""Results are generated, not edited: every file under docs/results/ is a make target's output.

The outputs are declared in one place, ``benchmarks/_bench/pages.py`` (``PAGES``), which the
benchmark scripts also write through; the scripts share that helper package and never import
each other. "Tracked" here means what a commit of the working tree
would hold: the files git tracks that are still there, and the files git does not ignore.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "benchmarks"))

from _bench import pages  # noqa: E402


def _git(*args: str) -> list[str]:
    done = subprocess.run(
        ["git", *args], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout
    return [line for line in done.splitlines() if line]


def _tracked(folder: str) -> set[str]:
    """The files under ``folder`` a commit of the working tree would hold."""
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    try:
        inside = _git("rev-parse", "--is-inside-work-tree")
    except subprocess.CalledProcessError:
        pytest.skip("not in a git checkout")
    if inside != ["true"]:
        pytest.skip("not in a git checkout")
    files = set(_git("ls-files", "--cached", "--others", "--exclude-standard", "--", folder))
    return files - set(_git("ls-files", "--deleted", "--", folder))


def _recipes() -> dict[str, str]:
    """Makefile target -> its recipe lines, joined."""
    recipes: dict[str, list[str]] = {}
    current = None
    for line in (REPO / "Makefile").read_text().splitlines():
        rule = re.match(r"^([A-Za-z0-9_.$()-]+):", line)
        if rule and not line.startswith("\t"):
            current = rule.group(1)
            recipes[current] = []
        elif line.startswith("\t") and current is not None:
            recipes[current].append(line)
        elif line.strip() and not line.startswith("#"):
            current = None
    return {target: "\n".join(lines) for target, lines in recipes.items()}


def test_every_results_file_is_declared_and_every_declared_file_is_there():
    declared = {path for page in pages.PAGES.values() for path in page.outputs()}
    tracked = _tracked("docs/results")
    assert not tracked - declared, (
        "files under docs/results that no make target writes (declare them in benchmarks/"
        f"_bench/pages.py, or move them to benchmarks/out/): {sorted(tracked - declared)}"
    )
    assert not declared - tracked, f"declared outputs missing: {sorted(declared - tracked)}"


def test_benchmarks_holds_scripts_only():
    tracked = _tracked("benchmarks")
    assert tracked, "no benchmark scripts found"
    templates = pages.TEMPLATES.relative_to(REPO).as_posix()
    not_scripts = sorted(
        path
        for path in tracked
        if not path.endswith(".py")
        and not (path.startswith(f"{templates}/") and path.endswith(".md.j2"))
    )
    assert not not_scripts, (
        f"benchmarks/ should hold scripts (and the pages' templates) only: {not_scripts}"
    )
    results = sorted(path for path in tracked if {"results", "out"} & set(Path(path).parts[1:-1]))
    assert not results, f"results are tracked under benchmarks/: {results}"


def _imported(path: Path) -> set[str]:
    """The top-level names of the modules ``path`` imports (absolute imports only)."""
    import ast

    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_scripts_import_the_helper_never_each_other():
    scripts = {path.stem: path for path in (REPO / "benchmarks").glob("*.py")}
    helper = sorted((REPO / "benchmarks" / "_bench").glob("*.py"))
    tools = [p for p in (REPO / "tools").rglob("*.py") if "node_modules" not in p.parts]
    found = []
    for path in [*scripts.values(), *helper, *tools]:
        others = _imported(path) & (set(scripts) - {path.stem})
        if others:
            found.append(f"{path.relative_to(REPO)} imports {sorted(others)}")
    for path in tools:
        if "_bench" in _imported(path):
            found.append(f"{path.relative_to(REPO)} imports the benchmarks' helper")
    assert not found, "a script imports another (share it through benchmarks/_bench/):\n" + (
        "\n".join(found)
    )


def test_each_page_is_written_by_its_make_target():
    recipes = _recipes()
    for page in pages.PAGES.values():
        assert page.target in recipes, f"{page.name}: no make target {page.target!r}"
        assert (REPO / page.script).is_file(), f"{page.name}: {page.script} is missing"
        assert re.search(rf"\$\(PY\) {re.escape(page.script)}(\s|$)", recipes[page.target]), (
            f"{page.name}: `make {page.target}` does not run {page.script}"
        )


def test_each_page_opens_with_command_commit_machine_and_date():
    for page in pages.PAGES.values():
        lines = page.markdown_path().read_text().splitlines()
        assert lines[0] == f"# {page.title}", f"{page.name}: the title should come first"
        assert lines[1] == ""
        fields = [re.match(r"- (\w+): (.+)$", line) for line in lines[2 : 2 + len(pages.FIELDS)]]
        assert all(fields), f"{page.name}: the header should be {pages.FIELDS}: {lines[2:6]}"
        assert tuple(f.group(1) for f in fields) == pages.FIELDS, page.name
        values = {f.group(1): f.group(2) for f in fields}
        assert values["command"].startswith(f"`make {page.target}`"), page.name


def test_page_headers_match_their_json():
    for page in pages.PAGES.values():
        record = pages.read(page)["provenance"]
        text = page.markdown_path().read_text()
        opening = "\n".join(text.splitlines()[2 : 2 + len(pages.header(record))])
        assert opening == "\n".join(pages.header(record)), (
            f"{page.name}: the page's header is not its JSON's (python benchmarks/pages.py render)"
        )


def test_links_stay_inside_docs_and_resolve():
    docs = (REPO / "docs").resolve()
    for page in pages.PAGES.values():
        path = page.markdown_path()
        for target in pages.links(path.read_text()):
            assert "://" not in target and not target.startswith("/"), (
                f"{page.name}: link {target!r} should be relative, to a file under docs/"
            )
            resolved = (path.parent / target.split("#", 1)[0]).resolve()
            assert resolved.is_relative_to(docs), f"{page.name}: {target!r} leaves docs/"
            assert resolved.is_file(), f"{page.name}: {target!r} does not exist"


def test_pictures_are_under_their_page():
    for page in pages.PAGES.values():
        for picture in page.pictures:
            assert Path(picture).parts[0] == page.name, picture
            assert picture in page.markdown_path().read_text(), (
                f"{page.name}: {picture} is declared but the page does not show it"
            )


def test_each_template_is_a_page_of_its_own():
    """``_bench.pages.render_template`` reads ``templates/<page>.md.j2``: one a declared page."""
    for path in sorted(pages.TEMPLATES.glob("*")):
        name = path.name.removesuffix(".md.j2")
        assert path.name.endswith(".md.j2") and name in pages.PAGES, (
            f"{path.relative_to(REPO)}: a template is named after its page, <page>.md.j2"
        )
        script = (REPO / pages.PAGES[name].script).read_text()
        assert re.search(rf'render_template\(\s*"{re.escape(name)}"', script), (
            f"{path.relative_to(REPO)}: {pages.PAGES[name].script} does not render it"
        )


def test_the_templates_renderer_is_strict_and_keeps_the_text():
    pytest.importorskip("jinja2")
    import jinja2

    environment = pages._templates()
    text = (
        "{{ x|fmt('.3f') }} {{ n|fmt(',') }} {{ d|fmt('+.1f') }}; {{ 1|plural('sweep') }}, "
        "{{ 2|plural('sweep') }}; {{ flag|yesno }}; {{ names|code }}\n"
        "{% for r in rows %}\n| {{ r }} |\n{% endfor %}\nend\n"
    )
    done = environment.from_string(text).render(
        x=0.12345, n=12345, d=2.25, flag=False, names=["a", "b"], rows=[1, 2]
    )
    assert done == "0.123 12,345 +2.2; 1 sweep, 2 sweeps; no; `a`, `b`\n| 1 |\n| 2 |\nend\n"
    with pytest.raises(jinja2.UndefinedError):
        environment.from_string("{{ missing }}").render()


def test_mkdocs_nav_names_every_page():
    nav = (REPO / "mkdocs.yml").read_text()
    for page in pages.PAGES.values():
        assert f"results/{page.name}.md" in nav, f"{page.name}: not in the nav of mkdocs.yml"


def test_every_page_can_be_rendered_again_from_its_json():
    """``make pages`` runs each page script with ``--page-only``: its ``markdown(report)``,
    through ``_bench.pages.parse``."""
    import ast

    for page in pages.PAGES.values():
        text = (REPO / page.script).read_text()
        names = {n.name for n in ast.parse(text).body if isinstance(n, ast.FunctionDef)}
        assert "markdown" in names, f"{page.script} has no markdown(report) for make pages"
        assert "pages.parse(" in text, f"{page.script}: read the options with pages.parse"
