"""Package namespaces whose names are imported on first use (PEP 562), so that importing one
light module of a package does not import its heavy siblings."""

from __future__ import annotations

import importlib


def lazy_names(package: str, names: dict[str, str]):
    """(``__getattr__``, ``__dir__``) for ``package``: ``names`` maps each public name to the
    module that defines it, relative to ``package`` or, starting with ``shapemetric.``,
    absolute."""

    def __getattr__(name: str):
        if name in names:
            module = names[name]
            if not module.startswith("shapemetric."):
                module = f"{package}.{module}"
            return getattr(importlib.import_module(module), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted(names)

    return __getattr__, __dir__
