"""The public API: every job package lists its entry points in ``__all__`` and each resolves;
the README shows only public names, and every Python block in it runs as written from the
repository root (on the bundled files)."""

from __future__ import annotations

import ast
import importlib
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from shapemetric.errors import InvalidInputError

REPO = Path(__file__).resolve().parent.parent
README = REPO / "README.md"

#: each job's package and the entry points a user is told about
PUBLIC = {
    "shapemetric": {"load_shape", "compute_saliency", "Shape"},
    "shapemetric.saliency": {"saliency_map", "feature_points", "compute_saliency"},
    "shapemetric.learned": {"load_model", "train_model", "LearnedMetric"},
    "shapemetric.matching": {"match_meshes", "MeshMatch"},
    "shapemetric.face": {"beautify_photo", "load_prior", "read_image", "write_image"},
    "shapemetric.human": {"load_prior", "HumanPrior", "write_samples"},
    "shapemetric.models": {"resolve", "cached", "bundled", "cards"},
}

#: names that need an optional extra to import
NEEDS = {
    "shapemetric.learned": "torch",
    "shapemetric.human": "torch",
    "shapemetric.face": "cv2",
}


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


@pytest.mark.parametrize("package", sorted(PUBLIC))
def test_every_listed_name_of_a_job_package_resolves(package):
    if package in NEEDS:
        pytest.importorskip(NEEDS[package])
    module = importlib.import_module(package)
    assert PUBLIC[package] <= set(module.__all__)
    for name in module.__all__:
        assert getattr(module, name) is not None, name
    assert set(PUBLIC[package]) <= set(dir(module))


def test_the_readme_uses_only_public_names():
    for block in _python_blocks(README.read_text()):
        for node in ast.walk(ast.parse(block)):
            if isinstance(node, ast.ImportFrom):
                package = importlib.import_module(node.module)
                exported = set(getattr(package, "__all__", ()))
                for alias in node.names:
                    assert alias.name in exported, f"{node.module}.{alias.name} is not public"
                assert not any(part.startswith("_") for part in node.module.split("."))
                assert node.module in PUBLIC, f"{node.module} is not a job's package"


def test_every_python_block_of_the_readme_runs_as_written(tmp_path):
    pytest.importorskip("torch")
    pytest.importorskip("cv2")
    blocks = _python_blocks(README.read_text())
    assert len(blocks) >= 4
    for number, block in enumerate(blocks, 1):
        env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
        done = subprocess.run(
            [sys.executable, "-c", block], cwd=REPO, env=env, capture_output=True, text=True
        )
        assert done.returncode == 0, f"README block {number} fails:\n{block}\n{done.stderr}"


def test_a_bundled_model_is_resolved_by_default_and_a_path_as_given(tmp_path):
    from shapemetric import models

    assert models.resolve(None, "face") == models.resolve("default", "face")
    assert models.resolve(None, "face") == models.bundled(models.DEFAULTS["face"])
    assert models.resolve(tmp_path, "face") == tmp_path
    with pytest.raises(InvalidInputError, match="no models for job"):
        models.resolve(None, "nope")


def test_the_model_cache_reads_once_and_again_when_the_files_change(tmp_path):
    from shapemetric import models

    reads = []

    def load(path):
        reads.append(path)
        return (path / "config.json").read_text()

    (tmp_path / "config.json").write_text("one")
    assert models.cached(tmp_path, load) == "one"
    assert models.cached(tmp_path, load) == "one"
    assert len(reads) == 1
    (tmp_path / "config.json").write_text("two")  # same size, perhaps the same clock tick
    assert models.cached(tmp_path, load) == "two"
    assert len(reads) == 2


def test_the_api_index_page_lists_every_public_name():
    page = (REPO / "docs" / "reference" / "api" / "index.md").read_text()
    for package in sorted(PUBLIC):
        if package == "shapemetric":
            continue
        if package in NEEDS:
            pytest.importorskip(NEEDS[package])
        for name in importlib.import_module(package).__all__:
            assert f"`{name}`" in page, f"{package}.{name} is missing from the API index"
