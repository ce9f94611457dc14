"""Decoder benchmarks: online decision latency, preprocessing throughput, calibration time.

Run by hand (not a test)::

    python bench/bench_decoder.py            # full: includes calibration on 1 h of 64-ch data
    python bench/bench_decoder.py --quick    # 10 min of data for calibration
    python bench/bench_decoder.py --realdata # cross-recording AUC on ../shared/data P300 sets
    python bench/bench_decoder.py --null subject1 --rotations 110 --shuffles 50
                                             # false-positive rate of "usable" under the null
    python bench/bench_decoder.py --studies  # units, warm-up, aliasing, CAR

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


#: The chain as calibration builds it at 512 Hz: band-pass and a 50 Hz notch (the band's
#: low-pass is the anti-alias filter).
DEFAULT_CHAIN = FilterSettings(notch=50.0)


def bench_throughput(raw, chunk: int, settings: FilterSettings = DEFAULT_CHAIN) -> float:
    """Seconds of 64 x 512 Hz data filtered per second of CPU, chunk by chunk."""
    data = raw.get_data() * 1e6
    filt = CausalFilter(settings, SFREQ, eeg_mask_of(raw.info))
    t0 = time.perf_counter()
    for a in range(0, data.shape[1], chunk):
        filt.process(data[:, a : a + chunk])
    return (data.shape[1] / SFREQ) / (time.perf_counter() - t0)


def bench_scipy_chain(raw, settings: FilterSettings = DEFAULT_CHAIN) -> float:
    """The peer: ``scipy.signal.sosfilt`` of the same sections in one block, then CAR."""
    from scipy import signal

    from decoder.preprocessing import design_sos

    data = raw.get_data() * 1e6
    sos = design_sos(settings, SFREQ)
    t0 = time.perf_counter()
    y = signal.sosfilt(sos, data, axis=1)
    y -= y.mean(axis=0, keepdims=True)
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


def chain_table(block, best_of: int = 5) -> None:
    """Throughput of the chain in chunks against scipy and MNE, interleaved, best of N."""
    rows = {c: 0.0 for c in (1, 16, 32, 512, block.n_times)}
    peer = iir = 0.0
    for _ in range(best_of):
        for c in rows:
            rows[c] = max(rows[c], bench_throughput(block, c))
        peer = max(peer, bench_scipy_chain(block))
        params = dict(order=4, ftype="butter", output="sos")
        iir = max(iir, bench_mne_filter(block, method="iir", phase="forward", iir_params=params))
    for c, x in rows.items():
        name = "one block" if c == block.n_times else f"chunks of {c:4d} samples"
        print(f"causal chain, {name:<22}: {x:8.1f} x real time  (/ scipy block {x / peer:.2f})")
    print(f"scipy sosfilt + CAR, same sections, one block: {peer:8.1f} x real time")
    print(f"MNE Raw.filter IIR sos forward (no CAR), one block: {iir:8.1f} x real time")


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


def _selection(es, families, y):
    """Best CV AUC over candidates for labels ``y``, with that candidate's DeLong interval."""
    from decoder.calibration import cross_validated_p
    from decoder.metrics import auc_delong

    best = (-np.inf, np.nan, np.nan)
    for family in families:
        p = cross_validated_p(family, es, y)
        ok = np.isfinite(p)
        res = auc_delong(y[ok], p[ok])
        if res[0] > best[0]:
            best = res
    return best


