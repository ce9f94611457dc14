"""Why a move has no decoded P(error): the one vocabulary, from the epoch to ``summary.json``.

The decoder gives the first group; the session (:mod:`app.session.core`) adds what only it
can know (a lost stream, a decision that never came, no decoder at all). A move still open
when a session is cut short carries the session's ending instead (``interrupted``...).
"""

from __future__ import annotations

from enum import StrEnum


class Undecodable(StrEnum):
    """Reason a move ends without P(error) (its decision's ``p_error`` is ``None``)."""

    # the decoder's
    OUTSIDE = "outside"  # the epoch window is not inside the recording
    GAP = "gap"  # the window spans a gap in the stream
    NON_FINITE = "non-finite"  # the window touches a NaN/inf sample
    WARM_UP = "warm-up"  # the causal filter had not settled yet
    FLAT_CHANNEL = "flat channel"  # a chain channel went flat in the window
    REJECTED = "rejected: amplitude"  # peak-to-peak above the rejection limit
    LATE = "late"  # the window's samples came after the decision deadline
    TIMEOUT = "timeout"  # no decision by the deadline
    UNTRAINED = "untrained"  # a session without calibration, before its first fit
    # the session's
    STREAM_LOST = "stream-lost"  # the EEG stream was lost while the move waited
    STOPPED = "stopped"  # the session stopped before the decision came
    UNDECODABLE = "undecodable"  # another process's decoder sent NaN, no reason given
    NO_DECODER = "no-decoder"  # a calibration block recorded without a decoder
    END_OF_RECORDING = "end of recording"  # a replay: the recording ends inside the window


#: The reasons the decoder itself gives (:class:`decoder.online.OnlineDecoder`).
DECODER_REASONS = (
    Undecodable.GAP,
    Undecodable.NON_FINITE,
    Undecodable.WARM_UP,
    Undecodable.FLAT_CHANNEL,
    Undecodable.REJECTED,
    Undecodable.LATE,
    Undecodable.TIMEOUT,
    Undecodable.UNTRAINED,
)
