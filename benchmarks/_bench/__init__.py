"""The benchmark scripts' one private helper package (not a script, not part of the library).

Every script in ``benchmarks/`` imports what it shares from here and never imports another
script (``tests/test_results_pages.py`` checks it):

- ``pages``: the result pages (``PAGES``: which make target writes which file), their
  provenance, writing and re-rendering, and the options every page's script has (``parse``);
- ``machine``: what a page records about the machine;
- ``peers``: the matchers the matching benchmarks compare and how their pairs are summed up;
- ``learned``: the learned metric's shared steps (its data, model digest, saliency report,
  the choice of theta and weight on training people, the inference settings' scores);
- ``per_point``: the per-point gradient-boosting baseline on the learned metric's inputs;
- ``runs``: a command timed as a user runs it, and contact sheets of equal tiles.

The scripts run as ``python benchmarks/NAME.py``, so ``benchmarks/`` is on their path and
they import ``from _bench import pages``.
"""
