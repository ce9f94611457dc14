"""Errors the decoder package raises for bad user input."""


class DecoderInputError(ValueError):
    """A recording, channel set, sampling rate, marker or model file is unusable.

    The message is one line saying what is wrong and how to fix it.
    """
