"""Move markers: range-checked, and junk never raises anything but MarkerError."""

from __future__ import annotations

import json

import pytest
from hypothesis import given
from hypothesis import strategies as st

from agent.gridworld import GridWorld
from app.streams.markers import (
    N_STATES,
    MarkerError,
    MoveMarker,
    format_move,
    parse_move,
    read_move,
)


def _move(**fields) -> str:
    d = {"move": 4, "state": 14, "x": 0, "y": 1, "action": "up", "phase": "online"}
    d.update(fields)
    return json.dumps(d)


def test_n_states_is_the_session_grid() -> None:
    assert GridWorld().n_states == N_STATES


def test_a_marker_round_trips() -> None:
    m = MoveMarker(7, 43, 2, 0, 3, "calibration")
    assert read_move(format_move(m)) == m == parse_move(format_move(m))


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ('{"move": 1e400, "state": 1, "x": 0, "y": 0, "action": "up"}', "move"),
        (_move(state=100000), "state"),
        (_move(state=-5), "state"),
        (_move(state=N_STATES), "state"),
        (_move(move=-1), "move"),
        (_move(move=2.5), "move"),
        (_move(move=True), "move"),
        (_move(move="3"), "move"),
        (_move(x=None), "x"),
        (_move(action="fly"), "action"),
        (_move(phase=3), "phase"),
    ],
)
def test_unusable_move_markers_raise_marker_error(text: str, field: str) -> None:
    with pytest.raises(MarkerError, match=field):
        read_move(text)
    assert parse_move(text) is None


@pytest.mark.parametrize("text", ["error", "", "[1, 2]", '{"event": "stop"}', "[[[[", "9" * 5000])
def test_other_strings_are_not_move_markers(text: str) -> None:
    assert read_move(text) is None and parse_move(text) is None


@given(st.text(max_size=200))
def test_parse_move_never_raises_on_any_text(text: str) -> None:
    parse_move(text)


KEYS = st.sampled_from(["move", "state", "x", "y", "action", "phase"])
VALUES = st.one_of(st.integers(), st.floats(), st.text(max_size=5), st.none())


@given(st.dictionaries(KEYS, VALUES))
def test_read_move_raises_only_its_own_error(fields: dict) -> None:
    try:
        marker = read_move(json.dumps(fields))
    except MarkerError:
        return
    if marker is not None:
        assert 0 <= marker.state < N_STATES and marker.move_id >= 0
