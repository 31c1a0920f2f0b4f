"""Gait analysis from foot-contact timelines: strides, duty factors, phase offsets, gait labels.

Input everywhere is a contact timeline `contacts`: bool [T, 4], one column per foot in
`egait.robots.LEGS` order (FR, FL, RR, RL), True while the foot is in stance, sampled every
`dt` seconds (0.02 s at the policy's 50 Hz). This module imports numpy only.

Gaits are named by their footfall pattern, after Xi, Yesilevskiy and Remy, "Selecting gaits
for economical locomotion of legged robots" (IJRR 35(9), 2016): a gait is characterised by the
phase at which each foot touches down, relative to a reference foot, and by the duty factor
(the fraction of the stride a foot spends in stance). The paper reproduced here (Liang, Sun,
Zhu et al., Sec. IV-B) describes the gaits its policies show in the same terms:

  four-beat walk   feet touch down one after the other; some feet always on the ground
  two-beat walk    diagonal pairs touch down together, with moments of four-foot support
  trot             diagonal pairs together, neither four-foot support nor flight
  fly trot         a trot with moments where all four feet are in the air
  bounce           all four feet touch down and lift off (almost) together — a pronk

Definitions used by `classify` (φ_j is foot j's touch-down phase in stride fractions,
Δ(a, b) the circular distance between φ_a and φ_b, in [0, 0.5]; d̄ the mean duty factor;
"synchronous" means Δ ≤ `sync_tol` (0.1), "half a cycle apart" means |Δ − 0.5| ≤ `sync_tol`;
"walking" means d̄ > `walk_duty` (0.55: Xi et al.'s walk/run boundary d̄ = 0.5 plus a margin,
so that four-foot support is observable); "flight" means the fraction of the stride with no
foot on the ground is ≥ `flight_min` (0.05)):

  ================  ==================================================================
  label             footfall pattern
  ================  ==================================================================
  pronk             all four feet synchronous (the paper's "bouncing" gait), any duty
  two_beat_walk     diagonal pairs synchronous (FR≈RL, FL≈RR), the pairs half a cycle
                    apart, walking (d̄ > walk_duty)
  fly_trot          same footfalls, not walking, with flight (the paper's "fly trotting")
  trot              same footfalls, not walking, no flight
  pace              lateral pairs synchronous (FR≈RR, FL≈RL), half a cycle apart
  bound             front pair synchronous, hind pair synchronous (the pairs apart by any
                    lag: Hildebrand's bound sets none, and lag 0 is the pronk above)
  four_beat_walk    no two feet synchronous (four separate footfalls), walking;
                    `footfall_order` and `sequence` tell lateral (hind foot followed by
                    the fore foot of the same side, e.g. RL→FL→RR→FR) from diagonal
                    sequence
  gallop            four separate footfalls, not walking
  other             periodic, but matches none of the above (e.g. a half bound)
  stand             every foot in stance for ≥ `stand_duty` (0.95) of the timeline
  undetermined      not enough evidence: no contact at all, a foot that never lifts off or
                    never lands, fewer than `min_strides` strides, or irregular footfalls
  ================  ==================================================================

The rules are checked in the order of the table (pronk first), so each label is unique.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence

import numpy as np

from egait.robots import LEGS

STAND = "stand"
FOUR_BEAT_WALK = "four_beat_walk"
TWO_BEAT_WALK = "two_beat_walk"
TROT = "trot"
FLY_TROT = "fly_trot"
PACE = "pace"
BOUND = "bound"
PRONK = "pronk"
GALLOP = "gallop"
OTHER = "other"
UNDETERMINED = "undetermined"

GAITS = (STAND, FOUR_BEAT_WALK, TWO_BEAT_WALK, TROT, FLY_TROT, PACE, BOUND, PRONK, GALLOP, OTHER, UNDETERMINED)

# Names as the paper's figures write them (Fig. 2, Fig. 3), for plot annotations.
DISPLAY_NAMES = {
    STAND: "stand",
    FOUR_BEAT_WALK: "four-beat walk",
    TWO_BEAT_WALK: "two-beat walk",
    TROT: "trot",
    FLY_TROT: "fly trot",
    PACE: "pace",
    BOUND: "bound",
    PRONK: "bounce (pronk)",
    GALLOP: "gallop",
    OTHER: "other",
    UNDETERMINED: "undetermined",
}

_FR, _FL, _RR, _RL = range(4)


@dataclasses.dataclass(frozen=True)
class GaitParams:
    """Thresholds of `classify` (see the module docstring for how each is used).

    Attributes:
      sync_tol: two touch-downs within this many stride fractions are synchronous.
      walk_duty: mean duty factor above which a gait is walking.
      flight_min: fraction of the stride with no foot in contact that counts as flight.
      stand_duty: fraction of time every foot must be in stance to call it standing.
      min_strides: complete strides of the reference foot needed to classify.
      min_consistency: least circular consistency (resultant length, in [0, 1]) of each
        foot's phase across strides; below it the footfalls are irregular.
      max_period_cv: largest coefficient of variation of the stride period.
      min_run: stance or swing runs shorter than this many samples are contact noise and
        are flipped before the analysis (1 disables the filter).
    """

    sync_tol: float = 0.1
    walk_duty: float = 0.55
    flight_min: float = 0.05
    stand_duty: float = 0.95
    min_strides: int = 2
    min_consistency: float = 0.6
    max_period_cv: float = 0.35
    min_run: int = 2

    def __post_init__(self):
        if not 0 < self.sync_tol < 0.25:
            raise ValueError(f"GaitParams.sync_tol must be in (0, 0.25), got {self.sync_tol}")
        if not 0 < self.walk_duty < 1:
            raise ValueError(f"GaitParams.walk_duty must be in (0, 1), got {self.walk_duty}")
        if not 0 <= self.flight_min < 1:
            raise ValueError(f"GaitParams.flight_min must be in [0, 1), got {self.flight_min}")
        if self.min_strides < 1:
            raise ValueError(f"GaitParams.min_strides must be >= 1, got {self.min_strides}")
        if self.min_run < 1:
            raise ValueError(f"GaitParams.min_run must be >= 1, got {self.min_run}")


@dataclasses.dataclass(frozen=True)
class GaitClassification:
    """A gait label and the numbers that decided it.

    Attributes:
      label: one of `GAITS`.
      reason: one line on why this label (the rule that matched, or what was missing).
      stride_period: median time between touch-downs of the reference foot (s); nan if
        there are fewer than two.
      num_strides: complete strides of the reference foot in the timeline.
      duty_factor: per foot (LEGS order), fraction of the analysed strides spent in stance.
      phase_offset: per foot, touch-down phase relative to the reference foot in stride
        fractions [0, 1) (circular mean over strides); nan for a foot with no touch-down.
      phase_consistency: per foot, resultant length of its phases across strides, in [0, 1]
        (1: the same phase every stride).
      flight_fraction: fraction of the analysed time with no foot in contact.
      four_support_fraction: fraction of the analysed time with all four feet in contact.
      footfall_order: legs in order of touch-down within a stride, from the reference foot.
      sequence: for four separate footfalls, "lateral" (each hind foot followed by the fore
        foot of its side), "diagonal" (by the fore foot of the other side) or "other";
        "" otherwise.
      reference: the reference foot.
    """

    label: str
    reason: str
    stride_period: float = float("nan")
    num_strides: int = 0
    duty_factor: tuple[float, ...] = (float("nan"),) * 4
    phase_offset: tuple[float, ...] = (float("nan"),) * 4
    phase_consistency: tuple[float, ...] = (float("nan"),) * 4
    flight_fraction: float = float("nan")
    four_support_fraction: float = float("nan")
    footfall_order: tuple[str, ...] = ()
    sequence: str = ""
    reference: str = LEGS[0]

    @property
    def mean_duty(self) -> float:
        """Mean duty factor over the four feet."""
        return float(np.mean(self.duty_factor))

    @property
    def stride_frequency(self) -> float:
        """1 / stride_period (Hz)."""
        return 1.0 / self.stride_period


def _check_contacts(contacts) -> np.ndarray:
    c = np.asarray(contacts)
    if c.ndim != 2 or c.shape[1] != len(LEGS):
        raise ValueError(f"contacts must have shape [T, {len(LEGS)}] (feet in {LEGS} order), got {c.shape}")
    if c.dtype != bool:
        if not np.all((c == 0) | (c == 1)):
            raise ValueError("contacts must be boolean (or 0/1)")
        c = c.astype(bool)
    return c


def _check_dt(dt: float) -> float:
    if not dt > 0:
        raise ValueError(f"dt must be > 0 seconds, got {dt}")
    return float(dt)


def _leg_index(leg) -> int:
    if isinstance(leg, (int, np.integer)):
        if not 0 <= leg < len(LEGS):
            raise ValueError(f"reference must be a leg index in [0, {len(LEGS)}) or one of {LEGS}, got {leg}")
        return int(leg)
    if leg not in LEGS:
        raise ValueError(f"reference must be one of {LEGS} or an index, got {leg!r}")
    return LEGS.index(leg)


def _runs(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start indices and lengths of the runs of equal values in a 1-D array."""
    change = np.flatnonzero(x[1:] != x[:-1]) + 1
    starts = np.concatenate([[0], change])
    lengths = np.diff(np.concatenate([starts, [len(x)]]))
    return starts, lengths


