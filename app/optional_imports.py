"""Keep PyTorch and Dask out of the processes that never use them.

Two libraries the decoder relies on import them whenever they are installed (the ``deep`` and
``cluster`` extras): pyRiemann (0.12) imports PyTorch for its tensor backend, and skops, when
imported, imports every scikit-learn module, including scikit-learn's vendored array-API
wrappers for PyTorch and Dask. The decoder only hands them numpy arrays, yet every command that
reads or writes a model paid for both: about 2.5 CPU-s, several seconds on a busy machine
(docs/benchmarks.md, "Start-up of a command").

:func:`install` refuses ``torch`` and ``dask`` to imports made *by those libraries' modules*
(pyRiemann then takes its no-PyTorch path, scikit-learn skips the two wrappers, as on an
install without the extras). Our own modules import them as usual (the neural solver, the
``dask`` backend of ``simulate``), and once loaded they are everybody's: a loaded module is
never refused.
"""

from __future__ import annotations

import importlib.abc
import sys

#: Libraries loaded only where our code asks for them.
OPTIONAL = frozenset({"torch", "dask"})
#: Top-level packages whose imports of :data:`OPTIONAL` are refused.
REFUSED_TO = frozenset({"pyriemann", "sklearn", "skops"})
_IMPORT_MACHINERY = frozenset(
    {"importlib", "importlib._bootstrap", "importlib._bootstrap_external"}
)


def _importer() -> str:
    """The module whose code runs the import being looked up (``""`` if none is found)."""
    frame = sys._getframe(2)  # the caller of find_spec is the import machinery
    while frame is not None:
        name = frame.f_globals.get("__name__", "")
        if name not in _IMPORT_MACHINERY and name != __name__:
            return name
        frame = frame.f_back
    return ""


class _RefuseOptional(importlib.abc.MetaPathFinder):
    """A finder that finds nothing: it only says no to :data:`REFUSED_TO`'s optional imports."""

    def find_spec(self, fullname, path=None, target=None):
        top = fullname.partition(".")[0]
        if top not in OPTIONAL or top in sys.modules:
            return None
        importer = _importer()
        if importer.partition(".")[0] in REFUSED_TO:
            raise ModuleNotFoundError(
                f"{fullname} is not loaded for {importer} (app.optional_imports)", name=fullname
            )
        return None


def install() -> None:
    """Refuse :data:`OPTIONAL` to :data:`REFUSED_TO` in this process (idempotent)."""
    if not any(isinstance(f, _RefuseOptional) for f in sys.meta_path):
        sys.meta_path.insert(0, _RefuseOptional())
