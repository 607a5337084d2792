"""RAM-Rmax: Rmax that shares experience across the states of one type (Algorithm 1).

Leffler, Littman & Edmunds (AAAI 2007), section "Algorithm". The learner is given the type
function kappa, the next-state function eta and the reward function r; it learns the
relocatable action model t from outcome counts t_C(c, a, o). The listing, and where each
line lives here::

    1-2   t_C(c, a, o) <- 0                         RAMRmax.__init__ (counts_)
    3-4   Q(s, a) <- r_max                          RAMRmax.__init__ (Q_)
    7     s' <- TakeAction(argmax_a Q(s_cur, a))    RAMRmax.act (ties: the agent's own RNG)
    8-10  t_C(kappa(s), a, o) += 1 for the o with   _count_outcome (ambiguity rules below)
          eta(s_cur, o) = s'
    11-17 repeat: Q(s, a) <- r_max if z < M, else   _replan -> ramrl.planning's compiled
          r(s, a) + gamma sum_o t_C/z max Q(eta(s, o), .)   solver, warm-started
          until Q stops changing

Choices the listing leaves open (all documented parameters):

* **Outcome source.** ``outcome_source="eta"`` (default) finds the outcome as in lines 8-10;
  ``"info"`` counts ``info["outcome"]`` reported by the environment (the robot's motion
  capture, the paper's footnote 2).
* **Several matching outcomes** (eta(s, o1) = eta(s, o2) = s'): ``ambiguity="split"``
  (default) adds 1/j to each of the j matches, so z stays the number of real samples;
  ``"count-all"`` adds 1 to each (the listing's literal reading); ``"raise"`` raises.
* **Counts after M.** By default counts keep growing and t is re-estimated from all of them
  (line 10 has no condition; the robot section's "the model was fine tuned").
  ``freeze_at_M=True`` stops counting a pair once it is known, as the PAC analysis assumes.
* **"Until Q stops changing"** is solved exactly: policy iteration (a linear solve per
  evaluation), warm-started from the previous policy, whenever the count change can affect
  Q -- i.e. unless the pair was unknown and is still unknown (then Q is r_max either way).
  At gamma = 1 with a non-negative reward (where policy iteration does not apply) value
  iteration to ``tol`` is used instead (``planner="value-iteration"``). Up to
  ``EXACT_SMALL_MAX`` = 450 states this is today's dense solve after every count change
  (Figure 4, bit for bit); above, :func:`ramrl.planning.incremental.exact_replan`: policy
  iteration from the last solve's policy with exact component-wise evaluations, so the
  greedy tie sets after every solve are those of a from-scratch :func:`ramrl.solve` (that
  module's docstring). Nothing n x n is stored above ``DENSE_MAX`` states.
* **When to replan** (``replan=``). ``"every"`` (default): after every count change that
  can matter, as above (Algorithm 1 as written). ``"on-known"``: only when a pair becomes
  known (counts and t keep growing in between, the policy stays the last solve's; the
  original Rmax's schedule). ``"doubling"``: also when a known pair's count z reaches
  2 z_last, z_last its count at the latest solve of any trigger (``z_last_``; UCRL2's
  stopping rule): O(k m log z) solves instead of one per step. A change of knownness always
  solves, with the properness repair. ``replan_now()`` forces a solve.
* **Starting from a prior** (``prior=``, issue 14; :mod:`ramrl.agents.type_model`): a
  :class:`~ramrl.agents.type_model.TypeModel` (or the path of its file) learned elsewhere,
  matched to this agent's types, actions and outcomes *by name* (``type_names``,
  ``action_names``, ``outcome_names``; :meth:`from_ram` passes the RAM's). Its counts
  times ``prior_weight`` w become pseudo-counts (``pseudo_``) added to ``counts_`` before
  line 7, so a covered pair is known from step 1 iff w z_prior >= M, and the first solve
  happens in the constructor; uncovered pairs (a type the prior never saw) are learned
  as usual. ``from_agent`` of a model file subtracts ``pseudo_``: only real samples are
  ever exported. A checkpoint embeds the prior actually used (``prior_model_``: its names,
  counts and content sha256, whether it was given as a path or an object), so
  ``checkpoint_params`` rebuilds the agent without the file and ``load`` refuses a
  checkpoint whose prior differs (by content) from the agent's.
* **Change detection** (``detect_changes=``; on by default with a prior, off without):
  when a pair becomes known (or starts known from the prior) its counts N are frozen as a
  *reference*, and every later outcome of the pair feeds a sequential likelihood-ratio
  test (:func:`change_llr_increment`): the KT (Dirichlet 1/2) predictive of the samples
  since the reference against the Dirichlet predictive of the reference plus those
  samples. An alarm at log LR >= log(P / change_alpha), P the live pairs, resets the
  pair (counts, pseudo-counts and reference dropped; ``relearned_`` records
  ``(step, type, action)``), the sample is counted as the first of the new model, and the
  change of knownness triggers a full solve. The false-alarm argument (Ville's inequality
  for the Bayes-mixture null and a union bound over pairs) is in docs/transfer.md.
* **Rewards** are given (the paper) or, with ``learn_reward=True``, estimated: r(c, a) as the
  mean reward of steps that did not enter a terminal state, and a terminal type's value as
  the mean of (reward - r(c, a)) over the steps that entered it from pairs (c, a) whose
  step reward has been seen (r_max until it has been entered; a step reward of 0 is
  assumed for entries from pairs never seen otherwise).
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from typing import Any, ClassVar, Literal

import numba
import numpy as np

from ramrl import _validate as v
from ramrl.agents.base import (
    AgentBase,
    Fail,
    check_close,
    check_counts,
    check_no_plus_inf,
    check_range,
    check_scalar_range,
)
from ramrl.agents.type_model import TypeModel, as_type_model
from ramrl.errors import StateError, ValidationError
from ramrl.planning.incremental import exact_replan
from ramrl.planning.iterative import eta_reverse
from ramrl.planning.kernels import ram_backup, ram_solve_dense, ram_value_iteration
from ramrl.planning.solvers import DENSE_MAX, TIE_TOL, policy_iteration
from ramrl.ram import RAM

__all__ = ["RAMRmax", "change_llr_increment"]

_AMBIGUITY = {"split": 0, "count-all": 1, "raise": 2}
_PLANNERS = ("policy-iteration", "value-iteration")
#: Replanning schedules (``replan=``), see the module docstring.
REPLAN_SCHEDULES = ("every", "on-known", "doubling")
#: Largest n for which the exact replan is the dense warm-started policy iteration after
#: every count change, inside the compiled step (Figure 4's path, bit for bit); above it,
#: :func:`ramrl.planning.incremental.exact_replan` (component-wise policy iteration, called
#: from Python). The crossover, measured on the ``bench_scaling`` worlds ("every", seed 0,
#: us per step, dense / component-wise): n = 361: 129 / 413 to the elbow (and 136 / 197
#: over 60 s, 3 seeds); 529: 166 / 142; 729: 356 / 192; 1,024: 865 / 323.
EXACT_SMALL_MAX = 450


# ---------------------------------------------------------------------------------------
# Compiled per-step kernels (shared with Rmax and the compiled experiment loop).
# ---------------------------------------------------------------------------------------


@numba.njit(cache=True)
def greedy_action(Q, s, rng, tie_tol):
    """Line 7: argmax_a Q(s, a), ties (within tie_tol, relative) broken uniformly by ``rng``.

    Draws one uniform number only when there is a tie, so a run without ties uses no
    randomness here.
    """
    m = Q.shape[1]
    best = Q[s, 0]
    for a in range(1, m):
        if Q[s, a] > best:
            best = Q[s, a]
    thresh = best - tie_tol * max(1.0, abs(best))
    count = 0
    for a in range(m):
        if Q[s, a] >= thresh:
            count += 1
    if count == 1:
        for a in range(m):
            if Q[s, a] >= thresh:
                return a
    pick = int(rng.random() * count)
    for a in range(m):
        if Q[s, a] >= thresh:
            if pick == 0:
                return a
            pick -= 1
    return m - 1


@numba.njit(cache=True)
def _count_outcome(counts, z, c, a, s, s_next, eta, outcome, ambiguity, freeze, M):
    """Lines 8-10. Returns the number of matching outcomes (0: s' impossible under eta;
    -1: several matches with ambiguity "raise"; -2: the pair is frozen, nothing counted)."""
    if freeze and z[c, a] >= M:
        return -2
    if outcome >= 0:
        counts[c, a, outcome] += 1.0
        z[c, a] += 1.0
        return 1
    l = eta.shape[1]
    j = 0
    for o in range(l):
        if eta[s, o] == s_next:
            j += 1
    if j == 0:
        return 0
    if j > 1 and ambiguity == 2:
        return -1
    add = 1.0 / j if ambiguity == 0 else 1.0
    for o in range(l):
        if eta[s, o] == s_next:
            counts[c, a, o] += add
    z[c, a] += 1.0 if ambiguity == 0 else float(j)
    return j


@numba.njit(cache=True)
def _refresh_pair(counts, z, t_hat, known, c, a, M):
    """Re-estimate t_hat(c, a, .) = t_C / z and knownness z >= M (lines 13-14, 17)."""
    zz = z[c, a]
    known[c, a] = zz >= M
    if zz > 0:
        for o in range(counts.shape[2]):
            t_hat[c, a, o] = counts[c, a, o] / zz


@numba.njit(cache=True)
def _count_and_schedule(s, a, s_next, outcome, kappa, eta, counts, z, t_hat, known,
                        ambiguity, freeze, M, replan, z_last):
    """Lines 8-10 and 13-14 of one observe(), then the schedule ``replan`` (0 every, 1
    on-known, 2 doubling; z_last: counts at the last solve). Returns 1 counted and a solve
    is due, 0 counted and no solve is due (the pair is still unknown, or the schedule
    waits), -2 nothing counted (the pair is frozen), -1 s' is impossible under eta, -3
    several outcomes match and ambiguity is "raise"."""
    c = kappa[s]
    was_known = known[c, a]
    j = _count_outcome(counts, z, c, a, s, s_next, eta, outcome, ambiguity, freeze, M)
    if j == 0:
        return -1
    if j == -1:
        return -3
    if j == -2:
        return -2
    _refresh_pair(counts, z, t_hat, known, c, a, M)
    if not was_known and not known[c, a]:
        return 0               # still unknown: Q(., a) = r_max for every state of type c
    if was_known and (replan == 1 or (replan == 2 and z[c, a] < 2.0 * z_last[c, a])):
        return 0               # the schedule waits (the policy stays the last solve's)
    return 1


@numba.njit(cache=True)
def ram_rmax_step(s, a, s_next, outcome, kappa, eta, eta_safe, counts, z, t_hat, known,
                  reward, term, term_value, r_max, M, gamma, ambiguity, freeze, planner,
                  tol, max_iter, tie_tol, Q, V, policy, replan, z_last):
    """One observe(): count the outcome, then replan if Q can have changed and the
    schedule ``replan`` (0 every, 1 on-known, 2 doubling; z_last: counts at the last solve)
    asks for it.

    Returns (status, evaluations): status 1 replanned, 0 no replan needed, -1 s' is
    impossible under eta, -3 several outcomes match and ambiguity is "raise", -4 the
    planner did not converge.
    """
    was_known = known[kappa[s], a]
    code = _count_and_schedule(s, a, s_next, outcome, kappa, eta, counts, z, t_hat, known,
                               ambiguity, freeze, M, replan, z_last)
    if code == -1 or code == -3:
        return code, 0
    if code != 1:
        return 0, 0
    # A pair that was known only gains support, so a proper policy stays proper; a pair
    # that just became known can close a loop, so the policy must be checked (repaired).
    # So must one whose last solve left trapped states (V = -inf there).
    still_proper = was_known
    if still_proper:
        for s_ in range(V.shape[0]):
            if V[s_] == -np.inf:
                still_proper = False
                break
    z_last[:] = z
    return _replan(kappa, eta_safe, t_hat, known, reward, term, term_value, r_max, gamma,
                   planner, tol, max_iter, tie_tol, Q, V, policy, still_proper)


@numba.njit(cache=True)
def ram_rmax_step_exact(s, a, s_next, outcome, kappa, eta, counts, z, t_hat, known,
                        ambiguity, freeze, M, replan, z_last, dirty):
    """observe() above ``EXACT_SMALL_MAX`` states, up to the solve: count the outcome (lines
    8-10), re-estimate the pair and mark it in ``dirty`` (k, m) (its rows changed since
    the last solve), then ask the schedule.

    Returns 1 a solve is needed (the caller runs :func:`ramrl.planning.incremental.
    exact_replan`), 0 nothing to do, or the negative codes of :func:`ram_rmax_step`.
    """
    code = _count_and_schedule(s, a, s_next, outcome, kappa, eta, counts, z, t_hat, known,
                               ambiguity, freeze, M, replan, z_last)
    if code == -2:
        return 0
    if code >= 0:
        dirty[kappa[s], a] = True
    return code


@numba.njit(cache=True)
def _replan(kappa, eta_safe, t_hat, known, reward, term, term_value, r_max, gamma,
            planner, tol, max_iter, tie_tol, Q, V, policy, still_proper):
    """Lines 11-17, solved exactly (policy iteration) or to ``tol`` (value iteration)."""
    if planner == 0:
        iters, ok = ram_solve_dense(policy, kappa, eta_safe, t_hat, reward, term,
                                     term_value, gamma, known, r_max, tie_tol, Q, V,
                                     still_proper, tol, max_iter)
    else:
        iters, delta = ram_value_iteration(V, kappa, eta_safe, t_hat, reward, term,
                                            term_value, gamma, known, r_max, tol, max_iter,
                                            True)
        ok = delta <= tol
        ram_backup(V, kappa, eta_safe, t_hat, reward, term, term_value, gamma, known,
                    r_max, Q)
    return (1 if ok else -4), iters


def change_llr_increment(ref: np.ndarray, win: np.ndarray, outcome: int) -> float:
    """One step of the change test of a pair: log q_new(o) - log q_same(o).

    q_new is the Krichevsky-Trofimov (Dirichlet(1/2)) predictive of the samples since the
    reference, q_same the Dirichlet(1/2) posterior predictive of the reference counts plus
    those samples (the pair did not change)::

        q_new(o)  = (win[o] + 1/2) / (sum(win) + l/2)
        q_same(o) = (ref[o] + win[o] + 1/2) / (sum(ref) + sum(win) + l/2)

    Their running sum is the log of a likelihood ratio that, under the null (outcomes
    drawn from a t(c, a, .) distributed as the posterior given the reference), is a
    nonnegative martingale of mean 1, so it ever reaches log(1/alpha) with probability at
    most alpha (Ville's inequality; docs/transfer.md).

    Args:
        ref: (l,) the reference counts N of the pair.
        win: (l,) the counts of the samples since the reference (before this one).
        outcome: the outcome o observed, in [0, l).

    Returns:
        The increment of the log likelihood ratio.
    """
    l = ref.shape[0]
    wz, rz = float(win.sum()), float(ref.sum())
    q_new = (win[outcome] + 0.5) / (wz + 0.5 * l)
    q_same = (ref[outcome] + win[outcome] + 0.5) / (rz + wz + 0.5 * l)
    return float(np.log(q_new) - np.log(q_same))


def _tuple_or_none(names: Sequence[str] | None) -> tuple[str, ...] | None:
    return None if names is None else tuple(names)


# ---------------------------------------------------------------------------------------
# The agent
# ---------------------------------------------------------------------------------------


class RAMRmax(AgentBase):
    """RAM-Rmax (Algorithm 1): Rmax over (type, action) pairs with known kappa and eta.

    Args:
        kappa: (n,) int, the type of each state.
        eta: (n, l) int, the next state of each outcome, -1 where it cannot occur.
        reward: (k, m) float, r(c, a); for terminal types, reward[c, 0] is the value of
            entering (see :mod:`ramrl.ram`). Used unless ``learn_reward``.
        terminal: (k,) bool, the terminal types.
        r_max: the largest reward (the optimistic value of unknown pairs, line 4 and 14).
        M: the experience threshold: a pair is known after M samples.
        gamma: discount in [0, 1] (the paper: 1).
        seed: seed or ``numpy.random.Generator`` for tie-breaking.
        outcome_source: "eta" (lines 8-10) or "info" (count ``info["outcome"]``).
        ambiguity: "split" (default), "count-all" or "raise"; see the module docstring.
        freeze_at_M: stop counting a pair once it is known (the PAC analysis' variant).
        learn_reward: estimate r per type instead of using ``reward`` (module docstring).
        planner: "policy-iteration" (exact; default where it applies) or "value-iteration".
        tol: value-iteration tolerance (only with that planner).
        max_iter: planner iteration cap.
        replan: the replanning schedule: "every" (default; Algorithm 1 as written: after
            every step the greedy tie sets are those of an exact solve of the current
            model), "on-known" (solve only when a pair becomes known; counts keep growing
            in between) or "doubling" (also when a known pair's count reaches twice its
            count at the latest solve, UCRL2's rule). See the module docstring.
        prior: a :class:`ramrl.agents.type_model.TypeModel`, the path of its file, or
            None; see the module docstring (needs the three name arguments).
        prior_weight: w > 0: the prior's counts times w are the pseudo-counts.
        type_names, action_names, outcome_names: this agent's names, to match a prior
            (``from_ram`` passes the RAM's).
        detect_changes: run the change test; None (default): on iff a prior is given.
        change_alpha: the change test's false-alarm probability over the whole run, all
            pairs together (union bound; see docs/transfer.md), in (0, 1).

    Attributes (learned state):
        counts_: (k, m, l) outcome counts t_C(c, a, o).
        z_: (k, m) samples per pair.
        known_: (k, m) bool, z >= M.
        Q_: (n, m) the last solve's action values; V_, policy_ the matching values and
            policy.
        z_last_: (k, m) the counts at the latest solve (the "doubling" schedule).
        plan_calls_: solves.
        plan_certified_: steps whose solve a certificate skipped; always 0 since the
            certificates were removed (they did not pay, :mod:`ramrl.planning.incremental`),
            kept so that checkpoints keep their format.
        pseudo_, ref_, win_, llr_: (with a prior or the change test) the pseudo-counts
            (part of ``counts_``), the reference counts and the samples since, and the
            log likelihood ratio of each pair's change test.
        relearned_: (r, 3) int, ``(step, type, action)`` of every detected change.
        prior_model_: the :class:`~ramrl.agents.type_model.TypeModel` the pseudo-counts
            came from (read once from a path), or None.

    Raises:
        ValidationError / ShapeError: bad arrays or parameters.
    """

    # What the counts and estimates mean (must match to load a checkpoint), and how and when
    # they are computed (may differ: replan only decides when the model is re-solved); see
    # ramrl.agents.base.
    _model_params: ClassVar[tuple[str, ...]] = (
        "kappa", "eta", "reward", "terminal", "r_max", "M", "gamma", "outcome_source",
        "ambiguity", "freeze_at_M", "learn_reward", "detect_changes", "change_alpha")
    # prior and prior_weight only set the initial learned state; a checkpoint carries its
    # result (pseudo_ and counts_), so they are run parameters. The prior itself is saved
    # too, whether given as a path or as an object: its names and content sha256 in
    # run_params.prior and its counts as the member run.prior.counts (_run_arrays), so that
    # checkpoint_params rebuilds the same agent without the file, and load refuses a
    # checkpoint whose prior differs from the agent's (_run_mismatches).
    _run_params: ClassVar[tuple[str, ...]] = ("seed", "planner", "tol", "max_iter", "replan",
                                              "prior", "prior_weight", "type_names",
                                              "action_names", "outcome_names")
    # A version-1 checkpoint was saved right after a solve of its counts ("every").
    _v1_array_defaults: ClassVar[dict[str, str]] = {"z_last": "z"}
    _v1_scalar_defaults: ClassVar[dict[str, Any]] = {"plan_certified": 0}
    # kappa and eta are the given structure (Rmax, which learns eta, overrides this).
    _fixed_arrays: ClassVar[tuple[str, ...]] = ("_kappa", "_eta", "_eta_safe")
    _eta_is_given: ClassVar[bool] = True

    def __init__(self, kappa, eta, reward, terminal, *, r_max: float, M: int = 5,
                 gamma: float = 1.0, seed: int | np.random.Generator | None = None,
                 outcome_source: Literal["eta", "info"] = "eta",
                 ambiguity: Literal["split", "count-all", "raise"] = "split",
                 freeze_at_M: bool = False, learn_reward: bool = False,
                 planner: Literal["policy-iteration", "value-iteration"] | None = None,
                 tol: float = 1e-10, max_iter: int = 100_000,
                 replan: Literal["every", "on-known", "doubling"] = "every",
                 prior: TypeModel | str | os.PathLike | None = None,
                 prior_weight: float = 1.0, type_names: Sequence[str] | None = None,
                 action_names: Sequence[str] | None = None,
                 outcome_names: Sequence[str] | None = None,
                 detect_changes: bool | None = None, change_alpha: float = 0.01) -> None:
        self.kappa, self.eta, self.reward, self.terminal = kappa, eta, reward, terminal
        self.replan = replan
        self.prior, self.prior_weight = prior, prior_weight
        self.type_names, self.action_names = type_names, action_names
        self.outcome_names = outcome_names
        self.detect_changes, self.change_alpha = detect_changes, change_alpha
        self.r_max, self.M, self.gamma, self.seed = r_max, M, gamma, seed
        self.outcome_source, self.ambiguity = outcome_source, ambiguity
        self.freeze_at_M, self.learn_reward = freeze_at_M, learn_reward
        self.planner, self.tol, self.max_iter = planner, tol, max_iter
        # The structure is validated by RAM itself (t unknown).
        self.structure_ = RAM(kappa, None, eta, reward, terminal)
        self._setup()

    @classmethod
    def from_ram(cls, ram: RAM, **kwargs: Any) -> RAMRmax:
        """Build from a RAM's kappa, eta, reward and terminal (its t is not given away),
        and, with a ``prior``, its type, action and outcome names."""
        if kwargs.get("prior") is not None:
            for field in ("type_names", "action_names", "outcome_names"):
                kwargs.setdefault(field, getattr(ram, field))
        return cls(ram.kappa, ram.eta, ram.reward, ram.terminal, **kwargs)

    # -- setup -----------------------------------------------------------------------------
    def _setup(self) -> None:
        ram = self.structure_
        self._r_max = v.real("r_max", self.r_max)
        self._M = v.positive_int("M", self.M)
        self._gamma = v.real("gamma", self.gamma, 0.0, 1.0)
        v.real("tol", self.tol, 0.0, None, low_open=True)
        v.positive_int("max_iter", self.max_iter)
        if self.outcome_source not in ("eta", "info"):
            raise ValidationError(f"outcome_source must be 'eta' or 'info', got "
                                  f"{self.outcome_source!r}")
        if self.ambiguity not in _AMBIGUITY:
            raise ValidationError(f"ambiguity must be one of {sorted(_AMBIGUITY)}, got "
                                  f"{self.ambiguity!r}")
        if self.replan not in REPLAN_SCHEDULES:
            raise ValidationError(f"replan must be one of {REPLAN_SCHEDULES}, got "
                                  f"{self.replan!r}")
        self._replan_code = REPLAN_SCHEDULES.index(self.replan)
        if self.planner is not None and self.planner not in _PLANNERS:
            raise ValidationError(f"planner must be one of {_PLANNERS}, got {self.planner!r}")
        n, m, k, l = ram.n_states, ram.n_actions, ram.n_types, ram.n_outcomes
        self.n_states, self.n_actions = n, m
        self._kappa = np.array(ram.kappa)
        self._eta = np.array(ram.eta)
        self._eta_safe = np.where(ram.eta < 0, np.arange(n)[:, None], ram.eta)
        self._term = np.array(ram.terminal_states)
        live_types = np.unique(ram.kappa[~self._term])
        self.pairs_ = int(live_types.size * m)
        self._live_pairs = np.zeros((k, m), dtype=bool)
        self._live_pairs[live_types] = True
        live_rewards = ram.reward[self._live_pairs]
        if self.planner is None:
            ssp = self._gamma < 1.0 or (not self.learn_reward and bool((live_rewards < 0).all()))
            self._planner_code = 0 if ssp else 1
        else:
            self._planner_code = _PLANNERS.index(self.planner)
            if (self._planner_code == 0 and self._gamma == 1.0 and not self.learn_reward
                    and not (live_rewards < 0).all()):
                raise ValidationError("planner='policy-iteration' at gamma = 1 needs every "
                                      "non-terminal reward to be negative; use "
                                      "planner='value-iteration'")
        if not self.learn_reward and (ram.reward[self._live_pairs] > self._r_max).any():
            raise ValidationError(f"reward has entries above r_max = {self._r_max}")
        self.rng_ = v.generator("seed", self.seed)
        self.counts_ = np.zeros((k, m, l))
        self.z_ = np.zeros((k, m))
        self.z_last_ = np.zeros((k, m))
        self.t_hat_ = np.zeros((k, m, l))
        self.known_ = np.zeros((k, m), dtype=bool)
        self.reward_ = np.array(ram.reward, dtype=np.float64)
        self.term_value_ = np.array(ram.terminal_value, dtype=np.float64)
        if self.learn_reward:
            self.reward_sum_ = np.zeros((k, m))
            self.reward_n_ = np.zeros((k, m))
            self.entry_sum_ = np.zeros((k, k, m))     # [terminal type, type, action]
            self.entry_n_ = np.zeros((k, k, m))
            self.term_value_[self._term] = self._r_max
            self.reward_[~ram.terminal] = self._r_max
        self.Q_ = np.full((n, m), self._r_max)                          # line 4
        self.Q_[self._term] = self.term_value_[self._term, None]
        self.V_ = self.Q_.max(axis=1)
        self.policy_ = np.zeros(n, dtype=np.int64)
        self.steps_ = 0
        self.all_known_step_ = -1
        self.plan_calls_ = 0
        self.plan_certified_ = 0
        self.plan_iterations_ = 0
        self.plan_seconds_ = 0.0
        self.last_plan_iterations_ = 0
        self._episode_open = False
        # Above EXACT_SMALL_MAX states every solve is planning.incremental.exact_replan.
        self._exact_path = (n > EXACT_SMALL_MAX and self._planner_code == 0
                            and not self.learn_reward)
        self._fallbacks = 0             # exact_replan solves that needed ramrl.solve
        # Pairs whose t or knownness changed since the last exact solve (all: none yet):
        # that solve's values stay exact wherever no changed row can be reached.
        self._dirty = np.ones((k, m), dtype=bool)
        # eta inverted once (eta is given and fixed; Rmax, which learns it, has none): the
        # solves' later evaluations then touch only the states upstream of a change.
        self._eta_reverse = (eta_reverse(self._eta_safe)
                             if self._exact_path and self._eta_is_given else None)
        self._setup_transfer(ram)

    def _setup_transfer(self, ram: RAM) -> None:
        """The prior's pseudo-counts and the change test's state (module docstring)."""
        prior = as_type_model(self.prior)
        # The model the pseudo-counts came from (a path is read once, here: what a
        # checkpoint embeds is this, not what the file holds later).
        self.prior_model_ = prior
        self._detect = bool(prior is not None if self.detect_changes is None
                            else self.detect_changes)
        self._transfer = prior is not None or self._detect
        if not self._transfer:
            return
        w = v.real("prior_weight", self.prior_weight, 0.0, None, low_open=True)
        alpha = v.real("change_alpha", self.change_alpha, 0.0, 1.0, low_open=True)
        if alpha >= 1.0:
            raise ValidationError(f"change_alpha must be in (0, 1), got {alpha!r}")
        self._threshold = float(np.log(max(self.pairs_, 1) / alpha))
        k, m, l = self.counts_.shape
        self.pseudo_ = np.zeros((k, m, l))
        self.ref_ = np.zeros((k, m, l))
        self.win_ = np.zeros((k, m, l))
        self.llr_ = np.zeros((k, m))
        self.relearned_ = np.zeros((0, 3), dtype=np.int64)
        if prior is None:
            return
        names = RAM(ram.kappa, None, ram.eta, ram.reward, ram.terminal,
                    _tuple_or_none(self.action_names), _tuple_or_none(self.type_names),
                    _tuple_or_none(self.outcome_names))
        try:
            counts, covered = prior.align(names)
        except ValidationError as exc:   # the mismatch named, and which prior it is
            what = (f" {os.fspath(self.prior)!r}" if isinstance(self.prior, str | os.PathLike)
                    else "")
            raise ValidationError(f"prior{what} does not fit this agent: {exc}") from None
        counts[~self._live_pairs] = 0.0
        # An outcome that eta makes impossible at every state of a type cannot be counted.
        self.pseudo_[...] = counts * w
        self.counts_ += self.pseudo_
        self.z_[...] = self.counts_.sum(axis=2)
        for c, a in zip(*np.nonzero(self.z_ > 0), strict=True):
            _refresh_pair(self.counts_, self.z_, self.t_hat_, self.known_, c, a, float(self._M))
        if self._detect:
            self.ref_[self.known_] = self.counts_[self.known_]
        if self.known_.any():
            self.replan_now()

    def _meta_params(self) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, Any]]:
        scalar, arrays, run = super()._meta_params()
        if "prior" in run:
            run["prior"] = self._prior_record()
        return scalar, arrays, run

    def _prior_record(self) -> dict[str, Any] | None:
        """``run_params.prior`` of a checkpoint: the type model's ``__meta__`` (format,
        version, names, source), the path it was read from (None for an object) and the
        sha256 of its content (:meth:`TypeModel.fingerprint`); None without a prior."""
        model = self.prior_model_
        if model is None:
            return None
        path = os.fspath(self.prior) if isinstance(self.prior, str | os.PathLike) else None
        return {**model._meta(), "path": path, "sha256": model.fingerprint()}

    def _run_arrays(self) -> dict[str, np.ndarray]:
        if "prior" not in self._run_params or self.prior_model_ is None:
            return {}
        return {"prior.counts": np.asarray(self.prior_model_.counts)}

    @classmethod
    def _decode_run(cls, run: dict[str, Any], arrays: dict[str, np.ndarray], where: str,
                    fail: Fail) -> dict[str, Any]:
        """``run_params.prior`` back to a :class:`TypeModel` (checked like a model file, and
        against its recorded sha256). A checkpoint written before priors were embedded
        holds a path or None there: kept as it is."""
        if "prior" not in cls._run_params:
            return super()._decode_run(run, arrays, where, fail)
        counts = arrays.pop("prior.counts", None)
        super()._decode_run(run, arrays, where, fail)   # any other run.* member: unknown
        record = run.get("prior")
        if isinstance(record, dict):
            TypeModel._check_record(where, "__meta__.run_params.prior", record,
                                    ("path", "sha256"))
            if counts is None:
                fail("run.prior.counts", "missing: run_params.prior embeds a type model, "
                                         "whose counts are this member")
            if not (record["path"] is None or isinstance(record["path"], str)):
                fail("__meta__.run_params.prior.path", "must be a string or null")
            model = TypeModel._from_record(where, "__meta__.run_params.prior", record,
                                           counts, "run.prior.counts")
            if model.fingerprint() != record["sha256"]:
                fail("run.prior.counts", f"the embedded prior is corrupt: its content has "
                                         f"sha256 {model.fingerprint()}, the checkpoint "
                                         f"recorded {record['sha256']!r}")
            run["prior"] = model
        elif counts is not None:
            fail("run.prior.counts", "unknown entry: run_params.prior embeds no type model")
        elif record is not None and not isinstance(record, str):
            fail("__meta__.run_params.prior", f"must be an embedded type model, a path or "
                                              f"null, got {record!r}"[:300])
        return run

    def _run_mismatches(self, run: dict[str, Any]) -> list[str]:
        """A checkpoint with an embedded prior loads only into an agent with the same prior
        (by content): the state's pseudo-counts came from it."""
        theirs = run.get("prior")
        if "prior" not in self._run_params or not isinstance(theirs, TypeModel):
            return []                   # no prior, or a checkpoint from before embedding
        ours = self.prior_model_
        if ours is not None and ours.fingerprint() == theirs.fingerprint():
            return []
        read = (f" read from {os.fspath(self.prior)!r}"
                if isinstance(self.prior, str | os.PathLike) else "")
        mine = ("no prior" if ours is None else
                f"a prior{read} with content sha256 {ours.fingerprint()[:16]}...")
        return [f"entry 'run.prior.counts': this agent has {mine}, the checkpoint a prior "
                f"with content sha256 {theirs.fingerprint()[:16]}... ({theirs!r}; a prior "
                f"file changed since the checkpoint was written?)"]

    # -- diagnostics -----------------------------------------------------------------------
    @property
    def known_pairs_(self) -> int:
        """Known (type, action) pairs among those that can be known (live types x actions)."""
        return int((self.known_ & self._live_pairs).sum())

    # -- protocol --------------------------------------------------------------------------
    # begin_episode / act / observe are AgentBase's (protocol order, and a failed observe
    # changes nothing); these are the learner's parts.
    def _begin(self, obs: int) -> None:
        """Start an episode (nothing to reset: Algorithm 1 carries t_C and Q across runs)."""
        v.index("obs", obs, self.n_states, error=ValidationError)

    def _act(self, obs: int) -> int:
        """Line 7: the greedy action, ties broken by the agent's generator."""
        s = v.index("obs", obs, self.n_states, error=ValidationError)
        return int(greedy_action(self.Q_, s, self.rng_, TIE_TOL))

    def _observe(self, obs: int, action: int, reward: float, next_obs: int,
                 terminated: bool, truncated: bool, info: dict | None) -> None:
        """Lines 8-17: count the outcome of (obs, action) -> next_obs and replan."""
        s = v.index("obs", obs, self.n_states, error=ValidationError)
        a = v.index("action", action, self.n_actions)
        s2 = v.index("next_obs", next_obs, self.n_states, error=ValidationError)
        r = self._check_reward(reward)
        if self._term[s]:
            raise StateError(f"observe() from terminal state {s}: the episode had ended")
        outcome = -1
        if self.outcome_source == "info":
            if info is None or "outcome" not in info:
                raise ValidationError("outcome_source='info' needs info['outcome'] from the "
                                      "environment")
            outcome = v.index("info['outcome']", info["outcome"], self._eta.shape[1],
                              error=ValidationError)
        if self.learn_reward:
            self._learn_reward(s, a, s2, r)
        self.steps_ += 1
        alarm = self._detect and self._change_test(s, a, s2, outcome)
        c = int(self._kappa[s])
        was_known = bool(self.known_[c, a])
        start = time.perf_counter()
        if self._exact_path:
            status, iters = self._step_exact(s, a, s2, outcome)
        elif self.n_states <= DENSE_MAX:
            status, iters = ram_rmax_step(
                s, a, s2, outcome, self._kappa, self._eta, self._eta_safe, self.counts_,
                self.z_, self.t_hat_, self.known_, self.reward_, self._term,
                self.term_value_, self._r_max, float(self._M), self._gamma,
                _AMBIGUITY[self.ambiguity], self.freeze_at_M, self._planner_code, self.tol,
                int(self.max_iter), TIE_TOL, self.Q_, self.V_, self.policy_,
                self._replan_code, self.z_last_)
        else:
            status, iters = self._step_sparse(s, a, s2, outcome)
        self._after_step(status, iters, time.perf_counter() - start, s, a, s2)
        if self._detect and not was_known and self.known_[c, a]:
            self.ref_[c, a] = self.counts_[c, a]           # a new reference: test from here
            self.win_[c, a] = 0.0
            self.llr_[c, a] = 0.0
        if alarm:
            self.replan_now()          # known -> unknown: a change of knownness, a full solve

    def _change_test(self, s: int, a: int, s2: int, outcome: int) -> bool:
        """Feed one outcome to the pair's change test; on an alarm reset the pair."""
        c = int(self._kappa[s])
        if self.ref_[c, a].sum() <= 0:
            return False                # no reference yet (the pair is being learned)
        if outcome < 0:
            match = np.flatnonzero(self._eta[s] == s2)
            if match.size != 1:
                return False            # ambiguous (or impossible: the step raises)
            outcome = int(match[0])
        self.llr_[c, a] += change_llr_increment(self.ref_[c, a], self.win_[c, a], outcome)
        self.win_[c, a, outcome] += 1.0
        if self.llr_[c, a] < self._threshold:
            return False
        for arr in (self.counts_, self.t_hat_, self.pseudo_, self.ref_, self.win_):
            arr[c, a] = 0.0
        self.z_[c, a] = 0.0
        self.z_last_[c, a] = 0.0
        self._dirty[c, a] = True
        self.llr_[c, a] = 0.0
        self.known_[c, a] = False
        self.relearned_ = np.vstack([self.relearned_,
                                     np.array([[self.steps_, c, a]], dtype=np.int64)])
        return True

    def _after_step(self, status: int, iters: int, seconds: float, s: int, a: int,
                    s2: int) -> None:
        if status == -1:
            raise ValidationError(f"transition {s} -> {s2} under action {a} matches no outcome "
                                  f"of eta[{s}] = {self._eta[s].tolist()}: the given eta is "
                                  f"wrong for this environment")
        if status == -3:
            raise ValidationError(f"transition {s} -> {s2} matches several outcomes of eta[{s}]"
                                  f" and ambiguity='raise'")
        if status == -4:
            raise ValidationError("the planner did not converge; raise max_iter or tol")
        if status == 1:
            self.plan_calls_ += 1
            self.plan_iterations_ += int(iters)
            self.plan_seconds_ += seconds
            self.last_plan_iterations_ = int(iters)
        if self.all_known_step_ < 0 and self.known_pairs_ == self.pairs_:
            self.all_known_step_ = self.steps_

    def _step_exact(self, s: int, a: int, s2: int, outcome: int) -> tuple[int, int]:
        """The step above EXACT_SMALL_MAX states: counting compiled, then exact_replan."""
        code = ram_rmax_step_exact(
            s, a, s2, outcome, self._kappa, self._eta, self.counts_, self.z_, self.t_hat_,
            self.known_, _AMBIGUITY[self.ambiguity], self.freeze_at_M, float(self._M),
            self._replan_code, self.z_last_, self._dirty)
        if code == 1:
            return self._full_solve()
        return code, 0

    def _full_solve(self) -> tuple[int, int]:
        """Lines 11-17 above EXACT_SMALL_MAX states (ramrl.planning.incremental)."""
        arrays = (self._kappa, self._eta_safe, self.t_hat_, self.reward_, self._term,
                  self.term_value_, self.known_, self._r_max)
        changed = self._dirty[self._kappa, self.policy_] & ~self._term
        ok, iters, fell_back = exact_replan(self.policy_, self.V_, self.Q_, arrays,
                                            self._gamma, TIE_TOL, int(self.max_iter),
                                            self._structure(), changed, self._eta_reverse)
        self._fallbacks += int(fell_back)
        # After a fallback (ramrl.solve) the next solve evaluates from scratch.
        self._dirty[:] = fell_back or not ok
        self.z_last_[:] = self.z_
        return (1 if ok else -4), iters

    def _structure(self) -> RAM:
        return self.structure_

    def replan_now(self) -> None:
        """Solve the current empirical model now (whatever the ``replan`` schedule).

        (The constructor parameter ``replan`` names the schedule and is stored as given,
        scikit-learn style, so the method that forces a solve is ``replan_now``.)
        """
        start = time.perf_counter()
        if self._exact_path:
            status, iters = self._full_solve()
        elif self.n_states <= DENSE_MAX:
            status, iters = _replan(self._kappa, self._eta_safe, self.t_hat_, self.known_,
                                    self.reward_, self._term, self.term_value_, self._r_max,
                                    self._gamma, self._planner_code, self.tol,
                                    int(self.max_iter), TIE_TOL, self.Q_, self.V_,
                                    self.policy_, False)
            self.z_last_[:] = self.z_
        else:
            status, iters = self._solve_sparse()
        self._after_step(status, iters, time.perf_counter() - start, 0, 0, 0)

    def _step_sparse(self, s: int, a: int, s2: int, outcome: int) -> tuple[int, int]:
        """The same step for large n: counting compiled, planning by sparse LU."""
        code = _count_and_schedule(s, a, s2, outcome, self._kappa, self._eta, self.counts_,
                                   self.z_, self.t_hat_, self.known_,
                                   _AMBIGUITY[self.ambiguity], self.freeze_at_M,
                                   float(self._M), self._replan_code, self.z_last_)
        if code == -1 or code == -3:
            return code, 0
        if code != 1:
            return 0, 0
        return self._solve_sparse()

    def _solve_sparse(self) -> tuple[int, int]:
        self.z_last_[:] = self.z_
        plan = policy_iteration(self.structure_, gamma=self._gamma, policy0=self.policy_,
                                t=self.t_hat_, known=self.known_, r_max=self._r_max,
                                max_iter=self.max_iter)
        self.Q_[:], self.V_[:], self.policy_[:] = plan.Q, plan.V, plan.policy
        return (1 if plan.converged else -4), plan.iterations

    def _check_reward(self, reward: float) -> float:
        r = v.real("reward", reward)
        if r > self._r_max + 1e-12 * max(1.0, abs(self._r_max)):
            raise ValidationError(f"reward {r} is above r_max = {self._r_max}: Rmax's "
                                  f"optimism needs r_max to bound every reward")
        return r

    def _learn_reward(self, s: int, a: int, s2: int, r: float) -> None:
        c, c2 = int(self._kappa[s]), int(self._kappa[s2])
        if self._term[s2]:
            self.entry_sum_[c2, c, a] += r
            self.entry_n_[c2, c, a] += 1
        else:
            self.reward_sum_[c, a] += r
            self.reward_n_[c, a] += 1
            self.reward_[c, a] = self.reward_sum_[c, a] / self.reward_n_[c, a]
        step = np.where(self.reward_n_ > 0, self.reward_, 0.0)           # (k, m)
        entered = self.entry_n_.sum(axis=(1, 2)) > 0
        for ct in np.flatnonzero(entered):
            value = ((self.entry_sum_[ct] - self.entry_n_[ct] * step).sum()
                     / self.entry_n_[ct].sum())
            self.term_value_[self._kappa == ct] = value
            self.Q_[self._kappa == ct] = value

    # -- state -----------------------------------------------------------------------------
    def _array_state(self) -> dict[str, np.ndarray]:
        out = {"counts": self.counts_, "z": self.z_, "z_last": self.z_last_,
               "t_hat": self.t_hat_,
               "known": self.known_, "Q": self.Q_, "V": self.V_, "policy": self.policy_,
               "reward": self.reward_, "term_value": self.term_value_}
        if self.learn_reward:
            out.update(reward_sum=self.reward_sum_, reward_n=self.reward_n_,
                       entry_sum=self.entry_sum_, entry_n=self.entry_n_)
        if self._transfer:
            out.update(pseudo=self.pseudo_, ref=self.ref_, win=self.win_, llr=self.llr_,
                       relearned=self.relearned_)
        return out

    def _array_spec(self) -> dict[str, tuple[tuple[int | range, ...], np.dtype]]:
        spec = super()._array_spec()
        if self._transfer:
            spec["relearned"] = ((range(0, 2**62), 3), np.dtype(np.int64))
        return spec

    def _scalar_state(self) -> dict[str, Any]:
        return {"steps": self.steps_, "all_known_step": self.all_known_step_,
                "plan_calls": self.plan_calls_, "plan_certified": self.plan_certified_,
                "plan_iterations": self.plan_iterations_,
                "plan_seconds": self.plan_seconds_}

    def _set_state(self, arrays: dict[str, np.ndarray], scalars: dict[str, Any]) -> None:
        self._dirty[:] = True           # the loaded model: the next solve evaluates whole
        for key, arr in arrays.items():
            if key == "relearned":
                self.relearned_ = np.array(arr, dtype=np.int64)
                continue
            getattr(self, f"{key}_")[...] = arr
        self.steps_ = int(scalars["steps"])
        self.all_known_step_ = int(scalars["all_known_step"])
        self.plan_calls_ = int(scalars["plan_calls"])
        self.plan_certified_ = int(scalars["plan_certified"])
        self.plan_iterations_ = int(scalars["plan_iterations"])
        self.plan_seconds_ = float(scalars["plan_seconds"])

    def _check_values(self, arrays: dict[str, np.ndarray], scalars: dict[str, Any],
                      model: dict[str, Any], fail) -> None:
        """What a loaded state must satisfy (see ramrl.agents.base): counts >= 0 (whole
        numbers unless split among ambiguous outcomes), z their sum, known = z >= M,
        t_hat = counts / z in [0, 1], policy in range, no NaN or +inf values, step counters
        that fit the counts, and 0 <= z_last <= z."""
        ambiguity = model.get("ambiguity", self.ambiguity)
        integer = ambiguity != "split" or model.get("outcome_source",
                                                    self.outcome_source) == "info"
        counts, z, t_hat = arrays["counts"], arrays["z"], arrays["t_hat"]
        # A prior's pseudo-counts (w x its counts) need not be whole numbers.
        whole = "pseudo" not in arrays or not arrays["pseudo"].any()
        check_counts(fail, "counts", counts, integer and whole)
        check_counts(fail, "z", z, whole)
        check_close(fail, "z", z, counts.sum(axis=2), "the sum of counts over outcomes")
        M = float(model["M"]) if isinstance(model["M"], int | float) else float(self._M)
        if not np.array_equal(arrays["known"], z >= M):
            c, a = (int(i) for i in np.argwhere(arrays["known"] != (z >= M))[0])
            fail("known", f"[{c}, {a}] = {bool(arrays['known'][c, a])} but z[{c}, {a}] = "
                          f"{z[c, a]} and M = {model['M']}")
        check_range(fail, "t_hat", t_hat, 0.0, 1.0)
        zz = z[..., None]
        expected = np.divide(counts, zz, out=np.zeros_like(counts), where=zz > 0)
        check_close(fail, "t_hat", t_hat, expected, "counts / z")
        for key in ("Q", "V"):
            check_no_plus_inf(fail, key, arrays[key])
        check_range(fail, "policy", arrays["policy"], 0, self.n_actions - 1)
        for key in ("reward", "term_value"):
            check_no_plus_inf(fail, key, arrays[key], finite=True)
        if "reward_n" in arrays:
            check_counts(fail, "reward_n", arrays["reward_n"])
            check_counts(fail, "entry_n", arrays["entry_n"])
            check_no_plus_inf(fail, "reward_sum", arrays["reward_sum"], finite=True)
            check_no_plus_inf(fail, "entry_sum", arrays["entry_sum"], finite=True)
        steps = scalars["steps"]
        check_scalar_range(fail, "steps", steps, 0)
        per_step = counts.shape[2] if ambiguity == "count-all" else 1
        real = z.sum() - (arrays["pseudo"].sum() if "pseudo" in arrays else 0.0)
        if real > steps * per_step + 1e-6:
            fail("steps", f"= {steps}, fewer than the {real:g} samples counted in z "
                          f"(pseudo-counts of a prior excluded)")
        check_scalar_range(fail, "all_known_step", scalars["all_known_step"], -1, steps)
        # + 1: a prior's first solve happens in the constructor, before any step; each
        # detected change adds one more.
        extra = 1 + len(arrays["relearned"]) if "pseudo" in arrays else 0
        check_scalar_range(fail, "plan_calls", scalars["plan_calls"], 0, steps + extra)
        check_scalar_range(fail, "plan_iterations", scalars["plan_iterations"], 0)
        check_scalar_range(fail, "plan_seconds", scalars["plan_seconds"], 0.0)
        # z_last: the counts at the latest solve, so 0 <= z_last <= z (counts only grow).
        check_counts(fail, "z_last", arrays["z_last"], whole)
        if (arrays["z_last"] > z + 1e-9).any():
            c, a = (int(i) for i in np.argwhere(arrays["z_last"] > z + 1e-9)[0])
            fail("z_last", f"[{c}, {a}] = {arrays['z_last'][c, a]:g} is above z[{c}, {a}] = "
                           f"{z[c, a]:g} (the counts at a solve cannot exceed today's)")
        check_scalar_range(fail, "plan_certified", scalars["plan_certified"], 0, steps)
        if "pseudo" in arrays:
            for key in ("pseudo", "ref", "win"):
                check_counts(fail, key, arrays[key], integer=False)
            if (arrays["pseudo"] > counts + 1e-9).any():
                fail("pseudo", "exceeds counts (the pseudo-counts are part of counts)")
            check_no_plus_inf(fail, "llr", arrays["llr"], finite=True)
            rel = arrays["relearned"]
            if rel.size and ((rel[:, 0] < 0).any() or (rel[:, 0] > steps).any()
                             or (rel[:, 1] < 0).any() or (rel[:, 1] >= counts.shape[0]).any()
                             or (rel[:, 2] < 0).any() or (rel[:, 2] >= counts.shape[1]).any()):
                fail("relearned", "holds a (step, type, action) out of range")
