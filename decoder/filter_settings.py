"""The settings of the causal preprocessing chain (:mod:`decoder.preprocessing`), and their
checks.

Apart from the filters themselves (which import MNE and SciPy), so that the command line
refuses a bad ``--l-freq``/``--h-freq``/``--notch`` before it imports them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from decoder.errors import DecoderInputError


@dataclass(frozen=True)
class FilterSettings:
    """Settings of the causal chain.

    Parameters
    ----------
    l_freq, h_freq : float or None
        Band-pass edges in Hz (``None`` drops that edge). Default 0.1–25 Hz.
    notch : float or None
        Line frequency to remove (50 or 60 Hz) with a narrow band-stop, or ``None``.
    order : int
        Butterworth order of each edge.
    car : bool
        Re-reference EEG channels to their common average.
    antialias : float or None
        Cut-off (Hz) of an extra causal anti-alias low-pass applied before decimating (a third
        of the decimated rate), or ``None``. Calibration sets it only for a band without a
        low-pass edge: otherwise that edge is the anti-alias filter
        (:func:`decoder.epochs.decimation_factor`).
    """

    l_freq: float | None = 0.1
    h_freq: float | None = 25.0
    notch: float | None = None
    order: int = 4
    car: bool = True
    antialias: float | None = None

    def __post_init__(self) -> None:
        for name in ("l_freq", "h_freq", "notch", "antialias"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0):
                flag = {"l_freq": "--l-freq", "h_freq": "--h-freq", "notch": "--notch"}.get(
                    name, name
                )
                raise DecoderInputError(
                    f"{flag} {value} is not a positive frequency in Hz: give one, or 'none'"
                )
        if not (isinstance(self.order, int) and 1 <= self.order <= 10):
            raise DecoderInputError(f"filter order {self.order} must be an integer 1-10")

    def to_dict(self) -> dict:
        """JSON-compatible form."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> FilterSettings:
        """Inverse of :meth:`to_dict`."""
        return cls(**d)
