"""Flat tabular MDPs <S, A, T, R> with a sparse transition matrix.

``P`` is a :class:`scipy.sparse.csr_matrix` of shape (n*m, n): row ``s*m + a`` is the
distribution T(s, a, .). ``R`` is (n, m), the expected reward R(s, a). ``terminal`` is (n,)
bool; terminal states are absorbing (their rows of P must be self-loops) and follow the same
convention as :mod:`ramrl.ram`: V(s) = R[s, 0] for terminal s, received on entering s.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ramrl import _validate as v
from ramrl.errors import ProbabilityError, ShapeError, ValidationError

__all__ = ["MDP"]


@dataclass(frozen=True, eq=False)
class MDP:
    """A validated flat MDP.

    Args:
        P: (n*m, n) transition matrix, anything :func:`scipy.sparse.csr_matrix` accepts
            (a dense (n, m, n) array is also accepted and reshaped).
        R: (n, m) float, expected reward R(s, a); for terminal s, ``R[s, 0]`` is its value.
        terminal: (n,) bool, the terminal (absorbing) states.
        action_names: optional display names of the m actions.

    Raises:
        ShapeError: shapes disagree.
        ValidationError: NaN or infinite entries, or entries that are not numbers.
        ProbabilityError: a row of P is not a probability vector, or a terminal state's row
            is not a self-loop.
    """

    P: sp.csr_matrix
    R: np.ndarray
    terminal: np.ndarray
    action_names: tuple[str, ...] | None = field(default=None)

    def __post_init__(self) -> None:
        R = v.float_array("R", self.R, (None, None))
        n, m = R.shape
        if n == 0 or m == 0:
            raise ValidationError(f"R must have at least one state and action, got {R.shape}")
        terminal = v.bool_array("terminal", self.terminal, (n,),
                                hint=f" (n = {n} states, from R's shape (n, m))")
        P = self.P
        if not sp.issparse(P):
            try:
                dense = np.asarray(P, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ValidationError(f"P must be a matrix of numbers: {exc}") from None
            if dense.shape == (n, m, n):
                dense = dense.reshape(n * m, n)
            P = dense
        try:
            P = sp.csr_matrix(P, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValidationError(f"P must be a matrix of numbers: {exc}") from None
        if P.shape != (n * m, n):
            raise ShapeError(f"P must have shape (n*m, n) = ({n * m}, {n}) for R of shape "
                             f"(n, m) = {R.shape}, got {P.shape}")
        P = P.copy()
        P.sum_duplicates()
        P.sort_indices()
        rows = np.repeat(np.arange(n * m), np.diff(P.indptr))
        bad = ~np.isfinite(P.data)
        if bad.any():
            e = int(np.argmax(bad))
            raise ValidationError(f"P[{rows[e]}, {P.indices[e]}] = {P.data[e]} (state "
                                  f"{rows[e] // m}, action {rows[e] % m}) is not finite")
        if (P.data < 0).any():
            e = int(np.argmax(P.data < 0))
            row = int(rows[e])
            raise ProbabilityError(f"P[{row}, {P.indices[e]}] = {P.data[e]:.6g} (state "
                                   f"{row // m}, action {row % m}) is negative")
        P.eliminate_zeros()
        sums = np.asarray(P.sum(axis=1)).ravel()
        bad = np.flatnonzero(np.abs(sums - 1) > v.PROBABILITY_ATOL)
        if bad.size:
            row = int(bad[0])
            raise ProbabilityError(f"P row {row} (state {row // m}, action {row % m}) sums to "
                                   f"{sums[row]:.12g}, not 1")
        # Terminal states are absorbing: each of their rows is exactly one self-loop.
        trows = (np.flatnonzero(terminal)[:, None] * m + np.arange(m)).ravel()
        starts = P.indptr[trows]
        single = np.diff(P.indptr)[trows] == 1
        loop = np.zeros(trows.size, dtype=bool)
        loop[single] = P.indices[starts[single]] == trows[single] // m
        if not loop.all():
            r = int(trows[np.argmin(loop)])
            raise ProbabilityError(
                f"P row {r} (terminal state {r // m}, action {r % m}) must be a self-loop: "
                f"terminal states are absorbing")
        P.data.setflags(write=False)
        R.setflags(write=False)
        terminal.setflags(write=False)
        set_ = object.__setattr__
        set_(self, "P", P)
        set_(self, "R", R)
        set_(self, "terminal", terminal)
        set_(self, "action_names", v.names("action_names", self.action_names, m))

    @property
    def n_states(self) -> int:
        """n = |S|."""
        return int(self.R.shape[0])

    @property
    def n_actions(self) -> int:
        """m = |A|."""
        return int(self.R.shape[1])

    @property
    def terminal_value(self) -> np.ndarray:
        """(n,) float: ``R[s, 0]`` for terminal states, 0 elsewhere."""
        return np.where(self.terminal, self.R[:, 0], 0.0)

    def T(self, s: int, a: int) -> np.ndarray:
        """The dense distribution T(s, a, .) of shape (n,)."""
        s = v.index("s", s, self.n_states)
        a = v.index("a", a, self.n_actions)
        return self.P[s * self.n_actions + a].toarray().ravel()

    def equals(self, other: MDP) -> bool:
        """Exact equality of P, R and terminal (no tolerance)."""
        if self.P.shape != other.P.shape:
            return False
        diff = (self.P != other.P)
        return (diff.nnz == 0 and np.array_equal(self.R, other.R)
                and np.array_equal(self.terminal, other.terminal))

    @classmethod
    def from_dense(cls, T: np.ndarray, R: np.ndarray, terminal: Sequence[bool],
                   action_names: Sequence[str] | None = None) -> MDP:
        """Build from a dense (n, m, n) transition array."""
        T = np.asarray(T, dtype=np.float64)
        if T.ndim != 3:
            raise ShapeError(f"T must have shape (n, m, n), got {T.shape}")
        n, m, _ = T.shape
        # The ignore: __post_init__ validates any bool sequence into the array ``terminal``.
        return cls(sp.csr_matrix(T.reshape(n * m, n)), R,
                   terminal,  # type: ignore[arg-type]  # a Sequence[bool], see above
                   tuple(action_names) if action_names is not None else None)

    def __repr__(self) -> str:
        return f"MDP(n_states={self.n_states}, n_actions={self.n_actions}, nnz={self.P.nnz})"
