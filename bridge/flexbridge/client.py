"""A lockstep client of the flexsim daemon: one session, resend on a lost datagram.

Every request is resent every `resend_s` until its reply arrives or `timeout_s` has passed since
it was first sent; then the daemon is taken to be gone (DaemonError). Replies to anything but the
request in flight (duplicates, late answers to an earlier resend) are read and dropped, so loss,
duplication and reordering on the network change nothing but the time a frame takes.
"""

import random
import socket
import time
from typing import Sequence

from . import wire

# Equilibrium seqs live in the upper half of the u64 range: their replies can never be taken for
# a Step's (both are StepReply, matched by seq), and they increase over a session as the daemon
# requires (docs/protocol.md), across every coupled trim of a run.
EQUILIBRIUM_SEQ_BASE = 1 << 63

DEFAULT_RESEND_S = 0.1
DEFAULT_TIMEOUT_S = 5.0


class DaemonError(Exception):
    """The daemon answered with an error, or could not be reached."""


class DaemonGone(DaemonError):
    """No reply within the timeout: the daemon stopped, or the network between is down."""


class Client:
    def __init__(self, host: str, port: int, *, resend_s: float = DEFAULT_RESEND_S,
                 timeout_s: float = DEFAULT_TIMEOUT_S):
        if not (resend_s > 0 and timeout_s > 0):
            raise ValueError(f"resend_s = {resend_s} and timeout_s = {timeout_s} must be > 0")
        self.address = (host, port)
        self.resend_s, self.timeout_s = resend_s, max(timeout_s, resend_s)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # A connected socket reports "port unreachable" instead of waiting out the timeout.
        self.sock.connect(self.address)
        self.token = 0
        self.n_modes = 0
        self.next_equilibrium_seq = EQUILIBRIUM_SEQ_BASE
        self.gone = False

    def _request(self, payload: bytes, accept, what: str) -> object:
        """Sends `payload` until a reply that `accept` recognizes arrives (others are dropped)."""
        start = time.monotonic()
        deadline = start + self.timeout_s
        while True:
            now = time.monotonic()
            if now >= deadline:
                break
            try:
                self.sock.send(payload)
            except ConnectionRefusedError:
                pass  # an ICMP error from an earlier send; the next resend may get through
            resend_at = min(now + self.resend_s, deadline)
            while True:
                wait = resend_at - time.monotonic()
                if wait <= 0:
                    break
                self.sock.settimeout(wait)
                try:
                    reply = wire.decode_reply(self.sock.recv(wire.MAX_DATAGRAM))
                except socket.timeout:
                    break
                except ConnectionRefusedError:
                    # Nobody listens (yet, or any more): wait out this interval, then resend.
                    time.sleep(max(resend_at - time.monotonic(), 0))
                    break
                except wire.WireError:
                    continue
                if not accept(reply):
                    continue
                if isinstance(reply, wire.Error):
                    raise DaemonError(f"flexsim daemon: {reply.message} (error {reply.code})")
                return reply
        self.gone = True
        host, port = self.address
        if not self.token:
            raise DaemonGone(
                f"flexsim daemon at {host}:{port} is not reachable: no reply to {what} in "
                f"{self.timeout_s:g} s (resent every {self.resend_s:g} s). Start it with "
                f"`flexsim serve --bind {host}:{port}`, or run the script with `flexsim fly`, "
                f"which starts one.")
        raise DaemonGone(
            f"flexsim daemon at {host}:{port} stopped answering: no reply to {what} in "
            f"{self.timeout_s:g} s (resent every {self.resend_s:g} s); was it stopped or killed?")

    def open(self, conf: str, level: str, damping: Sequence[float], initial_equilibrium: bool,
             state: wire.FlightState) -> wire.Welcome:
        nonce = random.getrandbits(64)
        msg = wire.hello(nonce, conf, level, damping, initial_equilibrium, state)
        welcome = self._request(msg, lambda r: getattr(r, "nonce", None) == nonce
                                or (isinstance(r, wire.Error) and r.token == 0), "the Hello")
        self.token, self.n_modes = welcome.token, welcome.n_modes
        return welcome

    def _for_me(self, seq: int):
        return lambda r: getattr(r, "token", None) == self.token and getattr(r, "seq", None) == seq

    def step(self, seq: int, state: wire.FlightState) -> wire.StepReply:
        if seq >= EQUILIBRIUM_SEQ_BASE:
            raise ValueError(f"Step seq {seq} is in the Equilibrium range (>= 2^63)")
        return self._request(wire.step(self.token, seq, state), self._for_me(seq), f"Step {seq}")

    def equilibrium(self, state: wire.FlightState) -> wire.StepReply:
        """The static equilibrium of `state`; each call takes the session's next Equilibrium seq."""
        seq = self.next_equilibrium_seq
        self.next_equilibrium_seq += 1
        return self._request(wire.equilibrium(self.token, seq, state), self._for_me(seq),
                             f"Equilibrium {seq - EQUILIBRIUM_SEQ_BASE}")

    def close(self):
        """Best effort, one interval at most: the daemon expires an idle session by itself, and a
        run that lost its daemon must not wait a second timeout to exit."""
        if self.token and not self.gone:
            try:
                self.sock.send(wire.close(self.token))
                deadline = time.monotonic() + self.resend_s
                while time.monotonic() < deadline:
                    self.sock.settimeout(max(deadline - time.monotonic(), 1e-4))
                    reply = wire.decode_reply(self.sock.recv(wire.MAX_DATAGRAM))
                    if isinstance(reply, wire.Closed) and reply.token == self.token:
                        break
            except (OSError, wire.WireError):
                pass
        self.token = 0
        self.sock.close()
