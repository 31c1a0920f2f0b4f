"""Hildebrand's gait analysis and `egait.gait.classify` on hand-made contact sequences.

Every sequence is built here from an explicit table of touch-down phases and duty factors
(20 samples a stride, so that 0.05 of a stride is one sample), with contact noise added by
hand: a one-sample gap in a stance, a one-sample blip in a swing, a touch-down one sample
late. Each case's labels and phases are written out by hand.
"""

import numpy as np
import pytest

from egait import gait, hildebrand
from egait.robots import LEGS

DT = 0.02
PERIOD = 20  # samples per stride: 0.4 s
STRIDES = 10


def hand_made(phase, duty, shifts=None, flips=()) -> np.ndarray:
    """bool [PERIOD · STRIDES, 4]: foot j in stance for round(duty_j · PERIOD) samples from
    sample k · PERIOD + round(phase_j · PERIOD) of every stride k (the strides before the first
    and after the last run into the window), its touch-down in stride k moved by
    shifts[(k, j)] samples; then each (t, j) of `flips` inverted."""
    duty = np.broadcast_to(np.asarray(duty, float), (4,))
    shifts = shifts or {}
    T = PERIOD * STRIDES
    c = np.zeros((T, 4), bool)
    for j in range(4):
        on, n = round(phase[j] * PERIOD), round(duty[j] * PERIOD)
        for k in range(-1, STRIDES + 1):
            start = k * PERIOD + on + shifts.get((k, j), 0)
            end = k * PERIOD + on + n
            c[max(start, 0):min(max(end, 0), T), j] = True
    for t, j in flips:
        c[t, j] = not c[t, j]
    return c


# Touch-down phases (FR, FL, RR, RL, stride fractions), duty factors, and the labels each
# analysis must give, by hand. Phases relative to FR are the table's minus FR's.
CASES = {
    # all four feet together
    "pronk": ([0.0, 0.0, 0.0, 0.0], 0.4, "pronk", "pronk"),
    # fore pair, then the hind pair half a stride later
    "bound": ([0.0, 0.0, 0.5, 0.5], 0.4, "bound", "bound"),
    # fore pair, hind pair 0.3 of a stride later: a bound (Hildebrand sets no pair lag)
    "bound_pair_lag_0.3": ([0.0, 0.0, 0.3, 0.3], 0.35, "bound", "bound"),
    # hind pair in unison, FL then FR 0.15 later: classify's table names it "other"
    "half_bound": ([0.15, 0.0, 0.55, 0.55], 0.35, "half_bound", "other"),
    "two_beat_walk": ([0.0, 0.5, 0.5, 0.0], 0.65, "two_beat_walk", "two_beat_walk"),
    "trot": ([0.0, 0.5, 0.5, 0.0], 0.5, "trot", "trot"),
    "fly_trot": ([0.0, 0.5, 0.5, 0.0], 0.35, "fly_trot", "fly_trot"),
    "pace": ([0.0, 0.5, 0.0, 0.5], 0.5, "pace", "pace"),
    # RL → FL → RR → FR, a quarter stride apart
    "lateral_walk": ([0.75, 0.25, 0.5, 0.0], 0.75, "lateral_sequence_walk", "four_beat_walk"),
    # RL → FR → RR → FL
    "diagonal_walk": ([0.25, 0.75, 0.5, 0.0], 0.75, "diagonal_sequence_walk", "four_beat_walk"),
    # RL RR FL FR: firsts of the pairs (RL, FL) on one side
    "transverse_gallop": ([0.7, 0.5, 0.2, 0.0], 0.3, "transverse_gallop", "gallop"),
    # RL RR FR FL: firsts (RL, FR) on opposite sides
    "rotary_gallop": ([0.5, 0.7, 0.2, 0.0], 0.3, "rotary_gallop", "gallop"),
    # FL and RR together, FR 0.2 and RL 0.35 of a stride after them: neither pair in unison,
    # so a rotary gallop by Hildebrand; classify's gallop needs four separate footfalls
    "lagged_pronk": ([0.2, 0.0, 0.0, 0.35], 0.55, "rotary_gallop", "other"),
}

# one of each noise: a 1-sample gap 2 samples into FR's stance of stride 4, a 1-sample blip
# in RL's swing 3 samples before its touch-down of stride 6, FL's touch-down of stride 3 one
# sample late
NOISY = dict(shifts={(3, 1): 1})


