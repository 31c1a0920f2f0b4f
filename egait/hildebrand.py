"""Gait analysis after Hildebrand: duty factors, relative phases and their spread over strides.

An analysis of foot-contact timelines written from Hildebrand's definitions, on its own and
apart from `egait.gait` (no code shared with it), so that the two can check each other.
Input: `contacts`, bool [T, 4], one column per foot in `egait.robots.LEGS` order (FR, FL,
RR, RL), True while the foot is in stance, sampled every `dt` seconds. numpy only.

Definitions (M. Hildebrand, "Symmetrical gaits of horses", Science 150:701–708, 1965;
"Analysis of asymmetrical gaits", J. Mammalogy 58(2):131–156, 1977; "The quadrupedal gaits
of vertebrates", BioScience 39(11):766–775, 1989):

  stride          the interval from one touch-down of the reference foot to its next.
  duty factor     of a foot: the fraction of its own stride (touch-down to next touch-down)
                  it spends in stance, averaged over its complete strides.
  relative phase  of foot j: (t_j − t_ref) / stride, the time by which its touch-down follows
                  the touch-down of the reference foot that starts the stride containing it,
                  in stride fractions [0, 1). Every touch-down inside a complete reference
                  stride counts; the phases are averaged on the circle (mean direction), and
                  their spread is the circular standard deviation √(−2 ln R) / 2π, in stride
                  fractions (R: the mean resultant length; 0 for the same phase every stride).

  Symmetrical gaits: the two feet of the fore pair, and those of the hind pair, touch down
  half a stride apart (within `sync_tol`). One number then places the gait, the lateral
  lag: the phase by which the left forefoot follows the left hindfoot (Hildebrand's
  "percent of stride interval that footfall of forefoot follows hindfoot of same side"),
  with the mean duty factor (above 0.5: walking, every moment on the ground with some foot):

    pace                   lateral lag ≈ 0 (fore and hind feet of a side together)
    trot                   lateral lag ≈ 0.5 (diagonal feet together); after the paper's
                           Sec. IV-B: "two-beat walk" with observable four-foot support,
                           "fly trot" with observable flight, else "trot"
    lateral-sequence       lateral lag in (0, 0.5): each hindfoot is followed by the forefoot
                           of its own side (LH → LF → RH → RF); a "walk" when duty > 0.5,
                           else a "run" (Hildebrand's running walk)
    diagonal-sequence      lateral lag in (0.5, 1): each hindfoot is followed by the forefoot
                           of the other side (LH → RF → RH → LF); "walk" or "run" as above

  Asymmetrical gaits (a pair not half a stride apart) are placed by three lags: the fore lag
  (phase by which the trailing forefoot follows the leading one, in [0, 0.5]), the hind lag
  (likewise for the hind feet) and the pair lag (phase by which the leading hindfoot follows
  the leading forefoot):

    pronk                  fore lag, hind lag and pair lag ≈ 0: all four feet together (the
                           paper's "bouncing": "the four legs touch and leave the ground
                           almost simultaneously")
    bound                  fore lag ≈ 0 and hind lag ≈ 0, pair lag not
    half-bound             exactly one of fore lag, hind lag ≈ 0
    transverse gallop      neither pair in unison; the first foot of the fore pair on the
                           side of the first foot of the hind pair (LH RH LF RF)
    rotary gallop          neither pair in unison; the firsts on opposite sides (LH RH RF LF)

  The leading foot of a pair is here the first of the two to touch down (riders call the
  second one the lead).

  "≈ x" means within `sync_tol` stride fractions of x on the circle; "observable" support or
  flight means at least `support_min` of the stride. `touchdown_spread` (the shortest arc of
  the stride holding all four mean touch-down phases) says how far a gait is from a pronk:
  0 for a pronk, 0.75 for a walk with evenly spaced footfalls; `liftoff_spread` is the same
  arc for the lift-offs, each foot's at its mean phase plus its duty factor.

Contact noise: a sample whose value differs from both neighbours is set to theirs (a
three-sample median), before anything else.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from egait.robots import LEGS

PRONK = "pronk"
BOUND = "bound"
HALF_BOUND = "half_bound"
TRANSVERSE_GALLOP = "transverse_gallop"
ROTARY_GALLOP = "rotary_gallop"
PACE = "pace"
TWO_BEAT_WALK = "two_beat_walk"
TROT = "trot"
FLY_TROT = "fly_trot"
LATERAL_WALK = "lateral_sequence_walk"
LATERAL_RUN = "lateral_sequence_run"
DIAGONAL_WALK = "diagonal_sequence_walk"
DIAGONAL_RUN = "diagonal_sequence_run"
STAND = "stand"
UNDETERMINED = "undetermined"

LABELS = (PRONK, BOUND, HALF_BOUND, TRANSVERSE_GALLOP, ROTARY_GALLOP, PACE, TWO_BEAT_WALK, TROT, FLY_TROT,
          LATERAL_WALK, LATERAL_RUN, DIAGONAL_WALK, DIAGONAL_RUN, STAND, UNDETERMINED)

_FOOT = {name: i for i, name in enumerate(LEGS)}


@dataclasses.dataclass(frozen=True)
class HildebrandGait:
    """The numbers of one contact timeline and the gait they name.

    Attributes:
      label: one of `LABELS`.
      reason: one line on what decided the label.
      reference: the foot phases are measured from.
      num_strides: complete strides of the reference foot.
      stride_period_s: median reference stride (s); nan with fewer than one.
      duty_factor: [4] per foot, mean over its own complete strides; nan without one.
      phase: [4] circular mean relative phase in [0, 1); the reference's is 0.
      phase_spread: [4] circular standard deviation of the phase over strides (stride
        fractions); nan for a foot with no touch-down in a reference stride.
      flight_fraction: fraction of the reference strides with no foot in stance.
      four_support_fraction: fraction with all four feet in stance.
      fore_lag, hind_lag: phase from the leading to the trailing foot of the pair, [0, 0.5].
      pair_lag: phase from the leading forefoot to the leading hindfoot, [0, 1).
      lateral_lag: phase from the left hindfoot to the left forefoot, [0, 1).
      touchdown_spread: shortest arc of the stride holding all four mean phases, [0, 0.75].
      liftoff_spread: the same for the lift-offs (phase + duty factor of each foot).
    """

    label: str
    reason: str
    reference: str
    num_strides: int = 0
    stride_period_s: float = float("nan")
    duty_factor: tuple[float, ...] = (float("nan"),) * 4
    phase: tuple[float, ...] = (float("nan"),) * 4
    phase_spread: tuple[float, ...] = (float("nan"),) * 4
    flight_fraction: float = float("nan")
    four_support_fraction: float = float("nan")
    fore_lag: float = float("nan")
    hind_lag: float = float("nan")
    pair_lag: float = float("nan")
    lateral_lag: float = float("nan")
    touchdown_spread: float = float("nan")
    liftoff_spread: float = float("nan")

    @property
    def stride_frequency_hz(self) -> float:
        """Strides per second, 1 / stride_period_s."""
        return 1.0 / self.stride_period_s

    def to_dict(self) -> dict:
        """The fields as JSON-ready values (tuples as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}


