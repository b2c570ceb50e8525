"""A package's public names, imported from their modules on first use.

A package `__init__` lists what it re-exports once, module by module, and
[`lazy_exports`][] gives it the module-level `__getattr__` and `__dir__` of PEP 562
(as numpy and scipy load their submodules): `import jslew` then costs the names, not
JAX, plotting, Dask and the importers, and `jslew.simulate` imports `jslew.solve` the
first time it is read. A name read once is kept in the package's namespace, so later
reads are plain attribute lookups. This module imports nothing of jslew's: the
command line's `--help` rests on it.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Callable, Iterable, Mapping


def lazy_exports(
    package: str, exports: Mapping[str, Iterable[str]]
) -> tuple[Callable[[str], object], Callable[[], list[str]], list[str]]:
    """`(__getattr__, __dir__, __all__)` for the package named `package`.

    **Arguments:**

    - `package`: the package's `__name__`.
    - `exports`: a module (relative to the package, `"._era"`, or absolute) to the
      names the package re-exports from it. A name listed twice is refused.

    A package's own modules and subpackages are attributes too (`jslew.io`,
    `fitting.reports._report`), imported on first read as an eager `__init__` would
    have imported them.
    """
    origin: dict[str, str] = {}
    for module, names in exports.items():
        for name in names:
            if name in origin:
                raise ValueError(f"{package}: {name!r} is exported by {origin[name]} and {module}")
            origin[name] = module
    public = sorted(origin)

    def __getattr__(name: str) -> object:
        if name in origin:
            value = getattr(importlib.import_module(origin[name], package), name)
        elif not name.startswith("__") and importlib.util.find_spec(f"{package}.{name}"):
            value = importlib.import_module(f"{package}.{name}")
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(public) | set(vars(sys.modules[package])))

    return __getattr__, __dir__, public
