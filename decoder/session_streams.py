"""Which streams of an XDF file belong to the session that wrote it.

A session's recorder binds to the streams the session resolved (its own outlets, the EEG
source it connected to, a truth or ErrP stream of another process) and lists them in the
file header, under ``<errp_irl_session>``: the session id and, per stream, its name, type,
source id and LSL uid. Offline tools read only those streams, so a stream of another
process that happened to carry a session's name (a second session with the same prefix, a
spoofer) can never be taken for the session's own. A file without that list (LabRecorder,
``errp-irl record``, another program) is read whole.

The header looks like::

    <info>...<errp_irl_session><id>errp-irl-3f9c1a2b</id>
      <stream><name>errp-irl-moves</name><type>Markers</type>
              <source_id>errp-irl-3f9c1a2b-moves</source_id><uid>...</uid></stream>
      ...</errp_irl_session></info>
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from xml.sax.saxutils import escape

#: The element of the XDF file header that lists a session's streams.
HEADER_TAG = "errp_irl_session"
_FIELDS = ("name", "type", "source_id", "uid")


def header_xml(session_id: str, streams: Iterable[Mapping[str, str]]) -> str:
    """The ``<errp_irl_session>`` element for a file header.

    ``streams`` are mappings with ``name``, ``type``, ``source_id`` and ``uid``.
    """
    items = "".join(
        "<stream>"
        + "".join(f"<{k}>{escape(str(s.get(k, '')))}</{k}>" for k in _FIELDS)
        + "</stream>"
        for s in streams
    )
    return f"<{HEADER_TAG}><id>{escape(session_id)}</id>{items}</{HEADER_TAG}>"


def _text(d: Mapping, key: str) -> str:
    value = d.get(key)
    if isinstance(value, list) and value and isinstance(value[0], str):
        return value[0]
    return ""


def listed_streams(header: Mapping | None) -> list[dict[str, str]] | None:
    """The streams a header lists as the session's own (``None``: the header lists none).

    ``header`` is the file header as :func:`pyxdf.load_xdf` returns it.
    """
    try:
        session = header["info"][HEADER_TAG][0]  # type: ignore[index]
    except (KeyError, IndexError, TypeError):
        return None
    if not isinstance(session, Mapping):
        return None
    items = session.get("stream") or []
    return [{k: _text(s, k) for k in _FIELDS} for s in items if isinstance(s, Mapping)]


def is_listed(info: Mapping, listed: list[dict[str, str]]) -> bool:
    """Whether a stream (its pyxdf ``info`` dict) is one of ``listed``.

    The same LSL outlet (uid), or the same source (source id and name: a stream that came
    back after a loss with another shape is a new stream in the file, with a new uid).
    """
    uid, sid, name = _text(info, "uid"), _text(info, "source_id"), _text(info, "name")
    for s in listed:
        if uid and uid == s["uid"]:
            return True
        if sid and sid == s["source_id"] and name == s["name"]:
            return True
    return False


def own_streams(streams: list[dict], header: Mapping | None) -> list[dict]:
    """The streams of ``streams`` (pyxdf's) the header lists; all of them when it lists none."""
    listed = listed_streams(header)
    if listed is None:
        return streams
    return [s for s in streams if is_listed(s.get("info") or {}, listed)]
