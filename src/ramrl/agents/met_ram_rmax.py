"""MetRAMRmax: RAM-Rmax that learns the type function from candidate features.

The paper's future work ("learning state types from perceptual experience", Leffler,
Littman & Edmunds, AAAI 2007, Conclusion), done the way its authors did next: Diuk, Li &
Leffler, "The Adaptive k-Meteorologists Problem and Its Application to Structure Learning
and Feature Selection in Reinforcement Learning" (ICML 2009). The learner is given eta,
r(s, a), the terminal states and an (n, F) integer array of candidate features of each
state, **not** kappa. Each *hypothesis* (a "meteorologist") is a feature subset S with
|S| <= D; it defines the type function

    kappa_S(s) = (the eta signature of s, the values of s's features in S),

where the eta signature is the set of outcomes o with eta(s, o) = -1 (on grid worlds: the
wall pattern, which eta reveals with zero samples). Every hypothesis keeps its own outcome
counts t_S(kappa_S(s), a, o). The listing (Algorithm 1 of the paper, with the
meteorologists' changes marked *), and where each line lives here::

    1-2   t_S(c, a, o) <- 0 for every hypothesis S *      __init__ (counts_: (H, K, m, l))
    3-4   Q(s, a) <- r_max                                __init__ (Q_)
    7     s' <- TakeAction(argmax_a Q(s_cur, a))          act (ties: the agent's RNG, as
                                                          RAM-Rmax)
    *     test the survivors' predictions of s'           _observe -> _test (below)
    8-10  t_S(kappa_S(s), a, o) += 1 for every S and     _observe (split among several
          the o with eta(s, o) = s'                        matching outcomes, like RAM-Rmax)
    11-17 plan on the RAM whose kappa joins the           _rebuild (the join), _refresh
          survivors' partitions (and the reward and       (t and known of one action),
          terminal classes); t from the finest            ramrl.planning's compiled solver
          survivor's counts; (s, a) known iff *every*      (ram_solve_dense / value
          survivor has >= M samples of (kappa_S(s), a)    iteration, as RAM-Rmax)
          and their predictions agree within epsilon *

**Outcome groups** (``outcome_groups``; default: every outcome its own group). The
agreement rule and the elimination test below compare the hypotheses' predictions of a
*coarser statistic* of the outcome, its group g(o) (an (l,) int map onto 0..G-1 fixed
before any sample): p_S(g) = sum_{o in g} p_S(o). The model the planner uses keeps the
fine outcomes (t from the finest survivor's counts). Why: the test's forecaster pays a
regret of about (G - 1)/2 ln z nats per context, and an L1 agreement within epsilon over
G cells needs about G / epsilon^2 samples, so with many outcomes (the robot's 58) neither
the test nor the agreement can conclude at the sample sizes M gives; a statistic that
carries the difference between the types in a few groups can (the robot study's
:func:`ramrl.studies.learned_types.robot_outcome_groups`, 3 groups by how much of a
nominal step the motion completes). The guarantee below holds for any fixed grouping; the
grouping only decides what the test can see: types that differ only *within* groups are
indistinguishable to it (documented, and tested).

**Knownness** (the meteorologists' KWIK rule). (s, a) is known iff every surviving
hypothesis S has z_S(kappa_S(s), a) >= M and the survivors' grouped estimates agree:
sum_g (max_S p_S(g) - min_S p_S(g)) <= epsilon, a bound on every pairwise L1 distance
(so it is slightly stricter than "pairwise L1 <= epsilon"). Unknown pairs are valued r_max
(line 14). With one hypothesis the rule is RAM-Rmax's z >= M, and MetRAMRmax chooses
exactly RAM-Rmax's actions (a test checks this).

**Elimination** (an anytime-valid likelihood-ratio test, in the outcome groups). Before
counting a sample (s, a, s'), every hypothesis j with z_j(kappa_j(s), a) >= M *predicts*:
its plain grouped estimate p_j, and its forecast q_j(s') = sum of q_j(g) over the groups
g holding an outcome o with eta(s, o) = s', with q_j the Krichevsky-Trofimov estimate
(t_j(g) + 1/2) / (z_j + G_s / 2) over the G_s groups possible at s (never 0). For each
ordered pair (i, j) of predicting hypotheses whose estimates disagree,
||p_i - p_j||_1 > epsilon, the sample is *selected* for (i, j); once (i, j) have disagreed
on a sample of i's context (kappa_i(s), a), every later sample of that context at which
both predict is selected too (``armed_``: the selection stays a function of the past, so
the guarantee is unchanged, and i's maximised likelihood below can no longer fit only the
subset of its context where they disagree). Then

    Lambda[i, j] = sum over the samples selected for (i, j) of ln q_j(s')
                   - ln max_theta L_i(theta; those samples),

where the second term is the log of the largest likelihood that any model of i's form
(one outcome distribution per (kappa_i type, action)) gives to the selected samples,
sum_ctx sum_o c ln(c / z) over their counts ``sel_counts_[i, j]``. Hypothesis i is
eliminated as soon as Lambda[i, j] >= beta for a surviving j (or the challenger, below):

    beta = ln(N_pairs / delta),   N_pairs = H (H - 1 + [challenger]).

*Derivation.* Let i be correct (its partition is at least as fine as the true kappa) and
p* the true model. (1) For any forecaster q_j computed from the past and any selection
rule fixed before s' is seen (both hold: the selection uses only counts and the past's
disagreements), the product of
q_j(s') / p*(s') over the selected samples is a non-negative martingale with mean 1, so by
Ville's inequality P(sup_t sum ln q_j - ln p* >= beta') <= exp(-beta') at all times at
once (no union over time). (2) p* is one of i's models, so p*(selected samples) <=
max_theta L_i(theta; selected samples). Hence Lambda[i, j] >= beta' implies the event in
(1), and a union bound over the N_pairs ordered pairs gives probability <= delta that a
correct hypothesis is ever eliminated. Nothing here assumes that i's own estimates are
accurate (the maximised likelihood upper-bounds the truth's), so the bound holds for every
M; with outcomes split among several matching ones (``eta(s, o1) = eta(s, o2)``) the
fractional counts make it approximate. It deviates from Diuk, Li & Leffler's test (squared
loss of the two predictions on the disagreeing samples) in using the likelihood, which gives
this clean anytime guarantee; the "compare only where they disagree by more than epsilon"
selection is theirs. The measured false-elimination rate is in the tests and in
docs/learned-types.md.

*How many samples.* A wrong i pools contexts with different outcome distributions; on its
selected samples ln q_j approaches the true log-likelihood while i's best pooled model
falls short of it by the KL divergence per sample. In a deterministic world where i pools
two equally visited contexts, each selected sample adds about ln 2, so elimination takes
about beta / ln 2 selected samples (beta = ln(2 / 0.05) = 3.7 for two hypotheses without
challenger: 6 samples; tested).

**When the truth is not among the hypotheses** (D too small, the relevant feature
missing), every hypothesis pools states with different dynamics, and the survivors may
agree with each other on a wrong model. The *challenger* (``challenger=True``, default) is
the per-state model (Rmax's: kappa(s) = s, always correct): it takes part in the
elimination test as a j (it is never eliminated and never needed for knownness), so a
hypothesis whose pooled prediction is worse than the per-state estimates, by the same
margin beta, is eliminated. When no hypothesis survives the learner *falls back* to the
per-state model (known iff the state's own count reaches M: Rmax's exploration) and says
so in ``fallback_`` / ``fallback_step_``; it never keeps planning with a refuted pooled
model. Pairs where survivors keep disagreeing simply stay unknown (valued r_max).

**Starting from a prior** (``prior=``, issue 14 item 2; :mod:`ramrl.agents.type_model`):
a :class:`~ramrl.agents.type_model.TypeModel` keyed by type names, and
``prior_type_names`` (n,), each state's name in the prior's vocabulary (``from_ram`` /
``from_env`` take the RAM's, e.g. ``"NE/ice"``, when a prior is given). The prior applies
to a hypothesis' type c iff every non-terminal state of c has one and the same name X:
then c starts from the prior's counts of X (matched by action and outcome name, as
RAM-Rmax: :meth:`TypeModel.counts_by_name`) times ``prior_weight`` w (``pseudo_``, added to
``counts_``). So the true {surface} partition (whose types are exactly the named ones) and
its refinements start from the prior everywhere, and a hypothesis that pools
differently named states starts empty where it pools them. Knownness is unchanged (every
survivor needs z >= M, so a covered pair is known from step 1 iff every survivor has
w z_prior >= M there and they agree): a prior makes the learner faster, never less
careful; with {surface} the only hypothesis it is RAM-Rmax from the same prior (tested).
The names are side information about the target, so they seed counts only; the test's
guarantee holds with them (a forecaster may use any prior). Change detection (RAM-Rmax's
``detect_changes``) is not offered here.

**Compiled.** The test, the count update and the refresh of one action's join classes
are numba kernels (:func:`_met_test`, :func:`_met_count`, :func:`_met_refresh`); the
grouped counts are derived state (``_gcounts``, the counts themselves without groups).

Diagnostics: ``hypotheses_`` (feature-index tuples) and :meth:`hypothesis_names`,
``eliminated_step_`` (H,) (the step each was eliminated, -1 if alive), ``survivors_``,
:meth:`survivors_at`, ``best_hypothesis_`` (the survivor with the least evidence against
it, ties to fewer features), ``fallback_``, ``disagreements_`` and ``llr_``.

Choices left open by the scheme, as parameters: ``epsilon`` (agreement, L1), ``delta``
(confidence of the test), ``M``, ``D``, ``V`` (values a feature may take), ``hypotheses``
(an explicit list instead of all subsets with |S| <= D), ``challenger`` and
``outcome_groups``.
"""

