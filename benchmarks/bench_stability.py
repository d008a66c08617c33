"""Speed of the section-3.3 stability analysis (pytest-benchmark; not run by make test)."""
import numpy as np

from sdrepro import stability as st


def test_bench_jacobian(benchmark):
    layer = st.SlidingLayer()
    layer.jacobian()  # warm-up (numba compile of the pair-block kernel)
    benchmark(layer.jacobian)


def test_bench_critical_rate(benchmark):
    jac = st.SlidingLayer().jacobian()
    benchmark(st.critical_gdot_star, jac)


def test_bench_map_point(benchmark):
    st.SlidingLayer().jacobian()
    benchmark(lambda: st.critical_gdot_star(st.SlidingLayer(tau=30.0, phi_a=0.7).jacobian()))


def test_bench_summary(benchmark):
    st.SlidingLayer().jacobian()
    result = benchmark.pedantic(st.stability_summary, rounds=2, iterations=1, warmup_rounds=0)
    assert np.isfinite(result["critical_shear_rate"])
