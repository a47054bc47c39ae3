"""jaxflight's benchmark suite: ``python -m benchmarks`` (see benchmarks/README.md).

The modules here are also importable (``from benchmarks import c_ref``) by the tests and by
``jaxflight bench``; the older scripts (step_throughput.py, trim_throughput.py, ...) still run as
``python benchmarks/<name>.py``.
"""
