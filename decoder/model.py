"""The calibrated model bundle: classifier plus everything needed to refuse the wrong data."""

from __future__ import annotations

from dataclasses import dataclass, field

import mne
import numpy as np

from decoder.classifiers import p_error
from decoder.epochs import Epocher, EpochSettings
from decoder.errors import DecoderInputError
from decoder.preprocessing import CausalFilter, FilterSettings


def package_versions() -> dict[str, str]:
    """Versions of the packages whose behaviour the model depends on."""
    import pyriemann
    import scipy
    import sklearn
    import skops

    return {
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "mne": mne.__version__,
        "scikit-learn": sklearn.__version__,
        "pyriemann": pyriemann.__version__,
        "skops": skops.__version__,
    }


@dataclass
class ErrPModel:
    """A fitted ErrP decoder and its recording contract.

    Attributes
    ----------
    pipeline : sklearn Pipeline
        Fitted; input ``(n_epochs, n_picks, n_times)`` in microvolts.
    ch_names : list of str
        Channels of the recordings it was calibrated on, in order (the online decoder expects
        chunks in this order).
    ch_types : list of str
        MNE channel types, same order.
    sfreq : float
        Sampling rate it was calibrated at.
    filter : FilterSettings
    epochs : EpochSettings
        With ``picks`` resolved to names.
    error_marker, correct_marker : str
        Marker texts of the two classes.
    threshold : float
        P(error) at or above which a move is called an error.
    classifier : str
        Pipeline family name.
    metrics : dict
        Calibration figures (cross-validated).
    versions : dict
        Package versions at calibration.
    """

    pipeline: object
    ch_names: list[str]
    ch_types: list[str]
    sfreq: float
    filter: FilterSettings
    epochs: EpochSettings
    error_marker: str
    correct_marker: str
    threshold: float
    classifier: str
    metrics: dict = field(default_factory=dict)
    versions: dict = field(default_factory=package_versions)

    @property
    def eeg_mask(self) -> np.ndarray:
        """Boolean mask of EEG channels."""
        return np.array([t == "eeg" for t in self.ch_types])

    def make_filter(self) -> CausalFilter:
        """A fresh causal filter with this model's settings."""
        return CausalFilter(self.filter, self.sfreq, self.eeg_mask)

    def make_epocher(self) -> Epocher:
        """The epocher with this model's settings."""
        return Epocher(self.epochs, self.ch_names, self.sfreq, self.eeg_mask)

    def check_raw(self, raw: mne.io.BaseRaw, name: str = "recording") -> None:
        """Refuse a recording with other channels or another sampling rate."""
        check_recording(self.ch_names, self.sfreq, raw, name)

    def check_stream(self, ch_names: list[str], sfreq: float, name: str = "EEG stream") -> None:
        """Refuse a live stream with other channels or another sampling rate."""
        check_channels(self.ch_names, self.sfreq, list(ch_names), float(sfreq), name)

    def p_error(self, X: np.ndarray) -> np.ndarray:
        """P(error) of epochs ``(n_epochs, n_picks, n_times)``."""
        return p_error(self.pipeline, X)

    def metadata(self) -> dict:
        """JSON-compatible description (everything but the pipeline)."""
        return {
            "ch_names": list(self.ch_names),
            "ch_types": list(self.ch_types),
            "sfreq": self.sfreq,
            "filter": self.filter.to_dict(),
            "epochs": self.epochs.to_dict(),
            "error_marker": self.error_marker,
            "correct_marker": self.correct_marker,
            "threshold": self.threshold,
            "classifier": self.classifier,
            "metrics": self.metrics,
            "versions": self.versions,
        }

    @classmethod
    def from_metadata(cls, pipeline: object, meta: dict) -> ErrPModel:
        """Inverse of :meth:`metadata`."""
        return cls(
            pipeline=pipeline,
            ch_names=list(meta["ch_names"]),
            ch_types=list(meta["ch_types"]),
            sfreq=float(meta["sfreq"]),
            filter=FilterSettings.from_dict(meta["filter"]),
            epochs=EpochSettings.from_dict(meta["epochs"]),
            error_marker=str(meta["error_marker"]),
            correct_marker=str(meta["correct_marker"]),
            threshold=float(meta["threshold"]),
            classifier=str(meta["classifier"]),
            metrics=dict(meta.get("metrics", {})),
            versions=dict(meta.get("versions", {})),
        )


def check_recording(
    ch_names: list[str], sfreq: float, raw: mne.io.BaseRaw, name: str = "recording"
) -> None:
    """Raise :class:`DecoderInputError` unless ``raw`` has these channels and this rate."""
    check_channels(ch_names, sfreq, list(raw.ch_names), float(raw.info["sfreq"]), name)


def check_channels(
    expected: list[str], sfreq: float, got: list[str], got_sfreq: float, name: str
) -> None:
    """Raise :class:`DecoderInputError` unless ``got`` equals ``expected`` at the same rate."""
    ch_names = list(expected)
    if abs(got_sfreq - sfreq) > 1e-6 * sfreq:
        raise DecoderInputError(
            f"{name} is sampled at {got_sfreq:g} Hz but the model expects {sfreq:g} Hz: "
            "resample the recording or calibrate a model at this rate"
        )
    if list(got) != ch_names:
        missing = [c for c in ch_names if c not in got]
        extra = [c for c in got if c not in ch_names]
        detail = []
        if missing:
            detail.append(f"missing {', '.join(missing[:8])}")
        if extra:
            detail.append(f"unexpected {', '.join(extra[:8])}")
        if not detail:
            detail.append("same channels in another order")
        raise DecoderInputError(
            f"{name} channels do not match the model ({'; '.join(detail)}): "
            "use recordings from the same montage or recalibrate"
        )