def noisy(phase, duty):
    flips = [(4 * PERIOD + round(phase[0] * PERIOD) + 2, 0), (6 * PERIOD + round(phase[3] * PERIOD) - 3, 3)]
    return hand_made(phase, duty, flips=flips, **NOISY)


def relative(phase):
    return (np.asarray(phase) - phase[0]) % 1.0


def circ_err(a, b):
    return np.abs((np.asarray(a) - np.asarray(b) + 0.5) % 1.0 - 0.5)


@pytest.mark.parametrize("name", sorted(CASES))
@pytest.mark.parametrize("noise", [False, True], ids=["clean", "noisy"])
def test_hildebrand_labels_and_phases(name, noise):
    phase, duty, label, _ = CASES[name]
    c = noisy(phase, duty) if noise else hand_made(phase, duty)
    r = hildebrand.analyse(c, DT)
    assert r.label == label, r.reason
    assert r.num_strides == STRIDES - 1 or r.num_strides == STRIDES - 2
    assert r.stride_period_s == pytest.approx(PERIOD * DT)
    assert r.stride_frequency_hz == pytest.approx(1 / (PERIOD * DT))
    assert np.all(circ_err(r.phase, relative(phase)) <= (0.01 if noise else 1e-9)), r.phase
    np.testing.assert_allclose(r.duty_factor, duty, atol=0.01 if noise else 1e-9)
    if not noise:
        np.testing.assert_allclose(r.phase_spread, 0.0, atol=1e-6)


@pytest.mark.parametrize("name", sorted(CASES))
@pytest.mark.parametrize("noise", [False, True], ids=["clean", "noisy"])
def test_classify_labels_and_phases(name, noise):
    phase, duty, _, label = CASES[name]
    c = noisy(phase, duty) if noise else hand_made(phase, duty)
    r = gait.classify(c, DT)
    assert r.label == label, r.reason
    assert r.stride_period == pytest.approx(PERIOD * DT)
    assert np.all(circ_err(r.phase_offset, relative(phase)) <= (0.01 if noise else 1e-9)), r.phase_offset
    np.testing.assert_allclose(r.duty_factor, duty, atol=0.02 if noise else 1e-9)


def test_walk_sequences_by_hand():
    lateral = gait.classify(hand_made(*CASES["lateral_walk"][:2]), DT)
    assert lateral.sequence == "lateral" and lateral.footfall_order == ("FR", "RL", "FL", "RR")
    diagonal = gait.classify(hand_made(*CASES["diagonal_walk"][:2]), DT)
    assert diagonal.sequence == "diagonal" and diagonal.footfall_order == ("FR", "RR", "FL", "RL")
    # Hildebrand's lateral lag: the phase by which FL follows RL, 0.25 and 0.75
    assert hildebrand.analyse(hand_made(*CASES["lateral_walk"][:2]), DT).lateral_lag == pytest.approx(0.25)
    assert hildebrand.analyse(hand_made(*CASES["diagonal_walk"][:2]), DT).lateral_lag == pytest.approx(0.75)


def test_lags_and_support_by_hand():
    # lagged pronk: FL, RR at 0; FR at 0.2; RL at 0.35. Fore: FL first, FR 0.2 behind; hind:
    # RR first, RL 0.35 behind; leading hind RR 0 after leading fore FL; all four within 0.35
    r = hildebrand.analyse(hand_made(*CASES["lagged_pronk"][:2]), DT)
    assert (r.fore_lag, r.hind_lag, r.pair_lag) == pytest.approx((0.2, 0.35, 0.0))
    assert r.touchdown_spread == pytest.approx(0.35)
    # lift-offs 0.55 after each touch-down: FL, RR at 0.55, FR at 0.75, RL at 0.9
    assert r.liftoff_spread == pytest.approx(0.35)
    np.testing.assert_allclose(r.phase, [0.0, 0.8, 0.8, 0.15], atol=1e-9)
    # bound of duty 0.35, pair lag 0.3: fore stance [0, 7), hind [6, 13) of 20: flight 7/20,
    # four-foot support 1/20
    b = hildebrand.analyse(hand_made(*CASES["bound_pair_lag_0.3"][:2]), DT)
    assert b.pair_lag == pytest.approx(0.3) and b.fore_lag == 0.0 and b.hind_lag == 0.0
    assert b.flight_fraction == pytest.approx(7 / 20) and b.four_support_fraction == pytest.approx(1 / 20)
    # two-beat walk of duty 0.65: diagonal stances [0, 13), [10, 23): two 3-sample overlaps
    w = hildebrand.analyse(hand_made(*CASES["two_beat_walk"][:2]), DT)
    assert w.four_support_fraction == pytest.approx(6 / 20) and w.flight_fraction == 0.0
    assert w.touchdown_spread == pytest.approx(0.5)
    # pronk: all lift-offs together; lateral walk of duty 0.75: a quarter stride apart
    assert hildebrand.analyse(hand_made(*CASES["pronk"][:2]), DT).liftoff_spread == pytest.approx(0.0)
    assert hildebrand.analyse(hand_made(*CASES["lateral_walk"][:2]), DT).liftoff_spread == pytest.approx(0.75)


