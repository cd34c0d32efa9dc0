"""Fixtures of the human tests: one anny body model and a few bodies for the whole session."""

import os
from pathlib import Path

import numpy as np
import pytest


def _anny_is_quick() -> bool:
    """anny builds in seconds once its cache exists (the first build takes minutes)."""
    if os.environ.get("SHAPEMETRIC_ANNY_TESTS") == "1":
        return True
    cache = Path(os.environ.get("ANNY_CACHE_DIR", Path.home() / ".cache" / "anny"))
    return any(cache.rglob("*.safetensors")) if cache.is_dir() else False


@pytest.fixture(scope="session")
def anny():
    """anny's model, or a skip when anny is missing or not yet cached here."""
    pytest.importorskip("anny", reason="anny is not installed (pip install 'shapemetric[human]')")
    if not _anny_is_quick():
        pytest.skip("anny's cache is not built (minutes); set SHAPEMETRIC_ANNY_TESTS=1 to build it")
    from shapemetric.human.bodies import anny_model

    return anny_model()


@pytest.fixture(scope="session")
def anny_bodies(anny):
    """Two anny bodies (a BodySet) and their rigs."""
    from shapemetric.human.bodies import sample_bodies
    from shapemetric.human.retarget import AnnyRig

    bodies = sample_bodies(2, seed=5, model=anny)
    return bodies, AnnyRig.from_vertices(anny, bodies.vertices)


@pytest.fixture(scope="session")
def cmu():
    from shapemetric.human.poses import cmu_expmap_skeleton

    return cmu_expmap_skeleton()


def identity_poses(skeleton, n=1):
    return np.tile(np.eye(3), (n, skeleton.n_joints, 1, 1))


def neutral_poses(skeleton, n=1):
    """CMU's rest pose with the trunk in its neutral posture (``retarget.NEUTRAL_POSTURE``)."""
    from shapemetric.human.retarget import neutral_rotations

    return np.tile(neutral_rotations(skeleton), (n, 1, 1, 1))
