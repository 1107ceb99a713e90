"""Exception tree of quadmanip. Errors raised by the Rust core arrive as these classes.

- ``QuadmanipError``: base of everything quadmanip raises.
- ``ConfigError`` (also ``ValueError``): an invalid or unknown configuration field; the message
  names the field (e.g. ``reach.pos_tol``).
- ``InvalidInputError`` (also ``ValueError``): a wrong shape, dtype, length or a non-finite value
  (NaN/inf actions); the message names the argument.
- ``UnreachableError`` (also ``ValueError``): an end-effector pose the arm cannot reach.
- ``SimulationError`` (also ``RuntimeError``): the simulation diverged.
- ``QuadmanipIOError`` (also ``OSError``): a file could not be read or written.
- ``RemoteError`` (``.code``: the gRPC status): a remote call failed — unknown session
  (``NOT_FOUND``), over a server limit (``RESOURCE_EXHAUSTED``); ``AuthenticationError``
  (``UNAUTHENTICATED``); ``ServerUnavailableError`` (also ``ConnectionError``). Invalid
  arguments sent to a server raise ``ConfigError`` / ``InvalidInputError`` as in-process,
  chosen by the status's typed details (``google.rpc.ErrorInfo``), with ``.field`` the
  offending field (``google.rpc.BadRequest``).
"""


class QuadmanipError(Exception):
    """Base class of quadmanip's errors. ``field`` names the offending field or argument
    (``reach.pos_tol``, ``actions``, ``num_envs``), the same in process and from a server;
    ``None`` where the error has none."""

    field: str | None = None


class ConfigError(QuadmanipError, ValueError):
    """Invalid configuration; the message names the field."""


class InvalidInputError(QuadmanipError, ValueError):
    """Wrong shape, dtype or value of an argument (including NaN/inf actions)."""


class UnreachableError(QuadmanipError, ValueError):
    """The requested end-effector pose is unreachable."""


class SimulationError(QuadmanipError, RuntimeError):
    """The simulation diverged."""


class QuadmanipIOError(QuadmanipError, OSError):
    """A file could not be read or written."""


class RemoteError(QuadmanipError):
    """A remote call failed (unknown session, over a server limit, ...); ``code`` is the gRPC
    status code name."""

    def __init__(self, message: str, code: str = "UNKNOWN") -> None:
        super().__init__(message)
        self.code = code


class AuthenticationError(RemoteError):
    """The server refused the token (missing or wrong)."""


class ServerUnavailableError(RemoteError, ConnectionError):
    """The server cannot be reached."""


__all__ = [
    "QuadmanipError",
    "ConfigError",
    "InvalidInputError",
    "UnreachableError",
    "SimulationError",
    "QuadmanipIOError",
    "RemoteError",
    "AuthenticationError",
    "ServerUnavailableError",
]
