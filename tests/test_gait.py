"""Gait analysis: hand-computed duty factors and phases, and the classifier on every gait."""

import numpy as np
import pytest

from egait import gait
from egait.robots import LEGS

DT = 0.02


def timeline(*rows: str) -> np.ndarray:
    """Contacts [T, 4] from one string per foot (LEGS order): '#' stance, '.' swing."""
    assert len(rows) == 4 and len({len(r) for r in rows}) == 1
    return np.array([[ch == "#" for ch in r] for r in rows]).T


# Period 8 samples. Reference FR touches down at 2, 10, 18: analysis window [2, 18).
HAND = timeline(
    "..######..######..######..",  # FR: stance 6 of 8
    "######..######..######..##",  # FL: touch-downs 8, 16, 24
    "....####....####....####..",  # RR: touch-downs 4, 12, 20, stance 4 of 8
    ".......#.......#.......#..",  # RL: one-sample stances at 7, 15, 23
)


def test_touchdowns_and_stride_period():
    td = gait.touchdowns(HAND)
    assert [list(t) for t in td] == [[2, 10, 18], [8, 16, 24], [4, 12, 20], [7, 15, 23]]
    assert gait.stride_period(HAND, DT) == pytest.approx(8 * DT)


def test_duty_factors_by_hand():
    # in [2, 18): FR 12/16, FL 4+6+2 = 12/16, RR 8/16, RL 2/16
    np.testing.assert_allclose(gait.duty_factors(HAND), [0.75, 0.75, 0.5, 0.125])


def test_phase_offsets_by_hand():
    offset, consistency = gait.phase_offsets(HAND)
    # FL: (8 − 2)/8 = 0.75, RR: (4 − 2)/8 = 0.25, RL: (7 − 2)/8 = 0.625, in both strides
    np.testing.assert_allclose(offset, [0.0, 0.75, 0.25, 0.625])
    np.testing.assert_allclose(consistency, 1.0)
    # relative to RR instead: FR touches down 6 samples after RR's 4, 12 → 0.75
    offset_rr, _ = gait.phase_offsets(HAND, reference="RR")
    np.testing.assert_allclose(offset_rr, [0.75, 0.5, 0.0, 0.375])


def test_phase_offsets_average_on_the_circle():
    c = np.zeros((30, 4), bool)
    for t in (2, 12, 22):  # FR strides [2, 12), [12, 22)
        c[t : t + 4, 0] = True
    c[11, 1] = c[13, 1] = True  # FL at phases 0.9 and 0.1 → circular mean 0, not 0.5
    c[:, 2:] = True
    offset, consistency = gait.phase_offsets(c)
    assert offset[1] == pytest.approx(0.0, abs=1e-9)
    assert consistency[1] == pytest.approx(np.cos(2 * np.pi * 0.1))


def test_flight_fraction_by_hand():
    pronk = timeline(*["..####....####....####"] * 4)  # window [2, 18): 8 of 16 samples airborne
    assert gait.flight_fraction(pronk) == pytest.approx(0.5)
    np.testing.assert_allclose(gait.duty_factors(pronk), 0.5)


def test_clean_contacts_removes_flicker_but_keeps_ends():
    c = timeline("#.##.###..#...#.", "#" * 16, "." * 16, ".#" + "." * 14)
    out = gait.clean_contacts(c, min_run=2)
    # FR: the 1-sample gaps at 1 and 4 filled, then the 1-sample stance at 10 and 14 removed
    assert "".join("#" if x else "." for x in out[:, 0]) == "########........"
    assert out[:, 1].all() and not out[:, 2].any()
    assert not out[:, 3].any()
    np.testing.assert_array_equal(gait.clean_contacts(c, min_run=1), c)


# Phase offsets in LEGS order (FR, FL, RR, RL) and duty factors of each gait.
GAITS = {
    "four_beat_walk": ([0.0, 0.5, 0.75, 0.25], 0.75),  # lateral sequence RL→FL→RR→FR
    "two_beat_walk": ([0.0, 0.5, 0.5, 0.0], 0.65),
    "trot": ([0.0, 0.5, 0.5, 0.0], 0.5),
    "fly_trot": ([0.0, 0.5, 0.5, 0.0], 0.35),
    "pace": ([0.0, 0.5, 0.0, 0.5], 0.45),
    "bound": ([0.0, 0.0, 0.5, 0.5], 0.4),
    "pronk": ([0.0, 0.0, 0.0, 0.0], 0.4),
    "gallop": ([0.2, 0.0, 0.7, 0.5], 0.3),  # transverse gallop, fore and hind pairs split by 0.2
}


@pytest.mark.parametrize("name", sorted(GAITS))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_classify_every_gait_with_jitter_and_flicker(name, seed):
    offsets, duty = GAITS[name]
    period = (0.45, 0.5, 0.6)[seed]
    c = gait.synthetic_contacts(offsets, duty, period, seconds=5.0, dt=DT, jitter_s=0.01, flip_prob=0.01, seed=seed)
    r = gait.classify(c, DT)
    assert r.label == name, r.reason
    assert r.stride_period == pytest.approx(period, abs=2 * DT)
    assert r.mean_duty == pytest.approx(duty, abs=0.05)
    expected = (np.asarray(offsets) - offsets[0]) % 1.0
    err = np.abs((np.asarray(r.phase_offset) - expected + 0.5) % 1.0 - 0.5)
    assert np.all(err < 0.06), (r.phase_offset, expected)