from __future__ import annotations

import itertools
import math
import numbers
import os
import time
from collections.abc import Sequence
from typing import Any, ClassVar, Literal

import numba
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
from ramrl.agents.ram_rmax import greedy_action
from ramrl.agents.type_model import TypeModel, as_type_model
from ramrl.errors import ShapeError, StateError, ValidationError
from ramrl.planning.kernels import ram_backup, ram_solve_dense, ram_value_iteration
from ramrl.planning.solvers import DENSE_MAX, TIE_TOL, policy_iteration
from ramrl.ram import RAM

__all__ = ["MetRAMRmax", "parse_hypotheses"]

_PLANNERS = ("policy-iteration", "value-iteration")


def parse_hypotheses(spec: str | Sequence[Sequence[int | str]] | None,
                     names: Sequence[str], D: int) -> list[tuple[int, ...]]:
    """The hypotheses as sorted feature-index tuples.

    Args:
        spec: ``None`` (every subset with |S| <= D, by size, then lexicographically), a
            sequence of subsets (feature indices or names), or the canonical string form
            ``"-;0;1;0+1"`` (``-`` the empty set; what ``get_params`` returns).
        names: the F feature names.
        D: the largest subset size when ``spec`` is ``None``.

    Raises:
        ValidationError: no hypotheses, an unknown feature, or a duplicate.
    """
    F = len(names)
    if spec is None:
        return [S for d in range(D + 1) for S in itertools.combinations(range(F), d)]
    if isinstance(spec, str):
        spec = [[] if part.strip() in ("-", "") else part.split("+")
                for part in spec.split(";")] if spec.strip() else []
    out: list[tuple[int, ...]] = []
    for k, S in enumerate(spec):
        if isinstance(S, str | int | np.integer):
            S = [S]
        idx = []
        for f in S:
            if isinstance(f, str) and f.strip().lstrip("-").isdigit():
                f = int(f)
            if isinstance(f, str):
                if f not in names:
                    raise ValidationError(f"hypotheses[{k}]: unknown feature {f!r}; expected "
                                          f"one of {list(names)}")
                idx.append(list(names).index(f))
            elif isinstance(f, numbers.Integral) and not isinstance(f, bool) and 0 <= f < F:
                idx.append(int(f))
            else:
                raise ValidationError(f"hypotheses[{k}]: {f!r} is not a feature index in "
                                      f"[0, {F}) or a feature name")
        key = tuple(sorted(set(idx)))
        if key in out:
            raise ValidationError(f"hypotheses[{k}] = {key} is given twice")
        out.append(key)
    if not out:
        raise ValidationError("hypotheses is empty: a type learner needs at least one "
                              "hypothesis (a feature subset)")
    return out


def _canonical(hyps: list[tuple[int, ...]]) -> str:
    return ";".join("+".join(map(str, S)) if S else "-" for S in hyps)


def _group_matrix(groups: np.ndarray, G: int) -> np.ndarray:
    """(l, G) 0/1: outcome o belongs to test group groups[o]."""
    out = np.zeros((groups.size, G))
    out[np.arange(groups.size), groups] = 1.0
    return out


@numba.njit(cache=True)
def _xlogx1(x):
    """x ln x with 0 ln 0 = 0."""
    return x * math.log(x) if x > 0.0 else 0.0


