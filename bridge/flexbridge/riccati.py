"""`python -m flexbridge.riccati`: the discrete algebraic Riccati equation for `flexsim control
design`, solved by SciPy (`scipy.linalg.solve_discrete_are`, the Schur method of Laub and its
generalized-eigenvalue form). Reads {"a", "b", "q", "r"} (lists of rows) on stdin and prints
{"x": rows} or {"error": message} on stdout; the design itself is Rust's (src/control)."""

import json
import sys
from typing import Any, Dict

import numpy as np


def solve(problem: Dict[str, Any]) -> Dict[str, Any]:
    """The stabilizing solution X of X = A'XA - A'XB (R + B'XB)^-1 B'XA + Q, or an error."""
    from scipy.linalg import solve_discrete_are

    try:
        a, b, q, r = (np.array(problem[k], dtype=float) for k in ("a", "b", "q", "r"))
        x = solve_discrete_are(a, b, q, r)
    except (KeyError, ValueError, np.linalg.LinAlgError) as e:
        return {"error": f"{type(e).__name__}: {e}"}
    if not np.all(np.isfinite(x)):
        return {"error": "the solution is not finite"}
    return {"x": x.tolist()}


def main() -> None:
    print(json.dumps(solve(json.load(sys.stdin))))


if __name__ == "__main__":
    main()
