"""Test-session setup: single-threaded BLAS, as `make test`, the CLI and the scripts use.

Must run before numpy is imported. Without it a plain ``pytest`` uses threaded BLAS
in-process while ``python -m sdrepro run`` subprocesses (SIGKILL/resume tests) run
single-threaded, and their bitwise comparisons differ by round-off.
"""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
