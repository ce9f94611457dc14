"""Limits of the synthetic subject that the command line checks before it imports the signal
code (and SciPy with it): a bad ``synth --srate`` is refused at once."""

#: Highest rate the synthetic subject streams (Hz): an amplifier's range; at 1e7 Hz it could
#: not keep up and never stopped.
MAX_SFREQ = 8192.0
