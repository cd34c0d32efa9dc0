"""The memory estimates of learned work and the refusal of work over a user's limit."""

import json
import os
import subprocess
import sys

import pytest

from shapemetric.batch.digest import settings_digest
from shapemetric.data import BUNNY
from shapemetric.errors import InvalidInputError
from shapemetric.learned import budget


def test_the_saliency_estimate_grows_with_the_square_of_the_draw():
    # second differences of a quadratic a p^2 + b p + c are 2 a: the two float32 buffers
    p = 5000
    second = (
        budget.saliency_bytes(p + 1) - 2 * budget.saliency_bytes(p) + budget.saliency_bytes(p - 1)
    )
    assert second == 2 * budget.SALIENCY_PER_PAIR
    assert budget.saliency_bytes(p) >= 2 * 4 * p * p  # at least the two (p, p) float32 buffers


def test_the_embedding_estimate_holds_six_dense_float64_matrices():
    n = 9000
    second = (
        budget.embedding_bytes(n + 1)
        - 2 * budget.embedding_bytes(n)
        + budget.embedding_bytes(n - 1)
    )
    assert second == 2 * budget.EMBEDDING_PER_PAIR
    assert budget.embedding_bytes(n) >= 6 * 8 * n * n


def test_resident_memory_rises_with_an_allocation():
    # in a fresh process: in this one, other tests' threads may free memory meanwhile
    probe = (
        "import numpy as np\n"
        "from shapemetric.learned.budget import resident_bytes\n"
        "before = resident_bytes()\n"
        "block = np.ones(50_000_000 // 8)  # 50 MB, every page touched\n"
        "print(resident_bytes() - before, block.sum() > 0)\n"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    rise, touched = done.stdout.split()
    assert touched == "True" and int(rise) > 40_000_000


def test_no_limit_never_refuses_and_a_limit_refuses_in_user_terms():
    budget.check_limit(10**15, None, "work", "do less")
    with pytest.raises(InvalidInputError) as error:
        budget.check_limit(10**12, 1000, "learned saliency on draws of 9 points", "do less")
    message = str(error.value)
    assert "1,000 MB" in message and "do less" in message and "9 points" in message
    assert "\n" not in message
    budget.check_limit(0, 10**9, "work", "do less")  # far above what the process holds
    with pytest.raises(InvalidInputError, match="megabytes > 0"):
        budget.check_limit(0, 0, "work", "do less")


def test_the_memory_limit_is_not_part_of_a_batch_resume_key():
    settings = {"method": "learned", "points": 4000}
    assert settings_digest({**settings, "memory_limit": 900.0}) == settings_digest(
        {**settings, "memory_limit": None}
    )
    assert settings_digest({**settings, "points": 4001}) != settings_digest(settings)


PROBE = """
import json, sys
import torch
torch.set_num_threads(1)
from shapemetric.learned.budget import resident_bytes
from shapemetric.learned.store import load_model
from shapemetric.mesh import load_shape
from shapemetric.models import bundled
model = load_model(bundled("learned-metric"))
shape = load_shape(sys.argv[1])
model.saliency(shape, points=300)  # first calls compile and cache: their peak is not the step's
def peak():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
with open("/proc/self/clear_refs", "w") as reset:  # the peak (VmHWM) restarts from here
    reset.write("5")
before = resident_bytes()
result = model.saliency(shape, points=int(sys.argv[2]))
print(json.dumps({"extra": peak() - before, "points": int(result.ids[0].size)}))
"""


def test_the_saliency_estimate_bounds_the_measured_peak():
    pytest.importorskip("torch")
    if not os.access("/proc/self/clear_refs", os.W_OK):
        pytest.skip("needs Linux's /proc/self/clear_refs to restart the peak memory count")
    done = subprocess.run(
        [sys.executable, "-c", PROBE, str(BUNNY), "1500"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    found = json.loads(done.stdout.strip().splitlines()[-1])
    assert found["points"] == 1500
    assert 0 < found["extra"] <= budget.saliency_bytes(found["points"])
