"""Paired PPO-vs-PID evaluation of the committed policy on 256 episodes for two keys (README, Reinforcement learning).

    python benchmarks/results/rl_level_flight/paired_eval.py [POLICY.npz [OUT.json]]
"""
import json
import sys

import jax
import numpy as np

import jaxflight.envs as E
from jaxflight.envs import training

HERE = "benchmarks/results/rl_level_flight/"
path = sys.argv[1] if len(sys.argv) > 1 else HERE + "policy.npz"
out_path = sys.argv[2] if len(sys.argv) > 2 else HERE + "paired.json"
policy, cfg = training.load_policy(path)
env = training.make_env(cfg)
out = {}
for seed in (1000, 2024):
    key = jax.random.PRNGKey(seed)
    a = E.evaluate(env, E.policy_controller(policy), key, n=256, steps=300)
    b = E.evaluate(env, E.pid_controller(env), key, n=256, steps=300)
    d = np.asarray(a.returns) - np.asarray(b.returns)
    out[seed] = {"ppo": float(np.mean(a.returns)), "pid": float(np.mean(b.returns)), "diff_mean": float(d.mean()),
                 "diff_se": float(d.std(ddof=1) / np.sqrt(len(d))), "frac_ppo_better": float((d > 0).mean()),
                 "ppo_terminated": float(np.mean(a.terminated)), "pid_terminated": float(np.mean(b.terminated))}
    print(seed, out[seed], flush=True)
with open(out_path, "w") as f:
    json.dump(out, f, indent=1)