def clean_contacts(contacts, min_run: int = 2) -> np.ndarray:
    """Removes contact flicker: interior runs shorter than `min_run` samples are flipped.

    Short swing gaps inside a stance are filled first, then short stance blips inside a
    swing are removed. Runs touching either end of the timeline are kept (they are cut, not
    short).

    Args:
      contacts: bool [T, 4].
      min_run: shortest run (samples) to keep; 1 returns a copy unchanged.
    Returns:
      bool [T, 4].
    """
    c = _check_contacts(contacts).copy()
    if min_run <= 1:
        return c
    for value in (False, True):  # gaps first, then blips
        for j in range(c.shape[1]):
            col = c[:, j]
            starts, lengths = _runs(col)
            for s, n in zip(starts, lengths):
                if col[s] == value and n < min_run and s > 0 and s + n < len(col):
                    col[s : s + n] = not value
    return c


def touchdowns(contacts) -> list[np.ndarray]:
    """Touch-down sample indices per foot: t with contact[t] and not contact[t − 1].

    Args:
      contacts: bool [T, 4].
    Returns:
      four int arrays (LEGS order), ascending.
    """
    c = _check_contacts(contacts)
    rising = c[1:] & ~c[:-1]
    return [np.flatnonzero(rising[:, j]) + 1 for j in range(c.shape[1])]


