"""Everything live: LSL streams, synthetic subject, replay, recorder, session, GUI, CLI."""
