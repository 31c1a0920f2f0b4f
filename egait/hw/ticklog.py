"""The runner's per-tick log: one structured record per policy tick, streamed to `.npy`.

Every policy tick is logged (timing, observation, action, targets, faults, the measured
state), the exit damping included (phase EXIT, one record per policy period), to a `.npy`
file of structured records that `read_log` (or plain `numpy.load`) reads, with the run's
metadata in a `.json` file beside it; `log_arrays` turns it into the arrays the evaluation
tools (egait.gait, egait.metrics) take.

A run on the stand-in also leaves the stand-in's ground truth beside the log
(`ground_truth_path`): one record per LowState it sent (`GROUND_TRUTH_DTYPE`), keyed by the
reply's tick, which the runner logs with every record; `ground_truth_of` joins the two.

Imports numpy, the standard library, egait.obs and egait.hw.phases only.
"""

from __future__ import annotations

import json
import os

import numpy as np

from egait.hw.phases import Phase
from egait.obs import projected_gravity


def log_dtype(step_size: int) -> np.dtype:
    """Record of one policy tick in the log (model joint order; NaN where not defined).

    Fields: t (s since start), phase (Phase), faults (Fault bits latched), period (s since
    the previous tick), compute (s: observation + inference + encode), state_age (s),
    tick (robot clock), command [3], obs [step_size] (this tick's observation step; the
    policy input is the last history_len of them), action [12], target [12] (rad, as sent:
    clamped and rate-limited), q, dq, tau_est [12], quat [4], rpy, gyro, acc [3],
    foot_force [4], power (W), and the running counts sent, damping_sent, received,
    rejected and reordered (LowStates older than one already received, by tick, dropped).
    """
    f4 = "<f4"
    return np.dtype(
        [
            ("t", "<f8"),
            ("phase", "u1"),
            ("faults", "<u2"),
            ("period", f4),
            ("compute", f4),
            ("state_age", f4),
            ("tick", "<u4"),
            ("command", f4, (3,)),
            ("obs", f4, (step_size,)),
            ("action", f4, (12,)),
            ("target", f4, (12,)),
            ("q", f4, (12,)),
            ("dq", f4, (12,)),
            ("tau_est", f4, (12,)),
            ("quat", f4, (4,)),
            ("rpy", f4, (3,)),
            ("gyro", f4, (3,)),
            ("acc", f4, (3,)),
            ("foot_force", "<i2", (4,)),
            ("power", f4),
            ("sent", "<u4"),
            ("damping_sent", "<u4"),
            ("received", "<u4"),
            ("rejected", "<u4"),
            ("reordered", "<u4"),
        ]
    )


# fields that hold NaN in a record until measured or computed
NAN_FIELDS = (
    "obs", "action", "target", "q", "dq", "tau_est", "quat", "rpy", "gyro", "acc", "state_age", "power", "compute",
)  # fmt: skip


def blank_record(step_size: int) -> np.ndarray:
    """An empty record: NaN in every field not measured or computed yet, zeros elsewhere."""
    rec = np.zeros((), log_dtype(step_size))
    for name in NAN_FIELDS:
        rec[name] = np.nan
    return rec


class TickLog:
    """Streams records to a `.npy` file whose header is fixed up on close.

    The header reserves room for any record count, so `close` rewrites it in place; a file
    left unclosed (a crash) is still read by `read_log`, which counts records from the size.
    """

    def __init__(self, path: str, dtype: np.dtype, meta: dict):
        self.path = path
        self.dtype = dtype
        self.count = 0
        directory = os.path.dirname(os.path.abspath(path))
        os.makedirs(directory, exist_ok=True)
        self._header_size = len(self._header(10**15, pad_to=0))
        self._f = open(path, "wb")
        self._f.write(self._header(0))
        with open(path + ".json", "w") as f:
            json.dump(meta, f, indent=1, default=str)

    def _header(self, n: int, pad_to: int | None = None) -> bytes:
        descr = np.lib.format.dtype_to_descr(self.dtype)
        text = "{'descr': %r, 'fortran_order': False, 'shape': (%d,), }" % (descr, n)
        size = self._header_size if pad_to is None else pad_to
        body_len = max(size - 10, len(text) + 1)
        body_len += -(10 + body_len) % 64  # numpy aligns the data to 64 bytes
        return (
            b"\x93NUMPY\x01\x00" + body_len.to_bytes(2, "little") + (text.ljust(body_len - 1) + "\n").encode("latin1")
        )

    def write(self, record: np.ndarray) -> None:
        """Appends one record (flushed every 50, so a crash loses at most one second)."""
        self._f.write(record.tobytes())
        self.count += 1
        if self.count % 50 == 0:
            self._f.flush()

    def close(self, summary: dict | None = None) -> None:
        """Writes the record count into the header and `summary` into the .json file."""
        if self._f.closed:
            return
        self._f.seek(0)
        self._f.write(self._header(self.count))
        self._f.close()
        if summary is not None:
            with open(self.path + ".json") as f:
                meta = json.load(f)
            meta["summary"] = summary
            with open(self.path + ".json", "w") as f:
                json.dump(meta, f, indent=1, default=str)


