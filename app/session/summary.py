"""A finished session in numbers (``summary.json``) and pictures (``session.png``)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

# Imported with the session, not when it ends: a stop (Ctrl-C) must write summary.json
# within its 2 s, and importing sklearn.metrics alone takes ~1 s on a loaded machine.
from sklearn.metrics import balanced_accuracy_score, roc_auc_score

from agent.settings import DEFAULT_THRESHOLD
from app.session.core import SessionCore
from app.session.state import Mode, MoveRecord
from decoder.jsonio import to_jsonable


def decoder_scores(
    records: list[MoveRecord], threshold: float = DEFAULT_THRESHOLD
) -> tuple[float | None, float | None, int]:
    """ROC-AUC and balanced accuracy of decided moves against the subject's ground truth.

    Returns ``(auc, balanced_accuracy, n_scored)``; both are ``None`` when there is no truth
    (a person) or only one class was seen.
    """
    scored = [r for r in records if r.p_error is not None and r.truth is not None]
    y = np.array([r.truth for r in scored], dtype=bool)
    if y.size == 0 or y.all() or not y.any():
        return None, None, len(scored)
    p = np.array([r.p_error for r in scored], dtype=float)
    auc = float(roc_auc_score(y, p))
    bacc = float(balanced_accuracy_score(y, p >= threshold))
    return auc, bacc, len(scored)


def decoder_rates(
    records: list[MoveRecord], threshold: float = DEFAULT_THRESHOLD
) -> tuple[float | None, float | None]:
    """Sensitivity and specificity of decided moves at ``threshold`` against the ground
    truth (``None`` for a class never seen, or without truth)."""
    scored = [(r.truth, r.p_error >= threshold) for r in records if r.p_error is not None]
    errors = [alarm for truth, alarm in scored if truth is True]
    corrects = [not alarm for truth, alarm in scored if truth is False]
    sens = float(np.mean(errors)) if errors else None
    spec = float(np.mean(corrects)) if corrects else None
    return sens, spec


def _percentile(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


@dataclass(slots=True)
class SessionSummary:
    """``summary.json``: the same keys from every mode (live, demo, simulation, replay).

    :func:`build_summary` fills what a session core knows; a mode fills the rest by
    attribute (a misspelt key is an error, a key a mode has nothing for stays ``None``).
    Adding a key is adding a field here.
    """

    # what the core knows (build_summary)
    mode: str | None = None
    ending: str | None = None
    status: str | None = None
    message: str | None = None
    moves: int = 0
    decoded_moves: int = 0
    undecoded_moves: int = 0
    undecoded_reasons: dict[str, int] = field(default_factory=dict)
    unaccounted_moves: list[int] = field(default_factory=list)
    truth_moves: int = 0
    truth_errors: int = 0
    scripted_errors: int | None = None  # a calibration block's scripted errors
    scored_moves: int = 0
    online_auc: float | None = None
    online_balanced_accuracy: float | None = None
    online_sensitivity: float | None = None  # the decoder's true rates (synthetic subject)
    online_specificity: float | None = None
    threshold: float = DEFAULT_THRESHOLD
    irl_converged: bool | None = None
    irl_iterations: int = 0
    irl_t: list[float] = field(default_factory=list)
    irl_stop_reason: str | None = None
    irl_watched_moves: int | None = None
    irl_probes: int | None = None  # watched moves shown for the decoder's rates
    irl_belief: str | None = None  # the agent's estimate of its decoder at the end
    irl_belief_told: dict[str, Any] | None = None  # what it started from
    irl_belief_estimates: list[dict[str, Any]] = field(default_factory=list)  # per iteration
    irl_pairs: list[dict[str, Any]] = field(default_factory=list)
    decoder_refits: list[dict[str, Any]] = field(default_factory=list)  # co-adaptation tries
    latency_ms_p50: float | None = None
    latency_ms_p99: float | None = None
    latency_ms_max: float | None = None
    latency_ms_min: float | None = None
    latency_wall_ms_p50: float | None = None
    latency_wall_ms_p99: float | None = None
    stream_pauses: list[dict[str, Any]] = field(default_factory=list)
    timeline_seconds: float | None = None
    clock_speed: float | None = None
    wall_seconds: float | None = None
    speed_factor: float | None = None
    # what the mode knows
    trajectory: int | str | None = None
    seed: int | None = None
    phase: str | None = None  # the demo's phase an error ended it in
    recording: str | None = None  # this block's recording
    recording_error: str | None = None
    recording_failed_at_move: int | None = None
    display: dict[str, Any] | None = None  # the participant display's frame timing
    decision_compute_ms_p50: float | None = None
    score_drift: dict[str, Any] | None = None  # the decoder's scores vs calibration's
    calibration: dict[str, Any] | None = None  # the calibration block and its decoder
    synthetic_subject: dict[str, Any] | None = None
    recorded_subject: dict[str, Any] | None = None  # its pools (app.synth.recorded)
    run_timeline_seconds: float | None = None  # a whole simulated run (block + online)
    cpu_seconds: float | None = None
    speed_factor_cpu: float | None = None
    demo_wall_seconds: float | None = None

    def describe_subject(
        self, person: Any, *, recorded: bool, n_channels: int | None, snr: float | None
    ) -> None:
        """Fill the subject's section: the recorded subject's pools, or the synthetic one's
        channels and SNR (``person`` is the subject that produced the EEG)."""
        if recorded:
            self.recorded_subject = {
                "channels": len(person.ch_names),
                "sfreq": person.sfreq,
                "pools": person.pool_summary(),
            }
        else:
            self.synthetic_subject = {"channels": n_channels, "snr": snr, "sfreq": person.sfreq}

    def to_dict(self) -> dict[str, Any]:
        """Every key, in declaration order."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def build_summary(
    core: SessionCore,
    *,
    clock_speed: float | None = 1.0,
    wall_seconds: float | None = None,
) -> SessionSummary:
    """The summary of one block, from its core.

    Latencies are measured from the end of a move's epoch window to its decision reaching the
    agent: ``latency_ms_*`` on the session timeline, ``latency_wall_ms_*`` in wall-clock
    milliseconds (the timeline's divided by ``clock_speed``; ``None`` on a simulated clock,
    where the timeline does not follow the wall clock). ``speed_factor`` is timeline seconds
    per wall second of the session. ``ending`` says how the session ended
    (:class:`app.session.state.Ending`).
    """
    records = core.records()
    threshold = core.threshold
    auc, bacc, n_scored = decoder_scores(records, threshold)
    sens, spec = decoder_rates(records, threshold)
    lat = [r.latency_ms for r in records if r.latency_ms is not None]
    reasons: dict[str, int] = {}
    for r in records:
        if r.p_error is None and r.reason is not None:
            reasons[r.reason] = reasons.get(r.reason, 0) + 1
    truth = [r.truth for r in records if r.truth is not None]
    duration = (
        (core.finished_at - core.started_at)
        if core.finished_at is not None and core.started_at is not None
        else None
    )
    wall_lat = [v / clock_speed for v in lat] if clock_speed else []
    scripted = [r.scripted_error for r in records if r.scripted_error is not None]
    online = core.mode == Mode.ONLINE
    return SessionSummary(
        mode=core.mode,
        ending=core.ending,
        status=core.status,
        message=core.message,
        moves=len(records),
        decoded_moves=sum(r.p_error is not None for r in records),
        undecoded_moves=sum(r.p_error is None and r.reason is not None for r in records),
        undecoded_reasons=reasons,
        unaccounted_moves=[r.move_id for r in records if not r.resolved],
        truth_moves=len(truth),
        truth_errors=int(sum(truth)),
        scripted_errors=int(sum(scripted)) if core.mode == Mode.CALIBRATION else None,
        scored_moves=n_scored,
        online_auc=auc,
        online_balanced_accuracy=bacc,
        online_sensitivity=sens,
        online_specificity=spec,
        threshold=threshold,
        irl_converged=bool(core.planner.converged) if online else None,
        irl_iterations=len(core.iterations),
        irl_t=list(core.irl_t),
        latency_ms_p50=_percentile(lat, 50),
        latency_ms_p99=_percentile(lat, 99),
        latency_ms_max=max(lat) if lat else None,
        latency_ms_min=min(lat) if lat else None,
        latency_wall_ms_p50=_percentile(wall_lat, 50),
        latency_wall_ms_p99=_percentile(wall_lat, 99),
        stream_pauses=core.pauses,
        decoder_refits=list(core.refits),
        timeline_seconds=duration,
        clock_speed=clock_speed,
        wall_seconds=wall_seconds,
        speed_factor=duration / wall_seconds if duration is not None and wall_seconds else None,
        # Why the agent stopped, what it believed about the decoder, and its posterior
        # P(error) per visited state-action (irl_pairs); empty for a scripted block.
        **core.planner.report(),
    )


