"""The watch on a diverging run (conf1's flutter dampings): the first frame whose largest |eta_i|
passes a bound is flagged, once; the run goes on."""

import math
import sys
from typing import Optional, Sequence, TextIO

from .errors import BridgeError

# |eta_i| beyond this flags a diverging run: about twelve times conf1's trim eta1 (-0.84).
DEFAULT_ETA_BOUND = 10.0


class EtaWatch:
    """Flags the first frame whose largest |eta_i| passes `bound` (None: never): a warning on
    `stream` (default stderr), once, and `passed` for the result JSON. The run goes on."""

    def __init__(self, bound: Optional[float], stream: Optional[TextIO] = None) -> None:
        if bound is not None and not (math.isfinite(bound) and bound > 0):
            raise BridgeError(f"--eta-bound {bound}: give a modal amplitude > 0")
        self.bound, self.stream = bound, stream
        self.passed: Optional[dict] = None

    def check(self, frame: int, time_s: float, eta: Sequence[float]) -> None:
        """Looks at frame `frame`'s modal amplitudes `eta` (at simulated time `time_s`)."""
        if self.passed is not None or self.bound is None or not eta:
            return
        if max(map(abs, eta)) <= self.bound:
            return
        i = max(range(len(eta)), key=lambda j: abs(eta[j]))
        self.passed = {"frame": frame, "time_s": time_s, "mode": i + 1, "eta": eta[i]}
        stream = self.stream if self.stream is not None else sys.stderr
        print(f"flexbridge: warning: |eta{i + 1}| = {abs(eta[i]):.4g} passed --eta-bound "
              f"{self.bound:g} at t = {time_s:.3f} s (frame {frame}): the flexible state is "
              f"diverging (flutter dampings?); the run goes on", file=stream, flush=True)
