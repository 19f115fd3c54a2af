"""btuf's one error type: raised anywhere, turned into one line and an exit code at the top."""

# Exit codes, shared by every command.
OK = 0
TREE_FAILED = 1
BAD_INPUT = 2
INTERNAL = 3


class BtufError(Exception):
    """An error a user can act on. ``code`` is the exit status: 2 bad input, 3 internal/simulator.
    ``details``: the traceback of the plugin code behind it, which ``--debug`` prints."""

    def __init__(self, message: str, code: int = BAD_INPUT, details: str | None = None):
        super().__init__(message)
        self.message = message
        self.code = code
        self.details = details

    def __str__(self) -> str:
        return self.message


class SimulatorError(BtufError):
    """The simulator died or misbehaved: exit 3."""

    def __init__(self, message: str, details: str | None = None):
        super().__init__(message, INTERNAL, details)

