"""Model files: skops round trip, refusal of foreign, truncated or tampered files."""

from __future__ import annotations

import os
import pickle
import zipfile

import mne
import numpy as np
import pytest
import skops.io as sio

from decoder.calibration import evaluate
from decoder.errors import DecoderInputError
from decoder.persistence import FORMAT, FORMAT_VERSION, _digest, load_model, save_model


@pytest.fixture
def model_and_raw(model_and_test):
    """The decoder tests' shared model (tests/decoder/conftest.py) and a recording of its
    channels at its rate."""
    return model_and_test


def test_round_trip_keeps_predictions_and_metadata(model_and_raw, tmp_path):
    model, raw = model_and_raw
    path = save_model(model, tmp_path / "m.errp")
    back = load_model(path)
    assert back.metadata() == model.metadata()
    X = np.random.default_rng(0).normal(0, 5, (7, len(model.epochs.picks), 205))  # 256 Hz
    np.testing.assert_array_equal(back.p_error(X), model.p_error(X))
    assert set(back.versions) >= {"mne", "scikit-learn", "pyriemann", "numpy"}
    assert back.ch_names == raw.ch_names and back.sfreq == 256.0


@pytest.mark.parametrize("name", ["stack", "xdawn4_ts", "bins_lda", "lda"])
def test_every_candidate_round_trips_through_skops(model_and_raw, tmp_path, name):
    """Each candidate calibration can choose is on the allow-list, windows included."""
    from dataclasses import replace

    from decoder.classifiers import make_classifier

    model, _ = model_and_raw
    rng = np.random.default_rng(1)
    n_picks, n_times = len(model.epochs.picks), 205
    X = rng.normal(0, 5, (60, n_picks, n_times))
    y = np.repeat([0, 1], 30)
    X[y == 1, :, 60:120] += 3.0
    pipeline = make_classifier(name, n_picks, model.epochs.tmin, 256.0).fit(X, y)
    fitted = replace(model, pipeline=pipeline, classifier=name)
    back = load_model(save_model(fitted, tmp_path / f"{name}.errp"))
    np.testing.assert_array_equal(back.p_error(X), fitted.p_error(X))


def _rewrite_member(src, dst, member, transform):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            zout.writestr(item, transform(data) if item.filename == member else data)


def test_tampered_metadata_is_refused(model_and_raw, tmp_path):
    model, _ = model_and_raw
    good = save_model(model, tmp_path / "m.errp")
    with zipfile.ZipFile(good) as z:
        schema = z.read("schema.json")
    assert b"threshold" in schema
    bad = tmp_path / "edited.errp"
    _rewrite_member(good, bad, "schema.json", lambda b: b.replace(b"threshold", b"threshOld"))
    with pytest.raises(DecoderInputError, match="modified or damaged"):
        load_model(bad)


def test_truncated_and_foreign_files_are_refused(model_and_raw, tmp_path):
    model, _ = model_and_raw
    good = save_model(model, tmp_path / "m.errp")
    data = good.read_bytes()
    (tmp_path / "cut.errp").write_bytes(data[: len(data) // 2])
    with pytest.raises(DecoderInputError, match="not an errp-irl model"):
        load_model(tmp_path / "cut.errp")
    (tmp_path / "p.errp").write_bytes(pickle.dumps({"format": FORMAT}))
    with pytest.raises(DecoderInputError, match="not a skops archive"):
        load_model(tmp_path / "p.errp")
    sio.dump({"hello": 1}, tmp_path / "other.skops")
    with pytest.raises(DecoderInputError, match="no errp-irl format tag"):
        load_model(tmp_path / "other.skops")
    with pytest.raises(DecoderInputError, match="not found"):
        load_model(tmp_path / "absent.errp")


def test_hostile_types_refused_without_executing(tmp_path):
    """A file whose digest is right but whose pipeline needs os.system is never loaded."""
    inner = sio.dumps({"payload": os.system})
    meta = "{}"
    bundle = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "metadata": meta,
        "pipeline": inner,
        "sha256": _digest(meta, inner),
    }
    sio.dump(bundle, tmp_path / "evil.errp")
    with pytest.raises(DecoderInputError, match=r"outside the allow-list.*system"):
        load_model(tmp_path / "evil.errp")
    sio.dump({"format": FORMAT, "x": os.system}, tmp_path / "evil2.errp")
    with pytest.raises(DecoderInputError, match="refused unloaded"):
        load_model(tmp_path / "evil2.errp")


def test_other_channels_or_rate_refused(model_and_raw):
    model, raw = model_and_raw
    with pytest.raises(DecoderInputError, match="sampled at 128 Hz but the model expects 256"):
        evaluate(model, [raw.copy().resample(128.0, verbose=False)])
    renamed = raw.copy().rename_channels({"Fz": "AFz"})
    with pytest.raises(DecoderInputError, match="lacks the model's EEG channels Fz"):
        evaluate(model, [renamed])
    last = raw.ch_names[-1]
    fewer = raw.copy().drop_channels([last])
    with pytest.raises(DecoderInputError, match=f"lacks the model's EEG channels {last}"):
        model.check_raw(fewer)
    # order and extra non-EEG channels do not matter: channels are picked by name
    reordered = raw.copy().reorder_channels([*raw.ch_names[1:], raw.ch_names[0]])
    model.check_raw(reordered)
    eog = mne.io.RawArray(
        np.zeros((1, raw.n_times)), mne.create_info(["EOG1"], 256.0, "eog"), verbose=False
    )
    model.check_raw(raw.copy().add_channels([eog], force_update_info=True))
    typed = raw.copy().set_channel_types({"Fz": "misc"}, on_unit_change="ignore")
    with pytest.raises(DecoderInputError, match="EEG in the model but misc"):
        model.check_raw(typed)
    model.check_stream(raw.ch_names, 256.0)
    with pytest.raises(DecoderInputError, match="EEG stream is sampled at 512 Hz"):
        model.check_stream(raw.ch_names, 512.0)
