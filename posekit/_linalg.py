"""Small numerical helpers shared by the averaging modules (:mod:`posekit.average`, :mod:`posekit.graph`).

It sits below both, so neither imports the other's private names.
"""

from __future__ import annotations

import numpy as np

__all__ = ["TINY", "HUGE", "project_so3"]

# squared norms outside [TINY, HUGE] cannot be normalised in float64 (1/√ overflows or the square overflowed)
TINY, HUGE = 1e-300, 1e300


def project_so3(M: np.ndarray) -> np.ndarray:
    """Nearest rotation (Frobenius) to each ``(..., 3, 3)`` matrix: ``U diag(1, 1, det(UVᵀ)) Vᵀ``."""
    U, _, Vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Vt))
    d = np.where(d == 0, 1.0, d)
    U = U.copy()
    U[..., :, 2] *= d[..., None]
    return U @ Vt