def stride_period(contacts, dt: float, reference="FR") -> float:
    """Median time between consecutive touch-downs of the reference foot (s); nan if < 2."""
    dt = _check_dt(dt)
    td = touchdowns(contacts)[_leg_index(reference)]
    return float(np.median(np.diff(td)) * dt) if len(td) >= 2 else float("nan")


def _stride_window(contacts, reference) -> tuple[int, int]:
    """[first, last) touch-down of the reference foot: whole strides only; else all of T."""
    c = _check_contacts(contacts)
    td = touchdowns(c)[_leg_index(reference)]
    if len(td) >= 2:
        return int(td[0]), int(td[-1])
    return 0, c.shape[0]


def duty_factors(contacts, reference="FR") -> np.ndarray:
    """Per-foot fraction of time in stance over the whole strides of the reference foot.

    The window runs from the first to the last touch-down of the reference foot, so that
    a periodic gait's duty factor does not depend on where the recording was cut; with fewer
    than two touch-downs the whole timeline is used.

    Args:
      contacts: bool [T, 4].
    Returns:
      float [4], in [0, 1].
    """
    c = _check_contacts(contacts)
    a, b = _stride_window(c, reference)
    return c[a:b].mean(axis=0)


def phase_offsets(contacts, reference="FR") -> tuple[np.ndarray, np.ndarray]:
    """Touch-down phase of each foot relative to the reference foot, in stride fractions.

    For each stride k of the reference foot, [t_k, t_{k+1}), the first touch-down t_j of foot
    j inside it gives the phase (t_j − t_k) / (t_{k+1} − t_k). The phases of all strides are
    averaged on the circle (so 0.98 and 0.02 average to 0.0).

    Args:
      contacts: bool [T, 4].
      reference: leg name or index; its own offset is 0.
    Returns:
      (offset, consistency): float [4] each. offset in [0, 1), nan for a foot with no
      touch-down inside any stride; consistency is the circular resultant length in [0, 1].
    """
    ref = _leg_index(reference)
    td = touchdowns(contacts)
    edges = td[ref]
    offset = np.full(len(LEGS), np.nan)
    consistency = np.full(len(LEGS), np.nan)
    if len(edges) < 2:
        return offset, consistency
    for j in range(len(LEGS)):
        phases = []
        for t0, t1 in itertools.pairwise(edges):
            inside = td[j][(td[j] >= t0) & (td[j] < t1)]
            if len(inside):
                phases.append((inside[0] - t0) / (t1 - t0))
        if phases:
            z = np.mean(np.exp(2j * np.pi * np.asarray(phases)))
            offset[j] = (np.angle(z) / (2 * np.pi)) % 1.0
            consistency[j] = np.abs(z)
    # a phase that rounds to 1.0 after the modulo belongs at 0
    offset[np.isclose(offset, 1.0)] = 0.0
    return offset, consistency