def null_study(raws, label, n_rotations, n_shuffles, seed=0, families=None, n_inner=None) -> dict:
    """How often chance data are called usable, by the old and the new rule.

    The epochs are cut once (labels do not change the chain). Null data sets: labels rotated
    within recordings (``n_rotations``) and shuffled within recordings (``n_shuffles``).

    - DeLong rule (the peer): the best candidate's DeLong interval excludes 0.5;
    - new rule: permutation p < 0.05 with ``calibrate``'s own ``N_PERMUTATIONS`` rotations.
      For each of the first ``n_rotations - N_PERMUTATIONS`` null sets, its inner null is
      ``N_PERMUTATIONS`` other rotations drawn at random from the rest: every rotation is an
      independent draw of the same kind ``calibrate`` makes, so this is the procedure itself,
      run on null data, without nesting 20 more selections inside each.
    """
    from decoder.calibration import N_PERMUTATIONS
    from decoder.classifiers import AUTO_CLASSIFIERS
    from decoder.dataset import extract_epochs
    from decoder.epochs import EpochSettings
    from decoder.significance import null_p, rotate_labels

    families = list(families or AUTO_CLASSIFIERS)
    n_inner = N_PERMUTATIONS if n_inner is None else n_inner
    model, rep = calibrate(raws, "2", "1", n_permutations=0, classifier=families[0])
    print(f"{label}: real labels CV AUC {rep['auc']:.4f} {rep['auc_ci95']}", flush=True)
    es = extract_epochs(raws, model.filter, EpochSettings(), "2", "1", model.ch_names)
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    rot = []
    for i in range(n_rotations):
        rot.append(_selection(es, families, rotate_labels(es.y, es.groups, rng)))
        print(f"  rotation {i}: best CV AUC {rot[-1][0]:.4f} [{rot[-1][1]:.4f}, "
              f"{rot[-1][2]:.4f}]", flush=True)  # fmt: skip
    rot = np.array(rot)
    shuf = []
    for i in range(n_shuffles):
        y = es.y.copy()
        for g in np.unique(es.groups):
            idx = np.flatnonzero(es.groups == g)
            y[idx] = rng.permutation(y[idx])
        shuf.append(_selection(es, families, y))
        print(f"  shuffle {i}: best CV AUC {shuf[-1][0]:.4f} [{shuf[-1][1]:.4f}, "
              f"{shuf[-1][2]:.4f}]", flush=True)  # fmt: skip
    shuf = np.array(shuf).reshape(-1, 3)
    n_outer = n_rotations - n_inner
    new = []
    for i in range(n_outer):
        others = np.delete(np.arange(n_rotations), i)
        inner = rng.choice(others, n_inner, replace=False)
        new.append(null_p(rot[i, 0], rot[inner, 0]) < 0.05)
    out = {
        "label": label,
        "epochs": len(es.y),
        "old_rule_shuffled": f"{int((shuf[:, 1] > 0.5).sum())}/{len(shuf)}",
        "old_rule_rotated": f"{int((rot[:, 1] > 0.5).sum())}/{len(rot)}",
        "new_rule_rotated": f"{int(np.sum(new))}/{n_outer}",
        "null_auc_median": float(np.median(rot[:, 0])),
        "null_auc_p95": float(np.percentile(rot[:, 0], 95)),
        "seconds": time.perf_counter() - t0,
    }
    print(out, flush=True)
    return out


def _online_p(model, data, ts, markers, start=0, chunk=32, units=None) -> dict:
    """P(error) per marker sample from an online decoder started at sample ``start``."""
    dec = OnlineDecoder(model, units=units)
    for s, _ in markers:
        if s >= start:
            dec.add_marker(int(s), ts[s])
    out = {}
    for i in range(start, data.shape[1], chunk):
        dec.push(data[:, i : i + chunk], ts[i : i + chunk])
        out.update({d.move_id: (d.p_error, d.reason) for d in dec.poll()})
    return out


def _markers_of(raw, labels=("2", "1")) -> list[tuple[int, str]]:
    from decoder.dataset import marker_samples

    out = []
    for lab in labels:
        out += [(int(s), lab) for s in marker_samples(raw, lab)]
    return sorted(out)


