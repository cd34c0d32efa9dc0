"""The browser app of thesis chapter 5 (needs the web extra: ``pip install 'shapemetric[web]'``).

>>> from shapemetric.face import FacePrior                      # doctest: +SKIP
>>> serve(FacePrior.load("prior.npz"))  # http://127.0.0.1:8000  # doctest: +SKIP

The names below load the web stack (Starlette) when first used, so that `limits` (the
defaults, read by the command line) does not need it.
"""

from __future__ import annotations

from typing import Any

__all__ = ["create_app", "parse_weights", "serve"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from shapemetric.web import app

        return getattr(app, name)
    raise AttributeError(f"module 'shapemetric.web' has no attribute {name!r}")
