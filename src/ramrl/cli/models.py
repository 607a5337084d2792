"""``ramrl size``, ``ramrl solve`` and ``ramrl show``: a model's sizes, its optimal policy,
and a picture of a grid world.

Commands (each prints plain text, or JSON with ``--json``)::

    ramrl size SPEC [--bits B]                the paper's representation sizes for a model
    ramrl solve SPEC [--gamma G] [--step-reward R]
                                              optimal values, policy, expected steps and
                                              outcome probabilities from the start
    ramrl show SPEC [--policy] --out FILE.png  a picture like the paper's Figure 3

SPEC is a registered Gymnasium id (``ramrl/MarbleMaze-v0``), a shipped layout name
(``marble_maze``), a layout file, or layout text (see ``docs/layouts.md`` and
:func:`ramrl.envs.model_from_spec`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, cast

import click
import numpy as np

from ramrl._click import MAX_ABS_REWARD, MAX_BITS, FiniteFloat
from ramrl.cli._base import RamrlCommand, echo_json, json_number
from ramrl.planning import evaluate_policy
from ramrl.planning import solve as solve_model
from ramrl.ram import RAM, representation_size, size_formulas

if TYPE_CHECKING:
    from ramrl.envs import Layout

__all__ = ["show", "size", "solve"]

_ARROW = ("↑", "→", "↓", "←")
REWARD = FiniteFloat(-MAX_ABS_REWARD, MAX_ABS_REWARD)


# -- helpers -------------------------------------------------------------------------------
class _Model:
    """What a SPEC resolves to: the RAM, and the layout / start state where known."""

    def __init__(self, spec: str) -> None:
        from ramrl.envs import Layout, model_from_spec

        obj = model_from_spec(spec)
        self.spec = spec
        self.layout: Layout | None = (obj if isinstance(obj, Layout)
                                      else getattr(obj, "layout", None))
        self.ram: RAM = obj.ram
        self.name = self.layout.name if self.layout is not None else spec
        start = getattr(obj, "start_state", None)
        if start is None and hasattr(obj, "reset"):
            start = int(obj.reset(seed=0)[0])
        self.start = 0 if start is None else int(start)

    def with_step_reward(self, step_reward: float | None) -> RAM:
        """The RAM with every non-terminal reward set to ``step_reward`` (if given)."""
        if step_reward is None:
            return self.ram
        if self.layout is not None:
            self.layout = self.layout.with_params(step_reward=step_reward)
            return self.layout.ram
        reward = np.array(self.ram.reward)
        reward[~self.ram.terminal] = step_reward
        ram = self.ram
        return RAM(ram.kappa, ram.t, ram.eta, reward, ram.terminal, ram.action_names,
                   ram.type_names, ram.outcome_names)


def _type_label(ram: RAM, c: int) -> str:
    return ram.type_names[c] if ram.type_names else f"type {c}"


# -- size ----------------------------------------------------------------------------------
#: The paper's grid-world parameters (section "An MDP Decomposition").
PAPER_GRID = {"m": 4, "k": 16, "l": 5, "h": 4}


def _gap_explanation(measured: dict[str, Any], ram: RAM) -> str:
    parts = []
    k, l, h = measured["k"], measured["l"], measured["h"]
    if k != PAPER_GRID["k"]:
        names = set(ram.type_names or ())
        why = (" (pit and goal are types of their own besides the 16 wall patterns)"
               if {"pit", "goal"} <= names else "")
        parts.append(f"k = {k} types, not 16{why}")
    if l != PAPER_GRID["l"]:
        parts.append(f"l = {l} outcomes, not 5")
    if h != PAPER_GRID["h"]:
        why = (" (a move blocked by a wall merges into 'stay', and a step reaches at most "
               "the intended and two perpendicular cells)" if h < 4 else "")
        parts.append(f"h = {h} non-zero successors per (state, action), not the paper's "
                     f"bound 4{why}")
    if not parts:
        return "no gap: the model has the paper's parameters k = 16, l = 5, h = 4"
    return "gap: " + "; ".join(parts) + "."


@click.command(cls=RamrlCommand)
@click.argument("spec")
@click.option("--bits", "-B", type=FiniteFloat(0, MAX_BITS, low_open=True), default=32.0,
              show_default=True, help="B, bits to write down one transition probability.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def size(spec: str, bits: float, as_json: bool) -> None:
    """The paper's representation sizes (in bits) for SPEC.

    The paper's formulas with the paper's grid-world parameters (k = 16, l = 5, h = 4:
    sparse 16n log n + 16nB, RAM 4n + 320B + 5n log n) beside the same formulas with the
    parameters measured on the model. Logs are base 2, not rounded.
    """
    model = _Model(spec)
    sizes = representation_size(model.ram, bits=bits)
    measured = sizes["params"]
    n, m = measured["n"], measured["m"]
    paper = None
    if m == PAPER_GRID["m"]:
        paper = size_formulas(n, m, PAPER_GRID["k"], PAPER_GRID["l"], PAPER_GRID["h"], bits)
    gap = (_gap_explanation(measured, model.ram) if paper is not None else
           f"the paper's grid-world parameters assume m = 4 actions; this model has m = {m}")
    rows = [("standard", "m n^2 B", "m n^2 B"),
            ("sparse", "16n log n + 16nB", "n m h (log n + B)"),
            ("ram", "4n + 320B + 5n log n", "n log k + k m l B + n l log n")]
    if as_json:
        echo_json({
            "spec": spec, "name": model.name, "bits": bits,
            "paper": None if paper is None else {"params": {"n": n, **PAPER_GRID},
                                                 **paper},
            "measured": {"params": measured, **{key: sizes[key] for key, _, _ in rows}},
            "bytes": sizes["bytes"], "explanation": gap,
        })
        return
    click.echo(f"{model.name}: n = {n} states, m = {m} actions, B = {bits:g} bits per "
               f"probability (sizes in bits; logs base 2, not rounded)")
    head_p = "paper (k=16, l=5, h=4)"
    head_m = f"measured (k={measured['k']}, l={measured['l']}, h={measured['h']})"
    click.echo(f"  {'':9} {head_p:>34}   {head_m:>40}")
    for key, paper_formula, formula in rows:
        left = (f"{paper_formula} = {paper[key]:,.1f}" if paper is not None else "n/a")
        right = f"{formula} = {sizes[key]:,.1f}"
        click.echo(f"  {key:9} {left:>34}   {right:>40}")
    click.echo(f"  bytes held by the arrays: RAM {sizes['bytes']['ram']:,}, flat MDP "
               f"{sizes['bytes']['mdp']:,}")
    click.echo(f"  {gap}")


# -- solve ---------------------------------------------------------------------------------
def _policy_grid(model: _Model, policy: np.ndarray) -> list[str]:
    layout = cast("Layout", model.layout)  # cast: called only when model.layout is not None
    lines = []
    for r in range(layout.rows):
        row = []
        for c in range(layout.cols):
            ch = str(layout.cells[r, c])
            s = int(layout.state_index[r, c])
            row.append(ch if ch in "OG#" else _ARROW[int(policy[s])])
        lines.append(" ".join(row))
    return lines


@click.command(cls=RamrlCommand)
@click.argument("spec")
@click.option("--gamma", "-g", type=FiniteFloat(0.0, 1.0), default=1.0,
              show_default=True, help="Discount factor (the paper uses 1).")
@click.option("--step-reward", "-r", type=REWARD, default=None,
              help="Reward of every non-terminal step (default: the model's; paper -0.001).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def solve(spec: str, gamma: float, step_reward: float | None, as_json: bool) -> None:
    """Optimal values and policy of SPEC, with expected steps and outcome probabilities.

    Solves the known model exactly (ramrl.solve) and evaluates the optimal policy
    (ramrl.evaluate_policy) from the start state.
    """
    model = _Model(spec)
    ram = model.with_step_reward(step_reward)
    plan = solve_model(ram, gamma=gamma)
    ev = evaluate_policy(ram, plan.policy, gamma=gamma, on_improper="flag")
    s0 = model.start
    labels = [_type_label(ram, int(c)) for c in ev.terminal_labels]
    probs = {lab: json_number(p) for lab, p in zip(labels, ev.terminal_probability[s0],
                                             strict=True)}
    actions = ram.action_names or tuple(str(a) for a in range(ram.n_actions))
    live = ~ram.terminal_states
    rewards = np.unique(ram.reward[ram.kappa[live]]) if live.any() else np.array([])
    result: dict[str, Any] = {
        "spec": spec, "name": model.name, "gamma": gamma,
        "step_reward": json_number(rewards[0]) if rewards.size == 1 else None,
        "start_state": s0, "value_start": json_number(plan.V[s0]),
        "expected_steps": json_number(ev.steps[s0]), "outcome_probabilities": probs,
        "proper": bool(ev.proper[s0]), "method": plan.method,
        "iterations": plan.iterations, "converged": plan.converged,
        "policy": [int(a) for a in plan.policy],
        "policy_names": [actions[int(a)] for a in plan.policy],
        "V": [json_number(x) for x in plan.V],
    }
    if model.layout is not None:
        result["policy_grid"] = _policy_grid(model, plan.policy)
    if as_json:
        echo_json(result)
        return
    click.echo(f"{model.name}: {ram.n_states} states, {ram.n_actions} actions, "
               f"{ram.n_types} types, {ram.n_outcomes} outcomes")
    step = "" if result["step_reward"] is None else f", step reward {result['step_reward']:g}"
    status = "converged" if plan.converged else "NOT converged"
    click.echo(f"gamma = {gamma:g}{step}; solver {plan.method}, {plan.iterations} "
               f"iterations, {status}")
    click.echo(f"V*(start) = {plan.V[s0]:.6f}   (start state {s0})")
    steps = ev.steps[s0]
    click.echo("expected steps from start = "
               + (f"{steps:.2f}" if math.isfinite(steps) else "inf (the policy may never "
                                                             "terminate)"))
    click.echo("outcome probabilities from start: "
               + ", ".join(f"{lab} {p:.6f}" if p is not None else f"{lab} n/a"
                           for lab, p in probs.items()))
    if model.layout is not None:
        r, c = model.layout.start
        click.echo(f"optimal policy (O pit, G goal, # blocked; start at row {r}, column "
                   f"{c}):")
        for line in result["policy_grid"]:
            click.echo("  " + line)
    else:
        click.echo("optimal policy: " + " ".join(result["policy_names"]))


# -- show ----------------------------------------------------------------------------------
@click.command(cls=RamrlCommand)
@click.argument("spec")
@click.option("--out", "-o", required=True, type=click.Path(dir_okay=False),
              help="Output image file (.png, .pdf, .svg).")
@click.option("--policy", "with_policy", is_flag=True,
              help="Draw the optimal policy as arrows.")
@click.option("--gamma", "-g", type=FiniteFloat(0.0, 1.0), default=1.0,
              show_default=True, help="Discount factor of the drawn policy.")
@click.option("--step-reward", "-r", type=REWARD, default=None,
              help="Step reward of the drawn policy (default: the layout's).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def show(spec: str, out: str, with_policy: bool, gamma: float, step_reward: float | None,
         as_json: bool) -> None:
    """Draw the grid world SPEC like the paper's Figure 3 (walls, pits, goal, start)."""
    model = _Model(spec)
    if model.layout is None:
        raise click.ClickException(f"{spec!r} is not a grid world; 'show' draws layouts")
    ram = model.with_step_reward(step_reward)
    from ramrl.analysis.maze_plot import save_layout_figure

    policy = solve_model(ram, gamma=gamma).policy if with_policy else None
    title = model.layout.name + (" with the optimal policy" if with_policy else "")
    try:
        save_layout_figure(model.layout, out, policy, title=title)
    except ValueError as exc:
        raise click.ClickException(f"cannot write {out!r}: {exc}") from None
    if as_json:
        echo_json({"spec": spec, "out": out, "policy": with_policy})
    else:
        click.echo(f"wrote {out}")


