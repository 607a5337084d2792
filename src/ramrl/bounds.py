"""The paper's bounds as a tool: Theorem 1, Rmax's analogue, and the combination locks.

Leffler, Littman & Edmunds (AAAI 2007), Theorem 1: "In a RAM MDP with n states, m actions,
k types, and l outcomes, there is a value of M, roughly l / (eps^2 (1 - gamma)^4), so that
RAM-Rmax will follow a 4 eps-optimal policy from its current state on all but
O(k m l / (eps^3 (1 - gamma)^6)) timesteps (ignoring log factors), with probability at least
1 - 2 delta." Proven "using the tools of Strehl, Li & Littman (2006)" (UAI 2006; in full in
Strehl, Li & Littman, JMLR 2009, "Reinforcement Learning in Finite MDPs: PAC Analysis"). "The
analogous result for Rmax in general MDPs is a numerator of n^2 m."

Two forms are computed:

* **rough** -- the paper's expressions exactly, no constants, no logs:
  M = l / (eps^2 (1 - gamma)^4), steps = k m l / (eps^3 (1 - gamma)^6).
* **explicit** -- one derivation (our own, PAPER-NOTES.md "Theorem 1, printable"): the L1
  deviation bound for a multinomial over l outcomes (Weissman et al. 2003),
  P(||t_hat - t||_1 >= tau) <= (2^l - 2) exp(-M tau^2 / 2), with a union bound over the k m
  pairs (each failing with probability delta / (k m)), and the simulation lemma with
  tau = eps (1 - gamma)^2 / (gamma R_max), give

      M = ceil( 2 gamma^2 R_max^2 (ln(2^l - 2) + ln(k m / delta)) / (eps^2 (1 - gamma)^4) ),

  and the step bound C * k m M / (eps (1 - gamma)^2) * ln(1/delta) * ln(1/(eps (1 - gamma)))
  with an unspecified constant C; the log factors are reported separately (each taken as
  at least 1 in the product, so the bound never shrinks below its main term).

Both forms are infinite (vacuous) at gamma = 1, which the paper's experiments use; they are
also far above the M = 5 and M = 4 that the experiments chose "by informal experimentation".
Rmax is the same result on the trivial RAM (k = n types, l = n outcomes), so its numerator
is n * m * n = n^2 m.

The combination locks (section "Learning Problems and Analysis"): a learner that knows only
eta or only kappa needs Omega(m n^2) steps to reach the goal; one that knows both reaches it
in O(n m k). All functions are pure and return plain dicts.

**Extreme inputs.** Every function returns for every valid input, never raising
``ZeroDivisionError`` or ``OverflowError``: a value too large for a float (about 1.8e308,
e.g. at eps = 1e-300 or R_max = 1e300) is ``math.inf``, and ``vacuous`` is then ``True``
as at gamma = 1 (an infinite bound says nothing). In JSON (``ramrl bounds --json``) the
infinities are ``null`` beside ``"vacuous": true``. The common case is computed exactly as
the formulas are written; only where a power or quotient would leave the float range is it
taken through logarithms.
"""

from __future__ import annotations

import math
import numbers
import sys
from typing import Any

from ramrl import _validate as v
from ramrl.errors import ValidationError

__all__ = ["SOURCES", "lock_bounds", "theorem1", "theorem1_explicit", "theorem1_rough"]

#: Where the formulas come from (printed by ``ramrl bounds --help``).
SOURCES: dict[str, str] = {
    "theorem1": "Leffler, Littman & Edmunds, AAAI 2007, Theorem 1",
    "pac_tools": "Strehl, Li & Littman, UAI 2006; JMLR 2009 (PAC analysis of finite MDPs)",
    "l1_deviation": "Weissman, Ordentlich, Seroussi, Verdu & Weinberger, HP Labs 2003",
    "locks": "Leffler, Littman & Edmunds, AAAI 2007, section 'Learning Problems and "
             "Analysis' (after Koenig & Simmons, AAAI 1993)",
}


def _check(epsilon: float, gamma: float, delta: float | None = None) -> tuple[float, ...]:
    eps = v.real("epsilon", epsilon, 0.0, None, low_open=True)
    gam = v.real("gamma", gamma, 0.0, 1.0)
    if delta is None:
        return eps, gam
    dl = v.real("delta", delta, 0.0, 1.0, low_open=True)
    if dl >= 1.0:
        raise ValidationError(f"delta must be in (0, 1), got {dl}")
    return eps, gam, dl


# Where eps and R_max may be squared and multiplied in floats without leaving the normal
# float range (1 - gamma >= 2^-53, so (1 - gamma)^6 stays normal).
_NORMAL_LOW, _NORMAL_HIGH = 1e-60, 1e60


def _power_inv(base: float, power: int) -> float:
    """1 / base**power, infinite at base = 0 or where base**power underflows."""
    return _div(1.0, _pow(base, power))


