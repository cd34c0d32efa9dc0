"""Every kind of .glb shapemetric writes passes the Khronos glTF validator without an error:
a posed body, a sampled motion and a retargeted clip, each as the command line writes it.

The validator is npm's ``gltf-validator``, installed under ``tools/gltf`` by ``make test``;
without Node.js or that install the tests skip and say why."""

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from shapemetric.cli import main
from shapemetric.human.bvh import format_bvh
from tests.human.test_retarget_clip import walking_clip

pytest.importorskip("torch")
pytest.importorskip("pygltflib")

TOOLS = Path(__file__).resolve().parents[2] / "tools" / "gltf"
NODE = shutil.which("node")
needs_validator = pytest.mark.skipif(
    NODE is None or not (TOOLS / "node_modules" / "gltf-validator").is_dir(),
    reason="the Khronos glTF validator is not installed (make test installs it with npm)",
)


def validate(path: Path) -> dict:
    """The validator's summary of one file: errors, warnings and the first error messages."""
    done = subprocess.run(
        [NODE, str(TOOLS / "validate.mjs"), str(path)],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


@needs_validator
def test_the_validator_finds_errors_in_a_broken_file(tmp_path):
    """So that the tests below can fail: a glb whose JSON chunk lies about its length."""
    broken = tmp_path / "broken.glb"
    broken.write_bytes(b"glTF" + (2).to_bytes(4, "little") + (40).to_bytes(4, "little") + b"x" * 28)
    assert validate(broken)["errors"] > 0


@needs_validator
@pytest.mark.usefixtures("anny")
def test_posed_bodies_motions_and_retargeted_clips_are_valid_gltf(tmp_path):
    posed = tmp_path / "posed"
    assert main(["human", "sample", "--n", "1", "--posed", "-o", str(posed), "--quiet"]) == 0
    motion = tmp_path / "motion.glb"
    assert main(["human", "animate", "--frames", "40", "-o", str(motion), "--quiet"]) == 0
    clip = tmp_path / "walk.bvh"
    clip.write_text(format_bvh(walking_clip(frames=31)))
    retargeted = tmp_path / "walk.glb"
    assert main(["human", "retarget", str(clip), "-o", str(retargeted), "--quiet"]) == 0
    for path in (posed / "posed" / "body_00000.glb", motion, retargeted):
        report = validate(path)
        assert report["errors"] == 0, (path.name, report["messages"])
