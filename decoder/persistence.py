"""Save and load :class:`~decoder.model.ErrPModel` files with skops, never with pickle.

A model file is a skops archive of a plain dictionary: a format tag, the metadata as JSON
text, the fitted pipeline as an inner skops archive (bytes) and a SHA-256 over metadata and
pipeline. Loading checks, before anything is constructed: the file is a skops archive whose
outer layer holds only built-in types, the tag is ours, the digest matches (truncation,
corruption or a hand edit), and every type the pipeline needs is on :data:`ALLOWED_TYPES`.
skops itself never imports or calls anything that is not trusted, so a hostile file is
refused without executing anything from it. The digest is not a signature: someone who
rewrites the whole file can recompute it, but still cannot get past the type allow-list.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path

import numpy as np

from decoder.errors import DecoderInputError
from decoder.model import ErrPModel

FORMAT = "errp-irl-model"
FORMAT_VERSION = 2  # 2: chain channels = good EEG only, anti-alias, units, operating point

#: Types a model's pipeline may contain beyond skops' defaults (numpy, builtins, and the
#: scikit-learn types skops trusts by default).
ALLOWED_TYPES = (
    "decoder.classifiers.BinMeans",
    "decoder.classifiers.EpochVectorizer",
    "decoder.classifiers.MeanLogOdds",
    "decoder.classifiers.ShrinkageLDA",
    "decoder.classifiers.TimeWindow",
    "decoder.covariance.ledoit_wolf_covariance",
    "sklearn.pipeline.Pipeline",
    "sklearn.calibration.CalibratedClassifierCV",
    "sklearn.calibration._CalibratedClassifier",
    "sklearn.calibration._SigmoidCalibration",
    "sklearn.linear_model._logistic.LogisticRegression",
    "sklearn.discriminant_analysis.LinearDiscriminantAnalysis",
    "sklearn.preprocessing._data.StandardScaler",
    "pyriemann.estimation.XdawnCovariances",
    "pyriemann.spatialfilters.Xdawn",
    "pyriemann.tangentspace.TangentSpace",
)


def _digest(meta_json: str, pipeline_bytes: bytes) -> str:
    h = hashlib.sha256()
    h.update(FORMAT.encode())
    h.update(meta_json.encode("utf-8"))
    h.update(b"\0")
    h.update(pipeline_bytes)
    return h.hexdigest()


def save_model(model: ErrPModel, path: str | Path) -> Path:
    """Write ``model`` to ``path`` (skops archive).

    Returns
    -------
    path : Path
    """
    import skops.io as sio

    path = Path(path)
    inner = sio.dumps(model.pipeline)
    untrusted = set(sio.get_untrusted_types(data=inner))
    if not untrusted <= set(ALLOWED_TYPES):
        # Refuse to write what load_model would refuse to read.
        raise DecoderInputError(
            f"pipeline holds types outside the allow-list: {', '.join(sorted(untrusted))}"
        )
    meta_json = json.dumps(model.metadata(), sort_keys=True, allow_nan=True)
    bundle = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "metadata": meta_json,
        "pipeline": inner,
        "sha256": _digest(meta_json, inner),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    sio.dump(bundle, tmp)
    tmp.replace(path)  # never leave a half-written model under the real name
    return path


def load_model(path: str | Path) -> ErrPModel:
    """Read a model written by :func:`save_model`, refusing anything else.

    Raises
    ------
    DecoderInputError
        Not a model file of ours, truncated, tampered with, or needing a type outside the
        allow-list. Nothing from the file is executed before these checks pass.
    """
    import skops.io as sio

    path = Path(path)
    if not path.is_file():
        raise DecoderInputError(f"model file not found: {path}")
    refuse = f"{path.name} is not an errp-irl model"
    if not zipfile.is_zipfile(path):
        raise DecoderInputError(f"{refuse} (not a skops archive, or truncated): recalibrate")
    try:
        outer_untrusted = sio.get_untrusted_types(file=path)
    except Exception as exc:  # a damaged archive raises zip, JSON or key errors
        raise DecoderInputError(f"{refuse} (damaged archive: {type(exc).__name__})") from exc
    if outer_untrusted:
        raise DecoderInputError(
            f"{refuse}: it asks for types {', '.join(outer_untrusted[:5])}; refused unloaded"
        )
    try:
        bundle = sio.load(path, trusted=[])
    except Exception as exc:
        raise DecoderInputError(f"{refuse} (damaged archive: {type(exc).__name__})") from exc
    if not isinstance(bundle, dict) or bundle.get("format") != FORMAT:
        raise DecoderInputError(f"{refuse} (no errp-irl format tag)")
    if bundle.get("format_version") != FORMAT_VERSION:
        raise DecoderInputError(
            f"{path.name} has model format version {bundle.get('format_version')}, this "
            f"errp-irl reads version {FORMAT_VERSION}: recalibrate"
        )
    meta_json, inner = bundle.get("metadata"), bundle.get("pipeline")
    if not isinstance(meta_json, str) or not isinstance(inner, bytes):
        raise DecoderInputError(f"{refuse} (malformed bundle)")
    if bundle.get("sha256") != _digest(meta_json, inner):
        raise DecoderInputError(
            f"{path.name} was modified or damaged after it was written (checksum mismatch): "
            "recalibrate"
        )
    try:
        untrusted = set(sio.get_untrusted_types(data=inner))
    except Exception as exc:
        raise DecoderInputError(f"{refuse} (damaged pipeline: {type(exc).__name__})") from exc
    extra = untrusted - set(ALLOWED_TYPES)
    if extra:
        raise DecoderInputError(
            f"{path.name} asks for types outside the allow-list ({', '.join(sorted(extra))}); "
            "refused unloaded"
        )
    try:
        pipeline = sio.loads(inner, trusted=sorted(untrusted))
        meta = json.loads(meta_json)
        model = ErrPModel.from_metadata(pipeline, meta)
    except DecoderInputError:
        raise
    except Exception as exc:
        raise DecoderInputError(f"{refuse} (unreadable content: {type(exc).__name__})") from exc
    _check_pipeline(model, path.name)
    return model


def _check_pipeline(model: ErrPModel, name: str) -> None:
    """Refuse a pipeline that cannot score epochs of the model's own channels and window
    (another model's pipeline, an unfitted estimator): found now, not at the first move."""
    import warnings

    try:
        epocher = model.make_epocher()
        x = np.random.default_rng(0).normal(0.0, 10.0, (2, len(epocher.picks), epocher.n_times))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a probe, not the user's data
            p = np.asarray(model.p_error(x), dtype=np.float64)
        ok = p.shape == (2,) and bool(np.all((p >= 0) & (p <= 1)))
    except Exception as exc:
        raise DecoderInputError(
            f"{name}: its classifier cannot score epochs of its own channels and window "
            f"({type(exc).__name__}: another model's pipeline, or an unfitted one): recalibrate"
        ) from None
    if not ok:
        raise DecoderInputError(f"{name}: its classifier returns no probabilities: recalibrate")
