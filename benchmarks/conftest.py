"""Adds what the timings depend on to pytest-benchmark's machine description.

pytest-benchmark records the CPU, the platform and Python; the suite's speed
also depends on numpy/scipy/numba and on how many BLAS threads run (the
Makefile sets one). These go into ``machine_info["sdrepro"]`` of every saved
JSON (``make bench``), so that a baseline says what it was measured with
(``benchmarks/baseline/MACHINE.md`` renders it). Nothing volatile (load,
time) goes here: pytest-benchmark warns when the machine_info of a compared
run differs from the current one.
"""
import os


def pytest_benchmark_update_machine_info(config, machine_info):
    import numba
    import numpy
    import scipy

    blas = numpy.__config__.CONFIG.get("Build Dependencies", {}).get("blas", {})
    machine_info["sdrepro"] = {
        "logical_cores": os.cpu_count(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "numba": numba.__version__,
        "blas": f"{blas.get('name', '?')} {blas.get('version', '')}".strip(),
        "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "(unset)"),
        "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "(unset)"),
        "NUMBA_DISABLE_JIT": os.environ.get("NUMBA_DISABLE_JIT", "0"),
    }
