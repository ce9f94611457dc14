"""The package layout keeps its promises: imports point one way, tests cannot shadow packages."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _imports(package: str) -> dict[str, set[str]]:
    """Every module of ``package`` → the modules it imports (at any depth of the file)."""
    out: dict[str, set[str]] = {}
    base = ROOT / package.replace(".", "/")
    for path in base.rglob("*.py") if base.is_dir() else [base.with_suffix(".py")]:
        module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
        names: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module)
        out[module] = names
    return out


@pytest.mark.parametrize(
    ("package", "forbidden"),
    [
        ("app.session", ("app.gui", "app.commands")),
        ("app.streams", ("app.session", "app.gui", "app.recording", "app.commands")),
        ("app.recording", ("app.session", "app.gui", "app.commands")),
        ("app.synth", ("app.session", "app.gui", "app.commands")),
        ("app.analysis", ("app.session", "app.gui", "app.commands")),
        ("app.config", ("app.session", "app.gui", "app.commands")),
        ("agent", ("app", "decoder")),
        ("decoder", ("app", "agent")),
    ],
)
def test_imports_point_one_way(package: str, forbidden: tuple[str, ...]) -> None:
    bad = {
        module: sorted(n for n in names if any(n == f or n.startswith(f + ".") for f in forbidden))
        for module, names in _imports(package).items()
    }
    assert {m: n for m, n in bad.items() if n} == {}


def test_session_code_never_reads_back_its_own_streams() -> None:
    # The session publishes moves, labels, decisions and agent events; it never opens an
    # inlet on them (the decoder and the subject are told by method calls).
    for module, names in _imports("app.session").items():
        if module in ("app.session.ports",):
            continue  # the remote-decoder and truth ports listen to OTHER processes
        assert "app.streams.inlet" not in names, module
    tree = ast.parse((ROOT / "app" / "session" / "ports.py").read_text(encoding="utf-8"))
    opening = {
        cls.name
        for cls in ast.walk(tree)
        if isinstance(cls, ast.ClassDef)
        for call in ast.walk(cls)
        if isinstance(call, ast.Call) and getattr(call.func, "id", None) == "Inlet"
    }
    assert opening == {"ErrPStreamDecisions", "TruthInlet"}  # other processes' streams only


def test_test_folders_are_not_packages() -> None:
    # A tests/decoder/__init__.py with tests/ on sys.path would shadow the real package.
    assert not list((ROOT / "tests").rglob("__init__.py"))
    import decoder

    assert Path(decoder.__file__).resolve().parent == ROOT / "decoder"
