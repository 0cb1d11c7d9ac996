"""The project's exceptions: one root, each subclass also a matching builtin.

Every exception class of cpsnav is here. `Interrupted` alone is not under the root: a Ctrl-C
must not be caught by an `except Exception`, so it is a KeyboardInterrupt only.
"""


class CpsnavError(Exception):
    """Root of every error cpsnav raises on purpose."""


class ConfigError(CpsnavError, ValueError):
    """A configuration or model parameter is invalid (found before anything starts)."""


class MessageError(CpsnavError, ValueError):
    """A message on the wire could not be decoded."""


class Rejected(MessageError):
    """A received message failed a receiver's check; `reason` names the check (a count key)."""

    def __init__(self, reason: str, detail: str):
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


class ContractError(CpsnavError, TypeError):
    """A node broke the node protocol: step order, an unknown port, a wrong message type."""


class ProtocolError(CpsnavError, RuntimeError):
    """A message on the bus broke its protocol (a bug, never a network condition)."""


class BusError(CpsnavError, RuntimeError):
    """An agent broke the bus protocol (a bad report), or the run stalled."""


class AgentFailure(CpsnavError, RuntimeError):
    """An agent did not come up, or died during the run; the message names it."""


class RecorderFailure(CpsnavError, RuntimeError):
    """The recorder process died or reported an error."""


class RecordingError(CpsnavError, ValueError):
    """A file is not a readable MCAP recording."""


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM reached the launcher."""
