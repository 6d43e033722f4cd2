"""The progress bar of a run on a terminal: one line on stderr, redrawn in place."""

import shutil
import sys
import time
from typing import Callable, Optional, TextIO


class Progress:
    """A single-line bar on a terminal: `\\r`, the bar, percentage, sim time / end time, frames per
    second. Drawn only after `delay_s` of wall time (a short run stays quiet) and at most every
    `interval_s`; `finish` draws the last state and ends the line. The caller calls `update` only
    every EVERY frames, so the per-frame cost is one modulo."""

    EVERY = 16  # frames between looks at the clock: about 100 a second at JSBSim's pace

    def __init__(self, end_s: Optional[float], stream: TextIO, *, delay_s: float = 0.5,
                 interval_s: float = 0.25, width: Optional[int] = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.end_s = end_s if end_s is not None and end_s > 0 else None
        self.stream, self.clock = stream, clock
        self.delay_s, self.interval_s, self.width = delay_s, interval_s, width
        self.start = clock()
        self.next_draw = self.start + delay_s
        self.drawn = False
        self.last_length = 0
        self.frames, self.sim_s = 0, 0.0

    @classmethod
    def for_stderr(cls, end_s: Optional[float]) -> Optional["Progress"]:
        """A bar when stderr is a terminal; None (nothing at all) in tests, CI and pipes."""
        stream = sys.stderr
        try:
            tty = stream is not None and stream.isatty()
        except (AttributeError, ValueError):
            tty = False
        return cls(end_s, stream) if tty else None

    def update(self, frames: int, sim_s: float) -> None:
        """`frames` flown at simulated time `sim_s`; drawn once the delay and the interval pass."""
        self.frames, self.sim_s = frames, sim_s
        now = self.clock()
        if now >= self.next_draw:
            self.next_draw = now + self.interval_s
            self._draw(now)

    def finish(self, frames: Optional[int] = None, sim_s: Optional[float] = None) -> None:
        """Ends the line if a bar was drawn; a run too short for one prints nothing."""
        if frames is not None:
            self.frames, self.sim_s = frames, sim_s
        if self.drawn:
            self._draw(self.clock())
            self.stream.write("\n")
            self.stream.flush()
            self.drawn = False

    def line(self, now: float) -> str:
        """The bar's text at wall time `now`."""
        elapsed = now - self.start
        fps = f"{self.frames / elapsed:.0f} frames/s" if elapsed > 0 else "- frames/s"
        if self.end_s is None:
            return f"t = {self.sim_s:.1f} s  {fps}"
        fraction = min(max(self.sim_s / self.end_s, 0.0), 1.0)
        text = f" {100 * fraction:3.0f}%  t = {self.sim_s:.1f} / {self.end_s:.1f} s  {fps}"
        columns = self.width or shutil.get_terminal_size((80, 24)).columns
        # Never as wide as the terminal: a line that wraps breaks `\r`.
        bar = max(min(40, columns - len(text) - 3), 0)
        if not bar:
            return text.strip()
        full = round(fraction * bar)
        return f"[{'#' * full}{'.' * (bar - full)}]{text}"

    def _draw(self, now: float) -> None:
        line = self.line(now)
        # \r, the line, and blanks over what a longer previous line left.
        pad = max(self.last_length - len(line), 0)
        self.last_length = len(line)
        self.stream.write("\r" + line + " " * pad)
        self.stream.flush()
        self.drawn = True
