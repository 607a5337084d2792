"""Rmax (Brafman & Tennenholtz 2002) on the flat state space.

The paper's baseline: the same knownness threshold M, but counts per (state, action) pair,
so nothing learned in one state helps another. Rmax *is* RAM-Rmax on the trivial RAM of the
MDP (section "Algorithm": "RAM-Rmax, when applied to a general MDP written in the RAM
representation via the transformation described earlier is precisely the Rmax algorithm"),
and this module implements it exactly so: one type per state (kappa(s) = s), and outcomes
that name next states. Since Rmax does not know the successors in advance, outcome slot j of
state s is the j-th distinct successor observed from s (the compact form of
:func:`ramrl.from_mdp`, learned as it is seen). Counting, knownness, planning and tie
breaking are RAM-Rmax's compiled kernels, so ``Rmax`` on ``mdp`` and ``RAMRmax`` on
``from_mdp(mdp)`` choose the same actions for the same seed.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np

from ramrl import _validate as v
from ramrl.agents.base import check_range
from ramrl.agents.ram_rmax import RAMRmax
from ramrl.errors import ValidationError
from ramrl.ram import RAM

__all__ = ["Rmax"]


class Rmax(RAMRmax):
    """Rmax: RAM-Rmax with one type per state and learned next-state slots.

    Args:
        n_states: n; observations are state indices in [0, n).
        n_actions: m.
        reward: (n, m) float, R(s, a); for terminal s, R[s, 0] is its value (the RAM
            convention; see :mod:`ramrl.ram`).
        terminal: (n,) bool, the terminal states.
        r_max, M, gamma, seed, ambiguity, freeze_at_M, learn_reward: as for
            :class:`ramrl.agents.RAMRmax`.
        planner, tol, max_iter, replan: as for :class:`ramrl.agents.RAMRmax`.
        slots: initial number of successor slots per state (grows as needed).

    Attributes (learned state, besides RAM-Rmax's):
        eta_: (n, L) int, the successors observed from each state, -1 in unused slots.
    """

    # Its eta slots are learned in place (and grow): only kappa (the identity) is fixed.
    _fixed_arrays: ClassVar[tuple[str, ...]] = ("_kappa",)
    _eta_is_given: ClassVar[bool] = False      # eta is learned: no fixed inverse
    # slots is a run parameter: only the initial capacity of the slot table, which grows;
    # replan only decides when the model is re-solved, not what the model is.
    _model_params: ClassVar[tuple[str, ...]] = (
        "n_states", "n_actions", "reward", "terminal", "r_max", "M", "gamma", "freeze_at_M",
        "learn_reward")
    _run_params: ClassVar[tuple[str, ...]] = ("seed", "planner", "tol", "max_iter", "slots",
                                             "replan")

    def __init__(self, n_states: int, n_actions: int, reward, terminal, *, r_max: float,
                 M: int = 5, gamma: float = 1.0,
                 seed: int | np.random.Generator | None = None, freeze_at_M: bool = False,
                 learn_reward: bool = False,
                 planner: Literal["policy-iteration", "value-iteration"] | None = None,
                 tol: float = 1e-10, max_iter: int = 100_000, slots: int = 4,
                 replan: Literal["every", "on-known", "doubling"] = "every") -> None:
        n = v.positive_int("n_states", n_states)
        m = v.positive_int("n_actions", n_actions)
        self.slots = slots
        L = min(v.positive_int("slots", slots), n)
        reward_arr = v.float_array("reward", reward, (n, m))
        terminal_arr = v.bool_array("terminal", terminal, (n,))
        eta = np.full((n, L), -1, dtype=np.int64)
        super().__init__(np.arange(n), eta, reward_arr, terminal_arr, r_max=r_max, M=M,
                         gamma=gamma, seed=seed, outcome_source="info", ambiguity="split",
                         freeze_at_M=freeze_at_M, learn_reward=learn_reward, planner=planner,
                         tol=tol, max_iter=max_iter, replan=replan)
        # Store the parameters as given (RAMRmax.__init__ stored its own view of them).
        self.n_states, self.n_actions = n_states, n_actions
        self.reward, self.terminal = reward, terminal
        self.n_states_, self.n_actions_ = n, m
        self.eta_ = self._eta

    @classmethod
    def from_mdp(cls, mdp, **kwargs: Any) -> Rmax:
        """Build from a flat MDP's sizes, R and terminal states (P is not given away)."""
        return cls(mdp.n_states, mdp.n_actions, mdp.R, mdp.terminal, **kwargs)

    @classmethod
    def from_ram(cls, ram: RAM, **kwargs: Any) -> Rmax:
        """Build from a RAM's flat reward (r(kappa(s), a)) and terminal states."""
        return cls(ram.n_states, ram.n_actions, ram.reward[ram.kappa], ram.terminal_states,
                   **kwargs)

    def _observe(self, obs: int, action: int, reward: float, next_obs: int,
                 terminated: bool, truncated: bool, info: dict | None) -> None:
        """Record s' in the slots of s (learning eta), then RAM-Rmax's count and replan.

        The slot table may grow here; if the step then fails, AgentBase's transaction puts
        it back."""
        s = v.index("obs", obs, self.n_states_, error=ValidationError)
        s2 = v.index("next_obs", next_obs, self.n_states_, error=ValidationError)
        super()._observe(obs, action, reward, next_obs, terminated, truncated,
                         {"outcome": self._slot(s, s2)})

    def _slot(self, s: int, s2: int) -> int:
        row = self._eta[s]
        hit = np.flatnonzero(row == s2)
        if hit.size:
            return int(hit[0])
        free = np.flatnonzero(row < 0)
        if not free.size:
            self._grow()
            free = np.flatnonzero(self._eta[s] < 0)
        o = int(free[0])
        self._eta[s, o] = s2
        self._eta_safe[s, o] = s2
        self._structure_dirty = True
        return o

    def _grow(self) -> None:
        n, L = self._eta.shape
        extra = min(L, n - L) or 1
        pad = lambda a, fill: np.concatenate(  # noqa: E731
            [a, np.full(a.shape[:-1] + (extra,), fill, dtype=a.dtype)], axis=-1)
        self._eta = pad(self._eta, -1)
        self.eta_ = self._eta
        self._eta_safe = np.where(self._eta < 0, np.arange(n)[:, None], self._eta)
        self.counts_ = pad(self.counts_, 0.0)
        self.t_hat_ = pad(self.t_hat_, 0.0)

    def _structure(self) -> RAM:
        if getattr(self, "_structure_dirty", False):
            self.structure_ = RAM(self._kappa, None, self._eta, self.structure_.reward,
                                  self.structure_.terminal)
            self._structure_dirty = False
        return self.structure_

    def _step_sparse(self, s: int, a: int, s2: int, outcome: int) -> tuple[int, int]:
        self._structure()
        return super()._step_sparse(s, a, s2, outcome)

    def _array_state(self) -> dict[str, np.ndarray]:
        return {**super()._array_state(), "eta": self._eta}

    def _array_spec(self) -> dict[str, tuple[tuple[int | range, ...], np.dtype]]:
        # The slot table has grown to some width L in [1, n] (the same for all three).
        spec = super()._array_spec()
        L = range(1, self.n_states_ + 1)
        for key in ("eta", "counts", "t_hat"):
            shape, dtype = spec[key]
            spec[key] = (shape[:-1] + (L,), dtype)
        return spec

    def _check_values(self, arrays: dict[str, np.ndarray], scalars: dict[str, Any],
                      model: dict[str, Any], fail) -> None:
        """RAM-Rmax's checks, plus the slot table: one width L, entries in [-1, n), the
        used slots of a row first and distinct, and no counts in unused slots."""
        eta = arrays["eta"]
        n, L = eta.shape
        for key in ("counts", "t_hat"):
            if arrays[key].shape[2] != L:
                fail(key, f"has {arrays[key].shape[2]} outcome slots but eta has {L}")
        check_range(fail, "eta", eta, -1, n - 1)
        used = eta >= 0
        if (used[:, 1:] & ~used[:, :-1]).any():
            s = int(np.argwhere(used[:, 1:] & ~used[:, :-1])[0, 0])
            fail("eta", f"[{s}] = {eta[s].tolist()} has a used slot after an unused one")
        ordered = np.sort(np.where(used, eta, -1 - np.arange(L)), axis=1)
        if (ordered[:, 1:] == ordered[:, :-1]).any():
            s = int(np.argwhere(ordered[:, 1:] == ordered[:, :-1])[0, 0])
            fail("eta", f"[{s}] = {eta[s].tolist()} names a successor twice")
        stray = (arrays["counts"] > 0) & ~used[:, None, :]
        if stray.any():
            s, a, o = (int(i) for i in np.argwhere(stray)[0])
            fail("counts", f"[{s}, {a}, {o}] = {arrays['counts'][s, a, o].item()!r} counts "
                           f"an unused slot (eta[{s}, {o}] = -1)")
        super()._check_values(arrays, scalars, model, fail)

    def _set_state(self, arrays: dict[str, np.ndarray], scalars: dict[str, Any]) -> None:
        # The loaded slot table replaces ours, whatever width each has.
        self._eta = arrays.pop("eta")
        self.eta_ = self._eta
        self._eta_safe = np.where(self._eta < 0, np.arange(self._eta.shape[0])[:, None],
                                  self._eta)
        self.counts_, self.t_hat_ = arrays.pop("counts"), arrays.pop("t_hat")
        self._structure_dirty = True
        super()._set_state(arrays, scalars)