@pytest.mark.parametrize("reference", LEGS)
def test_label_does_not_depend_on_the_reference_foot(reference):
    for name, (offsets, duty) in GAITS.items():
        c = gait.synthetic_contacts(offsets, duty, 0.5, seconds=4.0, jitter_s=0.01, seed=3)
        r = gait.classify(c, DT, reference=reference)
        assert r.label == name, (reference, r.reason)
        assert r.reference == reference
        assert r.phase_offset[LEGS.index(reference)] == 0.0


def test_trot_family_numbers():
    walk = gait.classify(gait.synthetic_contacts(GAITS["two_beat_walk"][0], 0.65, 0.5, 4.0), DT)
    trot = gait.classify(gait.synthetic_contacts(GAITS["trot"][0], 0.5, 0.5, 4.0), DT)
    fly = gait.classify(gait.synthetic_contacts(GAITS["fly_trot"][0], 0.35, 0.5, 4.0), DT)
    # ideal synchronous pairs: four-foot support 2(d − 0.5), flight 2(0.5 − d)
    assert walk.four_support_fraction == pytest.approx(0.3, abs=0.03) and walk.flight_fraction == 0.0
    assert trot.four_support_fraction == 0.0 and trot.flight_fraction == 0.0
    assert fly.flight_fraction == pytest.approx(0.3, abs=0.03) and fly.four_support_fraction == 0.0


def test_four_beat_sequence():
    lateral = gait.classify(gait.synthetic_contacts(GAITS["four_beat_walk"][0], 0.75, 0.8, 5.0), DT)
    assert lateral.sequence == "lateral"
    assert lateral.footfall_order == ("FR", "RL", "FL", "RR")
    # the paper's Sec. IV-B order: front-left, front-right, rear-left, rear-right
    paper = gait.classify(gait.synthetic_contacts([0.25, 0.0, 0.75, 0.5], 0.7, 0.8, 5.0), DT)
    assert paper.label == "four_beat_walk" and paper.sequence == "other"
    diagonal = gait.classify(gait.synthetic_contacts([0.0, 0.5, 0.25, 0.75], 0.75, 0.8, 5.0), DT)
    assert diagonal.label == "four_beat_walk" and diagonal.sequence == "diagonal"


def test_ambiguous_inputs():
    T = 200
    r = gait.classify(np.zeros((T, 4), bool), DT)
    assert r.label == "undetermined" and "no foot contact" in r.reason
    r = gait.classify(np.ones((T, 4), bool), DT)
    assert r.label == "stand"
    np.testing.assert_allclose(r.duty_factor, 1.0)
    assert gait.classify(np.ones((1, 4), bool), DT).label == "undetermined"

    one_stride = gait.synthetic_contacts(GAITS["trot"][0], 0.5, 0.5, seconds=0.6)
    r = gait.classify(one_stride, DT)
    assert r.label == "undetermined" and "too few strides" in r.reason

    three_legs = gait.synthetic_contacts(GAITS["trot"][0], 0.5, 0.5, seconds=4.0)
    three_legs[:, 3] = True
    r = gait.classify(three_legs, DT)
    assert r.label == "undetermined" and "RL never lift" in r.reason

    lame = gait.synthetic_contacts(GAITS["trot"][0], 0.5, 0.5, seconds=4.0)
    lame[:, 2] = False
    r = gait.classify(lame, DT)
    assert r.label == "undetermined" and "RR never touch" in r.reason

    noise = np.random.default_rng(0).random((T, 4)) < 0.5
    r = gait.classify(noise, DT)
    assert r.label == "undetermined", r.reason

    half_bound = gait.synthetic_contacts([0.0, 0.25, 0.6, 0.6], 0.4, 0.5, seconds=4.0)  # hind pair together only
    assert gait.classify(half_bound, DT).label == "other"


def test_input_validation():
    with pytest.raises(ValueError, match="contacts must have shape"):
        gait.classify(np.zeros((10, 3), bool), DT)
    with pytest.raises(ValueError, match="dt must be > 0"):
        gait.classify(np.zeros((10, 4), bool), 0.0)
    with pytest.raises(ValueError, match="reference"):
        gait.classify(np.zeros((10, 4), bool), DT, reference="XX")
    with pytest.raises(ValueError, match="sync_tol"):
        gait.GaitParams(sync_tol=0.3)
    with pytest.raises(ValueError, match="window_s"):
        gait.gait_over_time(np.zeros((10, 4), bool), DT, window_s=0)


def test_gait_over_time_follows_a_transition():
    parts = [
        gait.synthetic_contacts(GAITS["four_beat_walk"][0], 0.75, 0.8, 4.0, jitter_s=0.01, seed=0),
        gait.synthetic_contacts(GAITS["trot"][0], 0.5, 0.5, 4.0, jitter_s=0.01, seed=1),
        gait.synthetic_contacts(GAITS["fly_trot"][0], 0.35, 0.4, 4.0, jitter_s=0.01, seed=2),
    ]
    c = np.concatenate(parts)
    tl = gait.gait_over_time(c, DT, window_s=3.0, step_s=0.5)  # ≥ 3 strides of the slowest gait
    assert tl.window_s == pytest.approx(3.0) and tl.step_s == pytest.approx(0.5)
    assert len(tl.times) == len(tl.labels) == (600 - 150) // 25 + 1
    assert tl.labels[0] == "four_beat_walk" and tl.labels[-1] == "fly_trot"
    assert tl.labels[len(tl.labels) // 2] == "trot"
    seg = tl.segments(t_end=12.0)
    names = [s for _, _, s in seg]
    assert names[0] == "four_beat_walk" and names[-1] == "fly_trot" and "trot" in names
    assert seg[0][0] == 0.0 and seg[-1][1] == 12.0
    assert all(a < b for a, b, _ in seg)
    # shorter than a window: one window over everything
    short = gait.gait_over_time(c[:50], DT, window_s=2.0)
    assert len(short.results) == 1
