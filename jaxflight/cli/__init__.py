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


#: Environment variable that turns the persistent compilation cache off ("0", "off", "false", "no") or
#: names its folder (any other non-empty value).
COMPILE_CACHE_ENV = "JAXFLIGHT_COMPILE_CACHE"
#: The older, Monte-Carlo-only name of the same switch (still read: "off" or a folder).
_LEGACY_CACHE_ENV = "JAXFLIGHT_COMPILATION_CACHE"
_OFF = ("0", "off", "false", "no")
#: Compilations faster than this [s] are not written to the cache (JAX's default is 1 s: the trim's
#: and the viewer's jits, 0.3-1 s each, would be compiled again at every start).
CACHE_MIN_COMPILE_S = 0.1


def compile_cache_dir(enabled: bool = True, environ=None) -> str | None:
    """The folder of JAX's persistent compilation cache for the ``jaxflight`` command, or None (off).

    Off when ``enabled`` is False (``--no-compile-cache``) or ``$JAXFLIGHT_COMPILE_CACHE`` is "0",
    "off", "false" or "no"; a folder when that variable names one; else
    ``$XDG_CACHE_HOME/jaxflight/jax`` (``~/.cache/jaxflight/jax`` without XDG_CACHE_HOME).
    """
    env = os.environ if environ is None else environ
    value = env.get(COMPILE_CACHE_ENV, env.get(_LEGACY_CACHE_ENV, "")).strip()
    if not enabled or value.lower() in _OFF:
        return None
    if value and value.lower() not in ("1", "on", "true", "yes"):
        return os.path.expanduser(value)
    base = env.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "jaxflight", "jax")


def configure_compile_cache(enabled: bool = True) -> str | None:
    """Point JAX's persistent compilation cache at ``compile_cache_dir(enabled)``; returns the folder or None.

    A second ``jaxflight montecarlo`` or ``jaxflight fly`` then loads its compiled programs from
    disk instead of compiling them (docs/performance.md). Set through JAX's environment
    variables before JAX is imported (so ``jaxflight --help`` does not import it), through
    ``jax.config`` when it already is. An explicit ``JAX_COMPILATION_CACHE_DIR`` wins; off also
    turns off a cache that variable asked for.
    """
    path = compile_cache_dir(enabled)
    settings = ({"jax_enable_compilation_cache": False} if path is None else
                {"jax_enable_compilation_cache": True,
                 "jax_compilation_cache_dir": os.environ.get("JAX_COMPILATION_CACHE_DIR") or path,
                 "jax_persistent_cache_min_compile_time_secs": CACHE_MIN_COMPILE_S})
    if path is not None:
        path = settings["jax_compilation_cache_dir"]
    if "jax" in sys.modules:
        import jax

        for name, value in settings.items():
            jax.config.update(name, value)
    else:
        for name, value in settings.items():
            os.environ[name.upper()] = str(value).lower() if isinstance(value, bool) else str(value)
    return path


AIRCRAFT_HELP = "a shipped aircraft ('bourg', 'bourg-seed', 'c172', 'pa28') or the path of an aircraft TOML file"


def aircraft_from_spec(spec: str, flag: str = "--aircraft"):
    """The aircraft a CLI flag names: a shipped one (``bourg``, ``bourg-seed``, ``c172``, ``pa28``) or a TOML
    file's path."""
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
    parser.add_argument("--no-compile-cache", action="store_true",
                        help="do not keep compiled programs on disk (default: JAX's persistent compilation cache "
                             f"in $XDG_CACHE_HOME/jaxflight/jax or ~/.cache/jaxflight/jax; also {COMPILE_CACHE_ENV}=0)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in SUBCOMMANDS.values():
        try:
            importlib.import_module(module).register(sub)
        except ModuleNotFoundError as err:
            if err.name != module:
                raise
    return parser


def main(argv: list[str] | None = None) -> int:
    from jaxflight.core.compilation import configure_xla

    configure_xla()
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    configure_compile_cache(not args.no_compile_cache)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as err:
        print(f"jaxflight {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
