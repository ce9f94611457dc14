"""PyTorch and Dask load only where our code asks for them (app.optional_imports)."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("torch") is None or importlib.util.find_spec("dask") is None,
    reason="needs the deep and cluster extras (PyTorch, Dask) installed",
)

# In a fresh interpreter: this test process may have loaded either library already.
PROBE = """
import json, sys
from app import optional_imports
optional_imports.install()
optional_imports.install()  # idempotent
import pyriemann, skops.io
import pyriemann.geometry._backend as backend
import decoder.persistence
after_libraries = {"torch": "torch" in sys.modules, "dask": "dask" in sys.modules}
refused = ""
try:
    exec("import dask", {"__name__": "sklearn.probe"})
except ModuleNotFoundError as exc:
    refused = str(exc)
import torch, dask  # our own imports are never refused
finders = sum(type(f).__name__ == "_RefuseOptional" for f in sys.meta_path)
# With torch and dask loaded nothing is refused: scikit-learn's full list of estimators
from sklearn.utils import all_estimators
full = sum(1 for _, cls in all_estimators() if cls.__module__.startswith("sklearn."))
print(json.dumps({
    "after_libraries": after_libraries, "backend_torch": backend.torch is None,
    "refused": refused, "ours": [torch.__name__, dask.__name__], "finders": finders,
    "estimators": len(skops.io._trusted_types.SKLEARN_ESTIMATOR_TYPE_NAMES), "full": full,
}))
"""


def test_pyriemann_and_skops_load_without_torch_and_dask_which_stay_importable():
    done = subprocess.run(
        [sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=120, check=True
    )
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["after_libraries"] == {"torch": False, "dask": False}
    assert out["backend_torch"]  # pyRiemann took its no-PyTorch path
    assert "dask is not loaded for sklearn.probe" in out["refused"]
    assert out["ours"] == ["torch", "dask"]
    assert out["finders"] == 1
    # skops still trusts every scikit-learn estimator (the two skipped wrappers hold none)
    assert out["estimators"] == out["full"] > 100