#: The figures ``errp-irl demo`` and ``errp-irl session`` print when a session ends.
HEADLINE_KEYS = (
    "ending",
    "moves",
    "decoded_moves",
    "undecoded_moves",
    "online_auc",
    "online_balanced_accuracy",
    "irl_converged",
    "irl_iterations",
    "irl_stop_reason",
    "irl_belief",
    "latency_ms_p50",
    "latency_ms_p99",
    "latency_wall_ms_p50",
    "latency_wall_ms_p99",
)


def headline(summary: dict[str, Any]) -> str:
    """The headline figures of a session summary as indented JSON, then what the latencies
    are measured in."""
    text = json.dumps({k: summary.get(k) for k in HEADLINE_KEYS}, indent=2)
    speed = summary.get("clock_speed")
    note = (
        "latency: window end -> decision at the agent; latency_ms_* in ms of the session "
        f"timeline (clock speed {speed:g}x), latency_wall_ms_* in ms of wall clock"
        if speed
        else "latency: ms of the simulated timeline (no wall-clock latency on a simulated clock)"
    )
    return f"{text}\n{note}"


def write_summary(path: Path, summary: SessionSummary | dict[str, Any]) -> None:
    """Write ``summary`` as indented JSON (atomically: a crash never leaves half a file)."""
    doc = summary.to_dict() if isinstance(summary, SessionSummary) else summary
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(to_jsonable(doc), indent=2, default=str) + "\n")
    tmp.replace(path)


