"""``python -m benchmarks [--quick] | gate | report FILE | gpu``: see benchmarks/README.md.

XLA reads its flags when JAX is first imported, so they are set here, before anything imports
JAX: 512-bit vectors on AVX-512 CPUs and one XLA host device per core (the suite shards its
batches over them), unless XLA_FLAGS already names them. The GPU run leaves the flags alone.
"""

import os
import sys


def _cpu_flags() -> None:
    from jaxflight.core.compilation import configure_xla

    configure_xla(host_devices=os.cpu_count() or 1)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    cmd = argv[0] if argv and not argv[0].startswith("-") else None
    if cmd == "gpu":
        from benchmarks import gpu

        return gpu.main(argv[1:])
    if cmd == "report":
        from benchmarks import report

        return report.main(argv[1:])
    _cpu_flags()
    if cmd == "gate":
        from benchmarks import gate

        return gate.main(argv[1:])
    if cmd is not None:
        print(f"python -m benchmarks: unknown subcommand {cmd!r} (use gate, report, gpu, or options)",
              file=sys.stderr)
        return 2
    from benchmarks import suite

    return suite.main(argv)


if __name__ == "__main__":
    sys.exit(main())
