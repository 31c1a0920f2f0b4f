"""The policy's side of one runner tick: observation (with its history) → action → target.

The observation is built through `egait.obs` exactly as training builds it, from the
newest LowState; the action goes through the same `joint_targets` as in training. Any way
the policy can go wrong here is returned as a fault, never raised: a non-finite observation
or action (NON_FINITE), an inference that raises or returns the wrong shape (POLICY).

Imports numpy, the standard library, egait.obs and egait.hw only.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from egait.actuator import joint_targets
from egait.hw.policy_file import PolicyConstants
from egait.hw.protocol import NUM_LEG_MOTORS, LowState
from egait.hw.safety import Fault, non_finite
from egait.obs import projected_gravity


def observation_step(c: PolicyConstants, state: LowState, command, action, last_action) -> np.ndarray:
    """One step of the policy observation from a LowState, exactly as training builds it.

    Args:
      c: the policy's constants.
      state: the newest LowState (SDK order).
      command: [3] (v_x m/s, v_y m/s, ω_z rad/s).
      action, last_action: [12] a_{t−1} and a_{t−2} (model order).
    Returns:
      [step_size] float32, scaled.
    """
    return c.spec.step(
        np,
        gravity=projected_gravity(np, np.asarray(state.quaternion, np.float64)),
        command=np.asarray(command, np.float32),
        joint_pos=c.joint_map.to_model(state.q) - c.default_pose,
        joint_vel=c.joint_map.to_model(state.dq),
        action=action,
        last_action=last_action,
    )


@dataclasses.dataclass
class PolicyTick:
    """What one policy step produced (model order; None where it did not get that far).

    Attributes:
      obs: [step_size] this tick's observation step. action: [12] the raw action.
      target: [12] joint target (rad), before the runner's clamp and rate limit.
      fault: Fault.NONE, or why there is no target. reason: a few words on the fault.
    """

    obs: np.ndarray | None = None
    action: np.ndarray | None = None
    target: np.ndarray | None = None
    fault: Fault = Fault.NONE
    reason: str = ""


class PolicyStep:
    """Observation history, inference and joint target of the policy, one tick at a time.

    Args:
      constants: the policy's constants.
      policy: callable obs [obs_dim] float32 → actions [12].
    """

    def __init__(self, constants: PolicyConstants, policy):
        self.constants = constants
        self.policy = policy
        self.reset()

    def reset(self) -> None:
        """A fresh start, as an episode start in training: no history, zero past actions."""
        self._history = None
        self.action = np.zeros(NUM_LEG_MOTORS, np.float32)  # a_{t−1}, clipped
        self.last_action = np.zeros(NUM_LEG_MOTORS, np.float32)  # a_{t−2}

    def __call__(self, state: LowState, command: np.ndarray) -> PolicyTick:
        """One tick: the observation from `state` and `command` [3], the action, the target."""
        c = self.constants
        step = observation_step(c, state, command, self.action, self.last_action)
        self._history = c.spec.init_history(np, step) if self._history is None else c.spec.push(np, self._history, step)
        obs = c.spec.flatten(self._history)
        out = PolicyTick(obs=step)
        if non_finite(obs):
            return dataclasses.replace(out, fault=Fault.NON_FINITE, reason="non-finite observation")
        try:
            action = np.asarray(self.policy(obs), np.float32)
        except Exception as e:  # an inference error must not end the tick without a fault
            return dataclasses.replace(out, fault=Fault.POLICY, reason=f"inference failed: {type(e).__name__}: {e}")
        if action.shape != (NUM_LEG_MOTORS,):
            return dataclasses.replace(
                out, fault=Fault.POLICY, reason=f"policy returned an action of shape {action.shape}"
            )
        out.action = action
        if non_finite(action):
            return dataclasses.replace(out, fault=Fault.NON_FINITE, reason="non-finite action")
        out.target = joint_targets(np, action, c.default_pose, c.joint_action_scale, c.action_clip)
        self.last_action = self.action
        self.action = np.clip(action, -c.action_clip, c.action_clip)
        return out
