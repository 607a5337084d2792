"""``ramrl bounds`` (Theorem 1 and the combination-lock bounds) and ``ramrl
sample-complexity`` (non-eps-optimal steps counted on an environment)."""

from __future__ import annotations

import click

from ramrl._click import (
    MAX_M,
    MAX_MODEL_ACTIONS,
    MAX_MODEL_SIZE,
    MAX_PRIOR_WEIGHT,
    MAX_R_MAX,
    MAX_RUNS,
    MAX_SEED,
    MAX_STEPS,
    BoundedInt,
    FiniteFloat,
)
from ramrl._format import fmt_number
from ramrl.cli._base import RamrlCommand, echo_json

__all__ = ["bounds", "sample_complexity"]


def _make_env(env_id: str):
    import gymnasium as gym

    import ramrl.envs  # noqa: F401  (registers the ramrl ids)
    from ramrl.envs.wrappers import get_ram

    if env_id not in gym.registry:
        ids = sorted(k for k in gym.registry if k.startswith("ramrl/"))
        raise click.BadParameter(f"{env_id!r} is not a registered environment id (ramrl ids: "
                                 f"{', '.join(ids)})", param_hint="--env")
    env = gym.make(env_id)
    return env, get_ram(env)


_BOUNDS_HELP = """Theorem 1's experience threshold M and sample-complexity bound.

\b
Leffler, Littman & Edmunds (AAAI 2007), Theorem 1, proven with the tools of
Strehl, Li & Littman (UAI 2006; JMLR 2009):
  rough M      = l / (eps^2 (1 - gamma)^4)
  rough steps  = k m l / (eps^3 (1 - gamma)^6)    non-4eps-optimal steps,
                                                   probability >= 1 - 2 delta
\b
explicit (our derivation; Weissman et al. 2003 L1 bound + union bound over
k m pairs + simulation lemma):
  M     = ceil(2 gamma^2 R^2 (ln(2^l - 2) + ln(k m / delta)) / (eps^2 (1-gamma)^4))
  steps = C k m M / (eps (1 - gamma)^2) x ln(1/delta) x ln(1/(eps (1 - gamma)))
\b
Rmax is the same result with k = l = n: numerator n^2 m instead of k m l.
Combination locks: Omega(m n^2) steps with only kappa or only eta known,
O(n m k) with both. All bounds are infinite (vacuous) at gamma = 1, and so is
any bound beyond the float range (about 1.8e308); --json prints infinities
as null, with "vacuous": true.
With --env, n, m, k and l are read from the environment's RAM.
"""


@click.command("bounds", cls=RamrlCommand, help=_BOUNDS_HELP,
               context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--states", "-n", type=BoundedInt(1, MAX_MODEL_SIZE), default=None,
              help="n, states.")
@click.option("--actions", "-m", type=BoundedInt(1, MAX_MODEL_ACTIONS), default=None,
              help="m, actions.")
@click.option("--types", "-k", type=BoundedInt(1, MAX_MODEL_SIZE), default=None,
              help="k, types.")
@click.option("--outcomes", "-l", type=BoundedInt(1, MAX_MODEL_SIZE), default=None,
              help="l, outcomes.")
@click.option("--epsilon", "-e", type=FiniteFloat(0, MAX_R_MAX, low_open=True), default=0.1,
              show_default=True, help="Accuracy eps.")
@click.option("--delta", "-d", type=FiniteFloat(0, 1, low_open=True, high_open=True),
              default=0.05, show_default=True, help="Failure probability delta.")
@click.option("--gamma", "-g", type=FiniteFloat(0, 1), default=0.95, show_default=True,
              help="Discount gamma.")
@click.option("--r-max", type=FiniteFloat(0, MAX_R_MAX, low_open=True), default=1.0,
              show_default=True, help="R_max of the explicit M.")
