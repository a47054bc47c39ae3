"""``python -m benchmarks [--quick] | gate | report FILE | gpu``: see benchmarks/README.md.

XLA reads its flags when JAX is first imported, so they are set here, before anything imports
JAX: 512-bit vectors on AVX-512 CPUs and one XLA host device per core (the suite shards its
batches over them), unless XLA_FLAGS already names them. The GPU run leaves the flags alone.
"""

import os
import sys


def _cpu_flags() -> None:
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_prefer_vector_width" not in flags:
        flags += " --xla_cpu_prefer_vector_width=512"
    if "xla_force_host_platform_device_count" not in flags:
        flags += f" --xla_force_host_platform_device_count={os.cpu_count() or 1}"
    os.environ["XLA_FLAGS"] = flags.strip()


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