def _pow(base: float, power: int) -> float:
    """base**power for base >= 0; ``inf`` where it overflows (0.0 where it underflows)."""
    try:
        return float(base) ** power
    except OverflowError:
        return math.inf


def _div(num: float, den: float) -> float:
    """num / den for num, den >= 0 (ints of any size too); ``inf`` at den = 0 or on
    overflow (an ``int / float`` quotient too large for a float raises in Python)."""
    if den == 0:
        return math.inf if num > 0 else 0.0
    try:
        return num / den
    except OverflowError:
        return math.inf


def _ln_ratio(num: float, den: float) -> float:
    """ln(num / den) for num, den > 0, also where num / den leaves the float range."""
    q = _div(num, den)
    if 0.0 < q < math.inf:
        return math.log(q)
    return math.log(num) - math.log(den)


def _ln_2l_minus_2(l: int) -> float:
    """ln(2^l - 2) without overflow (l >= 2); 2^l - 2 = 2^l (1 - 2^(1 - l))."""
    return l * math.log(2.0) + math.log1p(-(2.0 ** (1 - l)))


def theorem1_rough(k: int, m: int, l: int, epsilon: float, gamma: float) -> dict[str, Any]:
    """The paper's "roughly" forms of Theorem 1.

    Args:
        k: types. m: actions. l: outcomes. epsilon: the accuracy eps > 0. gamma: discount.

    Returns:
        ``{"M": l / (eps^2 (1-gamma)^4), "steps": k m l / (eps^3 (1-gamma)^6),
        "numerator": k m l, "vacuous": ...}`` (``inf`` at gamma = 1 or beyond the float
        range; ``vacuous`` is then ``True``).
    """
    k, m, l = (v.positive_int(name, x) for name, x in (("k", k), ("m", m), ("l", l)))
    eps, gam = _check(epsilon, gamma)
    one_minus = 1.0 - gam
    M = _div(l, _pow(eps, 2)) * _power_inv(one_minus, 4)
    steps = _div(k * m * l, _pow(eps, 3)) * _power_inv(one_minus, 6)
    return {
        "M": M,
        "steps": steps,
        "numerator": k * m * l,
        "vacuous": one_minus == 0.0 or math.isinf(M) or math.isinf(steps),
    }


def theorem1_explicit(k: int, m: int, l: int, epsilon: float, delta: float, gamma: float,
                      r_max: float = 1.0) -> dict[str, Any]:
    """The explicit derivation of Theorem 1's M and step bound (module docstring).

    Args:
        k: types. m: actions. l: outcomes. epsilon: eps > 0. delta: in (0, 1).
        gamma: discount in [0, 1]. r_max: the largest reward (R_max), > 0.

    Returns:
        A dict with ``M`` (an int, or ``inf`` at gamma = 1), ``M_terms`` (the two log terms
        ln(2^l - 2) and ln(k m / delta)), ``steps_main`` = k m M / (eps (1-gamma)^2) (to be
        multiplied by the unknown constant C), ``log_factors`` (ln(1/delta),
        ln(1/(eps (1-gamma)))), ``steps_with_logs`` = steps_main times both log factors
        (each at least 1), ``probability`` = 1 - 2 delta, ``optimality`` = 4 eps,
        ``vacuous`` (``True`` where M or a step bound is infinite: at gamma = 1, or beyond
        the float range).
    """
    k, m, l = (v.positive_int(name, x) for name, x in (("k", k), ("m", m), ("l", l)))
    eps, gam, dl = _check(epsilon, gamma, delta)
    r_max = v.real("r_max", r_max, 0.0, None, low_open=True)
    one_minus = 1.0 - gam
    ln_outcomes = _ln_2l_minus_2(l) if l >= 2 else -math.inf   # l = 1: nothing to estimate
    ln_pairs = _ln_ratio(k * m, dl)
    if l == 1:
        M: float = 1
    elif one_minus == 0.0:
        M = math.inf
    else:
        if _NORMAL_LOW < eps < _NORMAL_HIGH and _NORMAL_LOW < r_max < _NORMAL_HIGH:
            raw = 2 * gam**2 * r_max**2 * (ln_outcomes + ln_pairs) / (eps**2 * one_minus**4)
        else:
            # Squares that would leave the float range (R_max ~ 1e300, eps ~ 1e-300): the
            # same product as (gamma R_max / eps)^2, the ratio taken before it is squared.
            raw = (2 * _pow(_div(gam * r_max, eps), 2) * (ln_outcomes + ln_pairs)
                   * _power_inv(one_minus, 4))
        M = max(1, math.ceil(raw)) if math.isfinite(raw) else math.inf
    try:
        steps_main = k * m * M / eps * _power_inv(one_minus, 2)
    except (OverflowError, ZeroDivisionError):   # an int k m M beyond the float range
        steps_main = _div(float(k * m) * float(M), eps) * _power_inv(one_minus, 2)
    ln_delta = _ln_ratio(1.0, dl)
    ln_horizon = math.inf if one_minus == 0.0 else _ln_ratio(1.0, eps * one_minus) \
        if eps * one_minus > 0.0 else -(math.log(eps) + math.log(one_minus))
    with_logs = steps_main * max(1.0, ln_delta) * max(1.0, ln_horizon)
    return {
        "M": M,
        "M_terms": {"ln(2^l - 2)": ln_outcomes, "ln(k m / delta)": ln_pairs},
        "steps_main": steps_main,
        "log_factors": {"ln(1/delta)": ln_delta, "ln(1/(eps (1 - gamma)))": ln_horizon},
        "steps_with_logs": with_logs,
        "constant": "C (unspecified)",
        "probability": 1.0 - 2.0 * dl,
        "optimality": 4.0 * eps,
        "vacuous": (one_minus == 0.0 or math.isinf(M) or math.isinf(steps_main)
                    or math.isinf(with_logs)),
    }