def warmup_study(model, raw, labels=("2", "1"), starts=None) -> None:
    """|P(error) started mid-stream - P(error) of a decoder running from the start|.

    The warm-up guard is switched off (``warmup = 0``) to see the raw transient; the table
    says how far from the start each decision's window begins.
    """
    rows = [raw.ch_names.index(c) for c in model.ch_names]
    data = raw.get_data()[rows] * 1e6
    sfreq = raw.info["sfreq"]
    ts = np.arange(data.shape[1]) / sfreq
    markers = _markers_of(raw, labels)

    def run(start):
        dec = OnlineDecoder(model)
        dec.epocher.warmup = 0
        for s, _ in markers:
            if s >= start:
                dec.add_marker(int(s), ts[s])
        out = {}
        for i in range(start, data.shape[1], 32):
            dec.push(data[:, i : i + 32], ts[i : i + 32])
            out.update({d.move_id: d.p_error for d in dec.poll()})
        return out

    ref = run(0)
    bins = [(0, 1), (1, 2), (2, 5), (5, 10), (10, 20)]
    diffs = {b: [] for b in bins}
    span = data.shape[1] / sfreq
    for s_sec in starts if starts is not None else np.arange(20.0, span - 25.0, 3.7):
        st = int(s_sec * sfreq)
        for k, p in run(st).items():
            if p is None or ref.get(k) is None:
                continue
            dt = (k + round(model.epochs.tmin * sfreq) - st) / sfreq
            for b in bins:
                if b[0] <= dt < b[1]:
                    diffs[b].append(abs(p - ref[k]))
    for b in bins:
        d = np.asarray(diffs[b])
        if d.size:
            print(f"  window starts {b[0]}-{b[1]} s after the decoder: median |dP| "
                  f"{np.median(d):.4f}, max {d.max():.4f} (n={d.size})")  # fmt: skip


def aliasing_study() -> None:
    """Total response of the chain at every frequency that folds into the band."""
    from scipy import signal

    from decoder.epochs import antialias_cutoff, decimation_factor
    from decoder.preprocessing import design_sos

    for sfreq in (256.0, 512.0, 1000.0):
        for notch in (None, 50.0):
            decim = decimation_factor(sfreq, 64.0, 25.0)
            new = sfreq / decim
            fs = FilterSettings(notch=notch, antialias=antialias_cutoff(sfreq, decim, 25.0))
            sos = design_sos(fs, sfreq)
            f = np.linspace(0, sfreq / 2, 20001)
            _, h = signal.sosfreqz(sos, worN=f, fs=sfreq)
            folded = np.abs(f - new * np.round(f / new))
            into_band = (f > new / 2) & (folded <= 25.0)
            # nothing folds when the rate is kept
            worst = 20 * np.log10(np.abs(h[into_band]).max()) if into_band.any() else -np.inf
            with np.errstate(divide="ignore"):  # Nyquist of an undecimated rate: -inf dB
                at = {x: 20 * np.log10(abs(signal.sosfreqz(sos, worN=[x], fs=sfreq)[1][0]))
                      for x in (25.0, new / 2, 50.0, 60.0)}  # fmt: skip
            print(f"  {sfreq:g} Hz -> {new:.1f} Hz (decimate {decim}), notch {notch}: worst "
                  f"response folding into 0-25 Hz {worst:.1f} dB; 25 Hz {at[25.0]:.1f} dB, "
                  f"new Nyquist {at[new / 2]:.1f} dB, 50 Hz {at[50.0]:.1f} dB, "
                  f"60 Hz {at[60.0]:.1f} dB")  # fmt: skip