def flight_fraction(contacts, reference="FR") -> float:
    """Fraction of the reference foot's whole strides with no foot in contact."""
    c = _check_contacts(contacts)
    a, b = _stride_window(c, reference)
    return float((~c[a:b].any(axis=1)).mean()) if b > a else float("nan")


def _phase_distance(a: float, b: float) -> float:
    """Circular distance between two phases in stride fractions, in [0, 0.5]."""
    d = abs(a - b) % 1.0
    return min(d, 1.0 - d)


def _footfall_order(offset: np.ndarray, ref: int) -> tuple[str, ...]:
    order = sorted(range(len(LEGS)), key=lambda j: ((offset[j] - offset[ref]) % 1.0, j))
    return tuple(LEGS[j] for j in order)


def _sequence(order: tuple[str, ...]) -> str:
    nxt = {order[i]: order[(i + 1) % len(order)] for i in range(len(order))}
    if nxt["RL"] == "FL" and nxt["RR"] == "FR":
        return "lateral"
    if nxt["RL"] == "FR" and nxt["RR"] == "FL":
        return "diagonal"
    return "other"


def classify(contacts, dt: float, reference="FR", params: GaitParams = GaitParams()) -> GaitClassification:
    """Names the gait of a contact timeline (definitions in the module docstring).

    Args:
      contacts: bool [T, 4], feet in LEGS order (FR, FL, RR, RL).
      dt: sample period (s), 0.02 at 50 Hz.
      reference: the foot phases are measured from (leg name or index).
      params: thresholds.
    Returns:
      GaitClassification.
    """
    dt = _check_dt(dt)
    ref = _leg_index(reference)
    c = clean_contacts(_check_contacts(contacts), params.min_run)
    if c.shape[0] < 2:
        return GaitClassification(UNDETERMINED, f"too short: {c.shape[0]} samples", reference=LEGS[ref])
    if not c.any():
        return GaitClassification(UNDETERMINED, "no foot contact at all (airborne or no data)", reference=LEGS[ref])
    stance = c.mean(axis=0)
    if np.all(stance >= params.stand_duty):
        return GaitClassification(
            STAND,
            f"every foot in stance for >= {params.stand_duty:.0%} of the time",
            duty_factor=tuple(float(s) for s in stance),
            flight_fraction=float((~c.any(axis=1)).mean()),
            four_support_fraction=float(c.all(axis=1).mean()),
            reference=LEGS[ref],
        )
    td = touchdowns(c)
    never_down = [LEGS[j] for j in range(len(LEGS)) if not c[:, j].any()]
    never_up = [LEGS[j] for j in range(len(LEGS)) if c[:, j].all()]
    if never_down or never_up:
        why = "; ".join(
            ([f"{', '.join(never_down)} never touch(es) down"] if never_down else [])
            + ([f"{', '.join(never_up)} never lift(s) off"] if never_up else [])
        )
        return GaitClassification(UNDETERMINED, why, duty_factor=tuple(float(s) for s in stance), reference=LEGS[ref])

    num_strides = max(len(td[ref]) - 1, 0)
    period = stride_period(c, dt, ref)
    duty = duty_factors(c, ref)
    offset, consistency = phase_offsets(c, ref)
    flight = flight_fraction(c, ref)
    a, b = _stride_window(c, ref)
    four_support = float(c[a:b].all(axis=1).mean())
    numbers = {
        "stride_period": period,
        "num_strides": num_strides,
        "duty_factor": tuple(float(x) for x in duty),
        "phase_offset": tuple(float(x) for x in offset),
        "phase_consistency": tuple(float(x) for x in consistency),
        "flight_fraction": flight,
        "four_support_fraction": four_support,
        "reference": LEGS[ref],
    }

    def result(label: str, reason: str, **extra) -> GaitClassification:
        return GaitClassification(label, reason, **{**numbers, **extra})

    if num_strides < params.min_strides:
        return result(UNDETERMINED, f"too few strides: {num_strides} of {LEGS[ref]} (need {params.min_strides})")
    missing = [LEGS[j] for j in range(len(LEGS)) if np.isnan(offset[j])]
    if missing:
        return result(UNDETERMINED, f"{', '.join(missing)} touch(es) down in no stride of {LEGS[ref]}")
    intervals = np.diff(td[ref])
    cv = float(np.std(intervals) / np.mean(intervals))
    if cv > params.max_period_cv:
        return result(UNDETERMINED, f"irregular stride period (CV {cv:.2f} > {params.max_period_cv})")
    if np.min(consistency) < params.min_consistency:
        j = int(np.argmin(consistency))
        return result(
            UNDETERMINED,
            f"irregular footfalls: {LEGS[j]} phase consistency {consistency[j]:.2f} < {params.min_consistency}",
        )

    tol = params.sync_tol
    dist = lambda i, j: _phase_distance(offset[i], offset[j])
    sync = lambda i, j: dist(i, j) <= tol
    half = lambda i, j: abs(dist(i, j) - 0.5) <= tol
    d_mean = float(np.mean(duty))
    walking = d_mean > params.walk_duty
    order = _footfall_order(offset, ref)
    pairs = [(i, j) for i in range(4) for j in range(i + 1, 4)]

    if all(sync(i, j) for i, j in pairs):
        return result(
            PRONK,
            f"all four feet synchronous (max Δ {max(dist(i, j) for i, j in pairs):.2f} <= {tol})",
            footfall_order=order,
        )
    if sync(_FR, _RL) and sync(_FL, _RR) and half(_FR, _FL):
        diag = f"diagonal pairs synchronous (Δ {dist(_FR, _RL):.2f}, {dist(_FL, _RR):.2f}), half a cycle apart"
        if walking:
            return result(TWO_BEAT_WALK, f"{diag}; mean duty {d_mean:.2f} > {params.walk_duty}", footfall_order=order)
        if flight >= params.flight_min:
            return result(FLY_TROT, f"{diag}; flight {flight:.2f} >= {params.flight_min}", footfall_order=order)
        return result(TROT, f"{diag}; mean duty {d_mean:.2f}, flight {flight:.2f}", footfall_order=order)
    if sync(_FR, _RR) and sync(_FL, _RL) and half(_FR, _FL):
        return result(
            PACE,
            f"lateral pairs synchronous (Δ {dist(_FR, _RR):.2f}, {dist(_FL, _RL):.2f}), half a cycle apart",
            footfall_order=order,
        )
    if sync(_FR, _FL) and sync(_RR, _RL):
        return result(
            BOUND,
            f"front pair and hind pair synchronous (Δ {dist(_FR, _FL):.2f}, {dist(_RR, _RL):.2f}), "
            f"pairs {dist(_FR, _RR):.2f} apart",
            footfall_order=order,
        )
    if not any(sync(i, j) for i, j in pairs):
        seq = _sequence(order)
        gaps = np.diff(np.sort(np.append((offset - offset[ref]) % 1.0, 1.0)))
        four = f"four separate footfalls ({seq} sequence {'→'.join(order)}, gaps {np.round(gaps, 2).tolist()})"
        if walking:
            return result(
                FOUR_BEAT_WALK,
                f"{four}; mean duty {d_mean:.2f} > {params.walk_duty}",
                footfall_order=order,
                sequence=seq,
            )
        return result(
            GALLOP, f"{four}; mean duty {d_mean:.2f} <= {params.walk_duty}", footfall_order=order, sequence=seq
        )
    return result(
        OTHER, f"periodic footfalls {np.round(offset, 2).tolist()} match no defined gait", footfall_order=order
    )


