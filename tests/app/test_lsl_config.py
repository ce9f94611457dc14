"""Keeping a rig to its machine: the merged liblsl config, and that liblsl obeys it."""

from __future__ import annotations

import configparser
import os
import subprocess
import sys
from pathlib import Path

import pytest

from app import lsl_config
from app.errors import UserError


def test_scope_and_session_id_merge_into_the_users_config() -> None:
    base = "[lab]\nKnownPeers = {10.0.0.2}\n[tuning]\nTimeProbeCount = 10\n"
    text = lsl_config.merged_text(base, "machine", "rig-3")
    cfg = configparser.ConfigParser()
    cfg.optionxform = str
    cfg.read_string(text)
    # "machine" is TTL-0 multicast (liblsl's own machine scope reaches one process only)
    assert cfg["multicast"]["TTLOverride"] == "0"
    assert cfg["multicast"]["AddressesOverride"].startswith("{239.255.172.215")
    assert cfg["lab"]["SessionID"] == "rig-3"
    assert cfg["lab"]["KnownPeers"] == "{10.0.0.2}"  # the user's own settings are kept
    assert cfg["tuning"]["TimeProbeCount"] == "10"


def test_a_users_machine_scope_becomes_the_form_that_works() -> None:
    text = lsl_config.merged_text("[multicast]\nResolveScope = machine\n", "", "")
    assert "TTLOverride = 0" in text and "ResolveScope = site" in text


@pytest.mark.parametrize(("scope", "sid"), [("planet", ""), ("", "a b"), ("", "x" * 65)])
def test_bad_scope_or_session_id_is_one_line(scope: str, sid: str) -> None:
    with pytest.raises(UserError, match="LSL"):
        lsl_config.check(scope, sid)


def test_nothing_asked_changes_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LSLAPICFG", "/some/file.cfg")
    assert lsl_config.apply("", "") is None
    assert os.environ["LSLAPICFG"] == "/some/file.cfg"


@pytest.mark.lsl
@pytest.mark.slow  # waits out discovery timeouts, ~6 s
def test_a_stream_of_another_session_id_is_invisible(tmp_path: Path, source_id: str) -> None:
    """Two processes: an outlet under SessionID A; resolvers under A and under B."""
    code = """
import sys, time, pylsl
from app import lsl_config
lsl_config.apply("machine", sys.argv[1])
if sys.argv[2] == "serve":
    o = pylsl.StreamOutlet(pylsl.StreamInfo(sys.argv[3], "EEG", 1, 10, "float32", sys.argv[3]))
    print("up", flush=True); time.sleep(8)
else:
    print(len(pylsl.resolve_byprop("source_id", sys.argv[3], minimum=3,
                                   timeout=float(sys.argv[4]))))
"""
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    # three serving processes: liblsl's own machine scope would find one of them
    servers = [
        subprocess.Popen(
            [sys.executable, "-c", code, "rigA", "serve", source_id],
            env=env,
            stdout=subprocess.PIPE,
            text=True,
        )
        for _ in range(3)
    ]
    try:
        for server in servers:
            assert server.stdout.readline().strip() == "up"

        def found(session: str, timeout: float) -> int:
            run = subprocess.run(
                [sys.executable, "-c", code, session, "look", source_id, str(timeout)],
                env=env,
                capture_output=True,
                text=True,
                timeout=30,
            )
            return int(run.stdout.strip())

        assert found("rigA", 5.0) == 3  # returns once all three are found
        # A stream B could see would be found as fast as A finds its three (under a second on
        # loopback), and one is enough to fail: 2 s of looking, not 5, show that none is.
        assert found("rigB", 2.0) == 0
    finally:
        for server in servers:
            server.kill()
            server.wait()
            server.stdout.close()