def studies(data_root) -> None:
    """Units online, CAR with a flat channel, filter warm-up, aliasing."""
    from decoder.calibration import read_all

    print("aliasing (chain response, dB):")
    aliasing_study()

    train = simulate_calibration_raw(600.0, np.random.default_rng(21), n_channels=16)
    test = simulate_calibration_raw(300.0, np.random.default_rng(22), n_channels=16)
    model, _ = calibrate([train], "error", "correct", n_permutations=0)
    rows = [test.ch_names.index(c) for c in model.ch_names]
    data = test.get_data()[rows] * 1e6
    ts = np.arange(data.shape[1]) / test.info["sfreq"]
    markers = _markers_of(test, ("error", "correct"))
    ref = _online_p(model, data, ts, markers)
    print(f"units (synthetic, 16 ch, model {model.classifier}, threshold {model.threshold:.3f}):")
    for unit, f in (("mV", 1e-3), ("V", 1e-6), ("-6", 1.0), ("0", 1e-6)):
        got = _online_p(model, data * f, ts, markers, units=[unit] * len(rows))
        d = [abs(got[k][0] - ref[k][0]) for k in ref if ref[k][0] is not None]
        print(f"  stream in {unit!r}: max |P - P(µV)| {max(d):.2e} over {len(d)} decisions")
    print("warm-up (synthetic, 16 ch at 512 Hz, 300 s):")
    warmup_study(model, test, ("error", "correct"))

    files = sorted((data_root / "subject1-session1").glob("*.csv"))
    raws = read_all(files)
    model, _ = calibrate(raws[:5], "2", "1", n_permutations=0)
    print(f"warm-up (subject 1 file 6, model on files 1-5, {model.classifier}):")
    warmup_study(model, raws[5])

    from decoder.readers import read_recording

    xdf = (
        data_root.parent
        / "bci-essentials"
        / ("sub-P001_ses-S001_task-P300Checkboard_run-001_eeg.xdf")
    )
    raw = read_recording(xdf)
    dsi = ["F3", "F4", "C3", "C4", "Pz", "Fz", "Cz"]
    raw7 = raw.copy().pick(dsi)
    trg = mne.io.RawArray(
        np.zeros((1, raw7.n_times)), mne.create_info(["TRG"], raw7.info["sfreq"], "eeg"),
        verbose=False,
    )  # fmt: skip
    with_trg = raw7.copy().add_channels([trg], force_update_info=True)
    from decoder.channels import infer_types

    with_trg.set_channel_types(
        dict(zip(with_trg.ch_names, infer_types(with_trg.ch_names, with_trg.get_channel_types()),
                 strict=True)), on_unit_change="ignore")  # fmt: skip
    from decoder.dataset import good_eeg_channels
    from decoder.preprocessing import filter_raw

    ref, _, _ = filter_raw(raw7, FilterSettings(), picks=good_eeg_channels(raw7))
    got, _, _ = filter_raw(with_trg, FilterSettings(), picks=good_eeg_channels(with_trg))
    err = np.abs(got - ref).max()
    kind = with_trg.get_channel_types()[-1]
    print(f"CAR with a flat TRG typed EEG beside 7 EEG: TRG typed {kind}, "
          f"max |difference| at any EEG channel {err:.2e} µV")  # fmt: skip