def test_phase_spread_is_the_circular_standard_deviation():
    # FR touches down at 20, 40, …, 180 (its stance at 0 starts the record, no touch-down):
    # 8 strides, each holding one FL touch-down at phase 0.5; the one at 71 is a sample late
    r = hildebrand.analyse(hand_made(*CASES["trot"][:2], shifts={(3, 1): 1}), DT)
    phases = np.array([0.5] * 7 + [0.55])
    R = abs(np.mean(np.exp(2j * np.pi * phases)))
    assert r.num_strides == 8
    assert r.phase_spread[1] == pytest.approx(np.sqrt(-2 * np.log(R)) / (2 * np.pi))
    assert r.phase[1] == pytest.approx(np.angle(np.mean(np.exp(2j * np.pi * phases))) / (2 * np.pi) % 1.0)
    assert r.phase_spread[0] == 0.0 and r.phase_spread[2] == 0.0


def test_median_removes_single_samples_only():
    c = np.zeros((8, 4), bool)
    c[:, 0] = [1, 1, 0, 1, 1, 0, 0, 1]  # one gap at 2; the 2-sample gap stays; the last sample stays
    c[:, 1] = [0, 1, 0, 0, 1, 1, 0, 0]  # a blip at 1 goes; the 2-sample stance stays
    out = hildebrand.median3(c)
    assert out[:, 0].tolist() == [1, 1, 1, 1, 1, 0, 0, 1]
    assert out[:, 1].tolist() == [0, 0, 0, 0, 1, 1, 0, 0]


def test_stand_irregular_and_bad_input():
    assert hildebrand.analyse(np.ones((100, 4), bool), DT).label == "stand"
    r = hildebrand.analyse(hand_made(*CASES["trot"][:2])[:70], DT)  # FR touches down at 20, 40, 60
    assert r.label == "undetermined" and "2 complete strides" in r.reason
    rng = np.random.default_rng(0)
    irregular = hand_made(*CASES["trot"][:2])
    irregular[:, 2] = False
    for start in np.sort(rng.choice(np.arange(0, 190, 10), 12, replace=False)) + rng.integers(0, 8, 12):
        irregular[start:start + 4, 2] = True
    assert hildebrand.analyse(irregular, DT).label == "undetermined"
    with pytest.raises(ValueError, match="contacts must have shape"):
        hildebrand.analyse(np.zeros((10, 3), bool), DT)
    with pytest.raises(ValueError, match="reference must be one of"):
        hildebrand.analyse(np.zeros((10, 4), bool), DT, reference="LF")
    with pytest.raises(ValueError, match="dt must be > 0"):
        hildebrand.analyse(np.zeros((10, 4), bool), 0.0)
    with pytest.raises(ValueError, match="sync_tol must be in"):
        hildebrand.analyse(np.zeros((10, 4), bool), DT, sync_tol=0.3)


@pytest.mark.parametrize("reference", LEGS)
def test_labels_do_not_depend_on_the_reference_foot(reference):
    for name, (phase, duty, label, classify_label) in CASES.items():
        c = hand_made(phase, duty)
        r = hildebrand.analyse(c, DT, reference=reference)
        assert r.label == label, (name, reference, r.reason)
        assert r.phase[LEGS.index(reference)] == 0.0
        assert gait.classify(c, DT, reference=reference).label == classify_label, (name, reference)
