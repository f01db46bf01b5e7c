"""Old spellings that keep working for one release, each with a :class:`DeprecationWarning`.

- modules of the flat 0.1 layout (``jghks.dec``, ``jghks.viz``, ...) resolve to their new place,
  whether imported (``import jghks.shapes``) or reached as attributes (``jghks.pipeline``);
- renamed keyword arguments (:func:`renamed_keywords`).
"""

from __future__ import annotations

import functools
import importlib
import importlib.abc
import importlib.util
import sys
import warnings

#: 0.1 module -> where it lives now (removed in 0.3).
MOVED_MODULES = {
    "jghks.factor": "jghks.linalg.factor",
    "jghks.lanczos": "jghks.linalg.lanczos",
    "jghks.repair": "jghks.mesh.repair",
    "jghks.diagnose": "jghks.mesh.diagnose",
    "jghks.shapes": "jghks.mesh.shapes",
    "jghks.dec": "jghks.operators.dec",
    "jghks.laplacians": "jghks.operators.laplacians",
    "jghks.cut": "jghks.geodesics.cuts",
    "jghks.coexact": "jghks.spectra.coexact",
    "jghks.frames": "jghks.kernels.frames",
    "jghks.signatures": "jghks.kernels.signatures",
    "jghks.descriptors": "jghks.kernels.descriptors",
    "jghks.sharding": "jghks.kernels.sharding",
    "jghks.pipeline": "jghks.app.pipeline",
    "jghks.batch": "jghks.app.batch",
    "jghks.store": "jghks.app.store",
    "jghks.cli": "jghks.app.cli",
    "jghks.resources": "jghks.app.resources",
    "jghks.viz": "jghks.app.figures",
}


def _warn_moved(old: str, stacklevel: int) -> None:
    warnings.warn(f"{old} is deprecated and will be removed in jghks 0.3: use "
                  f"{MOVED_MODULES[old]}", DeprecationWarning, stacklevel=stacklevel)


def moved_module(old: str):
    """The module that ``old`` (a key of :data:`MOVED_MODULES`) became, with a warning."""
    _warn_moved(old, stacklevel=4)
    return importlib.import_module(MOVED_MODULES[old])


class _MovedModuleFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Makes ``import jghks.<old>`` give the new module (the same object, not a copy)."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname in MOVED_MODULES:
            return importlib.util.spec_from_loader(fullname, self)
        return None

    def create_module(self, spec):
        _warn_moved(spec.name, stacklevel=2)
        return importlib.import_module(MOVED_MODULES[spec.name])

    def exec_module(self, module) -> None:  # the new module is already executed
        return None


def install_module_aliases() -> None:
    if not any(isinstance(f, _MovedModuleFinder) for f in sys.meta_path):
        sys.meta_path.append(_MovedModuleFinder())


def renamed_keywords(**renames: str):
    """Decorator: accept each old keyword (``old="new"``) with a DeprecationWarning."""

    def decorate(fn):
        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            for old, new in renames.items():
                if old in kwargs:
                    if new in kwargs:
                        raise TypeError(f"{fn.__name__}: pass {new}= only ({old}= is its "
                                        "deprecated spelling)")
                    warnings.warn(f"{fn.__name__}({old}=...) is deprecated and will be removed "
                                  f"in jghks 0.3: use {new}=", DeprecationWarning, stacklevel=2)
                    kwargs[new] = kwargs.pop(old)
            return fn(*args, **kwargs)

        return wrapper

    return decorate