def cross_session_study(data_root, pairs, adapt_epochs: int = 100) -> None:
    """Train on one session, test on the next: the chain, each adaptation step, the peers."""
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline

    from decoder.calibration import evaluate, read_all
    from decoder.classifiers import EpochVectorizer, p_error
    from decoder.dataset import extract_epochs
    from decoder.metrics import auc_delong, choose_threshold, rates

    def line(name, res):
        lo, hi = res["auc_ci95"]
        print(f"    {name:<40} AUC {res['auc']:.3f} [{lo:.3f}, {hi:.3f}]  sens "
              f"{res['sensitivity']:.3f} spec {res['specificity']:.3f}", flush=True)  # fmt: skip

    def files(where):
        # "folder/first3" and "folder/last3" split one folder's recordings in time
        folder, _, part = where.rpartition("/")
        if part in ("first3", "last3"):
            found = sorted((data_root / folder).glob("*.csv"))
            return found[:3] if part == "first3" else found[3:]
        return sorted((data_root / where).glob("*.csv"))

    for train_dir, test_dir in pairs:
        train = read_all(files(train_dir))
        test = read_all(files(test_dir))
        print(f"  {train_dir} -> {test_dir}:")
        for ref in ("car", "none", "auto"):
            model, rep = calibrate(train, "2", "1", reference=ref, n_permutations=0)
            tag = f"ours --reference {ref} ({model.classifier}, {rep['reference']})"
            line(tag, evaluate(model, test))
            if ref == "car":
                line(
                    "  + re-centring + threshold follows",
                    evaluate(model, test, adapt_epochs=adapt_epochs),
                )
                from decoder.adaptation import recentre

                es = extract_epochs(test, model.filter, model.epochs, "2", "1", model.ch_names)
                rec = recentre(model, es.X[:adapt_epochs])
                p = rec.p_error(es.X)
                auc, lo, hi = auc_delong(es.y, p)
                line("  + re-centring only", {"auc": auc, "auc_ci95": [lo, hi],
                                              **rates(es.y, p, model.threshold)})  # fmt: skip
        # peers on the same chain and epochs (CAR, the model's filter)
        es_tr = extract_epochs(train, model.filter, model.epochs, "2", "1", model.ch_names)
        es_te = extract_epochs(test, model.filter, model.epochs, "2", "1", model.ch_names)
        from pyriemann.estimation import XdawnCovariances
        from pyriemann.tangentspace import TangentSpace

        peers = {
            "peer: shrinkage LDA (sklearn)": make_pipeline(
                EpochVectorizer(), LinearDiscriminantAnalysis(solver="lsqr", shrinkage="auto")
            ),
            "peer: xDAWN(4)+TS+LR (pyRiemann)": make_pipeline(
                XdawnCovariances(nfilter=4, estimator="lwf", xdawn_estimator="lwf"),
                TangentSpace(metric="riemann"), LogisticRegression(max_iter=1000),
            ),
        }  # fmt: skip
        for name, clf in peers.items():
            clf.fit(es_tr.X, es_tr.y)
            p_tr = p_error(clf, es_tr.X)
            thr = choose_threshold(es_tr.y, p_tr)  # in-sample: peers have no CV threshold
            p = p_error(clf, es_te.X)
            auc, lo, hi = auc_delong(es_te.y, p)
            line(name, {"auc": auc, "auc_ci95": [lo, hi], **rates(es_te.y, p, thr)})


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="10 min instead of 1 h")
    parser.add_argument(
        "--smoke", action="store_true",
        help="tiny run (the smoke test): 5 decisions, one repeat, a 10 s block filtered, no "
        "long calibration",
    )  # fmt: skip
    parser.add_argument(
        "--seconds", type=float, default=None,
        help="length of each simulated recording (600 s; --smoke 120 s)",
    )  # fmt: skip
    parser.add_argument(
        "--channels", type=int, default=None, help=f"simulated channels ({N_CH}; --smoke 16)"
    )
    parser.add_argument("--realdata", action="store_true", help="P300 cross-recording figures")
    parser.add_argument("--null", choices=sorted(REAL), help="null-permutation study")
    parser.add_argument("--rotations", type=int, default=110)
    parser.add_argument("--shuffles", type=int, default=50)
    parser.add_argument("--studies", action="store_true", help="issue-10 figures")
    parser.add_argument("--cross-session", action="store_true", help="session transfer table")
    parser.add_argument(
        "--chain", action="store_true",
        help="only the chain's throughput (chunks, scipy, MNE) on 60 s of 64 ch x 512 Hz",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if args.chain:
        chain_table(simulate_calibration_raw(60.0, np.random.default_rng(2026), n_channels=N_CH,
                                             sfreq=SFREQ))  # fmt: skip
        return
    if args.cross_session:
        from pathlib import Path

        root = Path(__file__).resolve().parents[2] / "shared" / "data" / "eeg-notebooks-p300"
        pairs = [
            ("subject2/session1", "subject2/session2"),
            ("subject2/session2", "subject2/session1"),
            # not a second session: the same session's last three files (a later-in-time
            # control with a subject whose ERP does not flip)
            ("subject1-session1/first3", "subject1-session1/last3"),
        ]
        cross_session_study(root, pairs)
        return
    if args.studies:
        from pathlib import Path

        studies(Path(__file__).resolve().parents[2] / "shared" / "data" / "eeg-notebooks-p300")
        return
    if args.realdata:
        realdata()
        return
    if args.null:
        from pathlib import Path

        from decoder.calibration import read_all

        root = Path(__file__).resolve().parents[2] / "shared" / "data" / "eeg-notebooks-p300"
        raws = read_all(sorted((root / REAL[args.null]).glob("*.csv")))
        null_study(raws, args.null, args.rotations, args.shuffles)
        return
    rng = np.random.default_rng(2026)
    # --smoke proves the bench runs: 120 s is the shortest recording that still holds the
    # 10 error epochs calibration needs; the filters are timed on its first 10 s, once.
    seconds = args.seconds or (120.0 if args.smoke else 600.0)
    n_ch = args.channels or (16 if args.smoke else N_CH)
    repeats, best_of = (1, 1) if args.smoke else (2, 5)
    print(f"MNE {mne.__version__}; {n_ch} channels at {SFREQ:g} Hz")

    t0 = time.perf_counter()
    train = simulate_calibration_raw(seconds, rng, n_channels=n_ch, sfreq=SFREQ)
    test = simulate_calibration_raw(seconds, rng, n_channels=n_ch, sfreq=SFREQ)
    print(f"simulated 2 x {seconds:g} s in {time.perf_counter() - t0:.1f} s")

    for name in ("lda", "xdawn4_ts"):
        model, report = calibrate([train], "error", "correct", classifier=name, n_permutations=0)
        ms = bench_decision(model, test, n_decisions=5 if args.smoke else 300)
        print(
            f"one decision ({name}, {len(model.epochs.picks)} picks, 0.8 s window, "
            f"16-sample chunk): {_pct(ms)}  [n={len(ms)}, target < 5 ms]"
        )

    block = test.copy().crop(0.0, 10.0, include_tmax=False) if args.smoke else test
    span = f"{block.n_times / SFREQ:g} s:"
    for chunk in (1, 16, 32, 512):
        x = max(bench_throughput(block, chunk) for _ in range(repeats))
        print(f"causal chain, chunks of {chunk:4d} samples: {x:10.1f} x real time")
    # interleaved, best of five each (one with --smoke): the machine's load moves single runs
    # by 2x
    pairs = [
        (bench_throughput(block, block.n_times), bench_scipy_chain(block)) for _ in range(best_of)
    ]
    whole, peer = max(p[0] for p in pairs), max(p[1] for p in pairs)
    print(f"scipy sosfilt + CAR, same sections, one block: {peer:10.1f} x real time "
          f"(ours / scipy: {whole / peer:.2f})")  # fmt: skip
    iir = max(
        bench_mne_filter(
            block, method="iir", iir_params=dict(order=4, ftype="butter", output="sos"),
            phase="forward",
        )
        for _ in range(repeats)
    )  # fmt: skip
    fir = max(bench_mne_filter(block) for _ in range(repeats))
    ours32 = max(bench_throughput(block, 32) for _ in range(repeats))
    print(f"causal chain, one chunk of {span:<14}{whole:10.1f} x real time")
    print(f"MNE Raw.filter IIR sos forward (no CAR): {iir:10.1f} x real time")
    print(f"MNE Raw.filter default FIR zero-phase:   {fir:10.1f} x real time")
    print(
        f"ratio ours/MNE-IIR: one chunk {whole / iir:.2f}, 32-sample chunks {ours32 / iir:.2f}; "
        f"ours/MNE-FIR: one chunk {whole / fir:.2f}, 32-sample chunks {ours32 / fir:.2f}"
    )

    if args.smoke:
        print(f"aliasing: {aliasing_study.__doc__.splitlines()[0]}")
        aliasing_study()
        return
    minutes = 10 if args.quick else 60
    del train, test
    raws = [
        simulate_calibration_raw(600.0, rng, n_channels=n_ch, sfreq=SFREQ)
        for _ in range(minutes // 10)
    ]
    for classifier in ("auto", "xdawn4_ts"):
        t0 = time.perf_counter()
        # without the permutation test, which repeats the selection N_PERMUTATIONS times
        model, report = calibrate(raws, "error", "correct", classifier=classifier,
                                  n_permutations=0)  # fmt: skip
        dt = time.perf_counter() - t0
        n = report["epochs"]
        print(
            f"calibration ({classifier}) on {minutes} min of {n_ch}-ch data in "
            f"{len(raws)} recordings ({n['error']['used']} error + {n['correct']['used']} correct "
            f"epochs, {report['cv']}): {dt:.1f} s, chose {report['classifier']}, "
            f"CV AUC {report['auc']:.3f}"
        )


if __name__ == "__main__":
    main()
