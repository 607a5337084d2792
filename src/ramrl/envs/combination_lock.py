"""RAM combination locks: the paper's learning problems (Figure 2) as Gymnasium envs.

Leffler, Littman & Edmunds (AAAI 2007), section "Learning Problems and Analysis", after
Koenig & Simmons (1993). A lock has n states and m actions: s_0 is the start, s_{n-1} the
goal, s_1 .. s_{n-2} a chain. There are k = 3 types and l = 3 outcomes:

* types ``W = 0`` (white), ``B = 1`` (black), ``G = 2`` (the gray goal, terminal);
* outcomes ``F = 0`` (forward), ``E = 1`` (to the goal end), ``R = 2`` (reset to s_0).

The three constructions (``variant``), read off the paper:

``"eta-known"`` (the learner is given eta, not kappa)
    kappa(s_{i*}) = W, kappa(s_{n-1}) = G, kappa(s_i) = B for every other i < n - 1 (the
    paper writes "for all 0 <= i < n, i != i*"; the goal is gray, so it is excluded).
    t(B, a_0) = F, t(B, a_j) = R for j > 0; t(W, a_0) = F, t(W, a_{j*}) = E, t(W, a_j) = R
    otherwise. eta(s, E) = s_{n-1} and eta(s, R) = s_0 for every s; eta(s_i, F) = s_{i+1}
    for i < n - 2 and eta(s_{n-2}, F) = s_{n-2} (a self-transition).

``"kappa-known"`` (the learner is given kappa, not eta)
    "Roughly half" the states white: here s_i is W for even i and B for odd i < n - 1 (the
    colours are irrelevant to the dynamics, so a fixed pattern loses nothing). For both
    colours t(., a_0) = F, t(., a_{j*}) = E and t(., a_j) = R otherwise. eta(s, R) = s_0,
    eta(s_i, F) as above, eta(s_{i*}, E) = s_{n-1} and eta(s_i, E) = s_0 for every other i;
    the paper leaves eta(s_0, E) open unless i* = 0, and s_0 is taken (PAPER-NOTES.md).

``"both-known"``
    The ``"kappa-known"`` dynamics; the learner is given kappa and eta (see
    :func:`knowledge`).

The adversary's choice (i*, j*), with 0 <= i* <= n - 2 and 1 <= j* <= m - 1, is drawn once,
at construction, from ``seed`` (or given as ``i_star`` / ``j_star``) and is then fixed for
the life of the env instance: ``reset(seed=...)`` seeds only ``np_random`` (which the
deterministic dynamics never use). A uniformly random (i*, j*) is the right adversary for an
experiment: by Yao's principle a learner's *expected* steps against it lower-bound its
worst case, and the paper's counting argument gives Omega(m n^2) for that expectation too.

Rewards: every step pays ``step_reward`` (default -1, the paper's "uniform step costs", Koenig
& Simmons' action-penalty representation); entering the goal also pays ``goal_reward``
(default 0) and ends the episode (the terminal convention of :mod:`ramrl.ram`).
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any, Literal, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ramrl import _validate as v
from ramrl.errors import StateError, ValidationError
from ramrl.ram import RAM, to_mdp

if TYPE_CHECKING:
    from ramrl.mdp import MDP

__all__ = [
    "OUTCOME_NAMES",
    "TYPE_NAMES",
    "VARIANTS",
    "CombinationLockEnv",
    "LockKnowledge",
    "knowledge",
    "lock_ram",
]

#: The three constructions.
VARIANTS: tuple[Variant, ...] = ("eta-known", "kappa-known", "both-known")
#: Type names, indices 0..2.
TYPE_NAMES: tuple[str, ...] = ("W", "B", "G")
#: Outcome names, indices 0..2.
OUTCOME_NAMES: tuple[str, ...] = ("F", "E", "R")
W, B, G = 0, 1, 2
F, E, R = 0, 1, 2

Variant = Literal["eta-known", "kappa-known", "both-known"]


def _check_variant(variant: object) -> Variant:
    if variant not in VARIANTS:
        raise ValidationError(f"variant must be one of {list(VARIANTS)}, got {variant!r}")
    # cast: variant is one of VARIANTS, the values of Variant.
    return cast(Variant, str(variant))


def lock_ram(n: int, m: int, variant: Variant, i_star: int, j_star: int, *,
             step_reward: float = -1.0, goal_reward: float = 0.0) -> RAM:
    """The RAM of one combination lock (the constructions of the module docstring).

    Args:
        n: states (>= 3: a start, at least one chain state, the goal).
        m: actions (>= 2: a_0 and at least one candidate a_{j*}).
        variant: ``"eta-known"``, ``"kappa-known"`` or ``"both-known"``.
        i_star: the special state, 0 <= i* <= n - 2.
        j_star: the goal action, 1 <= j* <= m - 1.
        step_reward: r(c, a) of the white and black types.
        goal_reward: the goal's value (``reward[G, 0]``), paid on entering it.

    Returns:
        A :class:`ramrl.RAM` with k = 3 types (W, B, G) and l = 3 outcomes (F, E, R).

    Raises:
        ValidationError: a parameter out of range.
    """
    variant = _check_variant(variant)
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 3:
        raise ValidationError(f"n must be an integer >= 3 (start, chain, goal), got {n!r}")
    if isinstance(m, bool) or not isinstance(m, numbers.Integral) or m < 2:
        raise ValidationError(f"m must be an integer >= 2 (a_0 and a goal action), got {m!r}")
    n, m = int(n), int(m)
    i_star = v.index("i_star", i_star, n - 1, error=ValidationError)
    j_star = v.index("j_star", j_star, m, error=ValidationError)
    if j_star == 0:
        raise ValidationError("j_star must be in [1, m): a_0 is the forward action, got 0")
    step_reward = v.real("step_reward", step_reward)
    goal_reward = v.real("goal_reward", goal_reward)
    goal = n - 1
    idx = np.arange(n)

    kappa = np.empty(n, dtype=np.int64)
    if variant == "eta-known":
        kappa[:] = B
        kappa[i_star] = W
    else:
        kappa[:] = np.where(idx % 2 == 0, W, B)
    kappa[goal] = G

    t = np.zeros((3, m, 3))
    t[:, :, R] = 1.0                       # every action resets ...
    t[:, 0, :] = [1.0, 0.0, 0.0]           # ... except a_0, which moves forward
    goal_types = (W,) if variant == "eta-known" else (W, B)
    for c in goal_types:
        t[c, j_star, :] = [0.0, 1.0, 0.0]  # a_{j*} gives E
    t[G] = 0.0
    t[G, :, F] = 1.0                       # unused: the goal is terminal

    eta = np.empty((n, 3), dtype=np.int64)
    eta[:, F] = np.minimum(idx + 1, n - 2)  # F at s_{n-2} is a self-transition
    eta[:, R] = 0
    if variant == "eta-known":
        eta[:, E] = goal
    else:
        eta[:, E] = 0
        eta[i_star, E] = goal
    eta[goal] = goal

    reward = np.full((3, m), step_reward)
    reward[G] = goal_reward
    terminal = np.array([False, False, True])
    actions = tuple(f"a{j}" for j in range(m))
    return RAM(kappa, t, eta, reward, terminal, action_names=actions, type_names=TYPE_NAMES,
               outcome_names=OUTCOME_NAMES)


def _draw_secret(n: int, m: int, seed: int | np.random.SeedSequence | None
                 ) -> tuple[int, int]:
    rng = np.random.default_rng(seed)
    return int(rng.integers(0, n - 1)), int(rng.integers(1, m))


class CombinationLockEnv(gym.Env[int, int]):
    """A RAM combination lock (Figure 2) that exposes its RAM.

    Observations are state indices (``Discrete(n)``), actions ``Discrete(m)``. Dynamics are
    deterministic: the step from s under a goes to eta(s, o) with o = the single outcome of
    t(kappa(s), a). ``info`` of ``step`` holds ``outcome`` (the realised o, an int) and
    ``outcome_name``; it does *not* hold the type of the state, because in the
    ``"eta-known"`` problem kappa is what the learner must not be told. Reaching the goal
    ends the episode (``terminated``); there is no time limit.

    Args:
        n: states (>= 3).
        m: actions (>= 2).
        variant: ``"eta-known"``, ``"kappa-known"`` or ``"both-known"`` (module docstring).
        seed: the construction seed from which (i*, j*) are drawn once, at construction
            (default 0, so that ``gymnasium.make`` gives the same lock every time). An int
            or a :class:`numpy.random.SeedSequence`.
        i_star, j_star: give the adversary's choice instead of drawing it (either or both).
        step_reward: reward of every step (default -1.0, the paper's uniform step cost).
        goal_reward: value of the goal, paid on entering it (default 0.0).
        render_mode: ``None`` or ``"ansi"`` (one line: the colours, ``@`` at the agent).

    Attributes:
        ram: the :class:`ramrl.RAM`. mdp: ``ramrl.to_mdp(ram)``. i_star, j_star: the secret.
        start_state: 0. goal_state: n - 1. state: the current state (``None`` before reset).

    Raises:
        ValidationError: a bad parameter.

    Examples:
        >>> env = CombinationLockEnv(n=5, m=3, variant="eta-known", i_star=2, j_star=1)
        >>> obs, info = env.reset(seed=0)
        >>> [env.step(a)[0] for a in (0, 0, 1)]
        [1, 2, 4]
    """

    metadata = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(self, n: int = 16, m: int = 4, variant: Variant = "both-known", *,
                 seed: int | np.random.SeedSequence | None = 0, i_star: int | None = None,
                 j_star: int | None = None, step_reward: float = -1.0,
                 goal_reward: float = 0.0, render_mode: str | None = None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValidationError(f"render_mode must be None or one of "
                                  f"{self.metadata['render_modes']}, got {render_mode!r}")
        self.variant = _check_variant(variant)
        if seed is not None and not isinstance(seed, np.random.SeedSequence):
            seed = v.index("seed", seed, 2**63, error=ValidationError)
        # Validate n, m through lock_ram with a placeholder secret first.
        lock_ram(n, m, self.variant, 0, 1)
        drawn_i, drawn_j = _draw_secret(int(n), int(m), seed)
        self.n, self.m = int(n), int(m)
        self.construction_seed = seed
        self.i_star = drawn_i if i_star is None else v.index("i_star", i_star, self.n - 1,
                                                              error=ValidationError)
        self.j_star = drawn_j if j_star is None else v.index("j_star", j_star, self.m,
                                                              error=ValidationError)
        self.ram: RAM = lock_ram(self.n, self.m, self.variant, self.i_star, self.j_star,
                                 step_reward=step_reward, goal_reward=goal_reward)
        self.step_reward, self.goal_reward = float(step_reward), float(goal_reward)
        self.render_mode = render_mode
        # The ignores: Discrete is typed Space[np.int64], the observations and actions of
        # gym.Env[int, int] are Python ints (which Discrete contains).
        self.observation_space = spaces.Discrete(self.n)  # type: ignore[assignment]  # int obs
        self.action_space = spaces.Discrete(self.m)  # type: ignore[assignment]  # int actions
        self.start_state, self.goal_state = 0, self.n - 1
        self.state: int | None = None
        # Deterministic tables for the step: outcome of (s, a) and its next state.
        t = cast(np.ndarray, self.ram.t)  # cast: lock_ram always builds t
        self._outcome = np.argmax(t[self.ram.kappa], axis=-1)                # (n, m)
        self._next = self.ram.eta[np.arange(self.n)[:, None], self._outcome]  # (n, m)
        self._terminal = self.ram.terminal_states

    @cached_property
    def mdp(self) -> MDP:
        """The flat model ``ramrl.to_mdp(self.ram)`` (built on first use)."""
        return to_mdp(self.ram)

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[int, dict[str, Any]]:
        """Start an episode in s_0 (or in the non-terminal ``options["state"]``).

        ``seed`` seeds ``np_random`` only; the lock itself was fixed at construction.

        Raises:
            InvalidActionError: ``options["state"]`` is not a state index.
            ValidationError: an unknown option, or a terminal start state.
        """
        super().reset(seed=seed)
        state = v.reset_state(options, self.start_state, self._terminal)
        self.state = state
        return int(state), {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        """Take one deterministic step.

        Raises:
            StateError: before ``reset`` or after the goal was reached.
            InvalidActionError: ``action`` is not an integer in [0, m) (bools, floats,
                strings and ``None`` are rejected; numpy integers are accepted).
        """
        if self.state is None:
            raise StateError("step() called before reset(); call env.reset() first")
        a = v.index("action", action, self.m)
        s = self.state
        if self._terminal[s]:
            raise StateError(f"the episode ended in the goal state {s}; call env.reset() "
                             f"first")
        o = int(self._outcome[s, a])
        s2 = int(self._next[s, a])
        self.state = s2
        terminated = bool(self._terminal[s2])
        reward = self.step_reward + (self.goal_reward if terminated else 0.0)
        return s2, float(reward), terminated, False, {"outcome": o,
                                                      "outcome_name": OUTCOME_NAMES[o]}

    def render(self) -> str | None:
        """One text line for ``"ansi"`` (W / B / G per state, ``@`` at the agent)."""
        if self.render_mode != "ansi":
            return None
        cells = [TYPE_NAMES[c] for c in self.ram.kappa]
        if self.state is not None:
            cells[self.state] = "@"
        return " ".join(cells) + "\n"


@dataclass(frozen=True, eq=False)
class LockKnowledge:
    """What a learner is given about a lock (the paper's "background knowledge").

    Every learner is given the reward function (the paper "focuses on learning transition
    functions") and which state is the goal; the variants differ in kappa and eta.

    Attributes:
        variant: the knowledge setting.
        n_states, n_actions, n_types, n_outcomes: n, m, k, l.
        kappa: (n,) int type function, or ``None`` when it is not given.
        eta: (n, l) int next-state function, or ``None`` when it is not given.
        type_reward: (k, m) r(c, a) (for learners that know kappa).
        type_terminal: (k,) bool, terminal types.
        reward: (n, m) R(s, a) = r(kappa(s), a), for learners that do not know kappa.
        terminal: (n,) bool, the terminal states.
        r_max: an upper bound of every reward and of Q* (the optimistic value of unknown
            pairs): max(0, step_reward + goal_reward), valid since step rewards are <= 0.
    """

    variant: str
    n_states: int
    n_actions: int
    n_types: int
    n_outcomes: int
    kappa: np.ndarray | None
    eta: np.ndarray | None
    type_reward: np.ndarray
    type_terminal: np.ndarray
    reward: np.ndarray
    terminal: np.ndarray
    r_max: float


def knowledge(env: gym.Env, variant: Variant | None = None) -> LockKnowledge:
    """What a learner in a knowledge setting is given about a lock (or any RAM env).

    Args:
        env: a :class:`CombinationLockEnv` (possibly wrapped), or any env whose unwrapped
            object has ``.ram``.
        variant: the knowledge setting; default the env's own ``variant`` (``"both-known"``
            for an env without one). ``"eta-known"`` gives eta but not kappa,
            ``"kappa-known"`` kappa but not eta, ``"both-known"`` both.

    Returns:
        A :class:`LockKnowledge`.

    Raises:
        ValidationError: the env exposes no RAM, or a bad variant.
    """
    base = env.unwrapped
    ram = getattr(base, "ram", None)
    if not isinstance(ram, RAM):
        raise ValidationError(f"env must expose its RAM as env.unwrapped.ram, got "
                              f"{type(base).__name__}")
    variant = _check_variant(getattr(base, "variant", "both-known") if variant is None
                             else variant)
    gives_kappa = variant in ("kappa-known", "both-known")
    gives_eta = variant in ("eta-known", "both-known")
    live = ~ram.terminal
    top_step = float(ram.reward[live].max()) if live.any() else 0.0
    top_goal = float(ram.reward[ram.terminal, 0].max()) if ram.terminal.any() else 0.0
    r_max = max(0.0, top_step + top_goal, top_step)

    def frozen(arr: np.ndarray) -> np.ndarray:
        out = np.array(arr, copy=True)
        out.setflags(write=False)
        return out

    return LockKnowledge(
        variant=variant, n_states=ram.n_states, n_actions=ram.n_actions,
        n_types=ram.n_types, n_outcomes=ram.n_outcomes,
        kappa=frozen(ram.kappa) if gives_kappa else None,
        eta=frozen(ram.eta) if gives_eta else None,
        type_reward=frozen(ram.reward), type_terminal=frozen(ram.terminal),
        reward=frozen(ram.reward[ram.kappa]), terminal=frozen(ram.terminal_states),
        r_max=r_max)
