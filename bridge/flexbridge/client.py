"""A lockstep client of the flexsim daemon: one session, resend on a lost datagram."""

import random
import socket
import time
from typing import Sequence

from . import wire


class DaemonError(Exception):
    """The daemon answered with an error, or could not be reached."""


class Client:
    def __init__(self, host: str, port: int, timeout_s: float = 0.25, retries: int = 8):
        self.address = (host, port)
        self.timeout_s, self.retries = timeout_s, retries
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # A connected socket reports "port unreachable" instead of waiting out the timeout.
        self.sock.connect(self.address)
        self.sock.settimeout(timeout_s)
        self.token = 0
        self.n_modes = 0

    def _request(self, payload: bytes, accept) -> object:
        """Sends `payload` until a reply that `accept` recognizes arrives (older ones are dropped)."""
        for attempt in range(self.retries):
            try:
                self.sock.send(payload)
                deadline = time.monotonic() + self.timeout_s
                while True:
                    self.sock.settimeout(max(deadline - time.monotonic(), 1e-4))
                    reply = wire.decode_reply(self.sock.recv(wire.MAX_DATAGRAM))
                    if isinstance(reply, wire.Error) and accept(reply):
                        raise DaemonError(f"flexsim daemon: {reply.message} (error {reply.code})")
                    if accept(reply):
                        return reply
            except socket.timeout:
                continue
            except ConnectionRefusedError:
                time.sleep(self.timeout_s)
                continue
            except wire.WireError:
                continue
        host, port = self.address
        raise DaemonError(
            f"flexsim daemon at {host}:{port} is not reachable: no reply after {self.retries} tries "
            f"of {self.timeout_s} s. Start it with `flexsim serve --bind {host}:{port}`, or run "
            f"the script with `flexsim fly`, which starts one.")

    def open(self, conf: str, level: str, damping: Sequence[float], initial_equilibrium: bool,
             state: wire.FlightState) -> wire.Welcome:
        nonce = random.getrandbits(64)
        msg = wire.hello(nonce, conf, level, damping, initial_equilibrium, state)
        welcome = self._request(msg, lambda r: getattr(r, "nonce", None) == nonce
                                or (isinstance(r, wire.Error) and r.token == 0))
        self.token, self.n_modes = welcome.token, welcome.n_modes
        return welcome

    def _for_me(self, seq: int):
        return lambda r: getattr(r, "token", None) == self.token and getattr(r, "seq", None) == seq

    def step(self, seq: int, state: wire.FlightState) -> wire.StepReply:
        return self._request(wire.step(self.token, seq, state), self._for_me(seq))

    def equilibrium(self, seq: int, state: wire.FlightState) -> wire.StepReply:
        return self._request(wire.equilibrium(self.token, seq, state), self._for_me(seq))

    def close(self):
        if self.token:
            try:
                self._request(wire.close(self.token), lambda r: getattr(r, "token", None) == self.token)
            except DaemonError:
                pass  # the session expires by itself on the daemon
            self.token = 0
        self.sock.close()
