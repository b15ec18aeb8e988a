"""Stage-1 reproductions on the simulated scenarios (slow: ``python -m pytest -m slow``).

Only the criteria the tracker meets today are asserted here; the others (lost frames on
``wrist-rotation`` and ``random``, beam 1 against beam 5) are measured by
``python -m artipose.track`` and reported in the README.
"""

import pytest

from artipose.handsim import make_hand_sequence, truth_json
from artipose.rough import RoughTracker, TrackConfig
from artipose.track import evaluate_track

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("scenario", ["sudden-occlusion", "finger-bend"])
def test_scenario_is_never_lost_with_a_beam_of_five(scenario, seed):
    seq = make_hand_sequence(scenario, seed)
    tracker = RoughTracker(TrackConfig(beam=5))
    for mask in seq.masks:
        tracker.step(mask)
    metrics = evaluate_track(tracker.result(), truth_json(seq), beam=5)
    assert metrics["smoothed"]["lost_frames"] == 0
    assert metrics["smoothed"]["mean_keypoint_error_rel"] <= 0.10  # the target
    assert metrics["smoothed"]["estimated_frames"] == len(seq.masks)
