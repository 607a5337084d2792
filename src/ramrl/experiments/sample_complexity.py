"""Measured sample complexity: steps on which an agent's action is not eps-optimal.

Theorem 1 (Leffler, Littman & Edmunds, AAAI 2007) bounds the number of timesteps on which
RAM-Rmax does not follow a near-optimal policy; Strehl, Li & Littman (2006) call that number
the *sample complexity of exploration*. This module measures its simplest observable form on
any environment that exposes its RAM: run the agent and count the steps t on which the
action it takes is not eps-optimal under the true model,

    Q*(s_t, a_t) < V*(s_t) - eps,

with Q* and V* from :func:`ramrl.solve` on the environment's RAM (the agents never see it).
For greedy learners (Rmax, RAM-Rmax, Q-learning with epsilon = 0) a_t is the greedy action of
their current policy. The count is printed beside Theorem 1's bound for the same n, m, k, l
(:func:`sample_complexity_report`). The theorem's criterion is related but not the same:
it counts the steps on which the value of the agent's current (non-stationary) policy from
s_t is more than 4 eps below V*(s_t). The per-step test here is simple to read and is zero
exactly when every action taken is eps-greedy with respect to Q*.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from ramrl import _validate as v
from ramrl.agents.base import Agent
from ramrl.bounds import theorem1
from ramrl.planning import solve
from ramrl.ram import RAM

__all__ = ["count_non_eps_optimal_steps", "sample_complexity_report"]


def _ram_of(env: gym.Env) -> RAM:
    from ramrl.envs.wrappers import get_ram

    return get_ram(env)


def count_non_eps_optimal_steps(env: gym.Env, agent: Agent, *, epsilon: float,
                                gamma: float = 1.0, episodes: int = 1,
                                max_steps: int = 1_000_000, seed: int | None = None
                                ) -> dict[str, Any]:
    """Run ``agent`` in ``env`` and count the steps whose action is not eps-optimal.

    Args:
        env: a Gymnasium env exposing its RAM (``env.unwrapped.ram`` or a RAMWrapper).
        agent: any learner following :class:`ramrl.agents.Agent`.
        epsilon: eps >= 0; a step counts when V*(s) - Q*(s, a) > eps.
        gamma: the discount of Q* and V* (use the agent's).
        episodes: run this many episodes (each until termination or truncation).
        max_steps: stop after this many steps in total (the last episode may be cut).
        seed: passed to the first ``env.reset``.

    Returns:
        ``steps``, ``episodes`` (completed), ``non_eps_optimal_steps``,
        ``last_non_eps_optimal_step`` (1-based, 0 if none), ``per_episode`` (list of counts),
        ``epsilon``, ``gamma``, ``truncated`` (the step budget ran out).

    Raises:
        ValidationError: bad parameters, or an env without a RAM.
        ConvergenceError: the true model cannot be solved at this gamma.
    """
    eps = v.real("epsilon", epsilon, 0.0, None)
    gam = v.real("gamma", gamma, 0.0, 1.0)
    episodes = v.positive_int("episodes", episodes)
    max_steps = v.positive_int("max_steps", max_steps)
    ram = _ram_of(env)
    plan = solve(ram, gamma=gam)
    gap = plan.V[:, None] - plan.Q            # (n, m), >= 0 up to rounding
    bad = gap > eps
    steps = count = last = done_episodes = 0
    per_episode: list[int] = []
    out_of_budget = False
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed if ep == 0 else None)
        agent.begin_episode(obs)
        here = 0
        done = False
        while not done:
            if steps >= max_steps:
                out_of_budget = True
                break
            action = agent.act(obs)
            steps += 1
            if bad[int(obs), int(action)]:
                count += 1
                here += 1
                last = steps
            next_obs, reward, terminated, truncated, info = env.step(action)
            # Gymnasium types rewards SupportsFloat, Agent.observe takes a float; a ramrl
            # env's rewards are floats (and the agent validates the value).
            agent.observe(obs, action, reward,  # type: ignore[arg-type]  # see above
                          next_obs, terminated, truncated, info)
            obs, done = next_obs, bool(terminated or truncated)
        per_episode.append(here)
        if out_of_budget:
            break
        done_episodes += 1
    return {"steps": steps, "episodes": done_episodes, "non_eps_optimal_steps": count,
            "last_non_eps_optimal_step": last, "per_episode": per_episode,
            "epsilon": eps, "gamma": gam, "truncated": out_of_budget}


def sample_complexity_report(env: gym.Env, agent: Agent, *, epsilon: float, delta: float,
                             gamma: float, episodes: int = 1, max_steps: int = 1_000_000,
                             seed: int | None = None, r_max: float = 1.0) -> dict[str, Any]:
    """The measured count beside Theorem 1's bounds for the env's n, m, k, l.

    Args:
        env, agent, epsilon, gamma, episodes, max_steps, seed: as for
            :func:`count_non_eps_optimal_steps`.
        delta: the failure probability of the bound.
        r_max: R_max of the explicit bound (the largest reward magnitude).

    Returns:
        ``{"measured": ..., "bound": theorem1(...), "params": {n, m, k, l}}``.
    """
    ram = _ram_of(env)
    measured = count_non_eps_optimal_steps(env, agent, epsilon=epsilon, gamma=gamma,
                                           episodes=episodes, max_steps=max_steps, seed=seed)
    bound = theorem1(ram.n_states, ram.n_actions, ram.n_types, ram.n_outcomes,
                     epsilon=epsilon, delta=delta, gamma=gamma, r_max=r_max)
    return {"measured": measured, "bound": bound,
            "params": {"n": ram.n_states, "m": ram.n_actions, "k": ram.n_types,
                       "l": ram.n_outcomes}}
