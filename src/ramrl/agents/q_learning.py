"""Q-learning (Watkins 1989), the paper's model-free baseline.

Section "Grid-World Experiment": epsilon = 0 and alpha = 0.1, gamma = 1. The paper does not
give the initial values; with epsilon = 0 they are the only source of exploration besides
ties, so ``q0`` is an explicit parameter. The default q0 = 0 with a negative step reward is
Koenig & Simmons' (1993) "action-penalty" representation: every tried action looks worse
than an untried one, so the agent keeps exploring.

Update (Sutton & Barto 1998, eq. 6.8)::

    Q(s, a) <- Q(s, a) + alpha * (r + gamma * max_a' Q(s', a') - Q(s, a))

with max_a' Q(s', a') taken as 0 when s' is terminal (``terminated``); a truncated step
bootstraps as usual.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numba
import numpy as np

from ramrl import _validate as v
from ramrl.agents.base import AgentBase, check_no_plus_inf, check_scalar_range
from ramrl.agents.ram_rmax import greedy_action
from ramrl.errors import ValidationError
from ramrl.planning import TIE_TOL

__all__ = ["QLearning"]


@numba.njit(cache=True)
def q_act(Q, s, rng, epsilon, tie_tol):
    """Epsilon-greedy: a uniform action with probability epsilon, else greedy (seeded ties).

    With epsilon = 0 no number is drawn for the exploration coin.
    """
    if epsilon > 0.0 and rng.random() < epsilon:
        return int(rng.random() * Q.shape[1])
    return greedy_action(Q, s, rng, tie_tol)


@numba.njit(cache=True)
def q_update(Q, s, a, r, s2, terminated, alpha, gamma):
    """The Q-learning update of one transition (module docstring)."""
    target = r
    if not terminated:
        best = Q[s2, 0]
        for b in range(1, Q.shape[1]):
            if Q[s2, b] > best:
                best = Q[s2, b]
        target += gamma * best
    Q[s, a] += alpha * (target - Q[s, a])


class QLearning(AgentBase):
    """Tabular epsilon-greedy Q-learning.

    Args:
        n_states: n; observations are state indices in [0, n).
        n_actions: m.
        alpha: learning rate in (0, 1] (the paper: 0.1).
        epsilon: exploration rate in [0, 1] (the paper: 0).
        gamma: discount in [0, 1] (the paper: 1).
        q0: initial value of every Q(s, a) (default 0; see the module docstring).
        seed: seed or Generator for exploration and tie-breaking.

    Attributes:
        Q_: (n, m) action values.
    """

    # Q's meaning and its update rule (must match to load), and the seed (may differ).
    _model_params: ClassVar[tuple[str, ...]] = ("n_states", "n_actions", "alpha", "epsilon",
                                                "gamma", "q0")
    _run_params: ClassVar[tuple[str, ...]] = ("seed",)

    def __init__(self, n_states: int, n_actions: int, *, alpha: float = 0.1,
                 epsilon: float = 0.0, gamma: float = 1.0, q0: float = 0.0,
                 seed: int | np.random.Generator | None = None) -> None:
        self.n_states, self.n_actions = n_states, n_actions
        self.alpha, self.epsilon, self.gamma, self.q0, self.seed = alpha, epsilon, gamma, q0, seed
        self._n = v.positive_int("n_states", n_states)
        self._m = v.positive_int("n_actions", n_actions)
        self._alpha = v.real("alpha", alpha, 0.0, 1.0, low_open=True)
        self._epsilon = v.real("epsilon", epsilon, 0.0, 1.0)
        self._gamma = v.real("gamma", gamma, 0.0, 1.0)
        self.Q_ = np.full((self._n, self._m), v.real("q0", q0))
        self.rng_ = v.generator("seed", seed)
        self.steps_ = 0

    @classmethod
    def from_ram(cls, ram, **kwargs: Any) -> QLearning:
        """Build for an environment's sizes (Q-learning uses nothing else of the model)."""
        return cls(ram.n_states, ram.n_actions, **kwargs)

    # begin_episode / act / observe are AgentBase's (protocol order, failed calls change
    # nothing); these are the learner's parts.
    def _begin(self, obs: int) -> None:
        """Start an episode (Q carries over)."""
        v.index("obs", obs, self._n, error=ValidationError)

    def _act(self, obs: int) -> int:
        """The epsilon-greedy action."""
        s = v.index("obs", obs, self._n, error=ValidationError)
        return int(q_act(self.Q_, s, self.rng_, self._epsilon, TIE_TOL))

    def _observe(self, obs: int, action: int, reward: float, next_obs: int,
                 terminated: bool, truncated: bool, info: dict | None) -> None:
        """Apply the Q-learning update."""
        s = v.index("obs", obs, self._n, error=ValidationError)
        a = v.index("action", action, self._m)
        s2 = v.index("next_obs", next_obs, self._n, error=ValidationError)
        r = v.real("reward", reward)
        q_update(self.Q_, s, a, r, s2, bool(terminated), self._alpha, self._gamma)
        self.steps_ += 1

    def _array_state(self) -> dict[str, np.ndarray]:
        return {"Q": self.Q_}

    def _scalar_state(self) -> dict[str, Any]:
        return {"steps": self.steps_}

    def _set_state(self, arrays: dict[str, np.ndarray], scalars: dict[str, Any]) -> None:
        self.Q_[...] = arrays["Q"]
        self.steps_ = int(scalars["steps"])

    def _check_values(self, arrays: dict[str, np.ndarray], scalars: dict[str, Any],
                      model: dict[str, Any], fail) -> None:
        """A loaded Q must be finite, and steps >= 0."""
        check_no_plus_inf(fail, "Q", arrays["Q"], finite=True)
        check_scalar_range(fail, "steps", scalars["steps"], 0)
