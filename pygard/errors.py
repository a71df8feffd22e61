"""Exceptions raised by pygard, one per C status code."""


class GardError(Exception):
    """Base class: a GARD call failed. ``status`` is the C status code."""

    status = None

    def __init__(self, message, status=None):
        super().__init__(message)
        if status is not None:
            self.status = status


class GardInvalidArgument(GardError, ValueError):
    status = -1


class GardOutOfRange(GardError, ValueError):
    status = -2


class GardOutOfMemory(GardError, MemoryError):
    status = -3


class GardStateError(GardError, RuntimeError):
    status = -4


class GardTimeout(GardError, TimeoutError):
    status = -5


class GardIOError(GardError, OSError):
    status = -6


_BY_STATUS = {
    cls.status: cls
    for cls in (GardInvalidArgument, GardOutOfRange, GardOutOfMemory, GardStateError,
                GardTimeout, GardIOError)
}


def error_for(status, what):
    """The exception for a negative C status, with a message naming the call."""
    from ._gard import ffi, lib

    name = ffi.string(lib.gard_status_str(status)).decode()
    cls = _BY_STATUS.get(status, GardError)
    return cls(f"{what}: {name} (status {status})", status)


def check(status, what):
    """Raise the matching GardError when a C call returned a negative status."""
    if status < 0:
        raise error_for(status, what)
    return status
