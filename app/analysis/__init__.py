"""Analyses of a session's data: the montage check, online scoring, display timing."""
