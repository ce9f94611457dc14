"""The synthetic person judges moves against the trajectory it is given."""

from __future__ import annotations

import numpy as np

from agent.gridworld import GridWorld
from app.synth.person import SimulatedSubject

HOOK = """
[[trajectory]]
id = 1
name = "hook"
cells = [[0, 0], [1, 0], [1, 1], [1, 2], [1, 3], [1, 4], [1, 5], [1, 6], [1, 7], [1, 8],
         [1, 9], [0, 9]]
"""


def test_the_subject_uses_the_trajectories_file_it_is_given(tmp_path):
    path = tmp_path / "hook.toml"
    path.write_text(HOOK, encoding="utf-8")
    w = GridWorld()
    right, up = 1, 2
    start = w.state_index(0, 0)
    own = SimulatedSubject(np.random.default_rng(0), n_channels=16, trajectories_file=path)
    packaged = SimulatedSubject(np.random.default_rng(0), n_channels=16)
    # Trajectory 1 of the file starts with a step right; the packaged one goes straight up.
    assert not own.see(0, start, right, 1.0).error
    assert own.see(1, start, up, 2.0).error
    assert packaged.see(0, start, right, 1.0).error
    assert not packaged.see(1, start, up, 2.0).error


def test_a_sample_stamped_at_now_is_due_whatever_the_rounding():
    """``(t0 + 30) - t0`` is 29.999999999996 for this t0: the sample at t0 + 30 s is still due."""
    t0 = 54.7700034029619
    person = SimulatedSubject(np.random.default_rng(0), n_channels=16, sfreq=512.0, t0=t0)
    assert person.samples_due(t0 + 30.0) == 30 * 512 + 1