@dataclasses.dataclass(frozen=True)
class GaitTimeline:
    """Gait labels in sliding windows along a contact timeline.

    Attributes:
      times: [N] window centres (s from the timeline start).
      window_s: window length (s).
      step_s: time between window starts (s).
      results: N classifications, one per window.
    """

    times: np.ndarray
    window_s: float
    step_s: float
    results: tuple[GaitClassification, ...]

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(r.label for r in self.results)

    def segments(self, t_end: float | None = None) -> list[tuple[float, float, str]]:
        """Merges consecutive equal labels into (t_start, t_end, label) spans.

        Window i stands for [times[i] − step_s/2, times[i] + step_s/2]; the first span starts
        at 0 and the last one ends at `t_end` (default: the last window's end).
        """
        if not len(self.results):
            return []
        out: list[list] = []
        for t, label in zip(self.times, self.labels):
            lo, hi = t - self.step_s / 2, t + self.step_s / 2
            if out and out[-1][2] == label:
                out[-1][1] = hi
            else:
                out.append([lo, hi, label])
        out[0][0] = 0.0
        out[-1][1] = float(self.times[-1] + self.window_s / 2) if t_end is None else t_end
        return [(float(a), float(b), s) for a, b, s in out]


def gait_over_time(
    contacts,
    dt: float,
    window_s: float = 2.0,
    step_s: float | None = None,
    reference="FR",
    params: GaitParams = GaitParams(),
) -> GaitTimeline:
    """Classifies the gait in sliding windows, e.g. along a speed ramp.

    Args:
      contacts: bool [T, 4].
      dt: sample period (s).
      window_s: window length (s); a few strides (≥ 3 at the slowest gait) works best.
      step_s: time between window starts (s); default window_s / 4.
      reference, params: as for `classify`.
    Returns:
      GaitTimeline; a timeline shorter than one window gives one window over all of it.
    """
    dt = _check_dt(dt)
    c = _check_contacts(contacts)
    if not window_s > 0:
        raise ValueError(f"window_s must be > 0 seconds, got {window_s}")
    step_s = window_s / 4 if step_s is None else step_s
    if not step_s > 0:
        raise ValueError(f"step_s must be > 0 seconds, got {step_s}")
    w = max(round(window_s / dt), 2)
    s = max(round(step_s / dt), 1)
    T = c.shape[0]
    starts = list(range(0, T - w + 1, s)) if T >= w else [0]
    results, times = [], []
    for a in starts:
        b = min(a + w, T)
        results.append(classify(c[a:b], dt, reference, params))
        times.append((a + b) / 2 * dt)
    return GaitTimeline(np.asarray(times), w * dt, s * dt, tuple(results))