# the stand-in's record of one LowState reply: its tick (µs, the stand-in's clock), the
# simulation time (s) and the trunk's world position (m) and linear velocity (m/s)
GROUND_TRUTH_DTYPE = np.dtype([("tick", "<u4"), ("sim_time", "<f8"), ("base_pos", "<f4", (3,)),
                               ("base_lin_vel", "<f4", (3,))])


def ground_truth_path(log_path: str) -> str:
    """Where the stand-in's ground truth of the runner log `log_path` goes: RUN.npy →
    RUN.standin.npy (metadata in RUN.standin.npy.json)."""
    base = log_path[:-4] if log_path.endswith(".npy") else log_path
    return base + ".standin.npy"


def ground_truth_of(records: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """The stand-in's base velocity at each runner record, joined on the LowState tick.

    Args:
      records: [N] runner records (`read_log`); truth: [M] `GROUND_TRUTH_DTYPE` records.
    Returns:
      [N, 3] world linear velocity of the trunk (m/s) in the state each record used; NaN
      where the record has no state or the tick is not in `truth`.
    """
    out = np.full((len(records), 3), np.nan, np.float32)
    if not len(truth) or not len(records):
        return out
    order = np.argsort(truth["tick"], kind="stable")
    ticks = truth["tick"][order]
    i = np.minimum(np.searchsorted(ticks, records["tick"]), len(ticks) - 1)
    found = (ticks[i] == records["tick"]) & np.isfinite(records["q"][:, 0])  # no state: q is NaN
    out[found] = truth["base_lin_vel"][order[i[found]]]
    return out


def read_log(path: str) -> tuple[np.ndarray, dict]:
    """Reads a runner log.

    Returns:
      (records [N] structured array with the fields of `log_dtype`, metadata dict with
      "config", "policy" and, for a run that ended cleanly, "summary").
    """
    with open(path, "rb") as f:
        np.lib.format.read_magic(f)
        _, _, dtype = np.lib.format.read_array_header_1_0(f)
        offset = f.tell()
        n = (os.path.getsize(path) - offset) // dtype.itemsize
        records = np.fromfile(f, dtype=dtype, count=n)
    meta = {}
    if os.path.exists(path + ".json"):
        with open(path + ".json") as f:
            meta = json.load(f)
    return records, meta


def log_arrays(records: np.ndarray, contact_threshold: float = 1.0, policy_only: bool = True) -> dict[str, np.ndarray]:
    """A runner log as the arrays the evaluation tools take (egait.gait, egait.metrics),
    under the field names of egait.sim2sim's SimLog.

    Args:
      records: from `read_log`.
      contact_threshold: foot force above which a foot is in contact. The stand-in reports
        newtons (1.0 as sim2sim); a real Go1 reports raw sensor values (walk-these-ways
        uses 200).
      policy_only: keep only the ticks in which the policy drove the robot.
    Returns:
      time [N] (s), command [N, 3], base_quat [N, 4], projected_gravity [N, 3],
      base_ang_vel_body [N, 3] (rad/s), q, qd, tau, actions [N, 12], contacts [N, 4] bool
      (FR, FL, RR, RL), power [N] (W, Σ|τ·q̇| of the estimated torques), phase [N].
    """
    r = records[records["phase"] == Phase.POLICY] if policy_only else records
    quat = r["quat"].astype(np.float64)
    return {
        "time": r["t"].astype(np.float64),
        "command": r["command"],
        "base_quat": r["quat"],
        "projected_gravity": projected_gravity(np, quat).astype(np.float32),
        "base_ang_vel_body": r["gyro"],
        "q": r["q"],
        "qd": r["dq"],
        "tau": r["tau_est"],
        "actions": r["action"],
        "contacts": r["foot_force"] > contact_threshold,
        "power": r["power"],
        "phase": r["phase"],
    }
