"""egait on the robot: the Unitree Go1 low-level UDP protocol, a safety layer and the
policy runner, with a MuJoCo stand-in for the robot.

Importing `egait.hw` needs only numpy and the standard library (onnxruntime when a policy
is loaded); no JAX, no MuJoCo. The stand-in (`egait.hw.standin`, MuJoCo) is imported only
where it is used.
"""

from egait.hw.onnx_policy import OnnxPolicy, open_policy
from egait.hw.phases import Phase
from egait.hw.policy_file import PolicyConstants, PolicyFileError, PolicyMetadata, check_policy
from egait.hw.protocol import (
    LOW_CMD_LENGTH,
    LOW_STATE_LENGTH,
    POS_STOP_F,
    VEL_STOP_F,
    JointMap,
    LowCmd,
    LowState,
    ProtocolError,
    Remote,
    crc32,
    decode_low_cmd,
    decode_low_state,
    decode_remote,
    encode_low_cmd,
    encode_low_state,
    encode_remote,
)
from egait.hw.report import RunReport
from egait.hw.runner import Runner, RunnerConfig
from egait.hw.safety import Fault, SafetyConfig, SafetyLatch, damping_command
from egait.hw.ticklog import log_arrays, read_log
from egait.hw.udp import UdpClient

__all__ = [
    "LOW_CMD_LENGTH",
    "LOW_STATE_LENGTH",
    "POS_STOP_F",
    "VEL_STOP_F",
    "Fault",
    "JointMap",
    "LowCmd",
    "LowState",
    "OnnxPolicy",
    "Phase",
    "PolicyConstants",
    "PolicyFileError",
    "PolicyMetadata",
    "ProtocolError",
    "Remote",
    "RunReport",
    "Runner",
    "RunnerConfig",
    "SafetyConfig",
    "SafetyLatch",
    "UdpClient",
    "check_policy",
    "crc32",
    "damping_command",
    "decode_low_cmd",
    "decode_low_state",
    "decode_remote",
    "encode_low_cmd",
    "encode_low_state",
    "encode_remote",
    "log_arrays",
    "open_policy",
    "read_log",
]