def plot_session(core: SessionCore, path: Path, threshold: float = DEFAULT_THRESHOLD) -> list[str]:
    """The session's figure, one panel per thing it has (no empty panels).

    - decoded moves: P(error) per move, coloured by ground truth, with the threshold;
    - moves without a decoder (a first calibration block): each move's class label (the
      script's and, for the synthetic subject, the perceived truth), in move order;
    - IRL margin t per iteration, when IRL ran;
    - window end → decision latency, when decisions came.

    Returns the panels' titles.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    records = core.records()
    decoded = [r for r in records if r.p_error is not None]
    lat = [r.latency_ms for r in records if r.latency_ms is not None]
    panels = []
    if decoded or not records:
        panels.append(lambda ax: _plot_p_error(ax, records, threshold))
    else:
        panels.append(lambda ax: _plot_labels(ax, records))
    if core.irl_t:
        panels.append(lambda ax: _plot_irl(ax, core.irl_t))
    if lat:
        panels.append(lambda ax: _plot_latency(ax, lat))
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels) + 1, 4), squeeze=False)
    for draw, ax in zip(panels, axes[0], strict=True):
        draw(ax)
    titles = [ax.get_title() for ax in axes[0]]
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return titles


def _plot_p_error(ax, records, threshold: float) -> None:
    for label, colour, sel in (
        ("error (truth)", "tab:red", lambda r: r.truth is True),
        ("correct (truth)", "tab:green", lambda r: r.truth is False),
        ("no truth", "tab:blue", lambda r: r.truth is None),
    ):
        pts = [(r.move_id, r.p_error) for r in records if r.p_error is not None and sel(r)]
        if pts:
            ax.scatter(*zip(*pts, strict=True), s=12, c=colour, label=label)
    bad = [r.move_id for r in records if r.p_error is None]
    if bad:
        ax.scatter(bad, np.full(len(bad), -0.03), marker="x", c="k", label="undecoded")
    ax.axhline(threshold, ls="--", c="grey", label=f"threshold {threshold:.2f}")
    ax.set(xlabel="move id", ylabel="decoded P(error)", title="P(error) per move")
    ax.set_ylim(-0.07, 1.05)
    ax.legend(fontsize=8)


def _plot_labels(ax, records) -> None:
    rows = [("script", lambda r: r.scripted_error), ("subject (truth)", lambda r: r.truth)]
    rows = [(name, get) for name, get in rows if any(get(r) is not None for r in records)]
    for y, (_name, get) in enumerate(rows):
        for value, colour, label in ((True, "tab:red", "error"), (False, "tab:green", "correct")):
            ids = [r.move_id for r in records if get(r) is value]
            if ids:
                ax.scatter(ids, np.full(len(ids), y), s=18, c=colour, marker="s",
                           label=label if y == 0 else None)  # fmt: skip
    n_err = sum(bool(r.scripted_error if r.truth is None else r.truth) for r in records)
    ax.set_yticks(range(len(rows)), [name for name, _ in rows])
    ax.set_ylim(-0.8, len(rows) - 0.2)
    ax.set(
        xlabel="move id",
        title=f"calibration labels: {n_err} error, {len(records) - n_err} correct (no decoder)",
    )
    ax.legend(fontsize=8, loc="upper right")


def _plot_irl(ax, irl_t) -> None:
    ax.plot(np.arange(1, len(irl_t) + 1), irl_t, "o-")
    ax.set(xlabel="IRL iteration", ylabel="t = ||mu_E - mu||", title="IRL convergence")


def _plot_latency(ax, lat) -> None:
    ax.hist(lat, bins=30)
    ax.set(xlabel="ms (timeline)", ylabel="moves", title="window end -> decision at the agent")