@numba.njit(cache=True)
def _met_test(s, a, match_g, add_g, alive, challenger, kappa_h, gcounts, z, state_gcounts,
              state_z, possible_g, M, epsilon, sel_counts, sel_z, armed, log_forecast,
              log_max_lik, disagreements, beta, eliminated_step, step):
    """The elimination test of the module docstring on one sample, in the outcome groups
    (compiled; the loop over ordered pairs of predicting hypotheses). Returns True if a
    hypothesis was eliminated."""
    H = kappa_h.shape[0]
    G = match_g.size
    na = alive.size
    nc = na + (1 if challenger else 0)
    P = np.empty((nc, G))
    lq = np.empty(nc)
    who = np.empty(nc, dtype=np.int64)
    n_poss = 0.0
    for g in range(G):
        n_poss += possible_g[s, g]
    npred = 0
    for e in range(nc):
        if e < na:
            h = alive[e]
            c = kappa_h[h, s]
            zz = z[h, c, a]
        else:
            h = H
            c = 0
            zz = state_z[s, a]
        if zz < M:
            continue
        qsum = 0.0
        for g in range(G):
            cg = gcounts[h, c, a, g] if e < na else state_gcounts[s, a, g]
            P[npred, g] = cg / zz
            if match_g[g] > 0.0:
                qsum += (cg + 0.5 * possible_g[s, g]) / (zz + 0.5 * n_poss)
        lq[npred] = math.log(qsum)
        who[npred] = h
        npred += 1
    if npred < 2:
        return False
    selected = False
    for x in range(npred):
        i = who[x]
        if i == H:                     # the challenger is never the tested i
            continue
        ctx = kappa_h[i, s]
        for y in range(npred):
            if x == y:
                continue
            j = who[y]
            if not armed[i, j, ctx, a]:
                d = 0.0
                for g in range(G):
                    d += abs(P[x, g] - P[y, g])
                if d <= epsilon:
                    continue
                armed[i, j, ctx, a] = True
            gain = 0.0
            for g in range(G):
                if add_g[g] > 0.0:
                    c0 = sel_counts[i, j, ctx, a, g]
                    gain += _xlogx1(c0 + add_g[g]) - _xlogx1(c0)
                    sel_counts[i, j, ctx, a, g] = c0 + add_g[g]
            z0 = sel_z[i, j, ctx, a]
            gain -= _xlogx1(z0 + 1.0) - _xlogx1(z0)
            sel_z[i, j, ctx, a] = z0 + 1.0
            log_max_lik[i, j] += gain
            log_forecast[i, j] += lq[y]
            disagreements[i, j] += 1.0
            selected = True
    if not selected:
        return False
    out = False
    for x in range(na):
        i = alive[x]
        for y in range(nc):
            j = alive[y] if y < na else H
            if log_forecast[i, j] - log_max_lik[i, j] >= beta:
                eliminated_step[i] = step
                out = True
                break
    return out


@numba.njit(cache=True)
def _met_count(s, a, add, add_g, kappa_h, counts, z, gcounts, state_counts, state_z,
               state_gcounts, grouped):
    """Lines 8-10 for every hypothesis and the per-state model (compiled)."""
    H = kappa_h.shape[0]
    for h in range(H):
        c = kappa_h[h, s]
        for o in range(add.size):
            counts[h, c, a, o] += add[o]
        z[h, c, a] += 1.0
        if grouped:
            for g in range(add_g.size):
                gcounts[h, c, a, g] += add_g[g]
    for o in range(add.size):
        state_counts[s, a, o] += add[o]
    state_z[s, a] += 1.0
    if grouped:
        for g in range(add_g.size):
            state_gcounts[s, a, g] += add_g[g]


@numba.njit(cache=True)
def _met_refresh(a, rep, alive, finest, kappa_h, counts, z, gcounts, state_counts, state_z,
                 M, epsilon, term_join, t_join, known_join, only):
    """t and known of action a for the join classes (lines 13-14 with the * rule),
    compiled. ``only``: rewrite t only for the classes whose finest-survivor type is
    ``only`` (in fallback: the class of state ``only``); -1: every class. Returns
    (knownness changed, a touched class is or was known)."""
    K = rep.size
    na = alive.size
    G = gcounts.shape[3]
    l = counts.shape[3]
    pmax = np.empty(G)
    pmin = np.empty(G)
    changed = False
    touched_known = False
    for r in range(K):
        s = rep[r]
        if finest < 0:
            zz = state_z[s, a]
            known = zz >= M
            touched = only < 0 or s == only
            if touched and zz > 0.0:
                for o in range(l):
                    t_join[r, a, o] = state_counts[s, a, o] / zz
        else:
            known = True
            for x in range(na):
                h = alive[x]
                if z[h, kappa_h[h, s], a] < M:
                    known = False
                    break
            if known and na > 1:
                for g in range(G):
                    pmax[g] = -1.0
                    pmin[g] = 2.0
                for x in range(na):
                    h = alive[x]
                    c = kappa_h[h, s]
                    zz = z[h, c, a]
                    for g in range(G):
                        p = gcounts[h, c, a, g] / zz
                        if p > pmax[g]:
                            pmax[g] = p
                        if p < pmin[g]:
                            pmin[g] = p
                spread = 0.0
                for g in range(G):
                    spread += pmax[g] - pmin[g]
                known = spread <= epsilon
            cf = kappa_h[finest, s]
            touched = only < 0 or cf == only
            zf = z[finest, cf, a]
            if touched and zf > 0.0:
                for o in range(l):
                    t_join[r, a, o] = counts[finest, cf, a, o] / zf
        known = known and not term_join[r]
        old = known_join[r, a]
        if known != old:
            changed = True
            known_join[r, a] = known
        if touched and (known or old):
            touched_known = True
    return changed, touched_known


