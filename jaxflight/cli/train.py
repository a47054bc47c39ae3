"""``jaxflight train``: train a flight controller with brax's PPO, compare it with the PID autopilot.

    jaxflight train [--env level_flight] [--timesteps 20000000] [--out DIR]

Trains on the brax environment (``jaxflight.envs``, needs ``pip install -e
".[rl]"``), printing progress (environment steps, mean evaluation return,
steps/s, elapsed time), then evaluates the trained policy (deterministic) and
the PID autopilot (``jaxflight.envs.pid_controller``, full control authority)
on the same ``--eval-episodes`` episodes (same aircraft, targets, wind and
turbulence) with the same reward. DIR receives policy.npz (weights and
configuration; no pickle), summary.json (returns, terminations, wall time, the
command) and rollout.png (errors and controls, policy against PID, for the first
episodes).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ENV_NAMES = {"level_flight": "jaxflight_level_flight", "waypoint": "jaxflight_waypoint"}


def register(subparsers) -> None:
    p = subparsers.add_parser("train", help="train a flight controller with PPO (brax) and compare it with the PID",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", choices=sorted(ENV_NAMES), default="level_flight", help="task (default level_flight)")
    p.add_argument("--timesteps", type=int, default=20_000_000,
                   help="environment steps to train (default 2e7: about 7 min on 2 CPU cores)")
    p.add_argument("--num-envs", type=int, default=256, help="parallel environments (default 256)")
    p.add_argument("--episode-length", type=int, default=300, help="control steps per episode (10 Hz; default 300)")
    p.add_argument("--batch-size", type=int, default=None, help="PPO minibatch size in unrolls (default num-envs)")
    p.add_argument("--num-minibatches", type=int, default=8, help="PPO minibatches per update (default 8)")
    p.add_argument("--unroll-length", type=int, default=20, help="PPO unroll length (default 20)")
    p.add_argument("--hidden", default="64,64", help="hidden layer sizes of both networks (default 64,64)")
    p.add_argument("--learning-rate", type=float, default=3e-4, help="Adam learning rate (default 3e-4)")
    p.add_argument("--discounting", type=float, default=0.99, help="PPO discount per 0.1 s step (default 0.99)")
    p.add_argument("--entropy-cost", type=float, default=1e-3, help="PPO entropy bonus (default 1e-3)")
    p.add_argument("--num-evals", type=int, default=6, help="progress evaluations during training (default 6)")
    p.add_argument("--no-train-evals", action="store_true",
                   help="skip brax's evaluations during training (progress then shows training steps only)")
    p.add_argument("--eval-episodes", type=int, default=128, help="episodes of the final comparison (default 128)")
    p.add_argument("--seed", type=int, default=0, help="training seed; the comparison uses seed + 1000")
    p.add_argument("--out", default="train_results", help="output folder (default ./train_results)")
    p.add_argument("--no-plot", action="store_true", help="skip rollout.png")
    p.set_defaults(func=main)


def _hidden(text: str) -> tuple:
    try:
        sizes = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        sizes = ()
    if not sizes or min(sizes) < 1:
        raise ValueError(f"--hidden must be comma-separated positive layer sizes like 64,64, got {text!r}")
    return sizes


def _check(args) -> None:
    for name in ("timesteps", "num_envs", "episode_length", "num_minibatches", "unroll_length", "num_evals",
                 "eval_episodes"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    batch = args.batch_size or args.num_envs
    if batch * args.num_minibatches % args.num_envs:
        raise ValueError(f"--batch-size x --num-minibatches ({batch} x {args.num_minibatches}) must be a multiple "
                         f"of --num-envs ({args.num_envs})")


def _command(args) -> str:
    """The ``jaxflight train`` command line that reproduces this run."""
    parts = ["jaxflight train"]
    for key, value in sorted(vars(args).items()):
        if key in ("func", "command") or value is None or value is False:
            continue
        flag = "--" + key.replace("_", "-")
        parts.append(flag if value is True else f"{flag} {value}")
    return " ".join(parts)


def main(args: argparse.Namespace) -> int:
    _check(args)
    if not 0.0 < args.discounting <= 1.0:
        raise ValueError(f"--discounting must be in (0, 1], got {args.discounting}")
    hidden = _hidden(args.hidden)
    try:
        import jax

        from jaxflight.envs import evaluate, pid_controller, policy_controller, training
    except ImportError as err:
        if "brax" in str(err):
            raise ValueError(str(err)) from None
        raise
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env_name = ENV_NAMES[args.env]
    t_start = time.perf_counter()
    print(f"jaxflight train: {env_name}, {args.timesteps} steps, {args.num_envs} envs, hidden {hidden}, "
          f"seed {args.seed}, {jax.device_count()} {jax.devices()[0].platform} device(s)", flush=True)

    def progress(steps, metrics):
        ret = float(metrics.get("eval/episode_reward", float("nan")))
        sps = float(metrics.get("training/sps", 0.0))
        print(f"  steps {steps:>10d}  eval return {ret:8.2f}  {sps:8.0f} steps/s  "
              f"{time.perf_counter() - t_start:7.1f} s", flush=True)

    result = training.train(env_name, num_timesteps=args.timesteps, seed=args.seed, hidden=hidden,
                            value_hidden=hidden, num_evals=args.num_evals, progress=progress,
                            num_envs=args.num_envs, batch_size=args.batch_size or args.num_envs,
                            num_minibatches=args.num_minibatches, unroll_length=args.unroll_length,
                            episode_length=args.episode_length, learning_rate=args.learning_rate,
                            discounting=args.discounting, entropy_cost=args.entropy_cost,
                            run_evals=not args.no_train_evals)
    policy_path = training.save_policy(out / "policy.npz", result)
    print(f"trained in {result.wall_time:.1f} s; policy written to {policy_path}", flush=True)

    env = training.make_env(result.config)
    policy = result.make_policy(result.params, deterministic=True)
    key = jax.random.PRNGKey(args.seed + 1000)
    n, steps = args.eval_episodes, args.episode_length
    t_eval = time.perf_counter()
    ev_policy = evaluate(env, policy_controller(policy, env), key, n=n, steps=steps, record=not args.no_plot)
    ev_pid = evaluate(env, pid_controller(env), key, n=n, steps=steps, record=not args.no_plot)
    s_pol, s_pid = ev_policy.summary(), ev_pid.summary()
    import numpy as np

    diff = np.asarray(ev_policy.returns) - np.asarray(ev_pid.returns)  # same episodes: a paired comparison
    paired = {"return_difference_mean": float(diff.mean()),
              "return_difference_se": float(diff.std(ddof=1) / np.sqrt(n)) if n > 1 else float("nan"),
              "fraction_policy_better": float((diff > 0).mean())}
    summary = {"env": env_name, "command": _command(args), "timesteps": args.timesteps, "train_wall_time_s": result.wall_time,
               "eval_episodes": n, "eval_steps": steps, "policy": s_pol, "pid": s_pid,
               "policy_beats_pid": s_pol["return_mean"] > s_pid["return_mean"], "paired": paired,
               "history": [(s, m.get("eval/episode_reward")) for s, m in result.history],
               "config": result.config}
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    print(f"evaluation over {n} episodes of {steps} steps ({time.perf_counter() - t_eval:.1f} s):")
    for name, s in (("PPO policy", s_pol), ("PID autopilot", s_pid)):
        print(f"  {name:14s} return {s['return_mean']:8.2f} +- {s['return_std']:6.2f}   "
              f"length {s['length_mean']:6.1f}   terminated {100 * s['terminated']:5.1f} %")
    print(f"  per episode: policy - PID = {paired['return_difference_mean']:.2f} +- "
          f"{paired['return_difference_se']:.2f} (standard error); policy better in "
          f"{100 * paired['fraction_policy_better']:.0f} % of the episodes")
    written = [policy_path, out / "summary.json"]
    if not args.no_plot:
        from jaxflight.envs.plots import plot_comparison

        written.append(plot_comparison(ev_policy, ev_pid, out / "rollout.png", title=f"{env_name}: PPO vs PID"))
    print(f"wrote {', '.join(str(p) for p in written)}; total {time.perf_counter() - t_start:.1f} s")
    sys.stdout.flush()
    return 0
