"""The calibration report's ERP is drawn against a pre-stimulus baseline (-200...0 ms)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from app.synth.signal import simulate_calibration_raw
from decoder.calibration import ERP_BASELINE, calibrate
from decoder.report import draw_report, write_report


def test_erp_drawn_with_pre_stimulus_baseline(tmp_path: Path) -> None:
    raws = [
        simulate_calibration_raw(120.0, np.random.default_rng(s), n_channels=16, sfreq=256.0,
                                 snr=2.0)
        for s in (3, 4)
    ]  # fmt: skip
    model, report = calibrate(raws, "error", "correct", classifier="xdawn2_ts", n_permutations=0)
    # The model keeps its own window (0-0.8 s by default): only the figure reaches back.
    assert model.epochs.tmin == 0.0 and model.epochs.baseline is None
    erp = report["_erp"]
    assert erp["baseline"] == ERP_BASELINE == (-0.2, 0.0)
    times = erp["times"]
    assert times[0] <= -0.19 and times[-1] > 0.7
    pre = times < 0
    X = erp["X"]
    # Every epoch's pre-stimulus part averages to zero (the causally filtered EEG alone
    # wanders by microvolts over 200 ms), and the ERP after the marker is still there.
    assert np.abs(X[:, :, pre].mean(axis=2)).max() < 1e-6
    assert np.ptp(X[erp["y"] == 1].mean(axis=0)[:, ~pre]) > 3.0

    fig = draw_report(report)
    ax = fig.axes[0]
    assert "baseline -200…0 ms" in ax.get_ylabel()
    lines = {line.get_label().split(" ")[0]: line.get_data() for line in ax.lines}
    for name in ("error", "correct", "difference"):
        x, y = lines[name]
        assert abs(np.mean(y[x < 0])) < 1e-6  # what is plotted is corrected
    assert np.ptp(lines["error"][1][lines["error"][0] > 0]) > 3.0
    plt.close(fig)
    png = write_report(report, tmp_path / "report.png")
    assert png.stat().st_size > 10_000
