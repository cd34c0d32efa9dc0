"""The gaze folds of the cross-validation by shape (``learned.data.gaze_folds``) and the
summary the cross-validation page is rendered from (``benchmarks/learned_cv.py``)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError
from shapemetric.learned.data import VALIDATION_EVERY, VALIDATION_OFFSET, gaze_folds, gaze_split

REPO = Path(__file__).resolve().parents[2]
#: as many names as the shared gaze set has shapes, in no particular order
NAMES = [f"shape{(5 * i) % 42:02d}" for i in range(42)]


def test_every_shape_in_exactly_one_fold():
    folds = gaze_folds(NAMES)
    assert len(folds) == VALIDATION_EVERY
    seen = [name for fold in folds for name in fold]
    assert sorted(seen) == sorted(NAMES)
    assert len(seen) == len(set(seen))
    for a in range(len(folds)):
        for b in range(a + 1, len(folds)):
            assert not set(folds[a]) & set(folds[b])


@pytest.mark.parametrize("count, k", [(42, 5), (42, 6), (10, 3), (7, 7), (11, 2)])
def test_fold_sizes_differ_by_at_most_one(count, k):
    folds = gaze_folds([f"n{i}" for i in range(count)], k)
    sizes = [len(f) for f in folds]
    assert len(folds) == k and sum(sizes) == count
    assert max(sizes) - min(sizes) <= 1


def test_the_fixed_validation_split_is_one_fold():
    folds = gaze_folds(NAMES)
    validation = gaze_split(NAMES)[1]
    assert folds[VALIDATION_OFFSET] == validation
    assert [f for j, f in enumerate(folds) if j != VALIDATION_OFFSET and f == validation] == []


def test_folds_do_not_depend_on_the_order_of_the_names():
    rng = np.random.default_rng(3)
    expected = gaze_folds(NAMES)
    for _ in range(5):
        shuffled = list(rng.permutation(NAMES))
        assert gaze_folds(shuffled) == expected
    assert gaze_folds(list(reversed(NAMES))) == expected


def test_each_fold_is_sorted_and_strided_by_name():
    folds = gaze_folds(NAMES, 4)
    ordered = sorted(NAMES)
    for j, fold in enumerate(folds):
        assert fold == ordered[j::4]


@pytest.mark.parametrize("k", [0, 1, 43])
def test_bad_fold_counts_are_refused(k):
    with pytest.raises(InvalidInputError, match="k should be"):
        gaze_folds(NAMES, k)


def test_repeated_names_are_refused():
    with pytest.raises(InvalidInputError, match="distinct"):
        gaze_folds(NAMES + NAMES[:1])


@pytest.fixture
def learned_cv():
    sys.path.insert(0, str(REPO / "benchmarks"))
    try:
        import learned_cv

        yield learned_cv
    finally:
        sys.path.remove(str(REPO / "benchmarks"))


def _stage(folds, score):
    """A fake stage's cached results: every shape of fold j scores score(j, shape)."""
    return {
        j: {
            "per_shape": {
                "m": {n: {"auc": score(j, n), "lcc": 0.0, "nss": 1.0} for n in fold},
            },
            "score_seconds": 1.0,
        }
        for j, fold in enumerate(folds)
    }


def test_summary_means_per_fold_then_mean_and_sd_over_folds(learned_cv, monkeypatch):
    monkeypatch.setattr(learned_cv, "ROWS", {"m": ("stage", "m")})
    folds = gaze_folds([f"n{i}" for i in range(7)], 3)  # sizes 3, 2, 2
    done = {"stage": _stage(folds, lambda j, n: 0.5 + 0.1 * j + (0.01 if n == "n0" else 0))}
    report = learned_cv.summarise(done, folds, 10)
    row = report["rows"]["m"]
    per_fold = [f["auc"] for f in row["per_fold"]]
    assert per_fold == pytest.approx([0.5 + 0.01 / 3, 0.6, 0.7])
    assert row["mean"]["auc"] == pytest.approx(np.mean(per_fold))
    assert row["sd"]["auc"] == pytest.approx(np.std(per_fold, ddof=1))
    text = learned_cv.markdown(report)
    assert f"{row['mean']['auc']:.3f} ± {row['sd']['auc']:.3f}" in text


def test_summary_refuses_results_of_other_folds(learned_cv, monkeypatch):
    monkeypatch.setattr(learned_cv, "ROWS", {"m": ("stage", "m")})
    folds = gaze_folds([f"n{i}" for i in range(6)], 3)
    other = gaze_folds([f"n{i}" for i in range(6)], 2) + [[]]
    done = {"stage": _stage(other, lambda j, n: 0.5)}
    with pytest.raises(SystemExit, match="not the fold's"):
        learned_cv.summarise(done, folds, 10)


def test_summary_leaves_out_rows_missing_a_fold(learned_cv, monkeypatch):
    monkeypatch.setattr(learned_cv, "ROWS", {"m": ("stage", "m"), "x": ("other", "m")})
    folds = gaze_folds([f"n{i}" for i in range(6)], 3)
    partial = _stage(folds, lambda j, n: 0.5)
    del partial[1]
    report = learned_cv.summarise(
        {"stage": _stage(folds, lambda j, n: 0.5), "other": partial}, folds, 10
    )
    assert list(report["rows"]) == ["m"]
    assert "Not run (or not on every fold): x." in learned_cv.markdown(report)
