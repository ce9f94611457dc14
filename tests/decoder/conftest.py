"""Decoder tests: their helper module ``decoder_testing`` and a small shared model."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

HERE = str(Path(__file__).resolve().parent)
if HERE not in sys.path:  # --import-mode=importlib puts no test folder on the path
    sys.path.insert(0, HERE)

SFREQ = 256.0


@pytest.fixture(scope="session")
def model_and_test():
    """A model on 200 s of 16-channel synthetic EEG at 256 Hz, and 90 s of held-out EEG.

    Built once per process and shared by every module that asks (no test modifies either:
    they copy before they change). Treat both as read-only.
    """
    from app.synth.signal import simulate_calibration_raw
    from decoder.calibration import calibrate

    rng_train, rng_test = np.random.default_rng(31), np.random.default_rng(32)
    train = simulate_calibration_raw(200.0, rng_train, n_channels=16, sfreq=SFREQ)
    model, _ = calibrate([train], "error", "correct", classifier="xdawn2_ts", n_permutations=0)
    test = simulate_calibration_raw(90.0, rng_test, n_channels=16, sfreq=SFREQ)
    return model, test
