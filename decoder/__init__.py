"""EEG to P(error): readers, causal preprocessing, epoching, classifiers, calibration.

This package never imports ``agent`` or ``app``.
"""
