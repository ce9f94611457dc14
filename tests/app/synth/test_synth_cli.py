"""``errp-irl synth --duration`` ends by itself (closed loop, no agent on the network)."""

from __future__ import annotations

import pytest

from app.cli import main

pytestmark = pytest.mark.lsl


@pytest.mark.timeout(30)
def test_synth_duration_ends_without_an_agent(
    source_id: str, capsys: pytest.CaptureFixture[str]
) -> None:
    name = source_id.replace("_", "-")
    argv = ["synth", "--duration", "0.5", "--name", name, "--source-id", source_id]
    assert main(argv) == 0
    err = capsys.readouterr().err
    # 0.5 s at 512 Hz: the closing line reports what was pushed
    assert "pushed 25" in err and "0 moves" in err
