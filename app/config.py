"""Session configuration: one TOML file for everything, command-line flags override it.

See ``docs/session.example.toml`` for every key with its default. Unknown sections or keys,
and values of the wrong type, are refused with one line naming the file, the key and the fix.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from enum import StrEnum
from pathlib import Path
from typing import Any

from agent.errors import AgentInputError
from agent.settings import IRLSettings
from app import lsl_config
from app.errors import UserError
from app.streams.speed import check_speed

#: Shortest time between moves (timeline seconds): below it no one can watch a move, and
#: the session would flood its streams (--interval 1e-6).
MIN_MOVE_INTERVAL = 0.1

class Mode(StrEnum):
    """What a session block does (a marker's ``phase``, ``summary.json``'s ``mode``)."""

    CALIBRATION = "calibration"  # scripted moves with a set share of errors
    ONLINE = "online"  # the IRL agent learns from decoded ErrPs
    REPLAY = "replay"  # a recorded session decoded again


@dataclass(frozen=True)
class StreamsConfig:
    """LSL stream names."""

    prefix: str = "errp-irl"  # moves / errp / agent streams are "{prefix}-moves" etc.
    eeg: str = "errp-irl-synth"  # name of the EEG stream to decode
    eeg_type: str = "EEG"  # its LSL type, matched in any case (MNE-LSL's player says "eeg")
    truth: str = ""  # ground-truth marker stream ("" = none, a person; synth: "{eeg}-truth")
    resolve_timeout: float = 10.0  # seconds to wait for a stream to appear

    def moves(self) -> str:
        return f"{self.prefix}-moves"

    def errp(self) -> str:
        return f"{self.prefix}-errp"

    def agent(self) -> str:
        return f"{self.prefix}-agent"

    def labels(self) -> str:
        return f"{self.prefix}-labels"


@dataclass(frozen=True)
class LSLConfig:
    """Who hears the session's streams (liblsl settings; see docs/security.md)."""

    scope: str = ""  # "machine": this computer only; "" = liblsl's config (default: site)
    session_id: str = ""  # liblsl SessionID: only processes with the same one see each other


@dataclass(frozen=True)
class MontageConfig:
    """Channels: what the scope shows (the decoder takes its own from the model file)."""

    scope: tuple[str, ...] = ("Fz", "FCz", "Cz", "CPz", "Pz", "Oz")


@dataclass(frozen=True)
class DecoderConfig:
    """The decoder model and how long to wait for a decision."""

    model: str = ""  # skops model file written by `errp-irl calibrate`
    decision_timeout: float = 1.0  # s after a window's end before a move is undecodable
    remote: bool = False  # decisions from another process's ErrP stream ({prefix}-errp)
    # Refit the in-process decoder in the session on settled labels (app.session.coadaptation);
    # always on without a calibration block (the decoder starts untrained).
    coadapt: bool = False
    # What a calibration on the session's block uses; unset: the decoder's defaults
    # (decoder.calibration.N_PERMUTATIONS label rotations of the significance test, 0 skips
    # it; decoder.preprocessing.FilterSettings' band-pass; decoder.epochs.EpochSettings'
    # window). A model file carries its own chain, which online decoding and pacing follow.
    permutations: int | None = None
    l_freq: float | None = None  # band-pass edges, Hz
    h_freq: float | None = None
    tmin: float | None = None  # epoch window after each move's marker, s
    tmax: float | None = None

    def calibration_settings(self) -> dict[str, Any]:
        """Keyword arguments of :func:`decoder.calibration.calibrate` for a block."""
        from decoder.calibration import N_PERMUTATIONS
        from decoder.epochs import EpochSettings
        from decoder.preprocessing import FilterSettings

        band = {
            k: v for k, v in (("l_freq", self.l_freq), ("h_freq", self.h_freq)) if v is not None
        }
        window = {k: v for k, v in (("tmin", self.tmin), ("tmax", self.tmax)) if v is not None}
        return {
            "filter_settings": FilterSettings(**band),
            "epoch_settings": EpochSettings(**window),
            "n_permutations": N_PERMUTATIONS if self.permutations is None else self.permutations,
        }


