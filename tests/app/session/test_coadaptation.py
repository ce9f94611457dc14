"""The decoder learns in the session: without a calibration block it starts untrained and
learns from the session's settled labels; with one, refits are judged on held-back epochs."""

from __future__ import annotations

import pytest

from app.config import SessionConfig, override
from app.errors import UserError
from app.session.closed_loop import simulate_run


def test_a_session_without_calibration_learns_its_decoder(offline_config) -> None:
    s = simulate_run(offline_config(0, task={"calibration_moves": 0}), snr=2.0)

    assert s["calibration"]["moves"] == 0 and s["calibration"]["cv_auc"] is None
    # Until the first fit every move is watched undecoded ("untrained"); after it, decoded.
    assert s["undecoded_reasons"].get("untrained", 0) > 0
    refits = s["decoder_refits"]
    first = next(r for r in refits if r["adopted"])
    assert first["moves"] >= s["undecoded_reasons"]["untrained"] >= 2 * 8
    assert first["candidate_auc"] >= 0.6 and first["errors"] >= 8
    assert first["candidate_auc"] > 0.9  # at snr 2
    # Labels are the demonstration's: the synthetic subject perceives exactly the moves off
    # the demonstration as errors, so every label is its truth.
    assert all(r["label_accuracy"] == 1.0 for r in refits)
    # The evidence restarted from the fitted decoder: its out-of-fold operating point, and
    # the kept epochs of the untrained moves decoded out of fold (at snr 2 that alone
    # settles the demonstration: the run may end with few moves decoded live).
    told = s["irl_belief_told"]
    assert told["n_error"] >= 8 and told["n_error"] + told["n_correct"] <= s["moves"]
    assert s["irl_converged"] is True and s["ending"] == "converged"


@pytest.mark.slow
def test_refits_after_a_calibration_are_judged_on_held_back_epochs(offline_config) -> None:
    # A seed whose session runs long enough for refits to be tried (a session that converges
    # within a few dozen moves settles too few errors to try one).
    s = simulate_run(offline_config(3, decoder={"coadapt": True, "permutations": 0}), snr=1.0)

    assert s["calibration"]["moves"] == 80
    tried = [r for r in s["decoder_refits"] if r["candidate_auc"] is not None]
    assert tried, s["decoder_refits"]
    for r in tried:
        # the running model (the calibration's, then refits) was scored on the same epochs
        assert r["running_auc"] is not None and r["held_back"] >= 8
        assert r["adopted"] == (r["candidate_auc"] >= r["running_auc"])
    assert s["ending"] in ("converged", "not-converged", "stalled", "budget", "decoder-at-chance")


def test_calibration_moves_below_zero_is_refused() -> None:
    with pytest.raises(UserError, match="calibration_moves must be 0"):
        override(SessionConfig(), task_calibration_moves=-1)
    assert override(SessionConfig(), task_calibration_moves=0).task.calibration_moves == 0


def test_a_session_that_cannot_learn_a_decoder_stops_at_chance(offline_config) -> None:
    s = simulate_run(offline_config(2, task={"calibration_moves": 0}), snr=0.0)

    assert s["ending"] == "decoder-at-chance" and not s["irl_converged"]
    refits = s["decoder_refits"]
    # This seed's first fit passed its bar by luck (out-of-fold AUC 0.64 on noise); judged
    # later on held-back epochs with the demonstration's labels it is at chance: dropped.
    lucky = [i for i, r in enumerate(refits) if r["adopted"]]
    assert lucky and any("dropped" in r["reason"] for r in refits[lucky[-1] + 1 :])
    last = refits[-1]
    assert last["errors"] >= 40 and "no decoder after" in last["reason"]
    assert s["moves"] < 600  # the person is not kept watching to the budget (1,500)
