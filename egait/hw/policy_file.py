"""An exported policy file as the robot computer reads it: opened, checked, typed.

Everything a runner takes from a policy file is checked here before anything is sent:

* the file: it exists, is a file and parses as an ONNX model (a run directory, a
  `policy.npz` checkpoint or a corrupted file is refused with a line that says which);
* its metadata: every field against its own meaning and against the robot's ranges
  (`PolicyMetadata`): gains that reach the motors as they were verified (a Kp below 1/32 or
  a Kd in (0, 1/16), which the LowCmd carries as 0, is refused, and so are Kp −20, NaN, or
  above the Go1's sensible maximum of 100), a default pose inside the joint range, torque
  limits the motors have, a positive action clip, a control period the runner can hold, an
  observation layout the runner can build;
* everything the runner acts on: the sha256 of the graph (operators and weights), the opset
  imports and every metadata entry (canonical JSON) against the `policy_sha256` the exporter
  wrote, so that a file changed after export (a gain, a pose, a scale, the joint order, a
  weight) is refused; the hashes are of the bytes the onnxruntime session was built from
  (`OnnxPolicy.model`), never of a second read. A file without both hashes (exported before
  they existed) loads, reported as unverified (`unverified_text`; what it does carry is still
  checked), and a robot target refuses it unless told otherwise (`examples/run_robot.py
  --skip-hash-check`);
* its input and output: one float input `obs` [batch, obs_dim] and one output `actions`
  [batch, num_joints], and probe inferences that return finite actions of that shape.

Every refusal is a `PolicyFileError`: one line that names the field and what is allowed.
`PolicyMetadata` is the metadata, typed, for any robot of egait.robots (so that the
exporter and sim-to-sim read it the same way), and the one place that says what a file
exported before an entry existed means; `PolicyConstants` adds what the Go1 runner derives
from it (SDK joint order, target clamp, plausibility ranges). Opening a file for inference is
`egait.hw.onnx_policy.open_policy`.

Imports numpy, the standard library, egait.obs, egait.robots, egait.actuator (its names)
and egait.hw.protocol / safety. No JAX, no onnx, no onnxruntime.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import re
from typing import Any

import numpy as np

from egait.actuator import ACTUATORS
from egait.hw.protocol import MIN_KD, MIN_KP, NUM_LEG_MOTORS, JointMap
from egait.hw.safety import MAX_KD, MAX_KP, joint_limits
from egait.obs import GO1_OBSERVATION, OBSERVATIONS, ObsSpec, split_name
from egait.robots import ROBOTS, Robot

MAX_ACTION_CLIP = 100.0  # |action| bound; training clips at 10
MAX_ACTION_SCALE = 2.0  # rad per unit action
# s. A policy tick of the runner (observation, inference, encode) takes up to ~1 ms beside a
# 500 Hz sender on the same core (benchmarks/results/runner_latency_cpu.json): a period
# below 5 ms leaves the loop no margin to hold it, and the sender would drop targets
CONTROL_DT_RANGE = (0.005, 0.1)
MAX_HISTORY = 1000  # steps
RUNNER_OBS_TERMS = ("gravity", "command", "joint_pos", "joint_vel", "action", "last_action")
WEIGHTS_KEY = "weights_sha256"
POLICY_HASH_KEY = "policy_sha256"
_TOL = 1e-6  # float32 round trips of values equal to a limit


class PolicyFileError(ValueError):
    """A policy file the runner refuses. The message is one line: the file, the field, and
    what is allowed ("p.onnx: metadata kp: must be a finite number in (0, 1024] …, got -20").

    Attributes:
      field: what was wrong ("metadata kp", "input", "output", "weights_sha256", …), or
        None when the file itself is (missing, a directory, not ONNX).
      message: what is allowed, and what was found.
      path: the file, when known.
    """

    def __init__(self, field: str | None, message: str, path: str | None = None):
        self.field, self.message, self.path = field, message, path
        super().__init__(": ".join(x for x in (path, field, message) if x))

    def at(self, path: str | None) -> "PolicyFileError":
        """The same error, naming `path` (unless it already names a file)."""
        return self if self.path is not None or not path else PolicyFileError(self.field, self.message, path)


# File and weights


def onnx_graph_bytes(model: bytes) -> bytes:
    """The serialized graph (ModelProto field 7: operators and weights) of an ONNX file.

    Read from the protobuf wire format directly (varint keys; length-delimited fields
    skipped by their length), so that no onnx package is needed on the robot computer.

    Raises:
      ValueError: the bytes are not a protobuf message with a graph.
    """
    return _model_fields(model)[_GRAPH_FIELD]


def onnx_opset_bytes(model: bytes) -> bytes:
    """The serialized opset imports (ModelProto field 8: the operator sets, with their
    versions, that say what each operator of the graph computes) of an ONNX file."""
    return _model_fields(model)[_OPSET_FIELD]


def onnx_metadata_keys(model: bytes) -> list[str]:
    """The keys of an ONNX file's metadata entries (ModelProto field 14), in file order,
    repeats included: a map of them (onnxruntime's) keeps one value per key, so a key that
    appears twice is read differently by different readers."""
    entries = _length_delimited(memoryview(model), {_METADATA_FIELD})[_METADATA_FIELD]
    keys = []
    for entry in entries:
        key = _length_delimited(memoryview(entry), {1})[1]  # StringStringEntryProto.key
        keys.append(b"".join(key).decode("utf-8", "replace"))
    return keys


_GRAPH_FIELD, _OPSET_FIELD, _METADATA_FIELD = 7, 8, 14


def _model_fields(model: bytes) -> dict[int, bytes]:
    """{field: bytes} of the graph and opset fields of a ModelProto (repeated entries
    concatenated, as protobuf merges them). Raises ValueError for bytes that are not a
    protobuf message with a graph."""
    parts = _length_delimited(memoryview(model), {_GRAPH_FIELD, _OPSET_FIELD})
    if not parts[_GRAPH_FIELD]:
        raise ValueError("no graph")
    return {field: b"".join(p) for field, p in parts.items()}


def _length_delimited(data: memoryview, fields: set[int]) -> dict[int, list[bytes]]:
    """{field: [bytes of each occurrence]} of the length-delimited `fields` of one protobuf
    message; every other field is skipped by its wire type. Raises ValueError for bytes
    that are not a protobuf message."""
    i, n = 0, len(data)
    parts: dict[int, list[bytes]] = {f: [] for f in fields}
    while i < n:
        key, i = _varint(data, i)
        field, wire = key >> 3, key & 7
        if field == 0:
            raise ValueError(f"field number 0 at byte {i}")
        if wire == 0:
            _, i = _varint(data, i)
        elif wire == 1:
            i += 8
        elif wire == 5:
            i += 4
        elif wire == 2:
            length, i = _varint(data, i)
            if field in parts:
                parts[field].append(bytes(data[i : i + length]))
            i += length
        else:
            raise ValueError(f"wire type {wire} at byte {i}")
        if i > n:
            raise ValueError("truncated")
    return parts


def _varint(data: memoryview, i: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        if i >= len(data):
            raise ValueError("truncated varint")
        b = data[i]
        i += 1
        value |= (b & 0x7F) << shift
        if not b & 0x80:
            return value, i
        shift += 7
        if shift > 63:
            raise ValueError(f"varint longer than 10 bytes at byte {i}")


def weights_sha256(model: bytes) -> str:
    """sha256 (64 hex) of an ONNX file's graph: what the exporter writes as `weights_sha256`.

    The graph holds the operators and every weight; the metadata lies outside it, so the
    hash can be written into the file it describes.
    """
    return hashlib.sha256(onnx_graph_bytes(model)).hexdigest()


def canonical_json(value: Any) -> bytes:
    """The one JSON text of a JSON value: keys sorted, no spaces, UTF-8."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=False).encode("utf-8")


def policy_sha256(model: bytes, metadata: dict) -> str:
    """sha256 (64 hex) of everything a runner acts on: the graph (operators and weights),
    the opset imports and every metadata entry (decoded from JSON) but `policy_sha256`
    itself, in canonical JSON. What the exporter writes as `policy_sha256`.

    Args:
      model: the ONNX file's bytes (its own metadata is not read: `metadata` is).
      metadata: the decoded metadata, as `egait.hw.onnx_policy.OnnxPolicy.metadata` holds it.
    """
    entries = {k: v for k, v in metadata.items() if k != POLICY_HASH_KEY}
    fields = _model_fields(model)
    h = hashlib.sha256()
    for part in (b"egait policy 1", fields[_GRAPH_FIELD], fields[_OPSET_FIELD], canonical_json(entries)):
        h.update(len(part).to_bytes(8, "little"))  # length-prefixed: no two splits hash alike
        h.update(part)
    return h.hexdigest()


def read_policy_bytes(path: str) -> bytes:
    """The bytes of a policy file, or a PolicyFileError saying what the path is instead."""
    if not os.path.exists(path):
        raise PolicyFileError(None, "no such file", path)
    if os.path.isdir(path):
        raise PolicyFileError(
            None, "is a directory (a run directory?): pass its exported .onnx file (examples/export.py RUN_DIR "
            "writes one)", path
        )  # fmt: skip
    if path.endswith(".npz"):
        raise PolicyFileError(
            None, "is a training checkpoint (.npz), not an ONNX policy: export it with examples/export.py first", path
        )
    try:
        with open(path, "rb") as f:
            return f.read()
    except OSError as e:
        raise PolicyFileError(None, str(e.strerror or e), path) from None


def missing_hashes(metadata: dict) -> list[str]:
    """The hash entries (`policy_sha256`, `weights_sha256`) a file's metadata lacks: what a
    file exported before them carries no proof of."""
    return [key for key in (POLICY_HASH_KEY, WEIGHTS_KEY) if metadata.get(key) is None]


def unverified_text(path: str | None, metadata: dict) -> str:
    """One clause: which hashes `path` lacks and what therefore nothing checks ('' when it
    carries both)."""
    missing = missing_hashes(metadata)
    if not missing:
        return ""
    what = "its weights" if missing == [WEIGHTS_KEY] else "its gains, poses, scales, joint order and weights"
    return f"{path or 'the policy'} carries no {' and no '.join(missing)}: {what} are not verified"


def verify_hashes(model: bytes | None, metadata: dict, path: str | None = None) -> bool:
    """Checks a file against the hashes written at export: `policy_sha256` (graph, opset
    and metadata) and `weights_sha256` (the graph, for runners before the policy hash).

    Args:
      model: the bytes the onnxruntime session was built from (`OnnxPolicy.model`): the
        hashes are of what runs, never of a second read of the file. None: nothing to check.
      metadata: the decoded metadata of those bytes.
      path: the file, for the messages.
    Returns:
      True when both hashes are present and match: what the runner acts on is what was
      exported. False when one is missing (a file exported before it existed; the other,
      if any, matched) or there are no bytes.
    Raises:
      PolicyFileError: a hash is malformed or does not match.
    """
    weights, policy = _hash_entry(metadata, WEIGHTS_KEY), _hash_entry(metadata, POLICY_HASH_KEY)
    if (weights is None and policy is None) or model is None:
        return False
    if weights is not None and weights_sha256(model) != weights:
        raise _mismatch(WEIGHTS_KEY, weights_sha256(model), weights, "the weights do not match", path)
    if policy is not None:
        digest = policy_sha256(model, metadata)
        if digest != policy:
            raise _mismatch(POLICY_HASH_KEY, digest, policy, "its graph, opset or metadata (gains, poses, scales, "
                            "joint names, …) do not match", path)
    return weights is not None and policy is not None


def _mismatch(key: str, digest: str, expected: str, what: str, path: str | None) -> PolicyFileError:
    return PolicyFileError(f"metadata {key}", f"{what} the hash written at export ({digest[:12]}… ≠ {expected[:12]}…): "
                           "the file was changed after export or is corrupted; export it again", path)


# Metadata


@dataclasses.dataclass(frozen=True)
class PolicyMetadata:
    """The metadata of an exported policy, typed and checked (the policy's joint order).

    Attributes:
      robot: the egait.robots entry the policy was trained for.
      obs_spec: the observation layout.
      joint_names: [J] the policy's joint order.
      default_pose: [J] rad. joint_action_scale: [J] rad per unit action.
      action_scale, hip_scale: the scale and its extra factor on the hips.
      kp, kd: PD gains (N·m/rad, N·m·s/rad). control_dt: policy period (s).
      torque_limits: [J] N·m. joint_lower, joint_upper: [J] the model's joint range (rad;
        the robot's where the file has none). action_clip: |limit| of the raw action.
      egait_version, config_hash: provenance. weights_sha256: the graph's hash, or None.
      policy_sha256: the hash of graph, opset and metadata, or None.
      actuator: the actuator model the policy trained with (egait.actuator.ACTUATORS;
        "pd" for files without the entry).
      estimated_terms: names of the estimator's outputs. estimated_ranges: [lo, hi] of each.
    """

    robot: Robot
    obs_spec: ObsSpec
    joint_names: tuple[str, ...]
    default_pose: np.ndarray
    action_scale: float
    hip_scale: float
    joint_action_scale: np.ndarray
    kp: float
    kd: float
    control_dt: float
    torque_limits: np.ndarray
    joint_lower: np.ndarray
    joint_upper: np.ndarray
    action_clip: float
    egait_version: str
    config_hash: str
    weights_sha256: str | None
    policy_sha256: str | None = None
    actuator: str = "pd"
    estimated_terms: tuple[str, ...] = ()
    estimated_ranges: tuple[tuple[float, float], ...] = ()

    @classmethod
    def from_dict(cls, meta: dict) -> "PolicyMetadata":
        """Checks every field of `OnnxPolicy.metadata` (or of the dict the exporter writes).

        The one reader of the entries a file may lack: joint_lower / joint_upper (the robot's
        range), weights_sha256 / policy_sha256 (None: unverified), actuator ("pd", what
        every policy trained with before the entry existed), estimated_terms and
        estimated_ranges (none: no estimator). Every other entry is required.

        Raises:
          PolicyFileError: naming the first field that is missing or out of its range.
        """
        robot_name = _get(meta, "robot")
        if not isinstance(robot_name, str) or robot_name not in ROBOTS:
            raise _bad("robot", f"must be one of {sorted(ROBOTS)}", robot_name)
        robot = ROBOTS[robot_name]
        names = _get(meta, "joint_names")
        if not (
            isinstance(names, list) and all(isinstance(n, str) for n in names)
            and len(names) == robot.num_joints and sorted(names) == sorted(robot.joint_names)
        ):  # fmt: skip
            raise _bad("joint_names", f"must name each of {robot.name}'s {robot.num_joints} joints once", names)
        n = len(names)
        # the robot's own per-joint values, brought to the policy's joint order
        order = [robot.joint_names.index(j) for j in names]
        robot_lower = np.asarray(robot.joint_lower, np.float64)[order]
        robot_upper = np.asarray(robot.joint_upper, np.float64)[order]
        spec = _obs_spec(meta, n)
        lower = _vector(meta, "joint_lower", n, robot_lower, robot_upper, default=robot_lower)
        upper = _vector(meta, "joint_upper", n, robot_lower, robot_upper, default=robot_upper)
        if np.any(lower >= upper):
            raise _bad("joint_lower", "must lie below joint_upper for every joint", lower.tolist())
        limits = np.asarray(robot.torque_limits, np.float64)[order]
        terms = _estimated_terms(meta)
        return cls(
            robot=robot,
            obs_spec=spec,
            joint_names=tuple(names),
            default_pose=_vector(meta, "default_pose", n, lower, upper, what="the joint range").astype(np.float32),
            action_scale=_number(meta, "action_scale", 0.0, MAX_ACTION_SCALE, low_open=True, unit="rad"),
            hip_scale=_number(meta, "hip_scale", 0.0, 1.0, low_open=True),
            joint_action_scale=_vector(
                meta, "joint_action_scale", n, np.zeros(n), np.full(n, MAX_ACTION_SCALE), low_open=True
            ).astype(np.float32),
            kp=_gain(meta, "kp", MIN_KP, MAX_KP, "N·m/rad", "trunc(Kp·32)"),
            kd=_gain(meta, "kd", MIN_KD, MAX_KD, "N·m·s/rad", "trunc(Kd·16)", zero_ok=True),
            control_dt=_number(meta, "control_dt", *CONTROL_DT_RANGE, unit="s"),
            torque_limits=_vector(
                meta, "torque_limits", n, np.zeros(n), limits, low_open=True, what="the robot's motor limits"
            ),
            joint_lower=lower.astype(np.float32),
            joint_upper=upper.astype(np.float32),
            action_clip=_number(meta, "action_clip", 0.0, MAX_ACTION_CLIP, low_open=True),
            egait_version=_text(meta, "egait_version"),
            config_hash=_text(meta, "config_hash"),
            weights_sha256=_hash_entry(meta, WEIGHTS_KEY),
            policy_sha256=_hash_entry(meta, POLICY_HASH_KEY),
            actuator=_actuator(meta),
            estimated_terms=terms,
            estimated_ranges=_estimated_ranges(meta, len(terms)),
        )


def _hash_entry(meta: dict, key: str) -> str | None:
    """A hash entry: None (a file exported before it existed) or 64 lowercase hex digits."""
    value = meta.get(key)
    if value is not None and not (isinstance(value, str) and re.fullmatch(r"[0-9a-f]{64}", value)):
        raise _bad(key, "must be 64 lowercase hex digits", value)
    return value


def _actuator(meta: dict) -> str:
    value = meta.get("actuator", "pd")  # files exported before the entry trained with "pd"
    if value not in ACTUATORS:
        raise _bad("actuator", f"must be one of {list(ACTUATORS)}", value)
    return value


def _estimated_terms(meta: dict) -> tuple[str, ...]:
    value = meta.get("estimated_terms", [])
    if not (isinstance(value, list) and all(isinstance(t, str) and t for t in value) and len(set(value)) == len(value)):
        raise _bad("estimated_terms", "must be a list of distinct names", value)
    return tuple(value)


def _estimated_ranges(meta: dict, n: int) -> tuple[tuple[float, float], ...]:
    value = meta.get("estimated_ranges", [])
    ok = isinstance(value, list) and len(value) == n and all(
        isinstance(r, list) and len(r) == 2 and all(_is_number(x) for x in r) and r[0] < r[1] for r in value)
    if not ok:
        raise _bad("estimated_ranges", f"must be {n} [low, high] pairs (one per estimated_terms entry)", value)
    return tuple((float(lo), float(hi)) for lo, hi in value)


def _get(meta: dict, key: str) -> Any:
    if key not in meta:
        raise PolicyFileError(f"metadata {key}", "missing")
    return meta[key]


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _bad(key: str, allowed: str, value: Any) -> PolicyFileError:
    return PolicyFileError(f"metadata {key}", f"{allowed}, got {_short(value)}")


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _number(meta: dict, key: str, low: float, high: float, low_open: bool = False, unit: str = "") -> float:
    v = _get(meta, key)
    if not (_is_number(v) and (v > low if low_open else v >= low) and v <= high):
        bracket = "(" if low_open else "["
        raise _bad(key, f"must be a finite number in {bracket}{low:g}, {high:g}]" + (f" {unit}" if unit else ""), v)
    return float(v)


def _gain(meta: dict, key: str, low: float, high: float, unit: str, wire: str, zero_ok: bool = False) -> float:
    """A gain the motors receive as verified: in [low, high] (or exactly 0 where `zero_ok`).
    `low` is the smallest value the LowCmd's field (`wire`) carries as non-zero: a smaller
    gain would reach the motors as 0; `high` is the Go1's sensible maximum."""
    v = _get(meta, key)
    if _is_number(v) and (low <= v <= high or (zero_ok and v == 0)):
        return float(v)
    allowed = f"{'0 or ' if zero_ok else ''}a finite number in [{low:g}, {high:g}] {unit}"
    raise _bad(key, f"must be {allowed} (the LowCmd carries {wire}: below {low:g} the motors get 0; "
                    f"{high:g} is the Go1's sensible maximum)", v)


def _vector(
    meta: dict, key: str, n: int, low, high, low_open: bool = False, default=None, what: str = ""
) -> np.ndarray:
    """A [n] list of finite numbers inside [low, high] (per element; (low, high] if low_open)."""
    if key not in meta and default is not None:
        return np.asarray(default, np.float64)
    v = _get(meta, key)
    if not (isinstance(v, list) and len(v) == n and all(_is_number(x) for x in v)):
        raise _bad(key, f"must be {n} finite numbers", v)
    a = np.asarray(v, np.float64)
    low, high = np.asarray(low, np.float64), np.asarray(high, np.float64)
    bad = np.flatnonzero(((a <= low) if low_open else (a < low - _TOL)) | (a > high + _TOL))
    if bad.size:
        i = int(bad[0])
        bracket = "(" if low_open else "["
        within = f" ({what})" if what else ""
        raise _bad(key, f"entry {i} must lie in {bracket}{low[i]:g}, {high[i]:g}]{within}", float(a[i]))
    return a


def _text(meta: dict, key: str) -> str:
    v = _get(meta, key)
    if not (isinstance(v, str) and v):
        raise _bad(key, "must be a non-empty string", v)
    return v


def _obs_spec(meta: dict, num_joints: int) -> ObsSpec:
    raw = _get(meta, "obs_spec")
    try:
        spec = ObsSpec.from_json(json.dumps(raw))
    except (KeyError, TypeError, ValueError) as e:
        raise _bad("obs_spec", f"must be an egait observation layout ({e})", raw) from None
    if not (isinstance(spec.history_len, int) and 1 <= spec.history_len <= MAX_HISTORY):
        raise _bad("obs_spec", f"history_len must be an int in [1, {MAX_HISTORY}]", spec.history_len)
    if not all(isinstance(t.size, int) for t in spec.terms):
        raise _bad("obs_spec", "term sizes must be ints", [t.size for t in spec.terms])
    # "SET+TERM+…": an observation set with research code's own terms appended (egait.extensions);
    # the set's terms are checked here, the appended ones by name (their layout is the file's)
    base, extra = split_name(spec.name)
    if base not in OBSERVATIONS:
        raise _bad("obs_spec", f"name must be an observation set of {sorted(OBSERVATIONS)}", spec.name)
    expected = [(t.name, t.size) for t in ObsSpec.for_joints(num_joints, spec.history_len, base).terms]
    layout = [(t.name, t.size) for t in spec.terms]
    if layout[:len(expected)] != expected or tuple(n for n, _ in layout[len(expected):]) != extra:
        raise _bad("obs_spec", f"terms must be {expected}" + (f" then {list(extra)}" if extra else ""), layout)
    for t in spec.terms:
        if not all(_is_number(s) and s != 0 for s in t.scale) or not _is_number(t.noise):
            raise _bad("obs_spec", f"term {t.name}: scales must be finite and non-zero, noise finite", t.scale)
    if not _is_number(spec.clip):
        raise _bad("obs_spec", "clip must be finite", spec.clip)
    return spec


# What the Go1 runner derives


@dataclasses.dataclass(frozen=True)
class PolicyConstants:
    """What the runner needs from a policy file (model joint order throughout).

    Attributes:
      metadata: the checked metadata.
      spec: the observation layout. joint_map: model order ↔ SDK order.
      default_pose, joint_action_scale: [12] rad and rad per unit action.
      kp, kd: PD gains sent with the targets. control_dt: policy period (s).
      action_clip: |limit| of the raw action. lower, upper: [12] target clamp (rad),
        the intersection of the SDK's and the model's joint ranges.
      range_lower, range_upper: [12] the union of those ranges: where a joint can be.
      velocity_limits: [12] the robot's joint speed limits (rad/s).
    """

    metadata: PolicyMetadata
    spec: ObsSpec
    joint_map: JointMap
    default_pose: np.ndarray
    joint_action_scale: np.ndarray
    kp: float
    kd: float
    control_dt: float
    action_clip: float
    lower: np.ndarray
    upper: np.ndarray
    range_lower: np.ndarray
    range_upper: np.ndarray
    velocity_limits: np.ndarray

    @classmethod
    def from_metadata(cls, meta: dict) -> "PolicyConstants":
        """From `OnnxPolicy.metadata`: every field checked, then the runner's own needs (the
        Go1 observation set, a robot with a Unitree SDK, the runner's observation terms, a
        default pose inside the target clamp). The runner is Go1-only.

        Raises:
          PolicyFileError: naming the field.
        """
        m = PolicyMetadata.from_dict(meta)
        robot = m.robot
        if m.obs_spec.name != GO1_OBSERVATION:
            raise _bad("obs_spec", f"the hardware runner is Go1-only: the observation set must be {GO1_OBSERVATION!r}",
                       m.obs_spec.name)
        if robot.sdk_joint_lower is None or robot.sdk_joint_upper is None:
            with_sdk = sorted(r.name for r in ROBOTS.values() if r.sdk_joint_lower is not None)
            raise _bad("robot", f"must be a robot the Unitree low-level SDK drives ({with_sdk})", robot.name)
        if m.obs_spec.names != RUNNER_OBS_TERMS or len(m.joint_names) != NUM_LEG_MOTORS:
            raise _bad("obs_spec", f"terms must be {RUNNER_OBS_TERMS} over {NUM_LEG_MOTORS} joints", m.obs_spec.names)
        try:
            joint_map = JointMap.from_names(m.joint_names)
        except ValueError as e:
            raise PolicyFileError("metadata joint_names", str(e)) from None
        order = [robot.joint_names.index(j) for j in m.joint_names]

        def in_policy_order(robot_values) -> np.ndarray:
            return np.asarray(robot_values, np.float32)[order]

        sdk_lower, sdk_upper = in_policy_order(robot.sdk_joint_lower), in_policy_order(robot.sdk_joint_upper)
        try:
            lower, upper = joint_limits(sdk_lower, sdk_upper, m.joint_lower, m.joint_upper)
        except ValueError as e:
            raise PolicyFileError("metadata joint_lower", str(e)) from None
        outside = np.flatnonzero((m.default_pose < lower - _TOL) | (m.default_pose > upper + _TOL))
        if outside.size:
            i = int(outside[0])
            raise _bad(
                "default_pose", f"entry {i} must lie in [{lower[i]:g}, {upper[i]:g}] (the SDK's and the model's "
                "joint ranges both)", float(m.default_pose[i])
            )  # fmt: skip
        return cls(
            metadata=m,
            spec=m.obs_spec,
            joint_map=joint_map,
            default_pose=m.default_pose,
            joint_action_scale=m.joint_action_scale,
            kp=m.kp,
            kd=m.kd,
            control_dt=m.control_dt,
            action_clip=m.action_clip,
            lower=lower,
            upper=upper,
            range_lower=np.minimum(sdk_lower, m.joint_lower),
            range_upper=np.maximum(sdk_upper, m.joint_upper),
            velocity_limits=in_policy_order(robot.velocity_limits),
        )


# Input and output


def check_io(policy, constants: PolicyConstants, probes: int = 3) -> None:
    """Checks the policy's declared input/output and runs `probes` inferences (which also
    warm onnxruntime up: its first calls allocate).

    Args:
      policy: an OnnxPolicy, or any callable obs [obs_dim] → [12] with `metadata`.
      constants: from its metadata.
    Raises:
      PolicyFileError: field "input" or "output".
    """
    obs_dim, n = constants.spec.size, len(constants.metadata.joint_names)
    session = getattr(policy, "session", None)
    if session is not None:
        _check_tensors("input", session.get_inputs(), "obs", obs_dim)
        outputs = session.get_outputs()
        # a policy with an estimator also reports its estimate (egait.export), for the log
        estimate = [o for o in outputs if o.name == "estimate"]
        _check_tensors("output", [o for o in outputs if o.name != "estimate"], "actions", n)
        if estimate:
            _check_tensors("output", estimate, "estimate", len(constants.metadata.estimated_terms))
    rng = np.random.default_rng(0)
    for k in range(probes):
        obs = np.zeros(obs_dim, np.float32) if k == 0 else rng.normal(0.0, 1.0, obs_dim).astype(np.float32)
        try:
            out = np.asarray(policy(obs))
        except Exception as e:
            raise PolicyFileError("output", f"inference failed ({type(e).__name__}: {e})") from None
        if out.shape != (n,):
            raise PolicyFileError("output",
                                  f"must be {n} actions per observation, the policy returned shape {out.shape}")
        if not np.all(np.isfinite(out)):
            raise PolicyFileError("output", f"must be finite; the policy returned {_short(out.tolist())}")


def _check_tensors(what: str, tensors, name: str, size: int) -> None:
    """One float tensor `name` of shape [batch, size] (batch symbolic, unknown or 1)."""
    t = tensors[0] if len(tensors) == 1 else None
    ok = (
        t is not None and t.name == name and t.type == "tensor(float)" and len(t.shape) == 2
        and (not isinstance(t.shape[0], int) or t.shape[0] == 1) and t.shape[1] == size
    )  # fmt: skip
    if not ok:
        got = [(x.name, x.type, x.shape) for x in tensors]
        raise PolicyFileError(what, f"must be one float tensor {name!r} of shape [batch, {size}], got {got}")


def check_policy(policy, actuator: str | None = None) -> tuple[PolicyConstants, bool]:
    """Every check of a policy before it may drive a robot.

    Args:
      policy: from `open_policy`, or any callable with `metadata` (and `path`, `session`
        where it has them).
      actuator: the actuator model the robot's motors are (egait.actuator.ACTUATORS: a real
        Go1's driver is what "go1_net" models); a policy trained with another one is refused.
        None skips the check.
    Returns:
      (its constants, whether it carries both hashes written at export and they match the
      bytes its session runs).
    Raises:
      PolicyFileError: one line naming the field; prefixed by the file's path.
    """
    path = getattr(policy, "path", None)
    try:
        constants = PolicyConstants.from_metadata(policy.metadata)
        verified = verify_hashes(getattr(policy, "model", None), policy.metadata, path)
        check_io(policy, constants)
        trained = constants.metadata.actuator
        if actuator is not None and trained != actuator:
            raise PolicyFileError("metadata actuator", f"the policy trained with the {trained!r} actuator model, "
                                  f"these motors are {actuator!r}; pass --allow-actuator-mismatch to run it anyway")
    except PolicyFileError as e:
        raise e.at(path) from None
    return constants, verified
