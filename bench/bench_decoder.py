"""Decoder benchmarks: online decision latency, preprocessing throughput, calibration time.

Run by hand (not a test)::

    python bench/bench_decoder.py            # full: includes calibration on 1 h of 64-ch data
    python bench/bench_decoder.py --quick    # 10 min of data for calibration
    python bench/bench_decoder.py --realdata # cross-recording AUC on ../shared/data P300 sets

Prints medians and 99th percentiles, and the ratio of our causal chain against MNE's offline
``Raw.filter`` on the same data in the same run.
"""

from __future__ import annotations

import argparse
import time

import mne
import numpy as np

from app.synth.signal import simulate_calibration_raw
from decoder.calibration import calibrate
from decoder.online import OnlineDecoder
from decoder.preprocessing import CausalFilter, FilterSettings, eeg_mask_of

SFREQ = 512.0
N_CH = 64


def _pct(ms: list[float]) -> str:
    a = np.asarray(ms)
    return f"median {np.median(a):.3f} ms, p99 {np.percentile(a, 99):.3f} ms, max {a.max():.3f} ms"


def bench_decision(model, raw, n_decisions: int = 300, chunk: int = 16) -> list[float]:
    """Time push(chunk) + poll() for chunks that complete one marker's window."""
    data = raw.get_data() * 1e6
    ts = np.arange(data.shape[1]) / SFREQ
    dec = OnlineDecoder(model)
    warm = int(5 * SFREQ)
    dec.push(data[:, :warm], ts[:warm])
    n_win = dec.epocher.n_samples
    times = []
    pos = warm
    rng = np.random.default_rng(0)
    while len(times) < n_decisions and pos + 2 * n_win < data.shape[1]:
        marker_sample = pos + int(rng.integers(0, chunk))
        dec.add_marker(len(times), ts[marker_sample])
        # feed the window up to the chunk that completes it, untimed
        last = marker_sample + dec.epocher.offset + n_win  # first sample not needed
        stop_untimed = last - chunk
        dec.push(data[:, pos:stop_untimed], ts[pos:stop_untimed])
        assert dec.poll() == []
        t0 = time.perf_counter()
        dec.push(data[:, stop_untimed:last], ts[stop_untimed:last])
        out = dec.poll()
        times.append((time.perf_counter() - t0) * 1e3)
        assert len(out) == 1, out
        pos = last
    return times


def bench_throughput(raw, chunk: int) -> float:
    """Seconds of 64 x 512 Hz data filtered per second of CPU, chunk by chunk."""
    data = raw.get_data() * 1e6
    filt = CausalFilter(FilterSettings(), SFREQ, eeg_mask_of(raw.info))
    t0 = time.perf_counter()
    for a in range(0, data.shape[1], chunk):
        filt.process(data[:, a : a + chunk])
    return (data.shape[1] / SFREQ) / (time.perf_counter() - t0)


def bench_mne_filter(raw, **kwargs) -> float:
    """The same, for MNE's offline ``Raw.filter`` (in place on a copy)."""
    copy = raw.copy()
    t0 = time.perf_counter()
    copy.filter(0.1, 25.0, verbose="error", **kwargs)
    return (raw.n_times / SFREQ) / (time.perf_counter() - t0)


REAL = {
    "subject1 session1": "subject1-session1",
    "subject2 session1": "subject2/session1",
    "subject2 session2": "subject2/session2",
}


