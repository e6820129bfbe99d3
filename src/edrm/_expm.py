"""The matrix exponential in numpy: scaling and squaring with the degree-13 Padé approximant (Higham 2005).

The reference model's propagator and the paper's corrective filter need ``expm`` of small matrices of a small norm
(about 1e-3 over a control period) once per run; importing ``scipy.linalg`` for them took about a second of a warm
``edrm run paper`` on a 2-core machine, more than its whole 10 s simulation. For such matrices this agrees with
``scipy.linalg.expm`` to round-off (tests/test_expm.py). ADRC's augmented observer block (1-norm about 5e5 over a
period: 17 squarings) keeps ``scipy.linalg.expm``, whose treatment of such blocks (Al-Mohy and Higham 2009) this
plain version lacks: the two differ there by about 2e-7 relative.
"""

from __future__ import annotations

import numpy as np

#: Coefficients b_0 ... b_13 of the [13/13] Padé approximant of exp (Higham 2005, table 10.4).
_PADE_13 = (
    64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0, 129060195264000.0,
    10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0, 1.0,
)  # fmt: skip
#: The largest 1-norm for which the [13/13] approximant is accurate to double precision without scaling.
_THETA_13 = 5.371920351148152


def expm(matrix: np.ndarray) -> np.ndarray:
    """``e^matrix`` of a real square matrix, shape (n, n) (unitless: the caller's ``A t``)."""
    a = np.asarray(matrix, dtype=float)
    norm = float(np.linalg.norm(a, 1)) if a.size else 0.0
    squarings = max(0, int(np.ceil(np.log2(norm / _THETA_13)))) if norm > _THETA_13 else 0
    a = a / 2.0**squarings
    b = _PADE_13
    identity = np.eye(a.shape[0])
    a2 = a @ a
    a4 = a2 @ a2
    a6 = a4 @ a2
    u = a @ (a6 @ (b[13] * a6 + b[11] * a4 + b[9] * a2) + b[7] * a6 + b[5] * a4 + b[3] * a2 + b[1] * identity)
    v = a6 @ (b[12] * a6 + b[10] * a4 + b[8] * a2) + b[6] * a6 + b[4] * a4 + b[2] * a2 + b[0] * identity
    result = np.linalg.solve(v - u, v + u)
    for _ in range(squarings):
        result = result @ result
    return result
