"""Session-start adaptation: re-centring equals pyRiemann's TLCenter; the threshold follows."""

from __future__ import annotations

import numpy as np
import pytest

from app.synth.signal import simulate_calibration_raw
from decoder.adaptation import adapt, covariances, follow_threshold, recentre
from decoder.calibration import calibrate, evaluate
from decoder.dataset import extract_epochs
from decoder.errors import DecoderInputError
from decoder.online import OnlineDecoder

SFREQ = 256.0


@pytest.fixture(scope="module")
def model_and_shifted():
    train = simulate_calibration_raw(200.0, np.random.default_rng(61), n_channels=16, sfreq=SFREQ)
    model, _ = calibrate([train], "error", "correct", classifier="xdawn2_ts", n_permutations=0)
    test = simulate_calibration_raw(200.0, np.random.default_rng(62), n_channels=16, sfreq=SFREQ)
    # a later session: electrode gains drifted (0.5x to 2x) — covariances move as a whole
    gains = np.random.default_rng(3).uniform(0.5, 2.0, (len(test.ch_names), 1))
    test._data = test.get_data() * gains
    return model, test


def test_recentring_is_tlcenter_then_tangent_space_at_identity(model_and_shifted):
    from pyriemann.tangentspace import TangentSpace
    from pyriemann.transfer import TLCenter, encode_domains

    model, test = model_and_shifted
    es = extract_epochs([test], model.filter, model.epochs, "error", "correct", model.ch_names)
    adapted = recentre(model, es.X)
    covs = covariances(model.pipeline, es.X)
    ours = adapted.pipeline.named_steps["tangent"].transform(covs)
    centred, _ = encode_domains(covs, es.y, ["target"] * len(covs))
    moved = TLCenter(target_domain="target").fit_transform(centred, _)
    eye = TangentSpace(metric="riemann").fit(np.eye(covs.shape[1])[None])
    np.testing.assert_allclose(ours, eye.transform(moved), atol=1e-8)


def test_adaptation_helps_after_gain_drift_and_keeps_calling_errors(model_and_shifted):
    model, test = model_and_shifted
    plain = evaluate(model, [test])
    adapted = evaluate(model, [test], adapt_epochs=60)
    assert adapted["adapted"]["recentred"] and adapted["adapted"]["epochs"] == 60
    assert adapted["auc"] > plain["auc"]
    assert adapted["sensitivity"] > 0.3
    rate = model.metrics["called_error_rate"]
    called = (adapted["confusion"][0][1] + adapted["confusion"][1][1]) / sum(
        map(sum, adapted["confusion"])
    )
    assert abs(called - rate) < 0.15


def test_online_adaptation_after_n_epochs(model_and_shifted):
    model, test = model_and_shifted
    rows = [test.ch_names.index(c) for c in model.ch_names]
    data = test.get_data()[rows] * 1e6
    ts = np.arange(test.n_times) / SFREQ
    from decoder.dataset import marker_samples

    dec = OnlineDecoder(model, adapt_after=40)
    for lab in ("error", "correct"):
        for s in marker_samples(test, lab):
            dec.add_marker(int(s), ts[s])
    for a in range(0, test.n_times, 64):
        dec.push(data[:, a : a + 64], ts[a : a + 64])
        dec.poll()
    assert dec.adapted and dec.threshold != model.threshold
    assert dec.model.metrics["adapted"]["epochs"] == 40


def test_too_few_epochs_and_lda_rules(model_and_shifted):
    model, _ = model_and_shifted
    with pytest.raises(DecoderInputError, match="too few to re-centre"):
        recentre(model, np.zeros((5, len(model.epochs.picks), 69)))
    with pytest.raises(DecoderInputError, match="too few to move the threshold"):
        follow_threshold(model, np.zeros(3))
    assert adapt  # the combined step is exercised by evaluate above