CALIBRATION_ERRORS = 25  # enough error epochs for a cross-validated decoder (docs/session.md)


@dataclass(frozen=True)
class TaskConfig:
    """What the agent must learn and how the calibration block is scripted."""

    trajectory: int = 1
    trajectories_file: str = ""  # "" = the packaged agent/data/trajectories.toml
    calibration_moves: int = 120
    # Scripted erroneous moves of a calibration block (exactly); None = CALIBRATION_ERRORS, or
    # half the block when the block is too short for that many (a wrong move needs a right one
    # after it).
    calibration_errors: int | None = None

    @property
    def scripted_errors(self) -> int:
        """The number of wrong moves the calibration block scripts."""
        if self.calibration_errors is None:
            return min(CALIBRATION_ERRORS, self.calibration_moves // 2)
        return self.calibration_errors


@dataclass(frozen=True)
class PacingConfig:
    """Timing, in session-timeline seconds."""

    move_interval: float = 1.5
    iteration_pause: float = 1.5
    lead_in: float = 3.0  # before the first move (filter settling)
    speed: float = 1.0  # timeline speed (> 1 only with the synthetic subject)
    clock_origin: float = 0.0  # LSL time where an accelerated timeline starts (0 = now)


@dataclass(frozen=True)
class IRLConfig(IRLSettings):
    """``[irl]``: the online learner's settings (:class:`agent.settings.IRLSettings`, where
    each default is written) and the session's time budget.

    ``max_rollout_moves`` left out (or 0 in the file): the demonstration's length + 5.
    """

    budget_minutes: float = 0.0  # > 0: also at most this many minutes of watched moves
    evidence: str = "scores"  # "scores" (the decoder's calibrated score) or "decisions" (hard)

    def settings(self, move_interval: float) -> IRLSettings:
        """The learner's settings, the watched budget cut to ``budget_minutes`` of moves."""
        budget = self.watched_budget
        if self.budget_minutes > 0:
            budget = min(budget, max(1, int(self.budget_minutes * 60.0 / move_interval)))
        values = {f.name: getattr(self, f.name) for f in fields(IRLSettings)}
        return IRLSettings(**{**values, "watched_budget": budget})


@dataclass(frozen=True)
class DisplayConfig:
    """The participant's window (see app.gui.participant)."""

    participant: bool = True  # open the participant window (with the GUI)
    screen: int = -1  # screen index for it (-1: windowed on the default screen)
    offset_ms: float = 0.0  # light on screen minus frame swap (errp-irl check-display)
    photodiode: bool = False  # the light-sensor patch, bottom-left, toggling on every move
    show_demonstration: bool = False  # reveal the demonstrated path (only if the protocol does)
    graphics: str = "auto"  # Qt Quick backend: auto, opengl or software


@dataclass(frozen=True)
class CheckConfig:
    """The montage check a session runs on its EEG stream before the first move."""

    seconds: float = 10.0  # how long to record for it (0: no check)
    ignore: bool = False  # calibrate even on a failing montage (--ignore-check)


@dataclass(frozen=True)
class BidsConfig:
    """What ``errp-irl export-bids --config`` writes into dataset_description.json."""

    name: str = ""  # dataset name ("" leaves mne-bids' default)
    authors: tuple[str, ...] = ()


@dataclass(frozen=True)
class SessionConfig:
    """A whole session."""

    mode: Mode = Mode.ONLINE
    out: str = "runs/session-{time}"  # {time}: the start time, a fresh folder per session
    gui: bool = True
    seed: int = 0
    record: bool = True
    on_recording_failure: str = "stop"  # the recording fails (full disk): "stop" or "pause"
    streams: StreamsConfig = field(default_factory=StreamsConfig)
    lsl: LSLConfig = field(default_factory=LSLConfig)
    montage: MontageConfig = field(default_factory=MontageConfig)
    decoder: DecoderConfig = field(default_factory=DecoderConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    pacing: PacingConfig = field(default_factory=PacingConfig)
    irl: IRLConfig = field(default_factory=IRLConfig)
    display: DisplayConfig = field(default_factory=DisplayConfig)
    check: CheckConfig = field(default_factory=CheckConfig)
    bids: BidsConfig = field(default_factory=BidsConfig)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (for the session folder's ``config.json``)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if hasattr(value, "__dataclass_fields__"):
                out[f.name] = {g.name: _plain(getattr(value, g.name)) for g in fields(value)}
            else:
                out[f.name] = _plain(value)
        return out


@dataclass(frozen=True)
class SyntheticDefaults:
    """Defaults of a run on the built-in synthetic subject (``errp-irl demo``, ``simulate
    --task closed-loop``) where they differ from a session with a person: an easy subject,
    a short calibration block and short pauses between rollouts keep ``demo --fast`` under
    two minutes."""

    snr: float = 2.0  # ErrP strength (1 = the synthetic subject's typical one)
    channels: int = 32  # cap size
    calibration_moves: int = 80
    iteration_pause: float = 0.75


#: The one set of synthetic-subject defaults.
SYNTHETIC = SyntheticDefaults()


def synthetic_defaults(config: SessionConfig) -> SessionConfig:
    """``config`` with the synthetic subject's calibration length and pauses."""
    return override(
        config,
        task_calibration_moves=SYNTHETIC.calibration_moves,
        pacing_iteration_pause=SYNTHETIC.iteration_pause,
    )


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


#: The modes a session config may ask for (a replay is a command of its own).
MODES = (Mode.CALIBRATION, Mode.ONLINE)


def _coerce(value: Any, default: Any, where: str) -> Any:
    """Check ``value`` against the type of ``default``."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise UserError(f"{where} must be true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise UserError(f"{where} must be an integer, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise UserError(f"{where} must be a number, got {value!r}")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise UserError(f"{where} must be a string, got {value!r}")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise UserError(f"{where} must be a list of strings, got {value!r}")
        return tuple(value)
    return value


def _apply(obj: Any, values: dict[str, Any], where: str, prefix: str = "") -> Any:
    known = {f.name: f for f in fields(obj)}
    changes: dict[str, Any] = {}
    for key, value in values.items():
        if key not in known:
            raise UserError(
                f"unknown key {key!r} in {where}: known keys are {', '.join(sorted(known))}"
            )
        current = getattr(obj, key)
        if hasattr(current, "__dataclass_fields__"):
            if not isinstance(value, dict):
                raise UserError(f"{where} [{key}] must be a table")
            changes[key] = _apply(current, value, f"[{key}] of {where}", f"{key}.")
        elif key in _OPTIONAL:
            # TOML has no null: a key left out is unset (for a count, 0 is unset too).
            kind = _OPTIONAL[key]
            changes[key] = _coerce(value, kind(0), f"{key} in {where}")
            if key in _ZERO_IS_UNSET and changes[key] == 0:
                changes[key] = None
        else:
            changes[key] = _coerce(value, current, f"{key} in {where}")
        if isinstance(changes[key], float) and not math.isfinite(changes[key]):
            raise UserError(f"{prefix}{key} must be a finite number, got {changes[key]!r}")
    try:
        return replace(obj, **changes)
    except AgentInputError as exc:  # a section that checks itself (agent.settings)
        raise UserError(f"{prefix}{exc}") from None


#: Keys whose value may be unset (``None``, their default), with their type.
_OPTIONAL = {
    "max_rollout_moves": int,
    "permutations": int,
    "l_freq": float,
    "h_freq": float,
    "tmin": float,
    "tmax": float,
    "calibration_errors": int,
}
_ZERO_IS_UNSET = frozenset({"max_rollout_moves"})


def load_config(path: str | Path | None) -> SessionConfig:
    """Read a TOML config (``None``: all defaults) and validate it."""
    config = SessionConfig()
    if path is None:
        return validate(config)
    file = Path(path)
    if not file.is_file():
        raise UserError(f"config file not found: {file} (see docs/session.example.toml)")
    try:
        data = tomllib.loads(file.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"{file} is not valid TOML ({exc}): fix the syntax") from None
    return validate(_apply(config, data, str(file)))


def override(config: SessionConfig, **flags: Any) -> SessionConfig:
    """Apply command-line flags; ``None`` means "not given". Keys are ``section_key`` or top-level.

    Example: ``override(cfg, mode="online", pacing_speed=4.0, decoder_model="m.skops")``.
    """
    top: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    section_names = {
        f.name for f in fields(config) if hasattr(getattr(config, f.name), "__dataclass_fields__")
    }
    for key, value in flags.items():
        if value is None:
            continue
        section, _, sub = key.partition("_")
        if sub and section in section_names:
            nested.setdefault(section, {})[sub] = value
        else:
            top[key] = value
    return validate(_apply(config, {**top, **nested}, "the command-line flags"))


#: What a decoding is to the agent: a hard decision or the decoder's score.
EVIDENCE = ("decisions", "scores")


def _non_finite(obj: Any, where: str = "") -> str | None:
    """Dotted name of the first float of ``obj`` (a config dataclass) that is inf or NaN."""
    for f in fields(obj):
        value = getattr(obj, f.name)
        name = f"{where}{f.name}"
        if hasattr(value, "__dataclass_fields__"):
            bad = _non_finite(value, f"{name}.")
            if bad:
                return bad
        elif isinstance(value, float) and not math.isfinite(value):
            return name
    return None


def _with_nul(obj: Any, where: str = "") -> str | None:
    """Dotted name of the first text of ``obj`` that holds a NUL character (no path, stream
    name or label may: the OS and liblsl cut or refuse them)."""
    for f in fields(obj):
        value = getattr(obj, f.name)
        name = f"{where}{f.name}"
        if hasattr(value, "__dataclass_fields__"):
            bad = _with_nul(value, f"{name}.")
            if bad:
                return bad
        texts = value if isinstance(value, tuple | list) else [value]
        if any(isinstance(t, str) and "\0" in t for t in texts):
            return name
    return None


#: Longest montage check (seconds): a check is a look at the signal, not a recording.
MAX_CHECK_SECONDS = 600.0


def _check_trajectories_file(path: Path) -> None:
    """Refuse a trajectory file that is not a regular file or too large to be one, before any
    stream is looked for (the file itself is read, and a missing one said, when the block is
    built)."""
    from agent.demonstrations import MAX_TRAJECTORY_BYTES

    if not path.exists():
        return
    if not path.is_file():
        raise UserError(f"task.trajectories_file {path} is not a regular file (*.toml)")
    if path.stat().st_size > MAX_TRAJECTORY_BYTES:
        raise UserError(
            f"task.trajectories_file {path} is larger than {MAX_TRAJECTORY_BYTES // 1000} kB: "
            "it is no trajectory file"
        )


def validate(config: SessionConfig) -> SessionConfig:
    """Refuse values that are well-typed but meaningless (before anything is started).

    Every float must be finite (an infinite move interval hangs the session, a NaN pause
    never ends); every number must be in the range where it means something.
    """
    bad = _non_finite(config)
    if bad:
        raise UserError(f"{bad} must be a finite number, got {_get(config, bad)!r}")
    bad = _with_nul(config)
    if bad:
        raise UserError(f"{bad} holds a NUL character (\\0): remove it")
    if config.mode not in MODES:
        raise UserError(f"mode {str(config.mode)!r} is not one of {', '.join(MODES)}")
    if config.on_recording_failure not in ("stop", "pause"):
        raise UserError(
            f"on_recording_failure {config.on_recording_failure!r} is not one of stop, pause"
        )
    if config.seed < 0:
        raise UserError(f"seed must be >= 0 (a numpy seed), got {config.seed}")
    if not config.out.strip():
        raise UserError("out must name a session folder, got an empty string")
    out = Path(config.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"out {config.out!r} is a file, not a folder: choose a folder name")
    s = config.streams
    if not s.resolve_timeout > 0:
        raise UserError(f"streams.resolve_timeout must be > 0 s, got {s.resolve_timeout}")
    for key in ("prefix", "eeg", "eeg_type"):
        if not getattr(s, key).strip():
            raise UserError(f"streams.{key} must not be empty")
    lsl_config.check(config.lsl.scope, config.lsl.session_id)
    p = config.pacing
    if not p.move_interval >= MIN_MOVE_INTERVAL:
        raise UserError(
            f"pacing.move_interval must be at least {MIN_MOVE_INTERVAL:g} s (a move a person "
            f"can watch), got {p.move_interval:g}"
        )
    if p.iteration_pause < 0 or p.lead_in < 0:
        raise UserError("pacing.iteration_pause and pacing.lead_in must be >= 0 s")
    try:
        check_speed(p.speed)
    except UserError as exc:
        raise UserError(f"pacing.speed: {exc}") from None
    if p.clock_origin < 0:
        raise UserError(f"pacing.clock_origin must be an LSL time >= 0, got {p.clock_origin}")
    t = config.task
    if t.trajectories_file:
        _check_trajectories_file(Path(t.trajectories_file))
    if t.trajectory < 1:
        raise UserError(f"task.trajectory must be >= 1, got {t.trajectory}")
    if t.calibration_moves < 0:
        raise UserError(
            "task.calibration_moves must be 0 (no calibration block: the decoder learns in "
            "the session) or more"
        )
    if t.calibration_errors is not None and not 0 <= t.calibration_errors <= (
        t.calibration_moves // 2
    ):
        raise UserError(
            f"task.calibration_errors must be between 0 and task.calibration_moves // 2 = "
            f"{t.calibration_moves // 2} (each wrong move is followed by a right one), got "
            f"{t.calibration_errors}"
        )
    if config.irl.budget_minutes < 0:
        raise UserError("irl.budget_minutes must be >= 0 (0: no time budget)")
    if config.irl.evidence not in EVIDENCE:
        raise UserError(
            f"irl.evidence {config.irl.evidence!r} is not one of {', '.join(EVIDENCE)}"
        )
    if not config.decoder.decision_timeout > 0:
        raise UserError("decoder.decision_timeout must be > 0 s")
    d = config.decoder
    if d.permutations is not None and d.permutations < 0:
        raise UserError("decoder.permutations must be >= 0 (0 skips the significance test)")
    if d.l_freq is not None and d.h_freq is not None and not 0 <= d.l_freq < d.h_freq:
        raise UserError(
            f"decoder.l_freq ({d.l_freq}) and decoder.h_freq ({d.h_freq}) must satisfy "
            "0 <= l_freq < h_freq (Hz)"
        )
    if d.tmin is not None and d.tmax is not None and not d.tmin < d.tmax:
        raise UserError(f"decoder.tmin ({d.tmin}) must be below decoder.tmax ({d.tmax}) s")
    if d.tmax is not None and not d.tmax > 0:
        raise UserError(f"decoder.tmax must be > 0 s, got {d.tmax}")
    if config.display.graphics not in ("auto", "opengl", "software"):
        raise UserError("display.graphics must be auto, opengl or software")
    if config.check.seconds != 0 and not 2 <= config.check.seconds <= MAX_CHECK_SECONDS:
        raise UserError(
            f"check.seconds must be 0 (no check) or 2 to {MAX_CHECK_SECONDS:g} s, got "
            f"{config.check.seconds:g}"
        )
    if abs(config.display.offset_ms) > 200:
        raise UserError("display.offset_ms must be within ±200 ms (measure it: check-display)")
    return replace(config, mode=Mode(config.mode))


def _get(config: SessionConfig, dotted: str) -> Any:
    value: Any = config
    for part in dotted.split("."):
        value = getattr(value, part)
    return value
