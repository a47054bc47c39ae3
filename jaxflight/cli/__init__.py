"""The ``jaxflight`` command. Each subcommand lives in its own module.

A subcommand module defines ``register(subparsers)``, which adds its parser
and sets ``func`` (called with the parsed ``argparse.Namespace``; returns an
exit code). Modules are imported lazily so ``jaxflight --help`` stays fast and
a missing optional dependency only disables its own subcommand.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

#: subcommand name -> module defining ``register(subparsers)``.
SUBCOMMANDS = {
    "simulate": "jaxflight.cli.simulate",
    "montecarlo": "jaxflight.cli.montecarlo",
    "trim": "jaxflight.cli.trim",
    "fit": "jaxflight.cli.fit",
    "train": "jaxflight.cli.train",
    "bench": "jaxflight.cli.bench",
    "fly": "jaxflight.cli.fly",
    "view": "jaxflight.cli.view",
}


def configure_cpu(host_devices: int | None = None) -> None:
    """XLA:CPU flags measured to help this simulator (see README), each only where XLA_FLAGS names none.

    512-bit vectors (AVX-512 machines; harmless elsewhere) and, when ``host_devices`` is given,
    the CPU split into that many XLA host devices (what ``jax.sharding`` spreads a batch over).
    XLA reads the flags when JAX first starts a backend, so call this before any computation.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_prefer_vector_width" not in flags:
        flags += " --xla_cpu_prefer_vector_width=512"
    if host_devices is not None and "xla_force_host_platform_device_count" not in flags:
        flags += f" --xla_force_host_platform_device_count={max(int(host_devices), 1)}"
    os.environ["XLA_FLAGS"] = flags.strip()


AIRCRAFT_HELP = "a shipped aircraft ('bourg', 'bourg-seed', 'c172') or the path of an aircraft TOML file"


def aircraft_from_spec(spec: str, flag: str = "--aircraft"):
    """The aircraft a CLI flag names: a shipped one (``bourg``, ``bourg-seed``, ``c172``) or a TOML file's path."""
    import jaxflight as jf
    from jaxflight.io.aircraft_file import SHIPPED

    if spec == "bourg":
        return jf.bourg()
    if spec == "bourg-seed":
        return jf.bourg("seed")
    if not os.path.exists(spec) and spec not in SHIPPED:
        raise FileNotFoundError(f"{flag}: no such file {spec!r} (or use one of {', '.join(sorted(SHIPPED))})")
    return jf.load_aircraft(spec)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="jaxflight", description="Batched, differentiable flight simulation in JAX.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in SUBCOMMANDS.values():
        try:
            importlib.import_module(module).register(sub)
        except ModuleNotFoundError as err:
            if err.name != module:
                raise
    return parser


def main(argv: list[str] | None = None) -> int:
    configure_cpu()
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as err:
        print(f"jaxflight {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
