"""Helpers of the contract tests (tests/test_*_contract.py, tests/test_trajectory.py): rotations written out by
hand, and the message of the PosekitError a call raises."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from posekit.errors import PosekitError


def z_rotations(deg: Any) -> np.ndarray:
    """Quaternions ``[cos(a/2), 0, 0, sin(a/2)]`` of rotations by ``deg`` degrees about z, ``deg.shape + (4,)``."""
    a = np.radians(np.asarray(deg, dtype=float))
    return np.stack([np.cos(a / 2), 0 * a, 0 * a, np.sin(a / 2)], -1)


def error_message(call: Callable[[], Any]) -> str:
    """The message of the :class:`PosekitError` that ``call()`` raises (the test fails if it raises none)."""
    with pytest.raises(PosekitError) as err:
        call()
    return str(err.value)
