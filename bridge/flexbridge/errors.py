"""The bridge's own errors: a run, trim or bench that cannot go on, and a run that stopped mid-way.

(The daemon's are client.DaemonError; the command line prints either as one `error:` line.)
"""


class BridgeError(Exception):
    """A run that cannot go on; the message says why and what to do."""


class RunStopped(BridgeError):
    """A run that stopped mid-way; `result` is what it had done (the JSON of a finished run, with
    "completed": false and the error), the CSV holds every frame before the stop."""

    def __init__(self, message: str, result: dict) -> None:
        super().__init__(message)
        self.result = result
