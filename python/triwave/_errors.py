"""The exception hierarchy: one class per tw_result value of triwave/common.h.

Every error the library reports arrives as a subclass of TriwaveError carrying the result
code (``code``) and the library's message (``message``, naming the file, field and value).
Where a built-in exception means the same thing, the class derives from it too, so
``except OSError`` catches a file that cannot be opened and ``except IndexError`` an index
out of range.  ClosedError (not a library code) is raised by any use of a closed handle.
"""

__all__ = [
    "TriwaveError", "InvalidArgumentError", "OutOfMemoryError", "TriwaveIOError",
    "CorruptFileError", "UnsupportedError", "NotFoundError", "NumericalError", "RangeError",
    "InternalError", "StoppedError", "ClosedError", "LibraryNotFoundError", "error_for",
]


class TriwaveError(Exception):
    """Base of every triwave error; ``code`` is the tw_result value (0 for Python-side)."""

    code = 0

    def __init__(self, message, code=None):
        super().__init__(message)
        self.message = message
        if code is not None:
            self.code = code


class InvalidArgumentError(TriwaveError, ValueError):
    """TW_ERR_INVALID_ARGUMENT: a caller-supplied value is out of its domain."""
    code = 1


class OutOfMemoryError(TriwaveError, MemoryError):
    """TW_ERR_OUT_OF_MEMORY: an allocation failed or would exceed a stated bound."""
    code = 2


class TriwaveIOError(TriwaveError, OSError):
    """TW_ERR_IO: open/read/write/mmap failed (errno in the message)."""
    code = 3


class CorruptFileError(TriwaveError):
    """TW_ERR_CORRUPT: a file's bytes violate the format."""
    code = 4


class UnsupportedError(TriwaveError):
    """TW_ERR_UNSUPPORTED: valid but not supported (version, flag, encoded block view)."""
    code = 5


class NotFoundError(TriwaveError, LookupError):
    """TW_ERR_NOT_FOUND: a named thing (family, block, key) does not exist."""
    code = 6


class NumericalError(TriwaveError, ArithmeticError):
    """TW_ERR_NUMERICAL: a computation failed a stated accuracy or rank check."""
    code = 7


class RangeError(TriwaveError, IndexError):
    """TW_ERR_RANGE: an index or size outside the allowed range."""
    code = 8


class InternalError(TriwaveError):
    """TW_ERR_INTERNAL: a broken internal invariant of the library (a bug)."""
    code = 9


class StoppedError(TriwaveError):
    """TW_STOPPED: an iteration was stopped by a callback."""
    code = 10


class ClosedError(TriwaveError, ValueError):
    """A handle was used after close() (raised by the module, never by the library)."""


class LibraryNotFoundError(TriwaveError, ImportError):
    """libtriwave.so was found nowhere the module looks (the message lists where)."""


_BY_CODE = {c.code: c for c in (InvalidArgumentError, OutOfMemoryError, TriwaveIOError,
                                CorruptFileError, UnsupportedError, NotFoundError,
                                NumericalError, RangeError, InternalError, StoppedError)}


def error_for(code, message):
    """Returns the exception instance for tw_result ``code`` (TriwaveError if unknown)."""
    cls = _BY_CODE.get(code, TriwaveError)
    return cls(message, code)
