"""UDP transport of the low-level protocol, client side.

Like the vendor library, the client binds a local port and `connect()`s to the robot
(192.168.123.10:8007 on a Go1), so the kernel drops datagrams from any other peer and the
robot replies to the bound port. Receiving never blocks: `poll` drains every queued
datagram, validates each, and keeps only the newest valid LowState, newest by the robot's
own `tick`, not by arrival: a reply the network delayed behind a later one never replaces
it (it is counted in `reordered`), and one whose tick equals the newest is no new state
(`repeated`: a duplicated reply, or a stream that froze), so that a robot whose tick stops
advancing goes stale. Errors are counted, not raised, so that a bad datagram or a missing
peer never stops the sender.

A tick that jumps (the robot rebooted and counts from 0 again, or one CRC-valid state
carried a far-future tick) would make every later state look older than the reference.
With `reanchor_s`, once no state has been taken for that long, the next valid state with
another tick becomes the new reference (counted in `tick_jumps`), so that a run that went
stale can be reset.

Imports the standard library and egait.hw.protocol only.
"""

from __future__ import annotations

import dataclasses
import errno
import socket
import time

from egait.hw.protocol import LOW_STATE_LENGTH, LowState, ProtocolError, decode_low_state, tick_is_older

ROBOT_IP = "192.168.123.10"
ROBOT_PORT = 8007
LOCAL_PORT = 8090  # what the vendor's C++ examples and walk-these-ways bind

_RECV_SIZE = 4096  # larger than any message, so oversized datagrams are seen whole


@dataclasses.dataclass
class UdpStats:
    """Counters of one client (all since it was opened).

    Attributes:
      sent: datagrams handed to the kernel.
      send_errors: sends that failed (e.g. ICMP port unreachable on loopback).
      received: datagrams read, valid or not.
      valid: valid LowStates among them.
      reordered: valid LowStates older (by tick) than one already received, dropped.
      repeated: valid LowStates with the tick of the newest one (duplicates), dropped.
      tick_jumps: times the tick reference was taken anew after `reanchor_s` without a
        new state (a reboot, a far-future tick).
      crc_errors, length_errors, head_errors, other_errors: rejected datagrams by reason.
      recv_errors: socket errors while receiving.
    """

    sent: int = 0
    send_errors: int = 0
    received: int = 0
    valid: int = 0
    reordered: int = 0
    repeated: int = 0
    tick_jumps: int = 0
    crc_errors: int = 0
    length_errors: int = 0
    head_errors: int = 0
    other_errors: int = 0
    recv_errors: int = 0

    @property
    def rejected(self) -> int:
        return self.crc_errors + self.length_errors + self.head_errors + self.other_errors


class UdpClient:
    """Low-level client socket: sends LowCmd datagrams, polls LowState datagrams.

    Args:
      robot_ip, robot_port: where commands go (the robot's motion controller).
      local_ip, local_port: what to bind; port 0 picks a free port (tests, stand-in).
      reanchor_s: after this long (s) without a new state, the next valid state with another
        tick is taken as the new reference; None: never (a tick that jumped back locks out).
    """

    def __init__(
        self, robot_ip: str = ROBOT_IP, robot_port: int = ROBOT_PORT, local_ip: str = "", local_port: int = LOCAL_PORT,
        reanchor_s: float | None = None,
    ):  # fmt: skip
        self.robot = (robot_ip, int(robot_port))
        self.stats = UdpStats()
        self._reanchor_s = reanchor_s
        self._newest_tick: int | None = None  # tick of the newest LowState returned
        self._taken_at = 0.0  # when it was taken (s, monotonic)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 16)
            self._sock.bind((local_ip, int(local_port)))
            self._sock.connect(self.robot)
            self._sock.setblocking(False)
        except BaseException:
            self._sock.close()
            raise

    @property
    def local_address(self) -> tuple[str, int]:
        return self._sock.getsockname()

    def send(self, datagram: bytes) -> bool:
        """Sends one datagram; returns False (and counts it) if the kernel refused it."""
        try:
            self._sock.send(datagram)
        except (BlockingIOError, InterruptedError, ConnectionRefusedError, OSError):
            self.stats.send_errors += 1
            return False
        self.stats.sent += 1
        return True

    def poll(self) -> LowState | None:
        """Drains the socket without blocking.

        Returns:
          the newest valid LowState (by tick) received since the last call, or None when
          none arrived that is newer than the last one returned.
        """
        latest = None
        while True:
            try:
                data = self._sock.recv(_RECV_SIZE)
            except (BlockingIOError, InterruptedError):
                return latest
            except OSError as e:
                # a connected UDP socket reports an earlier ICMP "port unreachable" here
                if e.errno == errno.ECONNREFUSED:
                    continue
                self.stats.recv_errors += 1
                return latest
            self.stats.received += 1
            try:
                state = decode_low_state(data)
            except ProtocolError as e:
                self._count_rejection(e.kind, len(data))
                continue
            self.stats.valid += 1
            if self._is_new(state.tick):
                latest, self._newest_tick, self._taken_at = state, state.tick, time.monotonic()

    def _is_new(self, tick: int) -> bool:
        """Whether a valid state of `tick` is a new one (and counts the ones that are not)."""
        newest = self._newest_tick
        if newest is None or tick_is_older(newest, tick):
            return True
        if tick == newest:
            self.stats.repeated += 1
            return False
        if self._reanchor_s is not None and time.monotonic() - self._taken_at > self._reanchor_s:
            self.stats.tick_jumps += 1  # the robot's clock jumped: this state is the new reference
            return True
        self.stats.reordered += 1
        return False

    def _count_rejection(self, kind: str, length: int) -> None:
        if kind == "crc":
            self.stats.crc_errors += 1
        elif kind == "length":
            self.stats.length_errors += 1
        elif kind == "head":
            self.stats.head_errors += 1
        else:
            self.stats.other_errors += 1

    def wait(self, timeout_s: float) -> LowState | None:
        """Polls until a valid LowState arrives or `timeout_s` (s) passes (for scripts)."""
        deadline = time.monotonic() + timeout_s
        while True:
            state = self.poll()
            if state is not None or time.monotonic() >= deadline:
                return state
            time.sleep(0.001)

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> "UdpClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


assert LOW_STATE_LENGTH < _RECV_SIZE
