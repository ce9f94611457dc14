"""Which machines hear the session's LSL streams: the liblsl config errp-irl runs with.

LSL has no authentication: every outlet serves its samples over TCP to whoever connects, and
by default (``ResolveScope = site``) announces itself by multicast to the whole local network,
so two rigs on one network with the same stream names would cross-talk. Two liblsl settings
keep a rig to itself (see docs/security.md):

* "machine": streams are discovered on this machine only (discovery multicast with TTL 0:
  liblsl's own ``ResolveScope = machine`` reaches one process only, see :data:`MACHINE_ONLY`);
* ``[lab] SessionID = <rig>``: only processes with the same SessionID see each other.

:func:`apply` merges them into the liblsl config the user already has (``$LSLAPICFG``,
``./lsl_api.cfg``, ``~/lsl_api/lsl_api.cfg``, ``/etc/lsl_api/lsl_api.cfg``, else ours) and
points ``$LSLAPICFG`` at the result. liblsl reads its config once, when the first stream,
inlet or resolver is made: call it before that (the command line does, first thing).
"""

from __future__ import annotations

import configparser
import hashlib
import io
import os
import re
import tempfile
from pathlib import Path

from app.errors import UserError

#: liblsl's ResolveScope values, narrowest first.
SCOPES = ("machine", "link", "site", "organization", "global")
_SESSION_ID = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")
#: Our default config (log level only), used when the user has none.
OWN_CFG = Path(__file__).with_name("lsl_api.cfg")


def check(scope: str, session_id: str) -> None:
    """Refuse a scope liblsl does not know, or a SessionID with odd characters."""
    if scope and scope not in SCOPES:
        raise UserError(f"LSL scope {scope!r} is not one of {', '.join(SCOPES)}")
    if session_id and not _SESSION_ID.match(session_id):
        raise UserError(f"LSL session id {session_id!r}: use 1-64 letters, digits, '_', '.' or '-'")


def user_config() -> Path | None:
    """The liblsl config file liblsl itself would read (``None``: none)."""
    env = os.environ.get("LSLAPICFG")
    if env:
        return Path(env) if Path(env).is_file() else None
    for path in (
        Path("lsl_api.cfg"),
        Path.home() / "lsl_api" / "lsl_api.cfg",
        Path("/etc/lsl_api/lsl_api.cfg"),
    ):
        if path.is_file():
            return path
    return None


#: Our "machine" scope: liblsl's site-scope multicast groups sent with TTL 0, which the IP
#: stack never lets leave the host. (liblsl's own ``ResolveScope = machine`` sends discovery
#: queries to 127.0.0.1:16571 by unicast, which reaches ONE of the processes listening on
#: that port: with three synthetic subjects running, a resolver found 1 of the 3; with TTL-0
#: multicast it found all of them.)
MACHINE_ONLY = {
    "ResolveScope": "site",
    "AddressesOverride": "{239.255.172.215, FF05:113D:6FDD:2C17:A643:FFE2:1BD1:3CD2}",
    "TTLOverride": "0",
}


def merged_text(base: str, scope: str, session_id: str) -> str:
    """``base`` (an lsl_api.cfg) with the scope (``"machine"``: :data:`MACHINE_ONLY`) and
    ``SessionID`` set."""
    parser = configparser.ConfigParser(interpolation=None, strict=False)
    parser.optionxform = str  # liblsl keys are case-sensitive
    parser.read_string(base)
    if scope:
        parser.setdefault("multicast", {})
        section = parser["multicast"]
        for key in ("AddressesOverride", "TTLOverride"):
            section.pop(key, None)
        if scope == "machine":
            section.update(MACHINE_ONLY)
        else:
            section["ResolveScope"] = scope
    elif parser.has_section("multicast") and parser["multicast"].get("ResolveScope") == "machine":
        # a user's ResolveScope = machine: keep its promise with the TTL-0 form that works
        parser["multicast"].update(MACHINE_ONLY)
    if session_id:
        parser.setdefault("lab", {})
        parser["lab"]["SessionID"] = session_id
    out = io.StringIO()
    parser.write(out)
    return out.getvalue()


def apply(scope: str = "", session_id: str = "") -> Path | None:
    """Make liblsl run with ``scope`` and ``session_id`` (empty: leave as configured).

    Returns the config file now in ``$LSLAPICFG`` (``None`` when nothing was asked).
    """
    check(scope, session_id)
    base_file = user_config() or OWN_CFG
    if not (scope or session_id) and not _machine_scope(base_file):
        return None
    try:
        base = base_file.read_text(encoding="utf-8")
        text = merged_text(base, scope, session_id)
    except (OSError, UnicodeDecodeError, configparser.Error) as exc:
        raise UserError(f"cannot read the liblsl config {base_file}: {exc}") from None
    folder = Path(tempfile.gettempdir()) / f"errp-irl-lsl-{os.getuid()}"
    folder.mkdir(mode=0o700, exist_ok=True)
    path = folder / f"lsl_api-{hashlib.sha256(text.encode()).hexdigest()[:16]}.cfg"
    if not path.is_file():
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    os.environ["LSLAPICFG"] = str(path)
    return path


def _machine_scope(path: Path) -> bool:
    """Whether a liblsl config asks for liblsl's own (unreliable) ``ResolveScope = machine``."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return False
    return re.search(r"(?m)^\s*ResolveScope\s*=\s*machine\s*$", text) is not None