@click.option("--env", "env_id", default=None,
              help="A registered env id (e.g. ramrl/MarbleMaze-v0): fills n, m, k, l.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def bounds(states, actions, types, outcomes, epsilon, delta, gamma, r_max, env_id,
           as_json) -> None:
    from ramrl.bounds import lock_bounds, theorem1

    sizes = {"n": states, "m": actions, "k": types, "l": outcomes}
    source = "options"
    if env_id is not None:
        env, ram = _make_env(env_id)
        env.close()
        from_env = {"n": ram.n_states, "m": ram.n_actions, "k": ram.n_types,
                    "l": ram.n_outcomes}
        sizes = {key: from_env[key] if val is None else val for key, val in sizes.items()}
        source = f"env {env_id}" + ("" if sizes == from_env else " (with option overrides)")
    missing = [f"--{name}" for name, key in (("states", "n"), ("actions", "m"),
                                             ("types", "k"), ("outcomes", "l"))
               if sizes[key] is None]
    if missing:
        raise click.UsageError(f"missing {', '.join(missing)} (or give --env ID)")
    n, m, k, l = sizes["n"], sizes["m"], sizes["k"], sizes["l"]
    out = theorem1(n, m, k, l, epsilon=epsilon, delta=delta, gamma=gamma, r_max=r_max)
    locks = lock_bounds(n, m, k)
    out["locks"] = locks
    out["source_of_sizes"] = source
    if as_json:
        echo_json(out)
        return
    ram, flat = out["ram_rmax"], out["rmax"]
    click.echo(f"Theorem 1 for n = {n}, m = {m}, k = {k}, l = {l} ({source}); eps = "
               f"{epsilon:g}, delta = {delta:g}, gamma = {gamma:g}, R_max = {r_max:g}")
    click.echo(f"  guarantee: {fmt_number(4 * epsilon)}-optimal (4 eps) on all but the steps "
               f"below, with probability >= {1 - 2 * delta:g} (1 - 2 delta)")
    head = f"  {'':46} {'RAM-Rmax':>18} {'Rmax':>18}"
    click.echo(head)
    rows = [
        ("model size numerator (k m l | n^2 m)", ram["rough"]["numerator"],
         flat["numerator"]),
        ("M, rough  l / (eps^2 (1-gamma)^4)", ram["rough"]["M"], flat["rough"]["M"]),
        ("M, explicit", ram["explicit"]["M"], flat["explicit"]["M"]),
        ("   log term ln(2^l - 2)", ram["explicit"]["M_terms"]["ln(2^l - 2)"],
         flat["explicit"]["M_terms"]["ln(2^l - 2)"]),
        ("   log term ln(k m / delta)", ram["explicit"]["M_terms"]["ln(k m / delta)"],
         flat["explicit"]["M_terms"]["ln(k m / delta)"]),
        ("steps, rough  k m l / (eps^3 (1-gamma)^6)", ram["rough"]["steps"],
         flat["rough"]["steps"]),
        ("steps, explicit  C x k m M / (eps (1-gamma)^2)", ram["explicit"]["steps_main"],
         flat["explicit"]["steps_main"]),
        ("   log factor ln(1/delta)", ram["explicit"]["log_factors"]["ln(1/delta)"],
         flat["explicit"]["log_factors"]["ln(1/delta)"]),
        ("   log factor ln(1/(eps (1-gamma)))",
         ram["explicit"]["log_factors"]["ln(1/(eps (1 - gamma)))"],
         flat["explicit"]["log_factors"]["ln(1/(eps (1 - gamma)))"]),
        ("steps, explicit with log factors (x C)", ram["explicit"]["steps_with_logs"],
         flat["explicit"]["steps_with_logs"]),
    ]
    for label, a, b in rows:
        click.echo(f"  {label:46} {fmt_number(a):>18} {fmt_number(b):>18}")
    if out["vacuous"] and gamma < 1:
        click.echo("  note: a bound shown as inf is beyond the float range (about 1.8e308): "
                   "vacuous; in --json it is null, with \"vacuous\": true")
    elif out["vacuous"]:
        click.echo("  note: gamma = 1 makes every bound infinite (vacuous); the paper's "
                   "experiments use gamma = 1 with M = 5 (maze) and M = 4 (robot).")
    click.echo(f"  combination locks (steps to first reach the goal): only kappa or only eta "
               f"known Omega(m n^2) ~ {fmt_number(locks['lower_one_known'])}; both known "
               f"O(n m k) ~ {fmt_number(locks['upper_both_known'])}")
    click.echo("  sources: " + "; ".join(out["sources"].values()))


@click.command("sample-complexity", cls=RamrlCommand,
               context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--env", "env_id", default="ramrl/MarbleMaze-v0", show_default=True,
              help="A registered env id that exposes its RAM.")
@click.option("--agent", type=click.Choice(["ram-rmax", "rmax"]), default="ram-rmax",
              show_default=True)