class MetRAMRmax(AgentBase):
    """RAM-Rmax with the type function learned from candidate features (module docstring).

    Args:
        eta: (n, l) int, the next state of each outcome, -1 where it cannot occur.
        reward: (n, m) float, r(s, a); for terminal states, reward[s, 0] is the value of
            entering s (the ramrl convention, :mod:`ramrl.ram`).
        terminal: (n,) bool, the terminal states.
        features: (n, F) non-negative int, the candidate features; each takes < V values.
        feature_names: F names (default ``f0``, ``f1``, ...).
        r_max: the largest reward (the optimistic value of unknown pairs).
        M: samples every survivor needs of (kappa_S(s), a) before (s, a) can be known.
        D: the largest feature subset of a hypothesis (0 <= D <= F).
        V: the most values a feature may take (default 4).
        epsilon: agreement threshold, L1 (default 0.2).
        delta: confidence of the elimination test (default 0.05).
        hypotheses: explicit feature subsets instead of all with |S| <= D (indices or
            names; see :func:`parse_hypotheses`).
        challenger: use the per-state model as a challenger in the test (default True).
        outcome_groups: (l,) int, the test group of each outcome (values 0..G-1, each
            used); default None, one group per outcome.
        gamma: discount in [0, 1] (default 1).
        seed: seed or ``numpy.random.Generator`` for tie-breaking.
        planner: "policy-iteration" or "value-iteration" (default: as RAM-Rmax).
        tol, max_iter: planner tolerance and iteration cap.
        prior: a :class:`~ramrl.agents.type_model.TypeModel`, the path of its file, or
            None (module docstring, "Starting from a prior").
        prior_weight: w > 0: the prior's counts times w are the pseudo-counts.
        prior_type_names: (n,) str, each state's type name in the prior's vocabulary
            (needed with a prior; ``from_ram`` takes the RAM's).
        action_names, outcome_names: this agent's names, to match a prior by name.

    Attributes (learned state):
        counts_: (H, K, m, l) outcome counts of each hypothesis' types; z_ (H, K, m).
        state_counts_, state_z_: (n, m, l) and (n, m), the per-state (challenger) counts.
        sel_counts_, sel_z_: (H, H + 1, K, m, G) and (H, H + 1, K, m), the grouped counts
            of the samples selected for each pair (i, j), in i's types (column H: the
            challenger); armed_ (H, H + 1, K, m) bool: (i, j) have disagreed in that
            context (every later sample there is selected).
        pseudo_: (H, K, m, l) the prior's pseudo-counts (None without a prior).
        log_forecast_, log_max_lik_: (H, H + 1), the two terms of Lambda (``llr_``).
        disagreements_: (H, H + 1) the number of samples selected for each pair.
        eliminated_step_: (H,) int, the step at which each hypothesis was eliminated (-1
            alive).
        Q_, V_, policy_: the current plan. kappa_join_, t_join_, known_join_: its RAM.

    Raises:
        ValidationError / ShapeError: bad arrays or parameters (features of the wrong
            shape, non-integer, negative or with more than V values; D > F; no hypotheses).
    """

    _model_params: ClassVar[tuple[str, ...]] = (
        "eta", "reward", "terminal", "features", "r_max", "M", "D", "V", "epsilon", "delta",
        "hypotheses", "challenger", "gamma", "outcome_groups")
    # prior, prior_weight and prior_type_names only set the initial learned state (the
    # pseudo-counts, which the checkpoint's counts carry), so they are run parameters.
    _run_params: ClassVar[tuple[str, ...]] = ("feature_names", "seed", "planner", "tol",
                                              "max_iter", "prior", "prior_weight",
                                              "prior_type_names", "action_names",
                                              "outcome_names")

    # Attribute types (assigned in _setup and _rebuild).
    n_states: int
    n_actions: int
    n_outcomes: int
    n_hypotheses: int
    steps_: int
    fallback_step_: int
    plan_calls_: int
    plan_iterations_: int
    _planner_code: int
    _finest: int
    plan_seconds_: float
    beta_: float
    _r_max: float
    _epsilon: float
    _delta: float
    _gamma: float
    counts_: np.ndarray
    z_: np.ndarray
    state_counts_: np.ndarray
    state_z_: np.ndarray
    sel_counts_: np.ndarray
    sel_z_: np.ndarray
    armed_: np.ndarray
    pseudo_: np.ndarray | None
    n_groups_: int
    _groups: np.ndarray
    _grouped: bool
    _group_matrix: np.ndarray
    _possible_g: np.ndarray
    _gcounts: np.ndarray
    _state_gcounts: np.ndarray
    log_forecast_: np.ndarray
    log_max_lik_: np.ndarray
    disagreements_: np.ndarray
    eliminated_step_: np.ndarray
    Q_: np.ndarray
    V_: np.ndarray
    policy_: np.ndarray
    n_types_: np.ndarray
    kappa_join_: np.ndarray
    t_join_: np.ndarray
    known_join_: np.ndarray
    reward_join_: np.ndarray
    _eta: np.ndarray
    _eta_safe: np.ndarray
    _possible: np.ndarray
    _term: np.ndarray
    _term_value: np.ndarray
    _reward: np.ndarray
    _kappa_h: np.ndarray
    _reward_class: np.ndarray
    _rep: np.ndarray
    _alive: np.ndarray
    _terminal_join: np.ndarray
    _M: int
    _V: int
    hypotheses_: list[tuple[int, ...]]
    feature_names_: tuple[str, ...]
    _structure: RAM | None

    def __init__(self, eta, reward, terminal, features, *,
                 feature_names: Sequence[str] | str | None = None, r_max: float, M: int = 5,
                 D: int = 1, V: int = 4, epsilon: float = 0.2, delta: float = 0.05,
                 hypotheses: str | Sequence[Sequence[int | str]] | None = None,
                 challenger: bool = True, gamma: float = 1.0,
                 outcome_groups: Sequence[int] | np.ndarray | None = None,
                 seed: int | np.random.Generator | None = None,
                 planner: Literal["policy-iteration", "value-iteration"] | None = None,
                 tol: float = 1e-10, max_iter: int = 100_000,
                 prior: TypeModel | str | os.PathLike | None = None,
                 prior_weight: float = 1.0,
                 prior_type_names: Sequence[str] | None = None,
                 action_names: Sequence[str] | None = None,
                 outcome_names: Sequence[str] | None = None) -> None:
        self.eta, self.reward, self.terminal, self.features = eta, reward, terminal, features
        self.feature_names = feature_names
        self.r_max, self.M, self.D, self.V = r_max, M, D, V
        self.epsilon, self.delta, self.hypotheses = epsilon, delta, hypotheses
        self.challenger, self.gamma, self.seed = challenger, gamma, seed
        self.planner, self.tol, self.max_iter = planner, tol, max_iter
        self.outcome_groups = outcome_groups
        self.prior, self.prior_weight, self.prior_type_names = (prior, prior_weight,
                                                                prior_type_names)
        self.action_names, self.outcome_names = action_names, outcome_names
        self._setup()

    @classmethod
    def from_ram(cls, ram: RAM, features: Any = None, feature_names: Any = None,
                 **kwargs: Any) -> MetRAMRmax:
        """Build from a RAM's eta, per-state rewards and terminal states -- *not* its kappa
        -- and the candidate features (required)."""
        if features is None:
            raise ValidationError("MetRAMRmax needs features= (an (n, F) int array); "
                                  "ramrl.envs.get_features(env) returns an env's")
        if kwargs.get("prior") is not None and kwargs.get("prior_type_names") is None:
            if ram.type_names is None:
                raise ValidationError("a prior is matched by type names: give "
                                      "prior_type_names= (one per state) or a RAM with "
                                      "type_names")
            kwargs["prior_type_names"] = [ram.type_names[c] for c in ram.kappa]
        if kwargs.get("prior") is not None:
            for field in ("action_names", "outcome_names"):
                kwargs.setdefault(field, getattr(ram, field))
        return cls(ram.eta, ram.reward[ram.kappa], ram.terminal_states, features,
                   feature_names=feature_names, **kwargs)

    @classmethod
    def from_env(cls, env: Any, **kwargs: Any) -> MetRAMRmax:
        """Build from an environment's RAM (eta, rewards, terminal) and its features."""
        from ramrl.envs.wrappers import get_features, get_ram

        feats, names = get_features(env)
        return cls.from_ram(get_ram(env), feats, names, **kwargs)

    def get_params(self) -> dict[str, Any]:
        """As :meth:`AgentBase.get_params`, with ``feature_names`` joined by ``|`` (so that
        checkpoints store it as JSON; ``hypotheses`` is kept in its canonical string form,
        see :func:`parse_hypotheses`)."""
        params = super().get_params()
        params["feature_names"] = "|".join(self.feature_names_)
        return params

    def _meta_params(self) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, Any]]:
        scalar, arrays, run = super()._meta_params()
        prior = self.prior
        # A TypeModel object is not a file: saved as None (the counts hold its effect).
        run["prior"] = os.fspath(prior) if isinstance(prior, str | os.PathLike) else None
        return scalar, arrays, run

    # -- setup -----------------------------------------------------------------------------
    def _setup(self) -> None:
        self._r_max = v.real("r_max", self.r_max)
        self._M = v.positive_int("M", self.M)
        self._V = v.positive_int("V", self.V)
        self._epsilon = v.real("epsilon", self.epsilon, 0.0, 2.0)
        self._delta = v.real("delta", self.delta, 0.0, 1.0, low_open=True)
        if self._delta >= 1.0:
            raise ValidationError(f"delta must be in (0, 1), got {self._delta}")
        self._gamma = v.real("gamma", self.gamma, 0.0, 1.0)
        v.real("tol", self.tol, 0.0, None, low_open=True)
        v.positive_int("max_iter", self.max_iter)
        if not isinstance(self.challenger, bool | np.bool_):
            raise ValidationError(f"challenger must be a bool, got {self.challenger!r}")
        if self.planner is not None and self.planner not in _PLANNERS:
            raise ValidationError(f"planner must be one of {_PLANNERS}, got {self.planner!r}")
        eta = v.int_array("eta", self.eta, (None, None), low=0, allow=-1)
        n, l = eta.shape
        if n == 0 or l == 0:
            raise ShapeError(f"eta must be (n, l) with n, l >= 1, got {eta.shape}")
        if eta.max() >= n:
            raise ValidationError(f"eta has a next state {int(eta.max())} >= n = {n}")
        reward = v.float_array("reward", self.reward, (n, None))
        m = reward.shape[1]
        term = v.bool_array("terminal", self.terminal, (n,))
        if term.all():
            raise ValidationError("every state is terminal: nothing to learn")
        feats = np.asarray(self.features)
        if feats.ndim != 2 or feats.shape[0] != n:
            raise ShapeError(f"features must be an (n, F) = ({n}, F) array (one row per "
                             f"state), got shape {feats.shape}")
        if feats.dtype.kind not in "iu":
            raise ValidationError(f"features must hold integers (feature values), got dtype "
                                  f"{feats.dtype}")
        feats = feats.astype(np.int64)
        F = feats.shape[1]
        if F and feats.min() < 0:
            s, f = (int(i) for i in np.argwhere(feats < 0)[0])
            raise ValidationError(f"features must be non-negative, got features[{s}, {f}] = "
                                  f"{int(feats[s, f])}")
        if isinstance(self.feature_names, str):
            names = tuple(self.feature_names.split("|")) if self.feature_names else ()
        elif self.feature_names is None:
            names = tuple(f"f{i}" for i in range(F))
        else:
            names = tuple(str(x) for x in self.feature_names)
        if len(names) != F:
            raise ShapeError(f"feature_names must have {F} names (one per column of "
                             f"features), got {len(names)}")
        for f in range(F):
            values = np.unique(feats[:, f])
            if values.size > self._V or (values.size and values.max() >= self._V):
                raise ValidationError(
                    f"feature {names[f]!r} takes {values.size} values up to "
                    f"{int(values.max())}; at most V = {self._V} values 0..{self._V - 1} "
                    f"are allowed (raise V, or re-code the feature)")
        if (isinstance(self.D, bool) or not isinstance(self.D, numbers.Integral)
                or self.D < 0):
            raise ValidationError(f"D must be an integer >= 0, got {self.D!r}")
        if self.D > F:
            raise ValidationError(f"D = {self.D} is larger than the number of features F = "
                                  f"{F}: a hypothesis has at most F features")
        self.feature_names_ = names
        self.hypotheses_ = parse_hypotheses(self.hypotheses, names, int(self.D))
        if self.hypotheses is not None:
            # Kept in the canonical string form, which checkpoints store and compare.
            self.hypotheses = _canonical(self.hypotheses_)
        H = len(self.hypotheses_)
        self.n_states, self.n_actions, self.n_outcomes = n, m, l
        self.n_hypotheses = H
        self._eta = eta
        self._eta_safe = np.where(eta < 0, np.arange(n)[:, None], eta)
        self._possible = eta >= 0
        self._term = term
        self._term_value = np.where(term, reward[:, 0], 0.0)
        self._reward = reward
        live = ~term
        if (reward[live] > self._r_max).any():
            raise ValidationError(f"reward has entries above r_max = {self._r_max}")
        # kappa_S for every hypothesis: unique rows of (eta signature, features in S).
        sig = np.unique(self._possible, axis=0, return_inverse=True)[1].reshape(-1)
        kappa_h = np.empty((H, n), dtype=np.int64)
        for h, S in enumerate(self.hypotheses_):
            rows = np.column_stack([sig, feats[:, list(S)]]) if S else sig[:, None]
            kappa_h[h] = np.unique(rows, axis=0, return_inverse=True)[1].reshape(-1)
        self._kappa_h = kappa_h
        self.n_types_ = kappa_h.max(axis=1) + 1                         # (H,)
        K = int(self.n_types_.max())
        # Reward / terminal classes that every join keeps apart.
        self._reward_class = np.unique(np.column_stack([reward, term]), axis=0,
                                       return_inverse=True)[1].reshape(-1)
        n_pairs = H * (H - 1 + (1 if self.challenger else 0))
        self.beta_ = math.log(max(n_pairs, 1) / self._delta)
        if self.planner is None:
            ssp = self._gamma < 1.0 or bool((reward[live] < 0).all())
            self._planner_code = 0 if ssp else 1
        else:
            self._planner_code = _PLANNERS.index(self.planner)
            if (self._planner_code == 0 and self._gamma == 1.0
                    and not (reward[live] < 0).all()):
                raise ValidationError("planner='policy-iteration' at gamma = 1 needs every "
                                      "non-terminal reward to be negative; use "
                                      "planner='value-iteration'")
        groups = self._setup_groups(l)
        G = int(groups.max()) + 1
        self.n_groups_ = G
        self._groups = groups
        self._grouped = self.outcome_groups is not None
        gm = _group_matrix(groups, G)
        self._group_matrix = gm
        self._possible_g = (self._possible.astype(np.float64) @ gm > 0).astype(np.float64)
        self.rng_ = v.generator("seed", self.seed)
        self.counts_ = np.zeros((H, K, m, l))
        self.z_ = np.zeros((H, K, m))
        self.state_counts_ = np.zeros((n, m, l))
        self.state_z_ = np.zeros((n, m))
        self._sync_groups()
        self.sel_counts_ = np.zeros((H, H + 1, K, m, G))
        self.sel_z_ = np.zeros((H, H + 1, K, m))
        self.armed_ = np.zeros((H, H + 1, K, m), dtype=np.bool_)
        self.log_forecast_ = np.zeros((H, H + 1))
        self.log_max_lik_ = np.zeros((H, H + 1))
        self.disagreements_ = np.zeros((H, H + 1))
        self.eliminated_step_ = np.full(H, -1, dtype=np.int64)
        self.Q_ = np.full((n, m), self._r_max)                           # line 4
        self.Q_[term] = self._term_value[term, None]
        self.V_ = self.Q_.max(axis=1)
        self.policy_ = np.zeros(n, dtype=np.int64)
        self.steps_ = 0
        self.fallback_step_ = -1
        self.plan_calls_ = 0
        self.plan_iterations_ = 0
        self.plan_seconds_ = 0.0
        self._episode_open = False
        self.pseudo_ = self._setup_prior(eta, reward, term, m, l)
        if self.pseudo_ is not None:
            self.counts_ += self.pseudo_
            self.z_[...] = self.counts_.sum(axis=3)
            self._sync_groups()
        self._rebuild()
        if self.pseudo_ is not None and self.known_join_.any():
            self._replan(False, 0.0)

    def _setup_groups(self, l: int) -> np.ndarray:
        """The (l,) test group of each outcome: ``outcome_groups`` (values 0..G-1, each
        used), or one group per outcome."""
        if self.outcome_groups is None:
            return np.arange(l, dtype=np.int64)
        g = v.int_array("outcome_groups", self.outcome_groups, (l,), low=0)
        used = np.unique(g)
        if used.size != int(g.max()) + 1:
            missing = sorted(set(range(int(g.max()) + 1)) - set(used.tolist()))
            raise ValidationError(f"outcome_groups must use every group 0..{int(g.max())}; "
                                  f"group {missing[0]} has no outcome")
        return g.astype(np.int64)

    def _sync_groups(self) -> None:
        """The grouped counts (derived state): the same arrays as the outcome counts when
        every outcome is its own group."""
        if not self._grouped:
            self._gcounts, self._state_gcounts = self.counts_, self.state_counts_
        else:
            self._gcounts = self.counts_ @ self._group_matrix
            self._state_gcounts = self.state_counts_ @ self._group_matrix

    def _setup_prior(self, eta: np.ndarray, reward: np.ndarray, term: np.ndarray, m: int,
                     l: int) -> np.ndarray | None:
        """The prior's pseudo-counts (H, K, m, l), or None (module docstring, "Prior")."""
        prior = as_type_model(self.prior)
        if prior is None:
            return None
        w = v.real("prior_weight", self.prior_weight, 0.0, None, low_open=True)
        n = eta.shape[0]
        names = self.prior_type_names
        if names is None or isinstance(names, str) or len(names) != n:
            got = ("None" if names is None else repr(names) if isinstance(names, str)
                   else f"{type(names).__name__} of length {len(names)}")
            raise ValidationError(f"prior_type_names must give the prior's type name of each "
                                  f"of the {n} states, got {got}")
        for field, size in (("action_names", m), ("outcome_names", l)):
            got = getattr(self, field)
            if got is None or len(got) != size:
                raise ValidationError(f"{field} must name the {size} {field.split('_')[0]}s "
                                      f"to match a prior by name, got {got!r}")
        vocab, per_state = np.unique(np.asarray([str(x) for x in names], dtype=object),
                                     return_inverse=True)
        live = ~term
        action_names = tuple(self.action_names or ())
        outcome_names = tuple(self.outcome_names or ())
        prior_counts, _ = prior.counts_by_name(
            tuple(vocab.tolist()), action_names, outcome_names,
            live=np.isin(np.arange(vocab.size), per_state[live]))
        H, K = self._kappa_h.shape[0], self.counts_.shape[1]
        pseudo = np.zeros((H, K, m, l))
        for h in range(H):
            kh = self._kappa_h[h, live]
            names_h = per_state[live]
            lo = np.full(K, vocab.size)
            hi = np.full(K, -1)
            np.minimum.at(lo, kh, names_h)
            np.maximum.at(hi, kh, names_h)
            one = (lo == hi) & (hi >= 0)          # every live state of the type: one name
            pseudo[h, one] = prior_counts[hi[one]]
        return pseudo * w

    # -- the model the planner sees --------------------------------------------------------
    def _rebuild(self) -> None:
        """The join of the survivors' partitions with the reward and terminal classes, and
        its t and known for every action."""
        alive = np.flatnonzero(self.eliminated_step_ < 0)
        self._alive = alive
        if alive.size:
            rows = np.column_stack([self._kappa_h[alive].T, self._reward_class])
            _, rep, kj = np.unique(rows, axis=0, return_index=True, return_inverse=True)
            # The finest survivor (most types; ties: the first) supplies t.
            self._finest = int(alive[np.argmax(self.n_types_[alive])])
        else:
            kj, rep = np.arange(self.n_states), np.arange(self.n_states)
            self._finest = -1
        order = np.argsort(rep, kind="stable")      # classes numbered by first state
        relabel = np.empty_like(order)
        relabel[order] = np.arange(order.size)
        self.kappa_join_ = relabel[np.asarray(kj).reshape(-1)]
        self._rep = np.asarray(rep)[order]
        K = self._rep.size
        self.reward_join_ = self._reward[self._rep]
        self.t_join_ = np.zeros((K, self.n_actions, self.n_outcomes))
        self.known_join_ = np.zeros((K, self.n_actions), dtype=np.bool_)
        self._terminal_join = self._term[self._rep]
        for a in range(self.n_actions):
            self._refresh(a)
        self._structure = None

    def _refresh(self, a: int, only: int = -1) -> tuple[bool, bool]:
        """t and known of action a for every join class (lines 13-14 with the * rule; the
        agreement is measured in the outcome groups). ``only``: see :func:`_met_refresh`."""
        return _met_refresh(a, self._rep, self._alive, self._finest, self._kappa_h,
                            self.counts_, self.z_, self._gcounts, self.state_counts_,
                            self.state_z_, float(self._M), self._epsilon,
                            self._terminal_join, self.t_join_, self.known_join_, only)

    # -- diagnostics -----------------------------------------------------------------------
    @property
    def llr_(self) -> np.ndarray:
        """(H, H + 1): the test statistics Lambda[i, j] (column H: the challenger)."""
        return self.log_forecast_ - self.log_max_lik_

    @property
    def survivors_(self) -> np.ndarray:
        """(H,) bool: the hypotheses not eliminated."""
        return self.eliminated_step_ < 0

    @property
    def fallback_(self) -> bool:
        """True when every hypothesis is eliminated: the learner uses the per-state model."""
        return not bool(self.survivors_.any())

    def survivors_at(self, step: int) -> int:
        """How many hypotheses survived the first ``step`` steps."""
        e = self.eliminated_step_
        return int(((e < 0) | (e > step)).sum())

    @property
    def best_hypothesis_(self) -> int:
        """The surviving hypothesis with the least evidence against it (the smallest
        max_j Lambda[i, j] over the alive j and the challenger; ties: fewer features, then
        the first), or -1 in fallback."""
        alive = np.flatnonzero(self.survivors_)
        if not alive.size:
            return -1
        cols = np.append(alive, self.n_hypotheses) if self.challenger else alive
        worst = self.llr_[np.ix_(alive, cols)].max(axis=1)
        sizes = np.array([len(self.hypotheses_[h]) for h in alive])
        return int(alive[np.lexsort((alive, sizes, worst))[0]])

    def hypothesis_names(self, h: int) -> tuple[str, ...]:
        """The feature names of hypothesis ``h`` (``()`` for the walls-only hypothesis)."""
        return tuple(self.feature_names_[f] for f in self.hypotheses_[h])

    @property
    def known_pairs_(self) -> int:
        """Known (state, action) pairs of non-terminal states."""
        return int((self.known_join_[self.kappa_join_] & ~self._term[:, None]).sum())

    @property
    def pairs_(self) -> int:
        """Non-terminal (state, action) pairs."""
        return int((~self._term).sum() * self.n_actions)

    # -- protocol --------------------------------------------------------------------------
    def _begin(self, obs: int) -> None:
        v.index("obs", obs, self.n_states, error=ValidationError)

    def _act(self, obs: int) -> int:
        s = v.index("obs", obs, self.n_states, error=ValidationError)
        return int(greedy_action(self.Q_, s, self.rng_, TIE_TOL))

    def _matching_outcomes(self, s: int, a: int, s2: int, info: dict | None) -> np.ndarray:
        """(l,) bool: the outcomes o with eta(s, o) = s' (footnote 2: observable outcomes);
        a sample is split evenly among them. A subclass may read them elsewhere (the robot
        study counts the outcome the robot measured)."""
        match = self._eta[s] == s2
        if not match.any():
            raise ValidationError(f"transition {s} -> {s2} under action {a} matches no outcome "
                                  f"of eta[{s}] = {self._eta[s].tolist()}: the given eta is "
                                  f"wrong for this environment")
        return match

    def _observe(self, obs: int, action: int, reward: float, next_obs: int,
                 terminated: bool, truncated: bool, info: dict | None) -> None:
        s = v.index("obs", obs, self.n_states, error=ValidationError)
        a = v.index("action", action, self.n_actions)
        s2 = v.index("next_obs", next_obs, self.n_states, error=ValidationError)
        r = v.real("reward", reward)
        if r > self._r_max + 1e-12 * max(1.0, abs(self._r_max)):
            raise ValidationError(f"reward {r} is above r_max = {self._r_max}: Rmax's "
                                  f"optimism needs r_max to bound every reward")
        if self._term[s]:
            raise StateError(f"observe() from terminal state {s}: the episode had ended")
        match = self._matching_outcomes(s, a, s2, info)
        journal = self._journal(s, a)
        try:
            self._update(s, a, match)
        except BaseException:
            self._undo(journal)
            raise

    def _snapshot(self) -> tuple:
        """observe's snapshot (:meth:`AgentBase._snapshot`): the attribute dict and the RNG
        state only. :meth:`_observe` itself journals the array entries one sample can change
        and puts them back if the update fails (:meth:`_journal`); copying every array per
        step, the base class's way, costs far more than the step on the robot's 16,001
        states (its per-state counts alone are 22 MB)."""
        return dict(self.__dict__), {}, self.rng_.bit_generator.state

    def _journal(self, s: int, a: int) -> list[tuple[np.ndarray, Any, np.ndarray]]:
        """(array, index, copy) of every entry a sample of (s, a) can change in place; the
        arrays a rebuild replaces are new objects, which the attribute dict restores."""
        H = self.n_hypotheses
        hs = np.arange(H)
        types = self._kappa_h[:, s]
        pair = (hs[:, None], np.arange(H + 1)[None, :], types[:, None], a)
        if self._finest < 0:
            rows = np.flatnonzero(self._rep == s)
        else:
            rows = np.flatnonzero(self._kappa_h[self._finest, self._rep]
                                  == self._kappa_h[self._finest, s])
        index: list[tuple[np.ndarray, Any]] = [
            (self.counts_, (hs, types, a)), (self.z_, (hs, types, a)),
            (self.state_counts_, (s, a)), (self.state_z_, (s, a)),
            (self.sel_counts_, pair), (self.sel_z_, pair), (self.armed_, pair),
            (self.log_forecast_, ...), (self.log_max_lik_, ...), (self.disagreements_, ...),
            (self.eliminated_step_, ...), (self.known_join_, (slice(None), a)),
            (self.t_join_, (rows, a)), (self.Q_, ...), (self.V_, ...), (self.policy_, ...)]
        if self._grouped:
            index += [(self._gcounts, (hs, types, a)), (self._state_gcounts, (s, a))]
        return [(arr, idx, np.array(arr[idx], copy=True)) for arr, idx in index]

    @staticmethod
    def _undo(journal: list[tuple[np.ndarray, Any, np.ndarray]]) -> None:
        for arr, idx, old in journal:
            arr[idx] = old

    def _update(self, s: int, a: int, match: np.ndarray) -> None:
        """The test, lines 8-10 and the replan for one validated sample."""
        self.steps_ += 1
        start = time.perf_counter()
        add = match / match.sum()
        add_g = add @ self._group_matrix if self._grouped else add
        eliminated = self._test(s, a, add_g)
        _met_count(s, a, add, add_g, self._kappa_h, self.counts_, self.z_, self._gcounts,
                   self.state_counts_, self.state_z_, self._state_gcounts, self._grouped)
        if eliminated:
            if self.fallback_ and self.fallback_step_ < 0:
                self.fallback_step_ = self.steps_
            self._rebuild()
            replan, proper = True, False
        else:
            only = s if self._finest < 0 else int(self._kappa_h[self._finest, s])
            changed, touched_known = self._refresh(a, only)
            replan, proper = changed or touched_known, not changed
        if replan:
            self._replan(proper, time.perf_counter() - start)

    def _test(self, s: int, a: int, add_g: np.ndarray) -> bool:
        """The elimination test of the module docstring on sample (s, a, s'), in the outcome
        groups (``add_g``: the sample's share of each group); True if a hypothesis was
        eliminated."""
        return bool(_met_test(s, a, (add_g > 0).astype(np.float64), add_g, self._alive,
                              bool(self.challenger), self._kappa_h, self._gcounts, self.z_,
                              self._state_gcounts, self.state_z_, self._possible_g,
                              float(self._M), self._epsilon, self.sel_counts_, self.sel_z_,
                              self.armed_, self.log_forecast_, self.log_max_lik_,
                              self.disagreements_, self.beta_, self.eliminated_step_,
                              self.steps_))

    def _replan(self, still_proper: bool, seconds: float) -> None:
        """Lines 11-17 on the join RAM, with ramrl.planning's solvers (as RAM-Rmax)."""
        t0 = time.perf_counter()
        if still_proper and np.isneginf(self.V_).any():
            still_proper = False
        if self.n_states <= DENSE_MAX:
            if self._planner_code == 0:
                iters, ok = ram_solve_dense(
                    self.policy_, self.kappa_join_, self._eta_safe, self.t_join_,
                    self.reward_join_, self._term, self._term_value, self._gamma,
                    self.known_join_, self._r_max, TIE_TOL, self.Q_, self.V_, still_proper,
                    self.tol, int(self.max_iter))
            else:
                iters, delta = ram_value_iteration(
                    self.V_, self.kappa_join_, self._eta_safe, self.t_join_,
                    self.reward_join_, self._term, self._term_value, self._gamma,
                    self.known_join_, self._r_max, self.tol, int(self.max_iter), True)
                ok = delta <= self.tol
                ram_backup(self.V_, self.kappa_join_, self._eta_safe, self.t_join_,
                           self.reward_join_, self._term, self._term_value, self._gamma,
                           self.known_join_, self._r_max, self.Q_)
        else:
            if self._structure is None:
                self._structure = RAM(self.kappa_join_, None, self._eta, self.reward_join_,
                                      self._terminal_join)
            plan = policy_iteration(self._structure, gamma=self._gamma,
                                    policy0=self.policy_, t=self.t_join_,
                                    known=self.known_join_, r_max=self._r_max,
                                    max_iter=self.max_iter)
            self.Q_[:], self.V_[:], self.policy_[:] = plan.Q, plan.V, plan.policy
            iters, ok = plan.iterations, plan.converged
        if not ok:
            raise ValidationError("the planner did not converge; raise max_iter or tol")
        self.plan_calls_ += 1
        self.plan_iterations_ += int(iters)
        self.plan_seconds_ += seconds + time.perf_counter() - t0

    # -- state -----------------------------------------------------------------------------
    def _array_state(self) -> dict[str, np.ndarray]:
        return {"counts": self.counts_, "z": self.z_, "state_counts": self.state_counts_,
                "state_z": self.state_z_, "sel_counts": self.sel_counts_,
                "sel_z": self.sel_z_, "armed": self.armed_, "log_forecast": self.log_forecast_,
                "log_max_lik": self.log_max_lik_, "disagreements": self.disagreements_,
                "eliminated_step": self.eliminated_step_, "Q": self.Q_, "V": self.V_,
                "policy": self.policy_}

    def _scalar_state(self) -> dict[str, Any]:
        return {"steps": self.steps_, "fallback_step": self.fallback_step_,
                "plan_calls": self.plan_calls_, "plan_iterations": self.plan_iterations_,
                "plan_seconds": self.plan_seconds_}

    def _set_state(self, arrays: dict[str, np.ndarray], scalars: dict[str, Any]) -> None:
        for key, arr in arrays.items():
            getattr(self, f"{key}_")[...] = arr
        self.steps_ = int(scalars["steps"])
        self.fallback_step_ = int(scalars["fallback_step"])
        self.plan_calls_ = int(scalars["plan_calls"])
        self.plan_iterations_ = int(scalars["plan_iterations"])
        self.plan_seconds_ = float(scalars["plan_seconds"])
        self._sync_groups()
        self._rebuild()

    def _check_values(self, arrays: dict[str, np.ndarray], scalars: dict[str, Any],
                      model: dict[str, Any], fail) -> None:
        """Counts >= 0 summing to z (per hypothesis and per state), finite test statistics,
        elimination steps and counters that fit the step count, policy in range."""
        check_counts(fail, "counts", arrays["counts"], False)
        check_counts(fail, "z", arrays["z"])
        check_close(fail, "z", arrays["z"], arrays["counts"].sum(axis=3),
                    "the sum of counts over outcomes")
        check_counts(fail, "state_counts", arrays["state_counts"], False)
        check_counts(fail, "state_z", arrays["state_z"])
        check_close(fail, "state_z", arrays["state_z"], arrays["state_counts"].sum(axis=2),
                    "the sum of state_counts over outcomes")
        check_counts(fail, "sel_counts", arrays["sel_counts"], False)
        check_counts(fail, "sel_z", arrays["sel_z"])
        check_close(fail, "sel_z", arrays["sel_z"], arrays["sel_counts"].sum(axis=4),
                    "the sum of sel_counts over outcomes")
        check_no_plus_inf(fail, "log_forecast", arrays["log_forecast"], finite=True)
        check_no_plus_inf(fail, "log_max_lik", arrays["log_max_lik"], finite=True)
        check_range(fail, "log_forecast", arrays["log_forecast"], -np.inf, 0.0)
        check_range(fail, "log_max_lik", arrays["log_max_lik"], -np.inf, 1e-9)
        check_counts(fail, "disagreements", arrays["disagreements"])
        check_close(fail, "disagreements", arrays["disagreements"],
                    arrays["sel_z"].sum(axis=(2, 3)), "the number of selected samples")
        steps = scalars["steps"]
        check_scalar_range(fail, "steps", steps, 0)
        check_range(fail, "eliminated_step", arrays["eliminated_step"], -1, steps)
        if arrays["state_z"].sum() > steps + 1e-6:
            fail("steps", f"= {steps}, fewer than the {arrays['state_z'].sum():g} samples "
                          f"counted in state_z")
        for key in ("Q", "V"):
            check_no_plus_inf(fail, key, arrays[key])
        check_range(fail, "policy", arrays["policy"], 0, self.n_actions - 1)
        check_scalar_range(fail, "fallback_step", scalars["fallback_step"], -1, steps)
        # + 1: a prior's first solve happens in the constructor, before any step.
        check_scalar_range(fail, "plan_calls", scalars["plan_calls"], 0, steps + 1)
        check_scalar_range(fail, "plan_iterations", scalars["plan_iterations"], 0)
        check_scalar_range(fail, "plan_seconds", scalars["plan_seconds"], 0.0)
