"""What a run reports: counters, timing and faults, and how they read as text.

Faults that tripped only during the exit damping are kept apart from the faults of the run:
a robot that was walking tilts as it sits down under damping (ORIENTATION), which is what
the exit is for, not a fault of the run.

Imports the standard library only.
"""

from __future__ import annotations

import dataclasses

# why some faults trip during the exit damping although the run was fine
EXIT_FAULT_NOTES = {
    "ORIENTATION": "expected: under damping (Kp 0) a walking robot sinks and tilts as it sits down",
}


@dataclasses.dataclass
class RunReport:
    """Summary of one run (rates in Hz, times in ms).

    Attributes:
      duration_s: length of the policy loop. policy_ticks, policy_hz: ticks and their rate.
      sent, send_hz, damping_sent: sender datagrams, their rate, how many were damping.
      received, valid, rejected, crc_errors, send_errors: transport counters;
        length_errors, head_errors, other_errors: the other reasons a datagram is rejected.
      reordered: valid LowStates older (by the robot's tick) than one already received,
        dropped rather than used.
      repeated: valid LowStates with the tick of the newest one (duplicated replies, or a
        stream that froze), not used as new.
      tick_jumps: times the robot's tick jumped (a reboot, a far-future tick) and was taken
        as the new reference after state_timeout_s without a new state.
      state_loss: fraction of commands without a new LowState in reply, 1 − (valid −
        repeated) / sent, in [0, 1] (see `state_loss`).
      phase: the phase at the end. faults: names of the faults latched before the exit.
      exit_faults: faults that tripped only during the exit damping (a robot that was
        walking tilts as it sits down; the damping was already being sent).
      fault_events: [(t s since start, names, reason)] every trip of the latch.
      stop_reason: what ended the run: "duration", "stop" (Runner.stop), "SIGINT",
        "SIGTERM", "SIGHUP", "policy loop failed", "sender thread failed", "ramp done" (the
        command's ramp, command_source "ramp", is over).
      compute_p50_ms, compute_p99_ms: per-tick observation + inference + encode.
      period_jitter_p99_ms: p99 of |tick period − control_dt|. period_max_ms: the longest.
      rate_limited_ticks: policy ticks whose target the rate limit held back.
      exit_ticks: log records of the exit damping.
      exit_signals: the signals that ended the run if they came (["SIGINT", "SIGTERM",
        "SIGHUP"] from the main thread; SIGHUP missing where its inherited ignore was kept).
      policy_verified: the policy file (graph, opset and metadata) matched the
        `policy_sha256` written at export (False for files exported before it existed).
      log_path: the log file, if any.
    """

    duration_s: float = 0.0
    policy_ticks: int = 0
    policy_hz: float = 0.0
    sent: int = 0
    send_hz: float = 0.0
    damping_sent: int = 0
    received: int = 0
    valid: int = 0
    rejected: int = 0
    crc_errors: int = 0
    length_errors: int = 0
    head_errors: int = 0
    other_errors: int = 0
    send_errors: int = 0
    reordered: int = 0
    repeated: int = 0
    tick_jumps: int = 0
    state_loss: float = 0.0
    phase: str = "WAIT"
    faults: list = dataclasses.field(default_factory=list)
    exit_faults: list = dataclasses.field(default_factory=list)
    fault_events: list = dataclasses.field(default_factory=list)
    stop_reason: str = ""
    compute_p50_ms: float = float("nan")
    compute_p99_ms: float = float("nan")
    period_jitter_p99_ms: float = float("nan")
    period_max_ms: float = float("nan")
    rate_limited_ticks: int = 0
    exit_ticks: int = 0
    exit_signals: list = dataclasses.field(default_factory=list)
    policy_verified: bool = False
    log_path: str | None = None

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def state_loss(sent: int, valid: int, repeated: int) -> float:
    """The fraction of commands that got no new LowState in reply: 1 − (valid − repeated) /
    sent, in [0, 1]. A duplicated reply (the tick of the one before) is no reply of its own,
    so that duplicates cannot hide losses or push the figure below 0; a robot answering each
    command once with a new tick gives 1 − valid / sent."""
    if sent <= 0:
        return 0.0
    return min(1.0, max(0.0, 1.0 - (valid - repeated) / sent))


def summary_line(report: RunReport) -> str:
    """One human-readable line of a RunReport."""
    exit_part = ""
    if report.exit_faults:
        notes = [EXIT_FAULT_NOTES[n] for n in report.exit_faults if n in EXIT_FAULT_NOTES]
        exit_part = f"; during the exit damping: {', '.join(report.exit_faults)}" + (f" ({notes[0]})" if notes else "")
    return (
        f"policy {report.policy_hz:.1f} Hz ({report.policy_ticks} ticks, worst period {report.period_max_ms:.1f} ms), "
        f"sender {report.send_hz:.0f} Hz, state loss {100 * report.state_loss:.1f}%, "
        f"reordered {report.reordered}, repeated {report.repeated}, tick jumps {report.tick_jumps}, "
        f"CRC errors {report.crc_errors}, phase {report.phase}, "
        f"faults {', '.join(report.faults) or 'none'}, compute p99 {report.compute_p99_ms:.2f} ms, "
        f"jitter p99 {report.period_jitter_p99_ms:.2f} ms, ended by {report.stop_reason or '?'}" + exit_part
    )


def fault_lines(report: RunReport) -> list[str]:
    """One line per fault event of the run (the exit damping's are in `summary_line`), and
    one for a run that never received a valid LowState (it sent nothing but damping)."""
    exit_names = set(report.exit_faults)
    lines = [
        f"fault at {t:.2f} s: {', '.join(names)} ({reason})"
        for t, names, reason in report.fault_events
        if not set(names) <= exit_names
    ]
    if report.valid == 0 and report.sent > 0:
        got = (invalid_text(report.crc_errors, report.length_errors, report.head_errors, report.other_errors)
               if report.received else "no reply at all")
        lines.append(f"no valid LowState in the whole run ({got}): nothing but damping was sent")
    return lines


def invalid_text(crc_errors: int, length_errors: int, head_errors: int, other_errors: int = 0) -> str:
    """Rejected datagrams, by reason, in words."""
    total = crc_errors + length_errors + head_errors + other_errors
    return (f"{total} datagrams, none a valid LowState ({crc_errors} CRC errors, {length_errors} length errors, "
            f"{head_errors} head errors{f', {other_errors} other' if other_errors else ''})")
