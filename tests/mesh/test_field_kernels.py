"""The distance field's compiled loops (mesh/_field.c) against their numba reference."""

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest

from shapemetric.mesh import distance_field as df
from tests.shapes import make_bumpy_sphere

compiled_only = pytest.mark.skipif(
    df._compiled() is None, reason="the compiled loops were not built here"
)


def _surface():
    vertices, faces, _ = make_bumpy_sphere(3)
    return np.asarray(vertices, dtype=np.float64) * 0.8, np.asarray(faces)


@compiled_only
def test_the_compiled_field_equals_the_numba_field_bit_for_bit(monkeypatch):
    vertices, faces = _surface()
    for cloud in (False, True):
        compiled = df.gaussian_distance_field(vertices, None if cloud else faces, 96, 0.1)
        for name in ("_closest_point_per_voxel", "_splat_gaussian"):
            original = getattr(df, name)
            monkeypatch.setattr(df, name, lambda *a, _f=original: _f(*a, compiled=False))
        reference = df.gaussian_distance_field(vertices, None if cloud else faces, 96, 0.1)
        monkeypatch.undo()
        np.testing.assert_array_equal(compiled.values, reference.values)
        assert compiled.values.max() == pytest.approx(1.0, abs=0.05)  # the surface is in it


@compiled_only
def test_compiled_sampling_equals_numba_sampling_inside_and_outside_the_grid():
    rng = np.random.default_rng(1)
    values = rng.random((20, 17, 13)).astype(np.float32)
    centres = rng.uniform(-3, 23, size=(700, 3))  # some beyond every face of the grid
    offsets = rng.normal(scale=2.0, size=(37, 3))
    compiled = df._trilinear_around(values, centres, offsets)
    reference = df._trilinear_around(values, centres, offsets, compiled=False)
    np.testing.assert_allclose(compiled, reference, rtol=1e-6, atol=1e-7)


@compiled_only
def test_sampling_at_voxel_centres_returns_the_voxels_and_midpoints_average():
    values = np.arange(4 * 5 * 6, dtype=np.float32).reshape(4, 5, 6)
    centres = np.array([[1.0, 2.0, 3.0], [1.5, 2.0, 3.0], [2.0, 3.0, 4.5]])
    got = df._trilinear_around(values, centres, np.zeros((1, 3)))[:, 0]
    expected = [values[1, 2, 3], (values[1, 2, 3] + values[2, 2, 3]) / 2, values[2, 3, 4:6].mean()]
    np.testing.assert_allclose(got, expected, rtol=1e-6)


@compiled_only
def test_one_thread_and_several_sample_alike(monkeypatch):
    rng = np.random.default_rng(2)
    values = rng.random((16, 16, 16)).astype(np.float32)
    centres = rng.uniform(0, 15, size=(3000, 3))
    offsets = rng.normal(size=(9, 3))
    monkeypatch.setattr(df, "_threads", lambda: 1)
    one = df._trilinear_around(values, centres, offsets)
    monkeypatch.setattr(df, "_threads", lambda: 3)
    np.testing.assert_array_equal(df._trilinear_around(values, centres, offsets), one)


@compiled_only
def test_a_wrongly_sized_buffer_is_refused_not_overrun():
    kernels = df._compiled()
    values = np.zeros((4, 4, 4), dtype=np.float32)
    out = np.empty((2, 1), dtype=np.float32)
    with pytest.raises(ValueError, match="centres"):
        kernels.trilinear_around(values, 4, 4, 4, np.zeros((1, 3)), 2, np.zeros((1, 3)), 1, out)


@compiled_only
def test_saliency_of_a_small_mesh_does_not_import_numba(tmp_path):
    code = (
        "import sys\n"
        "from shapemetric.cli import main\n"
        "from shapemetric.data import BUNNY\n"
        f"try: main(['saliency', str(BUNNY), '-o', {str(tmp_path / 's.ply')!r}, '--quiet'])\n"
        "except SystemExit as exit: assert not exit.code, exit.code\n"
        "print('numba' in sys.modules)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "False"


def _can_compile() -> bool:
    """A C compiler and Python's headers, what the installation needs to build the loops."""
    headers = Path(sysconfig.get_paths()["include"]) / "Python.h"
    return shutil.which("cc") is not None and headers.exists()


@pytest.mark.skipif(not _can_compile(), reason="no C compiler or no Python headers here")
def test_the_loops_are_compiled_where_a_compiler_is():
    """Where the installation could compile them it did (else a command pays numba's start)."""
    assert df._compiled() is not None


@compiled_only
def test_nan_centres_and_a_flat_grid_are_handled_not_read_out_of_bounds():
    values = np.ones((4, 4, 4), dtype=np.float32)
    centres = np.array([[np.nan, 1.0, 1.0], [1e300, -1e300, 2.0]])
    got = df._trilinear_around(values, centres, np.zeros((1, 3)))
    np.testing.assert_array_equal(got, 1.0)  # clamped into the grid, NaN to its corner
    kernels = df._compiled()
    flat = np.zeros((4, 4, 1), dtype=np.float32)
    out = np.empty((1, 1), dtype=np.float32)
    with pytest.raises(ValueError, match="at least 2 voxels"):
        kernels.trilinear_around(flat, 4, 4, 1, np.zeros((1, 3)), 1, np.zeros((1, 3)), 1, out)
    voxels, chosen = df._closest_point_per_voxel(
        np.array([[np.nan, 0.0, 0.0], [1.0, 1.0, 1.0], [-5.0, 1.0, 1.0]]),
        np.zeros(3),
        1.0,
        (3, 3, 3),
    )
    assert voxels.tolist() == [13] and chosen.tolist() == [1]  # only the point inside counts


def test_the_numba_kernels_can_be_asked_for_by_the_environment():
    code = "import shapemetric.mesh.distance_field as d; print(d._compiled() is None)"
    env = {**os.environ, "SHAPEMETRIC_FIELD_LOOPS": "numba"}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "True"
