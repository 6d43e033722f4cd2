"""Which transport carries a run's frames: "udp" (a flexsim daemon at host:port, `flexsim serve`
or `flexsim fly`'s own) or "inprocess" (the daemon's core compiled into this package, no socket);
`connect` opens the one asked for. Both send the same requests and take the same replies."""

import os
from dataclasses import dataclass
from typing import Optional

from .client import Client, ClientOptions, Session
from .errors import BridgeError
from .inprocess import InProcessClient, core_daemon

TRANSPORTS = ("udp", "inprocess")


@dataclass(frozen=True)
class CoreOptions:
    """What `flexsim fly` sets on its daemon, for an in-process one: the transition cache
    (--cache-tolerance, --cached-flows; None: the defaults) and the control law file a session
    may run (--control)."""

    cache_tolerance: Optional[float] = None
    cached_flows: Optional[int] = None
    control_law: Optional[str] = None


def connect(transport: str, aircraft_dir: str, *, port: Optional[int], host: str = "127.0.0.1",
            options: ClientOptions = ClientOptions(), core: CoreOptions = CoreOptions()) -> Optional[Session]:
    """A session (not yet open) over `transport`: to the daemon at host:port over UDP (None
    without a port: JSBSim flies alone), or to a core in this process serving the configurations
    under `aircraft_dir`."""
    if transport == "udp":
        return Client(host, port, options) if port is not None else None
    if transport == "inprocess":
        if port is not None:
            raise BridgeError(f"--port {port} is a UDP daemon's: the in-process transport has none "
                              f"(give --transport udp, or no --port)")
        return InProcessClient(core_daemon(aircraft_dir, core.cache_tolerance, core.cached_flows,
                                           None if core.control_law is None else os.path.abspath(core.control_law)))
    raise BridgeError(f"transport {transport!r}: expected one of {', '.join(TRANSPORTS)}")
