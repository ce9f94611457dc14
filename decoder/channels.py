"""Channel types: only scalp EEG enters the common average and the classifier.

A channel's type comes, in this order, from its name when the name says what it is (``EOG*``,
``HEOG``, ``ECG``/``EKG``, ``EMG*``, ``TRG``, ``STI*``, and ``trig``/``marker``/``event``/
``status``/``stim`` anywhere in the name (``FeedBackEvent``), ``sample_index``,
``counter``, ``AUX``, accelerometer axes...), then from the type the file or stream states, then
from MNE's own inference for EDF-style names (``"EOG Fp1"``). Names win over stated types because
drivers routinely type every channel of a device "EEG" (DSI-7's ``TRG``, an EDF's ``ECG``).
"""

from __future__ import annotations

import re
from collections.abc import Sequence

#: LSL / XDF / MNE type strings mapped to MNE channel types (anything else is ``misc``).
STATED_TYPES = {
    "eeg": "eeg",
    "electroencephalography": "eeg",
    "eog": "eog",
    "heog": "eog",
    "veog": "eog",
    "ecg": "ecg",
    "ekg": "ecg",
    "emg": "emg",
    "stim": "stim",
    "trigger": "stim",
    "trg": "stim",
    "marker": "stim",
    "misc": "misc",
    "aux": "misc",
    "accelerometer": "misc",
    "acc": "misc",
    "gyro": "misc",
    "resp": "resp",
    "gsr": "gsr",
    "bio": "bio",
}

#: Name patterns (case-insensitive, full match after stripping) that fix the type.
_NAME_RULES = (
    (r"(h|v)?eog.*|.*\beog\b.*|e\d?eog|lo\d?|ro\d?|io\d?", "eog"),
    (r"(ecg|ekg).*|.*\b(ecg|ekg)\b.*", "ecg"),
    (r"emg.*|.*\bemg\b.*", "emg"),
    # A trigger column may be called "FeedBackEvent", "DIN_marker", "TriggerIn": these words
    # anywhere in a name mean it is not a scalp electrode.
    (r"trg\d*|sti\d*|sti\s?\d+|.*(trig|marker|event|status|stim).*|digital.*", "stim"),
    (
        r"sample_?index|sample_?counter|counter|packet.*|timestamp.*|.*aux.*|acc.*|gyro.*"
        r"|(x|y|z)_?dir|battery|valid.*|.*_?quality",
        "misc",
    ),
)


def type_from_name(name: str) -> str | None:
    """The type a channel name implies (``"eog"``, ``"ecg"``, ``"emg"``, ``"stim"``, ``"misc"``).

    ``None`` when the name says nothing (``"Cz"``, ``"ch3"``).
    """
    text = name.strip().lower()
    for pattern, kind in _NAME_RULES:
        if re.fullmatch(pattern, text):
            return kind
    return None


def infer_types(names: Sequence[str], stated: Sequence[str | None]) -> list[str]:
    """MNE channel types from names and stated types (see the module docstring).

    Parameters
    ----------
    names : sequence of str
    stated : sequence of str or None
        Type as the file or stream states it (any case), ``None`` or ``""`` when absent.

    Returns
    -------
    types : list of str
        MNE channel types.
    """
    out = []
    for name, kind in zip(names, stated, strict=True):
        from_name = type_from_name(name)
        if from_name is not None:
            out.append(from_name)
            continue
        key = (kind or "").strip().lower()
        out.append(STATED_TYPES.get(key, "misc") if key else "eeg")
    return out
