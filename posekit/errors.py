"""The one base exception for user errors.

Every error that bad input can cause derives from :class:`PosekitError`, itself a :class:`ValueError`, so
``except ValueError`` keeps working for library users and the command line catches exactly these (message,
exit status 2) while unexpected errors keep their traceback.
"""

from __future__ import annotations


class PosekitError(ValueError):
    """Bad input: the message names the argument (or file and line) and what was received."""


class ConvergenceError(PosekitError):
    """An iterative method stopped at its iteration cap before reaching its tolerance."""


class OperandError(PosekitError, TypeError):
    """An operator met an operand it does not take (``Quaternion * ndarray``, say): a PosekitError, and a
    TypeError as Python's own "unsupported operand" errors are; the message says what to write instead."""
