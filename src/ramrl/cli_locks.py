"""Standalone click commands: Theorem 1's bounds, the combination-lock reproduction, and
measured sample complexity.

``bounds``, ``lower_bounds`` (named ``lower-bounds``) and ``sample_complexity`` (named
``sample-complexity``) are plain :class:`click.Command` objects; attach them with
``main.add_command(bounds)`` and ``reproduce.add_command(lower_bounds)`` (or any group).
Every ramrl error is shown as a one-line ``Error: ...`` (exit code 1).
"""

from __future__ import annotations

import functools
import json
import math
import time

import click

from ramrl._json import jsonable
from ramrl.errors import RamrlError

__all__ = ["bounds", "lower_bounds", "sample_complexity"]


def _clean_errors(fn):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except RamrlError as exc:
            raise click.ClickException(str(exc)) from None
    return wrapper


def _fmt(x: float) -> str:
    if isinstance(x, float) and math.isinf(x):
        return "inf"
    if isinstance(x, int) or (isinstance(x, float) and x.is_integer() and abs(x) < 1e15):
        return f"{int(x):,}"
    return f"{x:.4g}"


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
O(n m k) with both. All bounds are infinite (vacuous) at gamma = 1.
With --env, n, m, k and l are read from the environment's RAM.
"""


@click.command("bounds", help=_BOUNDS_HELP,
               context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--states", "-n", type=click.IntRange(min=1), default=None, help="n, states.")
@click.option("--actions", "-m", type=click.IntRange(min=1), default=None, help="m, actions.")
@click.option("--types", "-k", type=click.IntRange(min=1), default=None, help="k, types.")
@click.option("--outcomes", "-l", type=click.IntRange(min=1), default=None,
              help="l, outcomes.")
@click.option("--epsilon", "-e", type=click.FloatRange(min=0, min_open=True), default=0.1,
              show_default=True, help="Accuracy eps.")
@click.option("--delta", "-d", type=click.FloatRange(0, 1, min_open=True, max_open=True),
              default=0.05, show_default=True, help="Failure probability delta.")
@click.option("--gamma", "-g", type=click.FloatRange(0, 1), default=0.95, show_default=True,
              help="Discount gamma.")
@click.option("--r-max", type=click.FloatRange(min=0, min_open=True), default=1.0,
              show_default=True, help="R_max of the explicit M.")
@click.option("--env", "env_id", default=None,
              help="A registered env id (e.g. ramrl/MarbleMaze-v0): fills n, m, k, l.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@_clean_errors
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
        click.echo(json.dumps(jsonable(out), indent=2, allow_nan=False))
        return
    ram, flat = out["ram_rmax"], out["rmax"]
    click.echo(f"Theorem 1 for n = {n}, m = {m}, k = {k}, l = {l} ({source}); eps = "
               f"{epsilon:g}, delta = {delta:g}, gamma = {gamma:g}, R_max = {r_max:g}")
    click.echo(f"  guarantee: {_fmt(4 * epsilon)}-optimal (4 eps) on all but the steps below, "
               f"with probability >= {1 - 2 * delta:g} (1 - 2 delta)")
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
        click.echo(f"  {label:46} {_fmt(a):>18} {_fmt(b):>18}")
    if out["vacuous"]:
        click.echo("  note: gamma = 1 makes every bound infinite (vacuous); the paper's "
                   "experiments use gamma = 1 with M = 5 (maze) and M = 4 (robot).")
    click.echo(f"  combination locks (steps to first reach the goal): only kappa or only eta "
               f"known Omega(m n^2) ~ {_fmt(locks['lower_one_known'])}; both known "
               f"O(n m k) ~ {_fmt(locks['upper_both_known'])}")
    click.echo("  sources: " + "; ".join(out["sources"].values()))


def _int_list(ctx, param, value: str) -> tuple[int, ...]:
    try:
        out = tuple(int(x) for x in value.replace(" ", "").split(",") if x)
    except ValueError:
        raise click.BadParameter(f"expected comma-separated integers, got {value!r}") from None
    if not out:
        raise click.BadParameter("expected at least one integer")
    return out


@click.command("lower-bounds", context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="results/locks",
              show_default=True, help="Results folder.")
@click.option("--ns", default="8,16,32,64,128,256", show_default=True, callback=_int_list,
              help="Numbers of states n.")
@click.option("--ms", default="2,4", show_default=True, callback=_int_list,
              help="Numbers of actions m.")
@click.option("--seeds", type=click.IntRange(min=1), default=10, show_default=True,
              help="Seeds per (n, m): a fresh random (i*, j*) each.")
@click.option("--step-cap", type=click.IntRange(min=1), default=None,
              help="Per-run step cap (default 10 m n^2 + 100).")
@click.option("--workers", type=click.IntRange(min=1), default=2, show_default=True,
              help="Worker processes (results do not depend on it).")
@click.option("--root-seed", type=click.IntRange(min=0), default=2007, show_default=True)
@click.option("--plot/--no-plot", default=True, show_default=True)
@click.option("--sample-complexity/--no-sample-complexity", "with_sc", default=True,
              show_default=True, help="Also count non-eps-optimal steps on two small locks.")
@_clean_errors
def lower_bounds(out_dir, ns, ms, seeds, step_cap, workers, root_seed, plot, with_sc) -> None:
    """Reproduce the combination-lock bounds (section "Learning Problems and Analysis").

    Records the steps until the goal is first reached for each learner and knowledge
    setting, writes scaling.parquet / scaling.csv / slopes.csv (and scaling.png), and
    prints the fitted exponents beside the paper's Omega(m n^2) and O(n m k).
    """
    from ramrl.experiments.lower_bounds import RAM_RMAX_CONSTANT, run_lower_bounds

    start = time.perf_counter()
    result = run_lower_bounds(out_dir, ns=ns, ms=ms, seeds=seeds, step_cap=step_cap,
                              workers=workers, root_seed=root_seed, plot=plot)
    df, slopes = result["frame"], result["slopes"]
    click.echo(f"{len(df)} runs ({df['censored'].sum()} censored) in {result['seconds']:.0f} s"
               f" with {workers} worker(s)")
    click.echo(f"  {'agent':12} {'variant':12} {'n exponent':>10} {'m exponent':>10} "
               f"{'expected':>12}  paper")
    for r in slopes.itertuples():
        paper = "O(n m k)" if r.agent in ("ram-rmax", "explorer") else "Omega(m n^2)"
        mark = "ok" if r.within else "OUT OF RANGE"
        click.echo(f"  {r.agent:12} {r.variant:12} {r.n_exponent:10.2f} {r.m_exponent:10.2f} "
                   f"{f'[{r.expected_low:g}, {r.expected_high:g}]':>12}  {paper}  {mark}")
    ram = df[df["agent"] == "ram-rmax"]
    if len(ram):
        ratio = (ram["steps_to_goal"] / ram["upper_n_m_k"]).max()
        click.echo(f"  RAM-Rmax: max steps / (n m k) = {ratio:.3f} (checked constant C = "
                   f"{RAM_RMAX_CONSTANT:g})")
    if with_sc:
        _lock_sample_complexity(root_seed)
    for key, path in result["paths"].items():
        click.echo(f"wrote {key}: {path}")
    click.echo(f"done in {time.perf_counter() - start:.0f} s")


def _lock_sample_complexity(root_seed: int, n: int = 16, m: int = 4, episodes: int = 20,
                            epsilon: float = 0.1, delta: float = 0.05,
                            gamma: float = 0.95) -> None:
    from ramrl.agents import RAMRmax, Rmax
    from ramrl.envs.combination_lock import CombinationLockEnv, knowledge
    from ramrl.experiments.sample_complexity import sample_complexity_report

    click.echo(f"measured sample complexity (steps whose action's Q* < V* - eps; eps = "
               f"{epsilon:g}, gamma = {gamma:g}, M = 1, {episodes} episodes) beside "
               f"Theorem 1's rough bound:")
    for variant in ("eta-known", "both-known"):
        env = CombinationLockEnv(n=n, m=m, variant=variant, seed=root_seed)
        kn = knowledge(env, "both-known")
        agents = {
            "ram-rmax": RAMRmax(kn.kappa, kn.eta, kn.type_reward, kn.type_terminal,
                                r_max=kn.r_max, M=1, gamma=gamma, seed=root_seed,
                                outcome_source="info"),
            "rmax": Rmax(kn.n_states, kn.n_actions, kn.reward, kn.terminal, r_max=kn.r_max,
                         M=1, gamma=gamma, seed=root_seed),
        }
        for name, agent in agents.items():
            rep = sample_complexity_report(env, agent, epsilon=epsilon, delta=delta,
                                           gamma=gamma, episodes=episodes, seed=0)
            side = "ram_rmax" if name == "ram-rmax" else "rmax"
            bound = rep["bound"][side]["rough"]["steps"]
            click.echo(f"  lock {variant:11} n={n} m={m}  {name:9} measured "
                       f"{rep['measured']['non_eps_optimal_steps']:6d} of "
                       f"{rep['measured']['steps']:6d} steps   bound ~ {_fmt(bound)}")


@click.command("sample-complexity", context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--env", "env_id", default="ramrl/MarbleMaze-v0", show_default=True,
              help="A registered env id that exposes its RAM.")
@click.option("--agent", type=click.Choice(["ram-rmax", "rmax"]), default="ram-rmax",
              show_default=True)
@click.option("--M", "M", type=click.IntRange(min=1), default=5, show_default=True,
              help="Experience threshold.")
@click.option("--episodes", type=click.IntRange(min=1), default=100, show_default=True)
@click.option("--max-steps", type=click.IntRange(min=1), default=1_000_000, show_default=True)
@click.option("--epsilon", "-e", type=click.FloatRange(min=0), default=0.1, show_default=True)
@click.option("--delta", "-d", type=click.FloatRange(0, 1, min_open=True, max_open=True),
              default=0.05, show_default=True)
@click.option("--gamma", "-g", type=click.FloatRange(0, 1), default=1.0, show_default=True)
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@_clean_errors
def sample_complexity(env_id, agent, M, episodes, max_steps, epsilon, delta, gamma, seed,
                      as_json) -> None:
    """Count the steps on which the agent's action is not eps-optimal (Q*(s, a) < V*(s) -
    eps, from the env's true RAM) and print the count beside Theorem 1's bound."""
    from ramrl.agents import RAMRmax, Rmax
    from ramrl.envs.combination_lock import knowledge
    from ramrl.experiments.sample_complexity import sample_complexity_report

    env, ram = _make_env(env_id)
    kn = knowledge(env, "both-known")
    if agent == "ram-rmax":
        learner = RAMRmax.from_ram(ram, r_max=kn.r_max, M=M, gamma=gamma, seed=seed)
    else:
        learner = Rmax.from_ram(ram, r_max=kn.r_max, M=M, gamma=gamma, seed=seed)
    rep = sample_complexity_report(env, learner, epsilon=epsilon, delta=delta, gamma=gamma,
                                   episodes=episodes, max_steps=max_steps, seed=seed,
                                   r_max=max(kn.r_max, 1e-12))
    if as_json:
        click.echo(json.dumps(jsonable(rep), indent=2, allow_nan=False))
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
               f"rough steps {_fmt(b['rough']['steps'])}, rough M {_fmt(b['rough']['M'])}, "
               f"explicit M {_fmt(b['explicit']['M'])}"
               + ("  (vacuous at gamma = 1)" if rep["bound"]["vacuous"] else ""))
    env.close()
