"""The recorded subject: the closed loop driven by real, labelled EEG recordings.

:class:`RecordedSubject` stands where :class:`~app.synth.person.SimulatedSubject` stands (the
same ``see`` / ``add_event`` / ``read_until`` interface), but its EEG is real. Given labelled
recordings — continuous with error/correct markers, or epochs files (read as epochs back to
back, :func:`decoder.readers.epochs_to_raw`) — its markers are split in time into a
**calibration pool** (the first part of every recording) and an **online pool** (the rest), a
guard of one epoch window apart so that no sample of an online epoch is in a calibration epoch.
For every move the subject perceives as an error (or as correct), it plays an unused real
epoch of that class from the current pool: the playhead jumps so that the epoch's marker falls
on the move's timestamp, half a second early when it can (real pre-stimulus EEG; from an
epochs file no earlier than the epoch's own start), with a 50 ms cross-fade. Between moves it
plays on from where it is: real background EEG of the same recording. When a pool runs out of
a class, its epochs are played again, least-recently first, and counted (``reused``).

The decoder, the calibration and the session loop are the same as with the synthetic subject:
only the EEG source differs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import mne
import numpy as np

from app.errors import UserError
from app.synth.person import TruthEvent, trajectory_error_model

#: Fraction of each recording's markers (in time) in the calibration pool.
CALIBRATION_FRACTION = 0.5

#: Seconds of real EEG played before an epoch's marker when the move is known in time.
LEAD_SECONDS = 0.5

#: Cross-fade of a jump of the playhead, in seconds.
FADE_SECONDS = 0.05

#: Window (s after the marker) that must not reach from one pool into the other.
GUARD_WINDOW = (-0.2, 1.0)

POOLS = ("calibration", "online")


@dataclass
class Pool:
    """Epochs of one pool: ``(recording, marker sample)`` per class, and how they were used."""

    epochs: dict[bool, list[tuple[int, int]]]
    played: dict[bool, int] = field(default_factory=lambda: {True: 0, False: 0})
    reused: int = 0

    def counts(self) -> dict[str, int]:
        """Epochs per class."""
        return {"error": len(self.epochs[True]), "correct": len(self.epochs[False])}

    def take(self, error: bool) -> tuple[int, int]:
        """The next unused epoch of the class (cycling, and counted, once all were played)."""
        items = self.epochs[error]
        if not items:
            raise UserError(
                f"the recorded subject has no {'error' if error else 'correct'} epoch left in "
                "a pool: give longer recordings"
            )
        k = self.played[error]
        self.played[error] = k + 1
        if k >= len(items):
            self.reused += 1
        return items[k % len(items)]


def split_pools(
    raws: Sequence[mne.io.BaseRaw],
    error_marker: str,
    correct_marker: str,
    calibration_fraction: float = CALIBRATION_FRACTION,
) -> dict[str, Pool]:
    """Split every recording's labelled markers in time into the two pools.

    The first ``calibration_fraction`` of each recording's markers go to calibration, the
    rest online; markers whose :data:`GUARD_WINDOW` would overlap the other pool's are dropped,
    and so are markers too near a recording's ends to be played whole.

    Raises
    ------
    UserError
        A marker is missing, or a pool would lack a class.
    """
    from decoder.dataset import marker_samples

    pools = {name: {True: [], False: []} for name in POOLS}
    for r, raw in enumerate(raws):
        sf = raw.info["sfreq"]
        per = [(int(s), True) for s in marker_samples(raw, error_marker)]
        per += [(int(s), False) for s in marker_samples(raw, correct_marker)]
        per.sort()
        lo, hi = int(-GUARD_WINDOW[0] * sf), raw.n_times - int(GUARD_WINDOW[1] * sf)
        per = [(s, e) for s, e in per if lo + LEAD_SECONDS * sf <= s < hi]
        if not per:
            continue
        cut = round(len(per) * calibration_fraction)
        boundary = per[cut][0] if cut < len(per) else raw.n_times
        guard = (GUARD_WINDOW[1] - GUARD_WINDOW[0]) * sf
        for s, e in per:
            if s < boundary - guard:
                pools["calibration"][e].append((r, s))
            elif s >= boundary:
                pools["online"][e].append((r, s))
    out = {name: Pool(epochs) for name, epochs in pools.items()}
    for name, pool in out.items():
        for label, n in pool.counts().items():
            if n == 0:
                marker = error_marker if label == "error" else correct_marker
                raise UserError(
                    f"the recordings give the {name} pool no {label} epoch (marker "
                    f"{marker!r}): check --{label}-marker or give more recordings"
                )
    return out


class RecordedSubject:
    """Real recorded EEG as the subject of a closed loop (see the module docstring).

    Parameters
    ----------
    raws : sequence of Raw
        Labelled recordings with the same EEG channels at one rate.
    error_marker, correct_marker : str
        Marker texts of the two classes.
    rng : numpy.random.Generator
        Shuffles each pool's order of play.
    trajectory : int, optional
        Demonstrated trajectory whose ErrP model decides what :meth:`see` perceives as an
        error (``None``: only :meth:`add_event`).
    trajectories_file : str, optional
        File holding ``trajectory`` (default: the packaged trajectories).
    t0 : float
        Timeline time of the first sample.
    calibration_fraction : float
        See :func:`split_pools`.
    """

    def __init__(
        self,
        raws: Sequence[mne.io.BaseRaw],
        error_marker: str,
        correct_marker: str,
        rng: np.random.Generator,
        *,
        trajectory: int | None = 1,
        trajectories_file: str | None = None,
        t0: float = 0.0,
        calibration_fraction: float = CALIBRATION_FRACTION,
    ) -> None:
        from decoder.channels import infer_types
        from decoder.readers import epochs_span

        raws = list(raws)
        if not raws:
            raise UserError("the recorded subject needs at least one recording")
        first = raws[0]
        types = infer_types(first.ch_names, first.get_channel_types())
        self.ch_names = [n for n, t in zip(first.ch_names, types, strict=True) if t == "eeg"]
        self.sfreq = float(first.info["sfreq"])
        for raw in raws[1:]:
            missing = [n for n in self.ch_names if n not in raw.ch_names]
            if missing or raw.info["sfreq"] != self.sfreq:
                raise UserError(
                    "the subject's recordings differ in channels or rate: give recordings of "
                    "one cap and amplifier"
                )
        if not self.ch_names:
            raise UserError("the subject's recordings hold no EEG channel")
        self._data = [raw.get_data(picks=self.ch_names) * 1e6 for raw in raws]
        self.pools = split_pools(raws, str(error_marker), str(correct_marker),
                                 calibration_fraction)  # fmt: skip
        for pool in self.pools.values():
            for error in (True, False):
                rng.shuffle(pool.epochs[error])
        self.phase = "calibration"
        self.error_model = (
            None if trajectory is None else trajectory_error_model(trajectory, trajectories_file)
        )
        self.t0 = float(t0)
        self.truth: list[TruthEvent] = []
        self.n_generated = 0
        # playhead: recording and its sample that output sample ``n_generated`` plays
        self._rec, self._pos = self.pools["calibration"].epochs[False][0][0], 0
        self._jumps: list[tuple[int, int, int]] = []  # (output sample, recording, source)
        self._fade = max(1, round(FADE_SECONDS * self.sfreq))
        # From epochs files, the lead stays inside the epoch's own pre-stimulus part (before
        # it lies the previous epoch, not continuous EEG).
        lead = LEAD_SECONDS
        for raw in raws:
            span = epochs_span(raw)
            if span is not None:
                lead = min(lead, max(0.0, -span[0]))
        self._lead = round(lead * self.sfreq)

    def use_pool(self, name: str) -> None:
        """Play epochs from ``"calibration"`` or ``"online"`` from now on."""
        if name not in POOLS:
            raise ValueError(f"pool {name!r}: choose {' or '.join(POOLS)}")
        self.phase = name

    def see(self, move_id: int, state: int, action: int, timestamp: float) -> TruthEvent:
        """The subject watches a move shown at ``timestamp``; returns what it perceived."""
        if self.error_model is None:
            raise RuntimeError("this subject has no trajectory ErrP model: use add_event")
        return self.add_event(timestamp, bool(self.error_model.is_error(state, action)), move_id)

    def add_event(self, timestamp: float, error: bool, move_id: int | None = None) -> TruthEvent:
        """Play a real epoch of the class so that its marker falls on ``timestamp``."""
        rec, marker = self.pools[self.phase].take(bool(error))
        at = round((timestamp - self.t0) * self.sfreq)
        jump = max(self.n_generated, at - self._lead)
        self._jumps.append((jump, rec, marker - (at - jump)))
        self._jumps.sort()
        event = TruthEvent(float(timestamp), bool(error), move_id)
        self.truth.append(event)
        return event

    def samples_due(self, now: float) -> int:
        """Samples stamped at or before ``now`` that are not generated yet."""
        # The guard keeps a sample stamped exactly at ``now`` due when ``now - t0`` rounds a
        # hair below a whole number of periods (``(t0 + 30) - t0`` can be 29.999999999996).
        return max(0, int((now - self.t0) * self.sfreq + 1e-6) + 1 - self.n_generated)

    def _play(self, rec: int, pos: int, n: int) -> np.ndarray:
        """``n`` samples of recording ``rec`` from ``pos``, wrapping at its end."""
        data = self._data[rec]
        idx = (pos + np.arange(n)) % data.shape[1]
        return data[:, idx]

    def generate(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The next ``n`` samples: ``(data (n_channels, n) µV, timestamps (n,))``."""
        n = int(n)
        start = self.n_generated
        out = np.empty((len(self.ch_names), max(n, 0)))
        k = 0
        while k < n:
            nxt = self._jumps[0][0] if self._jumps else None
            if nxt is not None and nxt <= start + k:
                _, rec, src = self._jumps.pop(0)
                m = min(self._fade, n - k)
                old = self._play(self._rec, self._pos, m)
                new = self._play(rec, src, m)
                w = (np.arange(m) + 1) / (self._fade + 1)
                out[:, k : k + m] = (1 - w) * old + w * new
                self._rec, self._pos = rec, src + m
                k += m
                continue
            stop = n if nxt is None else min(n, nxt - start)
            m = stop - k
            out[:, k:stop] = self._play(self._rec, self._pos, m)
            self._pos += m
            k = stop
        self.n_generated = start + max(n, 0)
        ts = self.t0 + (start + np.arange(max(n, 0))) / self.sfreq
        return out, ts

    def read_until(self, now: float) -> tuple[np.ndarray, np.ndarray]:
        """Every sample up to timeline time ``now``."""
        return self.generate(self.samples_due(now))

    def pool_summary(self) -> dict:
        """Per pool: epochs per class, epochs played per class, replays."""
        return {
            name: {
                **pool.counts(),
                "played_error": pool.played[True],
                "played_correct": pool.played[False],
                "reused": pool.reused,
            }
            for name, pool in self.pools.items()
        }