def synthetic_contacts(
    phase_offset: Sequence[float],
    duty: float | Sequence[float],
    period_s: float,
    seconds: float,
    dt: float = 0.02,
    jitter_s: float = 0.0,
    flip_prob: float = 0.0,
    seed: int = 0,
) -> np.ndarray:
    """A contact timeline of an ideal periodic gait, with optional timing jitter and flicker.

    Foot j touches down at (k + phase_offset[j]) · period_s for stride k and stays in stance
    for duty[j] · period_s; each touch-down and lift-off moves by an independent uniform
    ±jitter_s, and each sample flips with probability flip_prob (sensor noise).

    Args:
      phase_offset: [4] touch-down phases (stride fractions), LEGS order.
      duty: duty factor, one for all feet or [4].
      period_s, seconds, dt: stride period, duration and sample period (s).
    Returns:
      bool [round(seconds / dt), 4].
    """
    rng = np.random.default_rng(seed)
    phase_offset = np.asarray(phase_offset, float)
    duty = np.broadcast_to(np.asarray(duty, float), (len(LEGS),))
    T = round(seconds / dt)
    t = np.arange(T) * dt
    out = np.zeros((T, len(LEGS)), bool)
    n = int(np.ceil(seconds / period_s)) + 2
    for j in range(len(LEGS)):
        for k in range(-1, n):
            on = (k + phase_offset[j]) * period_s + rng.uniform(-jitter_s, jitter_s)
            off = on + duty[j] * period_s + rng.uniform(-jitter_s, jitter_s)
            out[(t >= on) & (t < off), j] = True
    if flip_prob > 0:
        out ^= rng.random(out.shape) < flip_prob
    return out