def realdata() -> None:
    """Leave-one-recording-out AUC per subject: our calibration vs plain shrinkage LDA."""
    from pathlib import Path

    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
    from sklearn.pipeline import make_pipeline

    from decoder.calibration import evaluate, read_all
    from decoder.classifiers import EpochVectorizer, p_error
    from decoder.dataset import extract_epochs
    from decoder.epochs import EpochSettings
    from decoder.metrics import auc_delong

    root = Path(__file__).resolve().parents[2] / "shared" / "data" / "eeg-notebooks-p300"
    for label, sub in REAL.items():
        files = sorted((root / sub).glob("*.csv"))
        raws = read_all(files)
        line = [f"{label} ({len(files)} files)"]
        for band in ((0.1, 25.0), (1.0, 12.0)):
            es = extract_epochs(raws, FilterSettings(*band), EpochSettings(), "2", "1")
            p = np.zeros(len(es.y))
            for g in np.unique(es.groups):
                tr, te = es.groups != g, es.groups == g
                lda = LinearDiscriminantAnalysis(solver="lsqr", shrinkage="auto")
                clf = make_pipeline(EpochVectorizer(), lda).fit(es.X[tr], es.y[tr])
                p[te] = p_error(clf, es.X[te])
            line.append(f"plain LDA {band[0]}-{band[1]} Hz {auc_delong(es.y, p)[0]:.3f}")
        modes = (
            ("defaults", None, "auto"),
            ("--choose-band", "auto", "auto"),
            ("--classifier all", None, "all"),
        )
        for choose, bands, classifier in modes:
            # Nested: calibration (with its own inner choice) never sees the held-out file.
            y_all, p_all, per_file, chosen = [], [], [], []
            t0 = time.perf_counter()
            for k in range(len(raws)):
                train = [r for i, r in enumerate(raws) if i != k]
                model, _ = calibrate(train, "2", "1", bands=bands, classifier=classifier)
                held = extract_epochs([raws[k]], model.filter, model.epochs, "2", "1")
                pk = model.p_error(held.X)
                y_all.append(held.y)
                p_all.append(pk)
                per_file.append(evaluate(model, [raws[k]])["auc"])
                chosen.append(f"{model.classifier}@{model.filter.l_freq}-{model.filter.h_freq}")
            auc, lo, hi = auc_delong(np.concatenate(y_all), np.concatenate(p_all))
            line.append(
                f"ours {choose}: pooled {auc:.3f} [{lo:.3f}, {hi:.3f}], per-file mean "
                f"{np.mean(per_file):.3f} (min {np.min(per_file):.3f}), "
                f"chose {sorted(set(chosen))} ({time.perf_counter() - t0:.0f} s)"
            )
        print("\n  ".join(line), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="10 min instead of 1 h")
    parser.add_argument("--realdata", action="store_true", help="P300 cross-recording figures")
    args = parser.parse_args()
    if args.realdata:
        realdata()
        return
    rng = np.random.default_rng(2026)
    print(f"MNE {mne.__version__}; {N_CH} channels at {SFREQ:g} Hz")

    t0 = time.perf_counter()
    train = simulate_calibration_raw(600.0, rng, n_channels=N_CH, sfreq=SFREQ)
    test = simulate_calibration_raw(600.0, rng, n_channels=N_CH, sfreq=SFREQ)
    print(f"simulated 2 x 10 min in {time.perf_counter() - t0:.1f} s")

    for name in ("lda", "xdawn4_ts"):
        model, report = calibrate([train], "error", "correct", classifier=name)
        ms = bench_decision(model, test)
        print(
            f"one decision ({name}, {len(model.epochs.picks)} picks, 0.8 s window, "
            f"16-sample chunk): {_pct(ms)}  [n={len(ms)}, target < 5 ms]"
        )

    for chunk in (1, 16, 32, 512):
        x = max(bench_throughput(test, chunk) for _ in range(2))
        print(f"causal chain, chunks of {chunk:4d} samples: {x:10.1f} x real time")
    whole = max(bench_throughput(test, test.n_times) for _ in range(2))
    iir = max(
        bench_mne_filter(
            test, method="iir", iir_params=dict(order=4, ftype="butter", output="sos"),
            phase="forward",
        )
        for _ in range(2)
    )  # fmt: skip
    fir = max(bench_mne_filter(test) for _ in range(2))
    ours32 = max(bench_throughput(test, 32) for _ in range(2))
    print(f"causal chain, one chunk of 10 min:       {whole:10.1f} x real time")
    print(f"MNE Raw.filter IIR sos forward (no CAR): {iir:10.1f} x real time")
    print(f"MNE Raw.filter default FIR zero-phase:   {fir:10.1f} x real time")
    print(
        f"ratio ours/MNE-IIR: one chunk {whole / iir:.2f}, 32-sample chunks {ours32 / iir:.2f}; "
        f"ours/MNE-FIR: one chunk {whole / fir:.2f}, 32-sample chunks {ours32 / fir:.2f}"
    )

    minutes = 10 if args.quick else 60
    del train, test
    raws = [
        simulate_calibration_raw(600.0, rng, n_channels=N_CH, sfreq=SFREQ)
        for _ in range(minutes // 10)
    ]
    for classifier in ("auto", "xdawn4_ts"):
        t0 = time.perf_counter()
        model, report = calibrate(raws, "error", "correct", classifier=classifier)
        dt = time.perf_counter() - t0
        n = report["epochs"]
        print(
            f"calibration ({classifier}) on {minutes} min of {N_CH}-ch data in "
            f"{len(raws)} recordings ({n['error']['used']} error + {n['correct']['used']} correct "
            f"epochs, {report['cv']}): {dt:.1f} s, chose {report['classifier']}, "
            f"CV AUC {report['auc']:.3f}"
        )


if __name__ == "__main__":
    main()
