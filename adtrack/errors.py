"""The project's own error types: bad input, told apart from programming errors.

Every check of a value the user gives (a configuration field, a scenario key, a box,
a frame, a file) raises :class:`InvalidValue` or :class:`InvalidType`. They subclass
:class:`ValueError` and :class:`TypeError`, so ``except ValueError`` keeps working,
and both are :class:`InputError`, the one type the ``adtrack`` command line reports
as a usage error (exit code 2, one line naming the problem). Any other exception is a
bug and keeps its traceback.
"""

from __future__ import annotations


class InputError(Exception):
    """Base of the errors that mean "the input is wrong", not "the code is wrong"."""


class InvalidValue(InputError, ValueError):
    """A value of the right type that is out of range, malformed or inconsistent."""


class InvalidType(InputError, TypeError):
    """A value of the wrong type (a string for a number, a list for a mapping, ...)."""


__all__ = ["InputError", "InvalidType", "InvalidValue"]
