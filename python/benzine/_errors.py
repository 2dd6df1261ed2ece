"""The exceptions of benzine.

Every error benzine raises is a :class:`BenzineError`; the subclasses say
what went wrong, and also derive from the standard exception a Python
user would expect, so ``except ValueError`` and ``except OSError`` keep
working. Messages come from the Rust code and name the particle (its index
in the input arrays), the field, the option or the file.

The extension module raises these classes; this module must not import
it.
"""

from __future__ import annotations

__all__ = [
    "BenzineError",
    "InputError",
    "ParameterError",
    "FileError",
    "FormatError",
    "ParameterWarning",
]


class BenzineError(Exception):
    """Base class of every error benzine raises."""


class InputError(BenzineError, ValueError):
    """Bad input arrays: wrong shape or dtype, mismatched lengths, NaN or
    infinite values, non-positive masses, negative softenings.

    The message names the array and, for a bad value, the particle's index.
    """


class ParameterError(BenzineError, ValueError):
    """An option out of its range (``theta``, ``order``, ``G``,
    ``n_bucket``, ``threads``, ...); the message names the option and the
    valid range."""


class FileError(BenzineError, OSError):
    """A file could not be read or written.

    Raised as such when the operating system refuses (missing file,
    permission denied; ``errno`` is then set), and as the subclass
    :class:`FormatError` when the file's contents are wrong. ``filename``
    is the file's path.
    """

    def __str__(self) -> str:
        # The message names the file and the reason; OSError's own format
        # ("[Errno 2] ...: 'path'") would repeat or lose parts of it.
        if len(self.args) == 1:
            return str(self.args[0])
        return super().__str__()


class FormatError(FileError):
    """A file's contents are not valid for its format: a bad header, a
    truncated file, trailing bytes, or an unusable value (the message names
    the particle, field and byte offset)."""


class ParameterWarning(UserWarning):
    """A parameter benzine reads but does not act on: a GASOLINE key it
    does not implement or that is harmless (verbosity, I/O knobs), a file
    read as TOML for want of a ``.toml`` or ``.param`` name, or a value
    that applies only to the ``benzine`` command (``run.ranks``)."""
