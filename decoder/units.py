"""One rule for channel units: whatever a stream or file says, the decoder works in microvolts.

Recognised, case-insensitively and ignoring spaces, dashes and underscores:

- SI spellings: ``µV``/``μV``/``uV``/``microvolt(s)``, ``mV``/``millivolt(s)``, ``V``/``volt(s)``,
  ``nV``/``nanovolt(s)``;
- MNE-LSL's numeric codes: MNE-LSL writes a channel's FIFF unit multiplier, the power of ten
  of the unit in volts (``"0"`` = volts, ``"-3"`` = millivolts, ``"-6"`` = microvolts);
- an empty unit: microvolts, the LSL / XDF convention for EEG, but the caller is told it was
  missing (:func:`scales_to_uv` returns which channels had none).

An unknown spelling (``"counts"``, ``"bits"``) is an error: guessing would be silent.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

from decoder.errors import DecoderInputError

#: Factor from the named unit to microvolts.
_TO_UV = {
    "nv": 1e-3,
    "nanovolt": 1e-3,
    "nanovolts": 1e-3,
    "uv": 1.0,
    "µv": 1.0,
    "μv": 1.0,
    "microvolt": 1.0,
    "microvolts": 1.0,
    "mv": 1e3,
    "millivolt": 1e3,
    "millivolts": 1e3,
    "v": 1e6,
    "volt": 1e6,
    "volts": 1e6,
}

#: Scalp EEG, once in microvolts, has an RMS between these bounds (drift removed); outside
#: them the stated unit is almost certainly wrong (a volt stream read as microvolts has an RMS
#: of ~1e-5, a microvolt stream read as volts ~1e7).
PLAUSIBLE_RMS_UV = (0.1, 5000.0)


def scale_to_uv(unit: str | None) -> float:
    """Factor that turns samples in ``unit`` into microvolts.

    Parameters
    ----------
    unit : str or None
        As written in a stream description or file (``"microvolts"``, ``"mV"``, ``"-6"``...).
        Empty or ``None`` means microvolts.

    Returns
    -------
    factor : float

    Raises
    ------
    DecoderInputError
        For a unit that is not a voltage this module knows.
    """
    text = "" if unit is None else str(unit).strip()
    if re.fullmatch(r"[+-]?\d{1,2}", text):
        # MNE-LSL: the power of ten of the unit in volts (FIFF unit multiplier).
        return 10.0 ** (int(text) + 6)
    key = re.sub(r"[\s_\-]", "", text).lower()
    if key == "":
        return 1.0
    if key in _TO_UV:
        return _TO_UV[key]
    raise DecoderInputError(
        f"unknown channel unit {text!r}: expected microvolts, millivolts, volts (any common "
        "spelling) or an MNE-LSL power of ten such as -6"
    )


def scales_to_uv(units: Sequence[str | None]) -> tuple[np.ndarray, list[int]]:
    """Per-channel factors to microvolts, and the channels whose unit was missing.

    Returns
    -------
    factors : ndarray, shape (n_channels,)
    missing : list of int
        Indices of channels without a stated unit (taken as microvolts).
    """
    factors = np.array([scale_to_uv(u) for u in units], dtype=np.float64)
    missing = [i for i, u in enumerate(units) if u is None or not str(u).strip()]
    return factors, missing


def implausible_amplitude(rms_uv: np.ndarray, names: Sequence[str]) -> str | None:
    """One line about channels whose RMS is not that of EEG in microvolts, else ``None``.

    Parameters
    ----------
    rms_uv : ndarray, shape (n_channels,)
        RMS per EEG channel after scaling to microvolts (drift removed).
    names : sequence of str
        Channel names for the message.
    """
    lo, hi = PLAUSIBLE_RMS_UV
    rms = np.asarray(rms_uv, dtype=np.float64)
    finite = rms[np.isfinite(rms)]
    if finite.size == 0:
        return None
    med = float(np.median(finite))
    if lo <= med <= hi:
        return None
    side = "small" if med < lo else "large"
    return (
        f"the EEG channels ({', '.join(list(names)[:4])}...) have a median RMS of {med:.3g} µV, "
        f"too {side} for EEG ({lo:g}-{hi:g} µV): check the unit the stream or file states"
    )
