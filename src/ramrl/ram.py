"""The RAM (relocatable action model) representation and its conversions.

Leffler, Littman & Edmunds (AAAI 2007), section "An MDP Decomposition", after Sherstov &
Stone (2005): the transition function T of an MDP is factored into

* ``kappa`` -- the *type function* kappa : S -> C, an int array of shape (n,);
* ``t`` -- the *relocatable action model* t : C x A -> Pr(O), a float array of shape
  (k, m, l) whose rows t[c, a, :] are probability vectors;
* ``eta`` -- the *next-state function* eta : S x O -> S, an int array of shape (n, l), with
  ``-1`` where outcome o cannot occur from s (a move into a wall: the type's t already sends
  that mass to "stay");
* ``reward`` -- r : C x A -> R, a float array of shape (k, m).

with n = |S| states, m = |A| actions, k = |C| types and l = |O| outcomes.

Terminal convention (used everywhere in ramrl: flat MDPs, planners, agents, environments):
``terminal[c]`` marks type c as terminal (absorbing). The value of a terminal state s is
``reward[kappa[s], 0]``; it is received on *entering* s, on top of the step reward
r(kappa(s_prev), a) of the step that entered it, and the episode then ends. So the value of
a non-terminal state obeys

    Q(s, a) = r(kappa(s), a) + gamma * sum_o t(kappa(s), a, o) * V(eta(s, o)),

with V(s') = reward[kappa(s'), 0] for terminal s'. The rows of ``t`` for terminal types are
never used and are not validated.

The conversions are the paper's: :func:`to_mdp` is T'(s, a, s') = sum_{o: eta(s, o) = s'}
t(kappa(s), a, o) and R'(s, a) = r(kappa(s), a); :func:`from_mdp` is the trivial
construction C = S, O = S, kappa(s) = s, eta(s, s') = s' (or its compact equivalent).
:func:`representation_size` is the paper's size analysis.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sp

from ramrl import _validate as v
from ramrl.errors import ProbabilityError, ValidationError

if TYPE_CHECKING:
    from ramrl.mdp import MDP

__all__ = ["RAM", "from_mdp", "representation_size", "size_formulas", "to_mdp"]


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class RAM:
    """A validated RAM model <S, A, C, O, kappa, t, eta, r> held as numpy arrays.

    Args:
        kappa: (n,) int, the type kappa(s) of each state, values in [0, k).
        t: (k, m, l) float, the relocatable action model t(c, a, o), or ``None`` for a RAM
            *structure* whose t is unknown (what a learner is given; the planners then take
            an empirical t).
        eta: (n, l) int, the next state eta(s, o) in [0, n), or -1 where o cannot occur.
        reward: (k, m) float, r(c, a); for a terminal type c, ``reward[c, 0]`` is its value.
        terminal: (k,) bool, which types are terminal (absorbing).
        action_names, type_names, outcome_names: optional display names.

    Raises:
        ShapeError: an array has the wrong rank or a length that disagrees with the others.
        ValidationError: a non-integer index array, a value out of range, NaN or infinity.
        ProbabilityError: a row of t for a non-terminal type is not a probability vector, or
            t gives positive probability to an outcome whose eta is -1.

    Examples:
        >>> import numpy as np, ramrl
        >>> ram = ramrl.RAM(kappa=[0, 1], t=[[[0.9, 0.1]], [[1.0, 0.0]]],
        ...                 eta=[[0, 1], [1, 1]], reward=[[-1.0], [0.0]],
        ...                 terminal=[False, True])
        >>> ram.n_states, ram.n_actions, ram.n_types, ram.n_outcomes
        (2, 1, 2, 2)
    """

    kappa: np.ndarray
    t: np.ndarray | None
    eta: np.ndarray
    reward: np.ndarray
    terminal: np.ndarray
    action_names: tuple[str, ...] | None = field(default=None)
    type_names: tuple[str, ...] | None = field(default=None)
    outcome_names: tuple[str, ...] | None = field(default=None)

    def __post_init__(self) -> None:
        reward = v.float_array("reward", self.reward, (None, None))
        k, m = reward.shape
        if k == 0 or m == 0:
            raise ValidationError(f"reward must have at least one type and one action, "
                                  f"got shape {reward.shape}")
        khint = f" (k = {k} types, from reward's shape (k, m))"
        terminal = v.bool_array("terminal", self.terminal, (k,), hint=khint)
        kappa = v.int_array("kappa", self.kappa, (None,), 0, k)
        n = kappa.shape[0]
        if n == 0:
            raise ValidationError("kappa must have at least one state, got 0")
        eta = v.int_array("eta", self.eta, (n, None), 0, n, allow=-1,
                          hint=f" (n = {n} states, from kappa's length)")
        l = eta.shape[1]
        if l == 0:
            raise ValidationError("eta must have at least one outcome column, got 0")
        set_ = object.__setattr__
        set_(self, "type_names", v.names("type_names", self.type_names, k))
        set_(self, "action_names", v.names("action_names", self.action_names, m))
        set_(self, "outcome_names", v.names("outcome_names", self.outcome_names, l))
        if self.t is not None:
            t = v.float_array("t", self.t, (k, m, l),
                              hint=f" (k, m from reward's shape {reward.shape}, l = {l} "
                                   f"from eta's shape {eta.shape})")
            live_type = np.broadcast_to(terminal[:, None], (k, m))
            v.probability_rows("t", t, skip=live_type, describe=self._describe_ta)
            # Footnote 2: an outcome that eta says cannot occur from s must have no mass.
            mass = (t > 0).any(axis=1) & ~terminal[:, None]             # (k, l)
            reach = mass[kappa] & (eta < 0)
            if reach.any():
                s, o = (int(i) for i in np.argwhere(reach)[0])
                c = int(kappa[s])
                a = int(np.argmax(t[c, :, o] > 0))
                raise ProbabilityError(
                    f"eta[{s}, {o}] = -1 (outcome {self._label(self.outcome_names, o)} "
                    f"cannot occur from state {s}) but t[{self._describe_ta((c, a))}, "
                    f"outcome {self._label(self.outcome_names, o)}] = {t[c, a, o]:.6g} > 0")
            set_(self, "t", _frozen(t))
        for name, arr in (("kappa", kappa), ("eta", eta), ("reward", reward),
                          ("terminal", terminal)):
            set_(self, name, _frozen(arr))

    # -- sizes -----------------------------------------------------------------------------
    @property
    def n_states(self) -> int:
        """n = |S|."""
        return int(self.kappa.shape[0])

    @property
    def n_actions(self) -> int:
        """m = |A|."""
        return int(self.reward.shape[1])

    @property
    def n_types(self) -> int:
        """k = |C|."""
        return int(self.reward.shape[0])

    @property
    def n_outcomes(self) -> int:
        """l = |O|."""
        return int(self.eta.shape[1])

    @property
    def terminal_states(self) -> np.ndarray:
        """(n,) bool: which states are terminal, ``terminal[kappa]``."""
        return self.terminal[self.kappa]

    @property
    def terminal_value(self) -> np.ndarray:
        """(n,) float: V(s) of each state if it is terminal (``reward[kappa[s], 0]``), else 0."""
        return np.where(self.terminal_states, self.reward[self.kappa, 0], 0.0)

    @functools.cached_property
    def _kernel_structure(self) -> tuple[np.ndarray, np.ndarray]:
        """(kappa, eta) as the planning kernels read them: kappa as uint8 / uint16 / int32
        (the smallest that holds k), eta as int32 (int64 if n >= 2**31) with each -1 replaced
        by the state itself (t is 0 there). Computed once per RAM; read-only."""
        k, n = self.n_types, self.n_states
        kdt = np.uint8 if k <= 256 else np.uint16 if k <= 65536 else np.int32
        edt = np.int32 if n < 2**31 else np.int64
        kappa = _frozen(self.kappa.astype(kdt))
        eta = np.where(self.eta < 0, np.arange(n)[:, None], self.eta).astype(edt)
        return kappa, _frozen(np.ascontiguousarray(eta))

    def with_t(self, t: np.ndarray | None) -> RAM:
        """Return a copy of this RAM with another relocatable action model (validated)."""
        return RAM(self.kappa, t, self.eta, self.reward, self.terminal, self.action_names,
                   self.type_names, self.outcome_names)

    # -- labels ----------------------------------------------------------------------------
    @staticmethod
    def _label(names: Sequence[str] | None, i: int) -> str:
        return f"{i} {names[i]!r}" if names else str(i)

    def _describe_ta(self, index: tuple[int, ...]) -> str:
        c, a = index[:2]
        return (f"type {self._label(self.type_names, c)}, "
                f"action {self._label(self.action_names, a)}")

    def __repr__(self) -> str:
        return (f"RAM(n_states={self.n_states}, n_actions={self.n_actions}, "
                f"n_types={self.n_types}, n_outcomes={self.n_outcomes}, "
                f"t={'None' if self.t is None else 'given'})")


def to_mdp(ram: RAM) -> MDP:
    """Flatten a RAM into the equivalent MDP (the paper's equation for T').

    T'(s, a, s') = sum_{o : eta(s, o) = s'} t(kappa(s), a, o) and R'(s, a) = r(kappa(s), a).
    Terminal states become absorbing self-loops; their R' row is their type's reward row, so
    V(s) = R'[s, 0] as in the RAM convention. Vectorized, time and memory O(n m l).

    Args:
        ram: a RAM with a known ``t``.

    Returns:
        The flat :class:`ramrl.MDP`, with ``P`` a CSR matrix of shape (n*m, n) whose row
        ``s*m + a`` is T'(s, a, .).

    Raises:
        ValidationError: ``ram.t`` is ``None``.
    """
    from ramrl.mdp import MDP

    if ram.t is None:
        raise ValidationError("to_mdp needs a RAM with a relocatable action model t; "
                              "this RAM has t = None")
    n, m, l = ram.n_states, ram.n_actions, ram.n_outcomes
    probs = ram.t[ram.kappa]                                     # (n, m, l)
    rows = np.broadcast_to((np.arange(n)[:, None] * m + np.arange(m))[:, :, None], (n, m, l))
    cols = np.broadcast_to(ram.eta[:, None, :], (n, m, l))
    keep = (probs > 0) & ~ram.terminal_states[:, None, None]
    term = np.flatnonzero(ram.terminal_states)
    rows = np.concatenate([rows[keep], (term[:, None] * m + np.arange(m)).ravel()])
    cols = np.concatenate([cols[keep], np.repeat(term, m)])
    data = np.concatenate([probs[keep], np.ones(term.size * m)])
    P = sp.csr_matrix((data, (rows, cols)), shape=(n * m, n))
    P.sum_duplicates()
    P.sort_indices()
    return MDP(P=P, R=ram.reward[ram.kappa], terminal=ram.terminal_states,
               action_names=ram.action_names)


def from_mdp(mdp: MDP, compact: bool = True) -> RAM:
    """Write an MDP as a RAM with one type per state (the paper's trivial construction).

    The paper takes C = S and O = S with kappa(s) = s, eta(s, s') = s' and t = T. That dense
    t has n * m * n entries, so by default the equivalent *compact* form is built: outcome o
    of state s is the o-th distinct successor of s (over all actions), so l is the largest
    number of distinct successors of any state, and eta pads with -1. Either way
    ``to_mdp(from_mdp(mdp))`` reproduces ``mdp`` exactly.

    Args:
        mdp: the flat MDP.
        compact: ``True`` (default) for the scalable form, ``False`` for the paper's literal
            O = S form (memory O(m n^2)).

    Returns:
        A RAM with n types, ``kappa = arange(n)`` and ``reward = mdp.R``.
    """
    n, m = mdp.n_states, mdp.n_actions
    P = mdp.P.tocsr()
    if not compact:
        t = P.toarray().reshape(n, m, n)
        eta = np.broadcast_to(np.arange(n), (n, n)).copy()
        return RAM(np.arange(n), t, eta, mdp.R, mdp.terminal, mdp.action_names)
    coo = P.tocoo()
    state = coo.row // m
    # Distinct (state, successor) pairs, numbered per state in successor order.
    pairs = np.unique(np.stack([state, coo.col], axis=1), axis=0)
    counts = np.bincount(pairs[:, 0], minlength=n)
    l = max(int(counts.max()), 1)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.arange(pairs.shape[0]) - starts[pairs[:, 0]]
    eta = np.full((n, l), -1, dtype=np.int64)
    eta[pairs[:, 0], slot] = pairs[:, 1]
    # The slot of each nonzero of P: look its (state, successor) up among the sorted pairs.
    key_pairs = pairs[:, 0] * n + pairs[:, 1]
    slot_of = slot[np.searchsorted(key_pairs, state * n + coo.col)]
    t = np.zeros((n, m, l))
    t[state, coo.row % m, slot_of] = coo.data
    return RAM(np.arange(n), t, eta, mdp.R, mdp.terminal, mdp.action_names)


def size_formulas(n: int, m: int, k: int, l: int, h: int, bits: float) -> dict[str, float]:
    """The paper's representation sizes, in bits (section "An MDP Decomposition").

    Logs are base 2 and not rounded up to whole bits.

    Args:
        n: states, m: actions, k: types, l: outcomes, h: non-zero successors per (s, a),
        bits: B, the bits needed to write down one transition probability.

    Returns:
        ``standard`` = m n^2 B, ``sparse`` = n m h (log n + B), and
        ``ram`` = n log k + k m l B + n l log n.
    """
    lg = math.log2
    return {
        "standard": m * n * n * bits,
        "sparse": n * m * h * (lg(n) + bits),
        "ram": n * lg(k) + k * m * l * bits + n * l * lg(n),
    }


def representation_size(model: RAM | MDP, bits: float = 32) -> dict[str, Any]:
    """Representation sizes of a model: the paper's formulas and the bytes actually held.

    For a RAM, k and l are its own; for an MDP, the RAM size is that of ``from_mdp(model)``
    (one type per state, compact form). h is measured as the largest number of non-zero
    successors of any non-terminal (s, a) in the flat model (for a RAM structure without t,
    the largest number of distinct possible successors of a state, an upper bound). For
    the paper's grid-world parameters (k = 16, m = 4, l = 5) ``ram`` is exactly
    4n + 320B + 5n log n. Logs are base 2 and not rounded up to whole bits.

    Measured values differ from the paper's worked example for a concrete grid: the paper
    takes k = 16 wall patterns and h = 4 successors (sparse size 16n log n + 16nB), while a
    model with pit and goal types has k = 18, and a blocked move merges into "stay", so a
    cell next to a wall has h = 3 distinct successors. :func:`size_formulas` evaluates the
    formulas with any parameters, e.g. the paper's.

    Args:
        model: a :class:`RAM` (with t) or a :class:`ramrl.MDP`.
        bits: B, bits per probability (default 32, a float32).

    Returns:
        A dict with keys ``standard``, ``sparse``, ``ram`` (bits, floats), ``params``
        (n, m, k, l, h, B) and ``bytes`` (the numpy/scipy arrays' ``nbytes``: ``ram``, and
        ``mdp`` for the CSR flat model, ``None`` for a RAM structure without t).

    Raises:
        ValidationError: ``model`` is neither a RAM nor an MDP, or ``bits`` is not > 0.
    """
    from ramrl.mdp import MDP

    bits = v.real("bits", bits, 0.0, None, low_open=True)
    if isinstance(model, RAM):
        ram = model
        mdp = to_mdp(model) if model.t is not None else None
    elif isinstance(model, MDP):
        mdp, ram = model, from_mdp(model)
    else:
        raise ValidationError(f"model must be a ramrl.RAM or ramrl.MDP, got "
                              f"{type(model).__name__}")
    if mdp is not None:
        live_rows = np.repeat(~mdp.terminal, mdp.n_actions)
        nnz = np.diff(mdp.P.indptr)[live_rows]
    else:
        # A RAM structure (no t): the distinct possible successors of each live state bound h.
        eta = np.sort(ram.eta[~ram.terminal_states], axis=1)
        nnz = ((eta[:, 1:] != eta[:, :-1]) & (eta[:, 1:] >= 0)).sum(axis=1) + (eta[:, 0] >= 0)
    h = int(nnz.max()) if nnz.size else 1
    n, m, k, l = ram.n_states, ram.n_actions, ram.n_types, ram.n_outcomes
    sizes: dict[str, Any] = dict(size_formulas(n, m, k, l, h, bits))
    sizes["params"] = {"n": n, "m": m, "k": k, "l": l, "h": h, "B": bits}
    ram_bytes = sum(a.nbytes for a in (ram.kappa, ram.t, ram.eta, ram.reward, ram.terminal)
                    if a is not None)
    mdp_bytes = None if mdp is None else int(
        mdp.P.data.nbytes + mdp.P.indices.nbytes + mdp.P.indptr.nbytes + mdp.R.nbytes
        + mdp.terminal.nbytes)
    sizes["bytes"] = {"ram": int(ram_bytes), "mdp": mdp_bytes}
    return sizes