def median3(contacts) -> np.ndarray:
    """Three-sample running median of each column (the first and last sample kept).

    Args:
      contacts: bool [T, 4].
    Returns:
      bool [T, 4]: every sample unlike both its neighbours flipped.
    """
    c = np.asarray(contacts, bool)
    out = c.copy()
    if len(c) >= 3:
        votes = c[:-2].astype(int) + c[1:-1] + c[2:]
        out[1:-1] = votes >= 2
    return out


def _edges(column: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(touch-downs, lift-offs) of one foot: samples t in contact after t − 1 not, and samples
    t out of contact after t − 1 in contact."""
    step = np.diff(column.astype(int))
    return np.flatnonzero(step == 1) + 1, np.flatnonzero(step == -1) + 1


def _stance_intervals(column: np.ndarray) -> list[tuple[int, int]]:
    """(touch-down, lift-off) sample pairs of one foot's complete stances."""
    downs, ups = _edges(column)
    out = []
    for d in downs:
        later = ups[ups > d]
        if len(later):
            out.append((int(d), int(later[0])))
    return out


def _circular(phases: np.ndarray) -> tuple[float, float]:
    """(mean direction in [0, 1), circular standard deviation) of phases in stride fractions."""
    z = np.exp(2j * np.pi * phases).mean()
    r = min(abs(z), 1.0)
    mean = float(np.angle(z) / (2 * np.pi)) % 1.0
    spread = float(np.sqrt(2.0 * np.log(1.0 / r)) / (2 * np.pi)) if r > 0 else float("inf")
    return (0.0 if np.isclose(mean, 1.0) else mean), spread


def _arc(phases) -> float:
    """Shortest arc of the stride (stride fractions) holding all the given phases."""
    ordered = np.sort(np.mod(phases, 1.0))
    gaps = np.diff(np.append(ordered, ordered[0] + 1.0))
    return float(1.0 - gaps.max())


def _ahead(a: float, b: float) -> float:
    """Phase by which b follows a, in [0, 1)."""
    return (b - a) % 1.0


def _near(x: float, target: float, tol: float) -> bool:
    """x within tol of target on the unit circle of phases."""
    d = abs(x - target) % 1.0
    return min(d, 1.0 - d) <= tol


def _lead(first: str, second: str, phase: dict) -> tuple[str, float]:
    """The leading foot of a pair (the first to touch down) and the lag of the other behind it,
    in [0, 0.5]."""
    lag = _ahead(phase[first], phase[second])
    return (first, lag) if lag <= 0.5 else (second, 1.0 - lag)


def analyse(contacts, dt: float, reference: str = "FR", sync_tol: float = 0.1, support_min: float = 0.05,
            stand_duty: float = 0.95, min_strides: int = 3, max_spread: float = 0.1) -> HildebrandGait:
    """Hildebrand's description of a contact timeline (definitions in the module docstring).

    Args:
      contacts: bool [T, 4] (or 0/1), feet in LEGS order.
      dt: sample period (s).
      reference: the foot the phases and strides are measured from, a name of LEGS.
      sync_tol: stride fractions within which two phases count as equal.
      support_min: least fraction of the stride of four-foot support or of flight that counts
        as observable (trot family).
      stand_duty: every foot in stance at least this fraction of the timeline: standing.
      min_strides: complete reference strides needed for a label.
      max_spread: largest circular standard deviation of a foot's phase (stride fractions)
        for a periodic gait; beyond it the footfalls are irregular.
    Returns:
      HildebrandGait.
    """
    c = np.asarray(contacts)
    if c.ndim != 2 or c.shape[1] != len(LEGS):
        raise ValueError(f"contacts must have shape [T, {len(LEGS)}] (feet in {LEGS} order), got {c.shape}")
    if not np.all((c == 0) | (c == 1)):
        raise ValueError("contacts must be boolean (or 0/1)")
    if not dt > 0:
        raise ValueError(f"dt must be > 0 seconds, got {dt}")
    if reference not in _FOOT:
        raise ValueError(f"reference must be one of {LEGS}, got {reference!r}")
    if not 0 < sync_tol < 0.25:
        raise ValueError(f"sync_tol must be in (0, 0.25) stride fractions, got {sync_tol}")
    if not (isinstance(min_strides, int) and min_strides >= 1):
        raise ValueError(f"min_strides must be a whole number >= 1, got {min_strides}")
    c = median3(c.astype(bool))
    ref = _FOOT[reference]

    if c.shape[0] and c.mean(axis=0).min() >= stand_duty:
        return HildebrandGait(STAND, f"every foot in stance ≥ {stand_duty} of the time", reference,
                              duty_factor=tuple(float(x) for x in c.mean(axis=0)))
    edges = _edges(c[:, ref])[0]
    strides = len(edges) - 1
    if strides < min_strides:
        return HildebrandGait(UNDETERMINED, f"{strides} complete strides of {reference} (need {min_strides})",
                              reference, num_strides=max(strides, 0))

    duty, phase, spread = [], [], []
    for j in range(len(LEGS)):
        stances = _stance_intervals(c[:, j])
        own = [(up - down) / (nxt - down) for (down, up), (nxt, _) in zip(stances, stances[1:])]
        duty.append(float(np.mean(own)) if own else float("nan"))
        phases = []
        for t in _edges(c[:, j])[0]:
            k = np.searchsorted(edges, t, side="right") - 1  # the reference stride holding t
            if 0 <= k < strides:
                phases.append((t - edges[k]) / (edges[k + 1] - edges[k]))
        if phases:
            m, s = _circular(np.asarray(phases))
        else:
            m, s = float("nan"), float("nan")
        phase.append(m)
        spread.append(s)
    window = c[edges[0]:edges[-1]]
    numbers = dict(
        reference=reference, num_strides=strides, stride_period_s=float(np.median(np.diff(edges)) * dt),
        duty_factor=tuple(duty), phase=tuple(phase), phase_spread=tuple(spread),
        flight_fraction=float((~window.any(axis=1)).mean()),
        four_support_fraction=float(window.all(axis=1).mean()))
    if any(np.isnan(duty)) or any(np.isnan(phase)):
        feet = [LEGS[j] for j in range(4) if np.isnan(duty[j]) or np.isnan(phase[j])]
        return HildebrandGait(UNDETERMINED, f"{', '.join(feet)}: no complete stride or no touch-down", **numbers)

    ph = dict(zip(LEGS, phase))
    fore_lead, fore_lag = _lead("FL", "FR", ph)
    hind_lead, hind_lag = _lead("RL", "RR", ph)
    numbers.update(fore_lag=fore_lag, hind_lag=hind_lag, pair_lag=_ahead(ph[fore_lead], ph[hind_lead]),
                   lateral_lag=_ahead(ph["RL"], ph["FL"]), touchdown_spread=_arc(phase),
                   liftoff_spread=_arc(np.add(phase, duty)))
    worst = int(np.argmax(spread))
    if spread[worst] > max_spread:
        return HildebrandGait(UNDETERMINED, f"irregular footfalls: {LEGS[worst]} phase spread "
                              f"{spread[worst]:.2f} > {max_spread}", **numbers)

    label, reason = _name(numbers, float(np.mean(duty)), fore_lead, hind_lead, sync_tol, support_min)
    return HildebrandGait(label, reason, **numbers)


def _name(n: dict, mean_duty: float, fore_lead: str, hind_lead: str, tol: float,
          support_min: float) -> tuple[str, str]:
    """(label, reason) from the lags and support fractions of `analyse`."""
    fore, hind, pair, lateral = n["fore_lag"], n["hind_lag"], n["pair_lag"], n["lateral_lag"]
    lags = f"fore lag {fore:.2f}, hind lag {hind:.2f}, pair lag {pair:.2f}"
    if abs(fore - 0.5) <= tol and abs(hind - 0.5) <= tol:  # symmetrical
        sym = f"symmetrical (pairs half a stride apart: {lags}), lateral lag {lateral:.2f}"
        if _near(lateral, 0.0, tol):
            return PACE, f"{sym} ≈ 0"
        if _near(lateral, 0.5, tol):
            four, flight = n["four_support_fraction"], n["flight_fraction"]
            if four >= support_min:
                return TWO_BEAT_WALK, f"{sym} ≈ 0.5, four-foot support {four:.2f}"
            if flight >= support_min:
                return FLY_TROT, f"{sym} ≈ 0.5, flight {flight:.2f}"
            return TROT, f"{sym} ≈ 0.5, four-foot support {four:.2f}, flight {flight:.2f}"
        walking = mean_duty > 0.5
        if lateral < 0.5:
            return (LATERAL_WALK if walking else LATERAL_RUN), f"{sym} in (0, 0.5), mean duty {mean_duty:.2f}"
        return (DIAGONAL_WALK if walking else DIAGONAL_RUN), f"{sym} in (0.5, 1), mean duty {mean_duty:.2f}"
    asym = f"asymmetrical ({lags})"
    fore_unison, hind_unison = fore <= tol, hind <= tol
    if fore_unison and hind_unison:
        if _near(pair, 0.0, tol):
            return PRONK, f"{asym}: all four feet together"
        return BOUND, f"{asym}: each pair in unison, the pairs apart"
    if fore_unison or hind_unison:
        return HALF_BOUND, f"{asym}: {'fore' if fore_unison else 'hind'} pair in unison, the other split"
    firsts = f"first of each pair {fore_lead}, {hind_lead}"
    if fore_lead[1] == hind_lead[1]:
        return TRANSVERSE_GALLOP, f"{asym}: neither pair in unison, {firsts} on the same side"
    return ROTARY_GALLOP, f"{asym}: neither pair in unison, {firsts} on opposite sides"
