"""PPO training of a flight controller (brax's ``ppo.train``), and policies saved as ``.npz``.

    from jaxflight.envs import training
    result = training.train("jaxflight_level_flight", num_timesteps=2_000_000)
    training.save_policy("policy.npz", result)
    policy, config = training.load_policy("policy.npz")     # (obs, key) -> (action, extras)

A saved policy is one ``.npz`` of plain float arrays (normaliser statistics,
policy and value network weights, keyed by their pytree paths) plus a JSON
string with the configuration (environment name and arguments, network sizes).
Loading rebuilds the networks from the configuration, checks every key and
shape against a freshly initialised template and reads the arrays with
``np.load(..., allow_pickle=False)``: a file cannot run code.
"""

from __future__ import annotations

import functools
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from brax import envs as brax_envs
from brax.training.acme import running_statistics, specs
from brax.training.agents.ppo import networks as ppo_networks
from brax.training.agents.ppo import train as ppo

from jaxflight.envs._compat import brax_compatible

#: PPO settings used by ``jaxflight train`` (CPU-sized: small networks, 10 Hz control).
DEFAULTS = {"num_envs": 256, "episode_length": 300, "unroll_length": 20, "batch_size": 256, "num_minibatches": 8,
            "num_updates_per_batch": 4, "discounting": 0.99, "learning_rate": 3e-4, "entropy_cost": 1e-3,
            "reward_scaling": 1.0, "normalize_observations": True, "clipping_epsilon": 0.2, "gae_lambda": 0.95,
            "max_grad_norm": 1.0}
HIDDEN = (64, 64)


class TrainResult(NamedTuple):
    """make_policy: brax's ``make_policy(params, deterministic)``; params: (normaliser, policy, value);
    metrics: the last evaluation's metrics; config: what ``save_policy`` stores; history: [(steps, metrics)];
    wall_time: seconds inside ``ppo.train`` (compilation included)."""

    make_policy: Callable
    params: Any
    metrics: dict
    config: dict
    history: list
    wall_time: float


def make_networks(observation_size: int, action_size: int, hidden=HIDDEN, value_hidden=HIDDEN):
    """brax PPO networks with observation normalisation and ``hidden`` layer sizes."""
    return ppo_networks.make_ppo_networks(observation_size, action_size,
                                          preprocess_observations_fn=running_statistics.normalize,
                                          policy_hidden_layer_sizes=tuple(hidden),
                                          value_hidden_layer_sizes=tuple(value_hidden))


def train(env_name: str = "jaxflight_level_flight", *, num_timesteps: int, seed: int = 0, hidden=HIDDEN,
          value_hidden=HIDDEN, env_kwargs: dict | None = None, num_evals: int = 5, num_eval_envs: int = 64,
          progress: Callable[[int, dict], None] | None = None, **ppo_kwargs) -> TrainResult:
    """Train a PPO policy on a registered jaxflight environment.

    Args:
      env_name: a brax-registered name (``jaxflight.envs.ENVIRONMENTS``).
      num_timesteps: environment steps (control steps over all lanes).
      seed: PRNG seed of brax's training.
      hidden, value_hidden: MLP layer sizes of the policy and value networks.
      env_kwargs: keyword arguments of the environment class.
      num_evals: evaluations during training (each calls ``progress``).
      progress: ``progress(steps, metrics)``; ``metrics["eval/episode_reward"]`` is the mean return.
      ppo_kwargs: override ``DEFAULTS`` or pass any other ``brax...ppo.train`` argument.
    """
    env_kwargs = dict(env_kwargs or {})
    env = brax_envs.get_environment(env_name, **env_kwargs)
    settings = {**DEFAULTS, **ppo_kwargs}
    history = []

    def progress_fn(steps, metrics):
        history.append((int(steps), {k: float(v) for k, v in metrics.items() if np.ndim(v) == 0}))
        if progress is not None:
            progress(int(steps), metrics)

    network_factory = functools.partial(ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=tuple(hidden),
                                        value_hidden_layer_sizes=tuple(value_hidden))
    start = time.perf_counter()
    with brax_compatible():
        make_policy, params, metrics = ppo.train(environment=env, num_timesteps=int(num_timesteps), seed=int(seed),
                                                 num_evals=int(num_evals), num_eval_envs=int(num_eval_envs),
                                                 network_factory=network_factory, progress_fn=progress_fn,
                                                 **settings)
    wall = time.perf_counter() - start
    config = {"format": "jaxflight-ppo-policy-1", "env_name": env_name, "env_kwargs": env_kwargs,
              "observation_size": int(env.observation_size), "action_size": int(env.action_size),
              "hidden": list(hidden), "value_hidden": list(value_hidden), "num_timesteps": int(num_timesteps),
              "seed": int(seed), "ppo": {k: v for k, v in settings.items() if isinstance(v, (int, float, bool))},
              "wall_time_s": wall}
    return TrainResult(make_policy, params, {k: float(v) for k, v in metrics.items() if np.ndim(v) == 0},
                       config, history, wall)


def _template(config: dict):
    obs, act = int(config["observation_size"]), int(config["action_size"])
    nets = make_networks(obs, act, config["hidden"], config["value_hidden"])
    key = jax.random.PRNGKey(0)
    normalizer = running_statistics.init_state(specs.Array((obs,), jnp.dtype("float32")))
    return nets, (normalizer, nets.policy_network.init(key), nets.value_network.init(key))


def _flatten(params) -> dict:
    leaves, _ = jax.tree_util.tree_flatten_with_path(params)
    return {"param/" + jax.tree_util.keystr(path): np.asarray(leaf) for path, leaf in leaves}


def save_policy(path, result: TrainResult | None = None, *, params=None, config: dict | None = None) -> Path:
    """Write a trained policy to ``path`` (.npz): the params' arrays and the JSON configuration."""
    params = result.params if result is not None else params
    config = result.config if result is not None else config
    arrays = _flatten(params)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, config=np.array(json.dumps(config)), **arrays)
    return path


def load_params(path):
    """(params, config) from a ``save_policy`` file (no pickle; keys and shapes checked)."""
    with np.load(path, allow_pickle=False) as data:
        if "config" not in data.files:
            raise ValueError(f"{path}: not a jaxflight policy file (no 'config' entry); write it with save_policy")
        config = json.loads(str(data["config"]))
        if config.get("format") != "jaxflight-ppo-policy-1":
            raise ValueError(f"{path}: unknown policy format {config.get('format')!r}")
        _, template = _template(config)
        leaves, treedef = jax.tree_util.tree_flatten_with_path(template)
        values = []
        for p, leaf in leaves:
            k = "param/" + jax.tree_util.keystr(p)
            if k not in data.files:
                raise ValueError(f"{path}: missing array {k!r}: the file does not match its configuration")
            v = data[k]
            if v.shape != np.shape(leaf):
                raise ValueError(f"{path}: array {k!r} has shape {v.shape}, expected {np.shape(leaf)}")
            values.append(jnp.asarray(v, dtype=jnp.result_type(leaf)))
    return jax.tree_util.tree_unflatten(treedef, values), config


def load_policy(path, deterministic: bool = True):
    """(policy, config): ``policy(obs, key) -> (action, extras)`` of a saved file, and its configuration."""
    params, config = load_params(path)
    nets, _ = _template(config)
    return ppo_networks.make_inference_fn(nets)(params, deterministic=deterministic), config


def make_env(config: dict):
    """The environment a policy was trained on (from its configuration)."""
    return brax_envs.get_environment(config["env_name"], **config.get("env_kwargs", {}))
