"""Learners for the combination-lock knowledge settings of the paper (Figure 2).

Leffler, Littman & Edmunds (AAAI 2007), section "Learning Problems and Analysis". Three
settings, one principled learner each (the flat references are :class:`ramrl.agents.Rmax`
and :class:`ramrl.agents.QLearning`):

* **kappa and eta known** -- :class:`Explorer`, the paper's own upper-bound learner: it
  "always acts to take a path to the nearest state s for which (kappa(s), a) has not been
  seen"; each walk is at most n steps and there are k m pairs, so it reaches the goal in
  O(n m k) steps. RAM-Rmax (:class:`ramrl.agents.RAMRmax`) with M = 1 behaves the same on
  these deterministic locks (an unknown pair is worth r_max, so the nearest one wins).
* **eta known, kappa unknown** -- :func:`eta_only_rmax`: RAM-Rmax with kappa = identity
  (each state its own type). Without kappa nothing observed in one state says anything
  about another, so learning t per state is all a learner can soundly do; it is Rmax that
  knows where each outcome leads. Omega(m n^2): see the paper's argument.
* **kappa known, eta unknown** -- :class:`KappaOnlyRmax`: Rmax-style optimism over two kinds
  of unknowns, (type, action) pairs (t, learned from the outcomes reported in
  ``info["outcome"]``, shared by every state of the type) and (state, outcome) pairs (eta,
  learned per state). Q(s, a) = r_max unless (kappa(s), a) is known *and* eta(s, o) has
  been seen for every outcome o that t(kappa(s), a) can produce.

Why :class:`KappaOnlyRmax` cannot beat Omega(n^2) (and, without outcome labels, Omega(m n^2)):
in the kappa-known lock every state's E outcome looks the same until it is tried, and only
eta(s_{i*}, E) leads to the goal; eta(s, E) of one state says nothing about another's, so a
learner must try E in up to n - 1 states, each failure resetting it to s_0, i steps from
s_i: sum_i i = Omega(n^2). The paper's count has a factor m more because it assumes the
outcome is read off (s, a, s') alone (footnote 2), and E and R both lead to s_0 everywhere
but s_{i*}: a learner that only sees s' cannot tell which of the m - 1 non-forward actions
gives E, so it must try all of them in every state (that learner is flat Rmax, which is
what remains of kappa-knowledge without outcome labels). With the labels that
``CombinationLockEnv`` reports, the learner knows j* after its first state, and the m
factor goes; the measured scaling in ``docs/learning-problems.md`` shows both.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np

from ramrl import _validate as v
from ramrl.agents.base import (
    AgentBase,
    check_close,
    check_counts,
    check_no_plus_inf,
    check_range,
    check_scalar_range,
)
from ramrl.agents.ram_rmax import RAMRmax, greedy_action
from ramrl.errors import StateError, ValidationError
from ramrl.planning import TIE_TOL, solve, value_iteration
from ramrl.ram import RAM

__all__ = ["Explorer", "KappaOnlyRmax", "eta_only_rmax"]

_OUTCOME_SOURCES = ("auto", "info", "eta")


def eta_only_rmax(eta, reward, terminal, *, r_max: float, M: int = 1, gamma: float = 1.0,
                  seed: int | np.random.Generator | None = None, **kwargs: Any) -> RAMRmax:
    """The eta-only learner: RAM-Rmax with each state its own type (kappa = identity).

    Args:
        eta: (n, l) int, the known next-state function.
        reward: (n, m) float, R(s, a) per state (kappa is unknown, so rewards are per state).
        terminal: (n,) bool, the terminal states.
        r_max, M, gamma, seed, **kwargs: as for :class:`ramrl.agents.RAMRmax` (M = 1 suits
            the deterministic locks).

    Returns:
        A :class:`ramrl.agents.RAMRmax` with ``kappa = arange(n)``.
    """
    eta_arr = v.int_array("eta", eta, (None, None), -1)
    n = eta_arr.shape[0]
    return RAMRmax(np.arange(n), eta_arr, reward, terminal, r_max=r_max, M=M, gamma=gamma,
                   seed=seed, **kwargs)


def _outcome_from(info: dict | None, l: int, required: bool) -> int:
    if info is not None and "outcome" in info:
        return v.index("info['outcome']", info["outcome"], l, error=ValidationError)
    if required:
        raise ValidationError("this learner needs info['outcome'] (the realised outcome) from "
                              "the environment, got info without it")
    return -1


class Explorer(AgentBase):
    """The paper's explorer for known kappa and eta in deterministic environments.

    "It keeps track of which (c, a) pairs have been seen. For those that have been seen, it
    records the outcome o that resulted. It uses its learned model of transitions, along
    with the known type and next-state function to build a graph of the known environment.
    It always acts to take a path to the nearest state s for which (kappa(s), a) has not
    been seen for some a." The known graph has an edge s -> eta(s, o) for each (s, a) whose
    pair (kappa(s), a) was seen with outcome o. Each step a breadth-first search (cached
    until the graph changes) finds the distance to the nearest *target*: a state with an
    unseen pair, or a terminal state (so a known path to the goal is taken as soon as it is
    no longer than the walk to the next unseen pair -- what Rmax with M = 1 does). At a
    target it tries an unseen action; elsewhere it takes a first step of a shortest path.
    Ties (several actions, or equally near targets) are broken uniformly by the agent's
    generator, which is drawn only when there is a tie.

    Outcomes are read from ``info["outcome"]`` when the environment reports them
    (``outcome_source="auto"`` or ``"info"``), else from (s, s') through eta. If several
    outcomes match, the pair keeps all consistent candidates and an edge counts as known
    only where all candidates lead to the same state (otherwise the action is tried there).

    Args:
        kappa: (n,) int, the type function.
        eta: (n, l) int, the next-state function (-1 where an outcome cannot occur).
        terminal: (k,) bool, the terminal types.
        n_actions: m.
        seed: seed or Generator for tie-breaking.
        outcome_source: ``"auto"`` (default), ``"info"`` or ``"eta"``.

    Attributes (learned state):
        tried_: (k, m) bool, pairs seen at least once.
        candidates_: (k, m, l) bool, outcomes still consistent with what each pair did.

    Raises:
        ValidationError: bad arrays, or (in ``observe``) a transition that contradicts a
            deterministic RAM with this kappa and eta.
    """

    _model_params: ClassVar[tuple[str, ...]] = ("kappa", "eta", "terminal", "n_actions",
                                                "outcome_source")
    _run_params: ClassVar[tuple[str, ...]] = ("seed",)

    def __init__(self, kappa, eta, terminal, *, n_actions: int,
                 seed: int | np.random.Generator | None = None,
                 outcome_source: Literal["auto", "info", "eta"] = "auto") -> None:
        self.kappa, self.eta, self.terminal = kappa, eta, terminal
        self.n_actions, self.seed, self.outcome_source = n_actions, seed, outcome_source
        m = v.positive_int("n_actions", n_actions)
        term = v.bool_array("terminal", terminal, (None,))
        if outcome_source not in _OUTCOME_SOURCES:
            raise ValidationError(f"outcome_source must be one of {list(_OUTCOME_SOURCES)}, "
                                  f"got {outcome_source!r}")
        self.structure_ = RAM(kappa, None, eta, np.zeros((term.shape[0], m)), term)
        ram = self.structure_
        self._n, self._m, self._k, self._l = ram.n_states, m, ram.n_types, ram.n_outcomes
        self._kappa = np.array(ram.kappa)
        self._eta = np.array(ram.eta)
        self._term = np.array(ram.terminal_states)
        self.rng_ = v.generator("seed", seed)
        self.tried_ = np.zeros((self._k, m), dtype=bool)
        self.candidates_ = np.ones((self._k, m, self._l), dtype=bool)
        self.steps_ = 0
        self._dirty = True

    @classmethod
    def from_ram(cls, ram: RAM, **kwargs: Any) -> Explorer:
        """Build from a RAM's kappa, eta and terminal types (its t is not given away)."""
        return cls(ram.kappa, ram.eta, ram.terminal, n_actions=ram.n_actions, **kwargs)

    # -- the known graph -------------------------------------------------------------------
    def _refresh(self) -> None:
        if not self._dirty:
            return
        n = self._n
        possible = self.candidates_[self._kappa] & (self._eta >= 0)[:, None, :]   # (n, m, l)
        succ = np.broadcast_to(self._eta[:, None, :], possible.shape)
        hi = np.where(possible, succ, -1).max(axis=-1)
        lo = np.where(possible, succ, n).min(axis=-1)
        known = self.tried_[self._kappa] & (hi >= 0) & (hi == lo)
        self.next_ = np.where(known, hi, -1)                                       # (n, m)
        self.frontier_ = ~self._term & ~known.all(axis=1)
        dist = np.full(n, np.inf)
        dist[self.frontier_ | self._term] = 0.0
        has_edge = self.next_ >= 0
        nxt = np.where(has_edge, self.next_, 0)
        for d in range(1, n + 1):
            reach = has_edge & (dist[nxt] == d - 1)
            new = np.isinf(dist) & reach.any(axis=1)
            if not new.any():
                break
            dist[new] = d
        self.dist_ = dist
        self._dirty = False

    # -- protocol --------------------------------------------------------------------------
    # begin_episode / act / observe are AgentBase's (protocol order, failed calls change
    # nothing); these are the learner's parts.
    def _begin(self, obs: int) -> None:
        """Start an episode (what was seen carries over)."""
        v.index("obs", obs, self._n, error=ValidationError)

    def _act(self, obs: int) -> int:
        """An unseen action at a target, else the first step of a shortest path to one."""
        s = v.index("obs", obs, self._n, error=ValidationError)
        if self._term[s]:
            raise StateError(f"act() in terminal state {s}: the episode has ended")
        self._refresh()
        if self.frontier_[s]:
            options = np.flatnonzero(self.next_[s] < 0)
        else:
            ok = self.next_[s] >= 0
            nxt = np.where(ok, self.next_[s], 0)
            options = np.flatnonzero(ok & (self.dist_[nxt] == self.dist_[s] - 1))
            if options.size == 0:       # no target reachable: nothing left to learn here
                options = np.arange(self._m)
        if options.size == 1:
            return int(options[0])
        return int(options[self.rng_.integers(options.size)])

    def _observe(self, obs: int, action: int, reward: float, next_obs: int,
                 terminated: bool, truncated: bool, info: dict | None) -> None:
        """Record the outcome of (kappa(obs), action)."""
        s = v.index("obs", obs, self._n, error=ValidationError)
        a = v.index("action", action, self._m)
        s2 = v.index("next_obs", next_obs, self._n, error=ValidationError)
        v.real("reward", reward)
        if self._term[s]:
            raise StateError(f"observe() from terminal state {s}: the episode had ended")
        o = (-1 if self.outcome_source == "eta"
             else _outcome_from(info, self._l, self.outcome_source == "info"))
        if o >= 0:
            if self._eta[s, o] != s2:
                raise ValidationError(f"info['outcome'] = {o} from state {s} should lead to "
                                      f"eta[{s}, {o}] = {self._eta[s, o]}, but the step went "
                                      f"to {s2}: the given eta is wrong for this environment")
            mask = np.zeros(self._l, dtype=bool)
            mask[o] = True
        else:
            mask = self._eta[s] == s2
        c = int(self._kappa[s])
        new = self.candidates_[c, a] & mask
        if not new.any():
            raise ValidationError(
                f"type {c}, action {a} did something new in state {s} (-> {s2}); the explorer "
                f"needs deterministic dynamics consistent with the given kappa and eta")
        if not self.tried_[c, a] or (new != self.candidates_[c, a]).any():
            self.tried_[c, a] = True
            self.candidates_[c, a] = new
            self._dirty = True
        self.steps_ += 1

    # -- state -----------------------------------------------------------------------------
    def _array_state(self) -> dict[str, np.ndarray]:
        return {"tried": self.tried_, "candidates": self.candidates_}

    def _scalar_state(self) -> dict[str, Any]:
        return {"steps": self.steps_}

    def _set_state(self, arrays: dict[str, np.ndarray], scalars: dict[str, Any]) -> None:
        self.tried_[...] = arrays["tried"]
        self.candidates_[...] = arrays["candidates"]
        self.steps_ = int(scalars["steps"])
        self._dirty = True

    def _check_values(self, arrays: dict[str, np.ndarray], scalars: dict[str, Any],
                      model: dict[str, Any], fail) -> None:
        """Untried pairs keep every candidate outcome, tried ones at least one; steps >= 0
        and at least the number of tried pairs."""
        tried, cand = arrays["tried"], arrays["candidates"]
        bad = ~tried & ~cand.all(axis=-1)
        if bad.any():
            c, a = (int(i) for i in np.argwhere(bad)[0])
            fail("candidates", f"[{c}, {a}] rules out outcomes of a pair never tried")
        bad = tried & ~cand.any(axis=-1)
        if bad.any():
            c, a = (int(i) for i in np.argwhere(bad)[0])
            fail("candidates", f"[{c}, {a}] rules out every outcome of a tried pair")
        check_scalar_range(fail, "steps", scalars["steps"], int(tried.sum()))


class KappaOnlyRmax(AgentBase):
    """Rmax for known kappa and unknown eta: optimism over (type, action) and (state, outcome).

    The learner counts the outcomes ``info["outcome"]`` of each (type, action) pair, as
    RAM-Rmax does with ``outcome_source="info"`` (a pair is known after M samples, and t is
    the empirical distribution over all counts), and records eta(s, o) = s' the first time
    outcome o happens in state s. Planning (Algorithm 1, lines 11-17, solved exactly by
    :func:`ramrl.solve`) uses

        Q(s, a) = r_max                                 if (kappa(s), a) has < M samples or
                                                        eta(s, o) is unseen for some o with
                                                        t_hat(kappa(s), a, o) > 0,
        Q(s, a) = r(kappa(s), a) + gamma sum_o t_hat(kappa(s), a, o) V(eta(s, o))   otherwise.

    Both kinds of unknowns are optimistic, as Rmax's "known state-action" condition
    requires: a prediction of the next state needs both t and eta. Replanning happens only
    when the set of known (s, a) or a known pair's t_hat changes. See the module docstring
    for why no learner with this knowledge can beat Omega(n^2) on the kappa-known lock.

    Args:
        kappa: (n,) int, the type function.
        reward: (k, m) float, r(c, a) (``reward[c, 0]`` is a terminal type's value).
        terminal: (k,) bool, the terminal types.
        n_outcomes: l, the number of outcomes ``info["outcome"]`` can take.
        r_max: the optimistic value of unknown pairs (an upper bound of every reward).
        M: the experience threshold per (type, action) pair (1 suits deterministic locks).
        gamma: discount in [0, 1].
        seed: seed or Generator for tie-breaking.
        planner: ``None`` (default: :func:`ramrl.solve`, exact policy iteration where it
            applies) or ``"value-iteration"`` (warm-started from the current Q, to ``tol``;
            exact and much faster on deterministic locks, whose values are integers).
        tol: the value-iteration tolerance.

    Attributes (learned state):
        counts_: (k, m, l) outcome counts; z_: (k, m) samples per pair.
        eta_: (n, l) the eta(s, o) seen so far, -1 where unseen.
        known_: (n, m) bool, the (s, a) whose next-state distribution is predicted.
        Q_: (n, m) values; policy_: (n,) the planner's policy (warm start).
    """

    _model_params: ClassVar[tuple[str, ...]] = ("kappa", "reward", "terminal", "n_outcomes",
                                                "r_max", "M", "gamma")
    _run_params: ClassVar[tuple[str, ...]] = ("seed", "planner", "tol")

    def __init__(self, kappa, reward, terminal, *, n_outcomes: int, r_max: float, M: int = 1,
                 gamma: float = 1.0, seed: int | np.random.Generator | None = None,
                 planner: Literal["value-iteration"] | None = None,
                 tol: float = 1e-10) -> None:
        self.kappa, self.reward, self.terminal = kappa, reward, terminal
        self.n_outcomes, self.r_max, self.M, self.gamma, self.seed = (n_outcomes, r_max, M,
                                                                      gamma, seed)
        self.planner, self.tol = planner, tol
        if planner not in (None, "value-iteration"):
            raise ValidationError(f"planner must be None or 'value-iteration', got {planner!r}")
        v.real("tol", tol, 0.0, None, low_open=True)
        l = v.positive_int("n_outcomes", n_outcomes)
        reward_arr = v.float_array("reward", reward, (None, None))
        k, m = reward_arr.shape
        term = v.bool_array("terminal", terminal, (k,))
        kappa_arr = v.int_array("kappa", kappa, (None,), 0, k)
        n = kappa_arr.shape[0]
        self._r_max = v.real("r_max", r_max)
        self._M = v.positive_int("M", M)
        self._gamma = v.real("gamma", gamma, 0.0, 1.0)
        live = np.isin(np.arange(k), kappa_arr[~term[kappa_arr]])
        if (reward_arr[live & ~term] > self._r_max).any():
            raise ValidationError(f"reward has entries above r_max = {self._r_max}")
        self._n, self._m, self._k, self._l = n, m, k, l
        self._kappa = kappa_arr
        self._type_reward = reward_arr
        self._state_reward = reward_arr[kappa_arr]
        self._term = term[kappa_arr]
        self.rng_ = v.generator("seed", seed)
        self.counts_ = np.zeros((k, m, l))
        self.z_ = np.zeros((k, m))
        self.eta_ = np.full((n, l), -1, dtype=np.int64)
        self.known_ = np.zeros((n, m), dtype=bool)
        self.Q_ = np.full((n, m), self._r_max)
        self.Q_[self._term] = reward_arr[kappa_arr[self._term], 0][:, None]
        self.policy_ = np.zeros(n, dtype=np.int64)
        self.steps_ = 0
        self.plan_calls_ = 0

    @classmethod
    def from_ram(cls, ram: RAM, **kwargs: Any) -> KappaOnlyRmax:
        """Build from a RAM's kappa, reward, terminal types and l (t and eta not given)."""
        return cls(ram.kappa, ram.reward, ram.terminal, n_outcomes=ram.n_outcomes, **kwargs)

    def _t_hat(self) -> np.ndarray:
        z = self.z_[..., None]
        return np.divide(self.counts_, z, out=np.zeros_like(self.counts_), where=z > 0)

    def _known(self, t_hat: np.ndarray) -> np.ndarray:
        """(n, m): pair known (z >= M) and eta seen for every outcome it can produce."""
        pair = (self.z_ >= self._M)[self._kappa]                                  # (n, m)
        needs = t_hat[self._kappa] > 0                                            # (n, m, l)
        seen = (self.eta_ >= 0)[:, None, :]
        return pair & ~(needs & ~seen).any(axis=-1) & ~self._term[:, None]

    def _replan(self, t_hat: np.ndarray) -> None:
        n = self._n
        eta_plan = np.where(self.eta_ >= 0, self.eta_, np.arange(n)[:, None])
        t_plan = t_hat[self._kappa].copy()                                       # (n, m, l)
        t_plan[~self.known_] = 0.0
        t_plan[~self.known_, 0] = 1.0      # placeholder rows: unknown pairs are not backed up
        plan_ram = RAM(np.arange(n), None, eta_plan, self._state_reward, self._term)
        if self.planner == "value-iteration":
            plan = value_iteration(plan_ram, gamma=self._gamma, tol=self.tol, q0=self.Q_,
                                   t=t_plan, known=self.known_, r_max=self._r_max)
        else:
            plan = solve(plan_ram, gamma=self._gamma, policy0=self.policy_, t=t_plan,
                         known=self.known_, r_max=self._r_max)
        if not plan.converged:
            raise ValidationError("the planner did not converge on the learned model")
        self.Q_[:] = plan.Q
        self.policy_[:] = plan.policy
        self.plan_calls_ += 1

    # -- protocol --------------------------------------------------------------------------
    def _begin(self, obs: int) -> None:
        """Start an episode (counts and the learned eta carry over)."""
        v.index("obs", obs, self._n, error=ValidationError)

    def _act(self, obs: int) -> int:
        """The greedy action, ties broken by the agent's generator (as RAM-Rmax, line 7)."""
        s = v.index("obs", obs, self._n, error=ValidationError)
        return int(greedy_action(self.Q_, s, self.rng_, TIE_TOL))

    def _observe(self, obs: int, action: int, reward: float, next_obs: int,
                 terminated: bool, truncated: bool, info: dict | None) -> None:
        """Count the reported outcome, record eta(s, o) = s', and replan if needed."""
        s = v.index("obs", obs, self._n, error=ValidationError)
        a = v.index("action", action, self._m)
        s2 = v.index("next_obs", next_obs, self._n, error=ValidationError)
        r = v.real("reward", reward)
        if r > self._r_max + 1e-12 * max(1.0, abs(self._r_max)):
            raise ValidationError(f"reward {r} is above r_max = {self._r_max}")
        if self._term[s]:
            raise StateError(f"observe() from terminal state {s}: the episode had ended")
        o = _outcome_from(info, self._l, required=True)
        if self.eta_[s, o] >= 0 and self.eta_[s, o] != s2:
            raise ValidationError(f"outcome {o} from state {s} led to {self.eta_[s, o]} before "
                                  f"and to {s2} now: eta must be a function of (s, o)")
        c = int(self._kappa[s])
        was_known = self.z_[c, a] >= self._M
        old_t = self.counts_[c, a] / self.z_[c, a] if was_known else None
        new_eta = self.eta_[s, o] < 0
        self.eta_[s, o] = s2
        self.counts_[c, a, o] += 1.0
        self.z_[c, a] += 1.0
        self.steps_ += 1
        # Nothing the plan depends on changed: a seen eta entry, a known pair whose
        # empirical distribution stayed the same (always so in a deterministic lock).
        t_changed = (old_t is not None
                     and not np.array_equal(old_t, self.counts_[c, a] / self.z_[c, a]))
        if not (new_eta or not was_known or t_changed):
            return
        t_hat = self._t_hat()
        known = self._known(t_hat)
        if t_changed or not np.array_equal(known, self.known_):
            self.known_[:] = known
            self._replan(t_hat)

    # -- state -----------------------------------------------------------------------------
    def _array_state(self) -> dict[str, np.ndarray]:
        return {"counts": self.counts_, "z": self.z_, "eta": self.eta_, "known": self.known_,
                "Q": self.Q_, "policy": self.policy_}

    def _scalar_state(self) -> dict[str, Any]:
        return {"steps": self.steps_, "plan_calls": self.plan_calls_}

    def _set_state(self, arrays: dict[str, np.ndarray], scalars: dict[str, Any]) -> None:
        for key, arr in arrays.items():
            getattr(self, f"{key}_")[...] = arr
        self.steps_ = int(scalars["steps"])
        self.plan_calls_ = int(scalars["plan_calls"])

    def _check_values(self, arrays: dict[str, np.ndarray], scalars: dict[str, Any],
                      model: dict[str, Any], fail) -> None:
        """Counts whole and >= 0 with z their sum, eta in [-1, n), policy in range, no NaN
        or +inf in Q, and counters that fit the counts."""
        counts, z = arrays["counts"], arrays["z"]
        check_counts(fail, "counts", counts)
        check_counts(fail, "z", z)
        check_close(fail, "z", z, counts.sum(axis=2), "the sum of counts over outcomes")
        check_range(fail, "eta", arrays["eta"], -1, self._n - 1)
        check_no_plus_inf(fail, "Q", arrays["Q"])
        check_range(fail, "policy", arrays["policy"], 0, self._m - 1)
        check_scalar_range(fail, "steps", scalars["steps"], float(z.sum()))
        check_scalar_range(fail, "plan_calls", scalars["plan_calls"], 0, scalars["steps"])