def theorem1(n: int, m: int, k: int, l: int, epsilon: float, delta: float, gamma: float,
             r_max: float = 1.0) -> dict[str, Any]:
    """Theorem 1 for RAM-Rmax beside the same result for Rmax (k = l = n).

    Args:
        n: states. m: actions. k: types. l: outcomes. epsilon, delta, gamma, r_max: as for
            :func:`theorem1_explicit`.

    Returns:
        ``{"params": ..., "ram_rmax": {"rough": ..., "explicit": ...}, "rmax": {"rough":
        ..., "explicit": ..., "numerator": n^2 m}, "ratio_rough_steps": Rmax / RAM-Rmax,
        "vacuous": any bound infinite (gamma == 1, or beyond the float range), "sources":
        SOURCES}``.

    Examples:
        >>> out = theorem1(69, 4, 16, 5, epsilon=0.1, delta=0.05, gamma=0.9)
        >>> out["ram_rmax"]["rough"]["numerator"], out["rmax"]["numerator"]
        (320, 19044)
    """
    n = v.positive_int("n", n)
    ram = {"rough": theorem1_rough(k, m, l, epsilon, gamma),
           "explicit": theorem1_explicit(k, m, l, epsilon, delta, gamma, r_max)}
    flat: dict[str, Any] = {"rough": theorem1_rough(n, m, n, epsilon, gamma),
                            "explicit": theorem1_explicit(n, m, n, epsilon, delta, gamma, r_max),
                            "numerator": n * n * int(m)}
    a, b = flat["rough"]["steps"], ram["rough"]["steps"]
    # The same denominators: the ratio of the numerators wherever a quotient of the steps
    # would leave the normal float range (inf, 0 or subnormal).
    normal = all(sys.float_info.min <= x < math.inf for x in (a, b))
    ratio = a / b if normal else flat["numerator"] / ram["rough"]["numerator"]
    return {
        "params": {"n": n, "m": int(m), "k": int(k), "l": int(l), "epsilon": float(epsilon),
                   "delta": float(delta), "gamma": float(gamma), "r_max": float(r_max)},
        "ram_rmax": ram,
        "rmax": flat,
        "ratio_rough_steps": ratio,
        "vacuous": any(bool(side[form]["vacuous"]) for side in (ram, flat)
                       for form in ("rough", "explicit")),
        "sources": dict(SOURCES),
    }


def lock_bounds(n: int, m: int, k: int = 3) -> dict[str, Any]:
    """The combination-lock bounds on the steps to first reach the goal.

    Args:
        n: states. m: actions. k: types (3 in the paper's locks).

    Returns:
        ``lower_one_known`` = m n^2 (the order of the paper's Omega(m n^2) for eta-only and
        kappa-only learners), ``upper_both_known`` = n m k (the order of O(n m k)), and
        ``explorer_worst_case`` = (k_live m + 1)(n - 1) with k_live = k - 1 non-goal types:
        the explorer's walks are at most n - 1 steps long and it needs at most one per
        unseen pair plus one to the goal. Only orders are claimed by the paper; the last
        entry is the constant our tests check (it is at most n m k for every n, m >= 1).
    """
    for name, x in (("n", n), ("m", m), ("k", k)):
        if isinstance(x, bool) or not isinstance(x, numbers.Integral) or x < 1:
            raise ValidationError(f"{name} must be an integer >= 1, got {x!r}")
    n, m, k = int(n), int(m), int(k)
    return {
        "lower_one_known": m * n * n,
        "upper_both_known": n * m * k,
        "explorer_worst_case": (max(k - 1, 1) * m + 1) * (n - 1),
        "source": SOURCES["locks"],
    }
