"""The calibrated model bundle: classifier plus everything needed to refuse the wrong data."""

from __future__ import annotations

from dataclasses import dataclass, field

import mne
import numpy as np

from decoder.classifiers import p_error
from decoder.epochs import Epocher, EpochSettings
from decoder.errors import DecoderInputError
from decoder.preprocessing import CausalFilter, FilterSettings, warmup_seconds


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
        The channels that enter the chain — the good EEG channels of the calibration
        recordings, in order (the online decoder expects chunks of these rows). Other channels
        of a recording or stream (EOG, triggers, bad electrodes) are ignored.
    ch_types : list of str
        MNE channel types, same order (all ``"eeg"``).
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
    bad_channels : list of str
        EEG channels excluded at calibration (flat, railed, noisy or in ``info["bads"]``).
    ignored_channels : list of str
        Non-EEG channels of the calibration recordings (never used).
    units : str
        Unit of the samples the pipeline was trained on (always microvolts).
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
    bad_channels: list[str] = field(default_factory=list)
    ignored_channels: list[str] = field(default_factory=list)
    units: str = "microvolts"

    def __post_init__(self) -> None:
        twice = sorted({c for c in self.ch_names if self.ch_names.count(c) > 1})
        if twice:
            raise DecoderInputError(
                f"the model lists channel {', '.join(twice)} more than once: it is damaged, "
                "recalibrate"
            )
        if not (np.isfinite(self.sfreq) and self.sfreq > 0):
            raise DecoderInputError(
                f"the model's sampling rate {self.sfreq!r} Hz is not a rate: it is damaged, "
                "recalibrate"
            )
        t = self.threshold
        if not (isinstance(t, int | float) and np.isfinite(t) and 0.0 <= t <= 1.0):
            raise DecoderInputError(
                f"the model's threshold {t!r} is not a probability between 0 and 1: recalibrate"
            )

    @property
    def eeg_mask(self) -> np.ndarray:
        """Boolean mask of the channels in the average reference (all of ``ch_names``)."""
        return np.ones(len(self.ch_names), dtype=bool)

    def make_filter(self) -> CausalFilter:
        """A fresh causal filter with this model's settings."""
        return CausalFilter(self.filter, self.sfreq, self.eeg_mask)

    def make_epocher(self) -> Epocher:
        """The epocher with this model's settings."""
        return Epocher(
            self.epochs,
            self.ch_names,
            self.sfreq,
            self.eeg_mask,
            h_freq=self.filter.h_freq,
            warmup_seconds=warmup_seconds(self.filter),
            lowpass_order=self.filter.order,
        )

    def check_raw(self, raw: mne.io.BaseRaw, name: str = "recording") -> None:
        """Refuse a recording that lacks the model's channels or has another sampling rate."""
        check_recording(self.ch_names, self.sfreq, raw, name)

    def check_stream(self, ch_names: list[str], sfreq: float, name: str = "EEG stream") -> None:
        """Refuse a live stream that lacks the model's channels or has another rate."""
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
            "bad_channels": list(self.bad_channels),
            "ignored_channels": list(self.ignored_channels),
            "units": self.units,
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
            threshold=meta["threshold"] if meta["threshold"] is None else float(meta["threshold"]),
            classifier=str(meta["classifier"]),
            metrics=dict(meta.get("metrics", {})),
            versions=dict(meta.get("versions", {})),
            bad_channels=list(meta.get("bad_channels", [])),
            ignored_channels=list(meta.get("ignored_channels", [])),
            units=str(meta.get("units", "microvolts")),
        )


def check_recording(
    ch_names: list[str], sfreq: float, raw: mne.io.BaseRaw, name: str = "recording"
) -> None:
    """Raise :class:`DecoderInputError` unless ``raw`` holds these channels at this rate."""
    check_channels(ch_names, sfreq, list(raw.ch_names), float(raw.info["sfreq"]), name)
    types = dict(zip(raw.ch_names, raw.get_channel_types(), strict=True))
    not_eeg = [c for c in ch_names if types[c] != "eeg"]
    if not_eeg:
        raise DecoderInputError(
            f"{name}: channels {', '.join(not_eeg[:8])} are EEG in the model but "
            f"{types[not_eeg[0]]} here: use recordings from the same montage or recalibrate"
        )


def check_channels(
    expected: list[str], sfreq: float, got: list[str], got_sfreq: float, name: str
) -> None:
    """Raise :class:`DecoderInputError` unless ``got`` holds every channel of ``expected``.

    Order and extra channels (EOG, triggers, auxiliary inputs) do not matter: the decoder picks
    its channels by name.
    """
    if not (np.isfinite(got_sfreq) and abs(got_sfreq - sfreq) <= 1e-6 * sfreq):
        raise DecoderInputError(
            f"{name} is sampled at {got_sfreq:g} Hz but the model expects {sfreq:g} Hz: "
            "resample the recording or calibrate a model at this rate"
        )
    missing = [c for c in expected if c not in got]
    if missing:
        raise DecoderInputError(
            f"{name} lacks the model's EEG channels {', '.join(missing[:8])}: use recordings "
            "from the same montage or recalibrate"
        )
