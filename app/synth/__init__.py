"""The synthetic subject: EEG with error-related potentials, streamed over LSL."""