@click.option("--M", "M", type=BoundedInt(1, MAX_M), default=5, show_default=True,
              help="Experience threshold.")
@click.option("--episodes", type=BoundedInt(1, MAX_RUNS), default=100, show_default=True)
@click.option("--max-steps", type=BoundedInt(1, MAX_STEPS), default=1_000_000,
              show_default=True)
@click.option("--epsilon", "-e", type=FiniteFloat(0, MAX_R_MAX), default=0.1,
              show_default=True)
@click.option("--delta", "-d", type=FiniteFloat(0, 1, low_open=True, high_open=True),
              default=0.05, show_default=True)
@click.option("--gamma", "-g", type=FiniteFloat(0, 1), default=1.0, show_default=True)
@click.option("--seed", type=BoundedInt(0, MAX_SEED), default=0, show_default=True)
@click.option("--prior", default=None, type=click.Path(exists=True, dir_okay=False),
              help="A type model file (docs/transfer.md) RAM-Rmax starts from: its counts "
                   "x --prior-weight are pseudo-counts, matched by type, action and outcome "
                   "name.")
@click.option("--prior-weight", default=None,
              type=FiniteFloat(0, MAX_PRIOR_WEIGHT, low_open=True),
              help="Weight w of the prior's counts (a pair is known from step 1 iff w z >= "
                   "M) [default 1; needs --prior].")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def sample_complexity(env_id, agent, M, episodes, max_steps, epsilon, delta, gamma, seed,
                      prior, prior_weight, as_json) -> None:
    """Count the steps on which the agent's action is not eps-optimal (Q*(s, a) < V*(s) -
    eps, from the env's true RAM) and print the count beside Theorem 1's bound."""
    from ramrl.agents import RAMRmax, Rmax, TypeModel
    from ramrl.envs.combination_lock import knowledge
    from ramrl.errors import CheckpointError
    from ramrl.experiments.sample_complexity import sample_complexity_report

    if prior is not None and agent != "ram-rmax":
        raise click.UsageError("--prior is for --agent ram-rmax (Rmax has no types)")
    if prior_weight is not None and prior is None:
        raise click.UsageError("--prior-weight needs --prior")
    model = None
    if prior is not None:
        try:
            model = TypeModel.load(prior)
        except CheckpointError as exc:
            raise click.BadParameter(str(exc), param_hint="'--prior'") from None
    env, ram = _make_env(env_id)
    kn = knowledge(env, "both-known")
    if agent == "ram-rmax":
        # The path (read and checked above): mismatch messages then name the file.
        extra = {} if model is None else {"prior": prior, "prior_weight": (
            1.0 if prior_weight is None else prior_weight)}
        learner = RAMRmax.from_ram(ram, r_max=kn.r_max, M=M, gamma=gamma, seed=seed, **extra)
    else:
        learner = Rmax.from_ram(ram, r_max=kn.r_max, M=M, gamma=gamma, seed=seed)
    rep = sample_complexity_report(env, learner, epsilon=epsilon, delta=delta, gamma=gamma,
                                   episodes=episodes, max_steps=max_steps, seed=seed,
                                   r_max=max(kn.r_max, 1e-12))
    if as_json:
        echo_json(rep)
        return
    meas = rep["measured"]
    side = "ram_rmax" if agent == "ram-rmax" else "rmax"
    b = rep["bound"][side]
    p = rep["params"]
    click.echo(f"{env_id}: n = {p['n']}, m = {p['m']}, k = {p['k']}, l = {p['l']}; {agent}, "
               f"M = {M}, gamma = {gamma:g}, eps = {epsilon:g}")
    click.echo(f"  measured: {meas['non_eps_optimal_steps']:,} non-eps-optimal steps of "
               f"{meas['steps']:,} ({meas['episodes']} episodes; last at step "
               f"{meas['last_non_eps_optimal_step']:,})")
    click.echo(f"  Theorem 1 ({'RAM-Rmax' if side == 'ram_rmax' else 'Rmax, k = l = n'}): "
               f"rough steps {fmt_number(b['rough']['steps'])}, "
               f"rough M {fmt_number(b['rough']['M'])}, "
               f"explicit M {fmt_number(b['explicit']['M'])}"
               + (("  (vacuous at gamma = 1)" if gamma == 1 else "  (vacuous: inf)")
                  if rep["bound"]["vacuous"] else ""))
    env.close()
