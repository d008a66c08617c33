#!/usr/bin/env python
"""Generate sdrepro/data/two_sphere_tables.npz (exact two-sphere scalars).

Run once (a few minutes for M = 600, ~2 GB of memory):

    .venv/bin/python tools/generate_two_sphere_tables.py --M 600

What it does, for the 22 equal-sphere resistance scalars (K&K normalisation):

1. Runs the Jeffrey & Onishi (1984) / Jeffrey (1992) twin-multipole
   recurrences (``sdrepro.hydro.jeffrey_onishi``) to get the power-series
   coefficients C_m of each function in t = 2/r, m <= M.
2. Evaluates the series with the singular part (1/xi, ln 1/xi, xi ln 1/xi)
   summed in closed form (Townsend 2023 eqs. 14-15). After the subtraction
   the coefficients D_m decay like m^-3 but *oscillate* (zero crossings
   spaced ~ sqrt(m)), so the truncated series converges only for
   xi >~ 30/M. There it is exact to ~1e-13.
3. Near contact (xi < XI_SWITCH) the remainder
   R(xi) = F - [g1/xi + g2 ln(1/xi) + g3 xi ln(1/xi)] is represented by its
   regular near-contact expansion
   F0 + a1 xi + sum_{k=2..K} (b_k xi^k ln(1/xi) + a_k xi^k),
   least-squares fitted to the exact series on [XI_FIT_LO, XI_FIT_HI]. The
   oscillating part of D_m contributes only terms ~ exp(-c/xi) to R, far
   below double precision there, so this expansion is the right model; its
   constant F0 is the lubrication constant. The fit is checked by varying K
   (reported as ``f0_spread``) and, in the tests, against the exact
   bispherical series of Stimson & Jeffery, Brenner and Jeffery (X^A, X^C).
4. On [XI_SWITCH, 2] the remainder is stored as Chebyshev coefficients on
   dyadic panels [2^-k, 2^-k+1]; for r >= 4 the plain power series
   (N_FAR terms, t <= 1/2) is used.

The output holds the tables, the raw coefficients and a JSON metadata string
(M, date, generator, fit settings, measured residuals).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sdrepro.hydro import jeffrey_onishi as jo  # noqa: E402
from sdrepro.hydro.jeffrey_onishi import (  # noqa: E402
    EXACT_F0,
    SCALAR_NAMES,
    SINGULAR_COEFFICIENTS,
)

XI_SWITCH_EXP = -4          # near expansion below xi = 2^-4 = 0.0625
XI_FIT_LO = 0.035           # fit window of the near-contact expansion [a]
XI_FIT_HI = 0.25            # (series exact to ~1e-11 there for M = 600)
N_FIT = 400
K_NEAR = 5                  # highest power k in the near expansion
#: Functions whose xi ln(1/xi) coefficient is fitted instead of fixed at the
#: published fraction: for Y^M_12 the series is inconsistent with
#: g3 = 333/2500 (J 64b.4 at lambda = 1); a free fit gives 0.12725(5) (all 21
#: others fit g3 to within 2e-5 of their fractions).
FREE_XI_LOG = ("YM12",)
N_CHEB = 24                 # Chebyshev coefficients per dyadic panel
N_FAR = 80                  # power-series terms used for r >= 4 (t <= 1/2)


def near_basis(xi, K):
    """Columns [1, xi L, xi, xi^2 L, xi^2, ..., xi^K L, xi^K], L = ln(1/xi).

    The xi L column is a correction to the fixed g3 xi L term; it is used
    (fitted) only for the functions in FREE_XI_LOG, else its coefficient is 0.
    """
    xi = np.asarray(xi, dtype=np.float64)
    L = -np.log(xi)
    cols = [np.ones_like(xi)]
    for k in range(1, K + 1):
        cols += [xi**k * L, xi**k]
    return np.stack(cols, axis=-1)


def singular(g, xi):
    g1, g2, g3 = (float(x) for x in g)
    L = -np.log(xi)
    return g1 / xi + g2 * L + g3 * xi * L


def cheb_fit(f, a, b, n):
    """Chebyshev coefficients c_0..c_{n-1} of f on [a, b] (Gauss nodes)."""
    k = np.arange(n)
    x = np.cos(np.pi * (k + 0.5) / n)
    vals = f(0.5 * (b - a) * x + 0.5 * (b + a))
    c = np.array([2.0 / n * np.sum(vals * np.cos(np.pi * j * (k + 0.5) / n)) for j in range(n)])
    c[0] *= 0.5
    return c


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--M", type=int, default=600, help="highest power of t (default 600)")
    ap.add_argument("--out", type=Path, default=ROOT / "sdrepro" / "data" / "two_sphere_tables.npz")
    ap.add_argument("--coeffs", type=Path, default=None,
                    help="reuse raw coefficients saved by an earlier run (npz)")
    args = ap.parse_args(argv)

    t0 = time.time()
    if args.coeffs is not None:
        raw = dict(np.load(args.coeffs))
    else:
        raw = jo.series_coefficients(args.M)
    M = len(next(iter(raw.values()))) - 1
    t_rec = time.time() - t0
    split = jo.split_11_12(raw)
    n = len(SCALAR_NAMES)

    xi_switch = 2.0**XI_SWITCH_EXP
    n_panels = 1 - XI_SWITCH_EXP            # [2^-4,2^-3], ..., [1, 2]
    xi_fit = np.geomspace(XI_FIT_LO, XI_FIT_HI, N_FIT)
    B = near_basis(xi_fit, K_NEAR)

    coeffs = np.zeros((n, M + 1))
    g = np.zeros((n, 3))
    near = np.zeros((n, B.shape[1]))
    panels = np.zeros((n_panels, n, N_CHEB))
    stats = {}
    for i, name in enumerate(SCALAR_NAMES):
        C, parity = split[name]
        coeffs[i] = C
        gi = SINGULAR_COEFFICIENTS[name]
        g[i] = [float(x) for x in gi]

        def remainder(xi, C=C, parity=parity, gi=gi):
            return jo.resummed_series(C, parity, gi, 2.0 / (2.0 + xi)) - singular(gi, xi)

        # truncation estimate of the series at the fit window's low end
        m = np.arange(M + 1)
        sel = (m % 2 == parity) & (m > 0)
        mm = np.maximum(m, 1)
        D = np.where(sel, C - g[i, 0] - 2 * g[i, 1] / mm + 4 * g[i, 2] / (mm * (mm + 2)), 0.0)
        env = np.abs(D[M - 60:]).max()
        t_lo = 2.0 / (2.0 + XI_FIT_LO)
        trunc = float(env * t_lo**M / (1 - t_lo**2))

        R = remainder(xi_fit)

        def fit(K, R=R, name=name):
            Bk = near_basis(xi_fit, K)
            use = np.ones(Bk.shape[1], dtype=bool)
            if name not in FREE_XI_LOG:
                use[1] = False          # xi L fixed by g3
            rhs = R.copy()
            ck = np.zeros(Bk.shape[1])
            if name in EXACT_F0:        # constant known in closed form
                use[0] = False
                ck[0] = EXACT_F0[name]
                rhs = R - EXACT_F0[name]
            sol, *_ = np.linalg.lstsq(Bk[:, use], rhs, rcond=None)
            ck[use] = sol
            return ck, float(np.abs(Bk @ ck - R).max())

        coef, resid = fit(K_NEAR)
        near[i] = coef
        f0_alt = [fit(K)[0][0] for K in (K_NEAR - 1, K_NEAR + 1)]
        for p in range(n_panels):
            hi = 2.0 ** (1 - p)
            panels[p, i] = cheb_fit(remainder, 0.5 * hi, hi, N_CHEB)
        tail = float(np.abs(panels[:, i, -3:]).max())
        stats[name] = {
            "F0": float(coef[0]),
            "xi_log_correction": float(coef[1]),
            "fit_residual_max": resid,
            "f0_spread_K_pm1": float(max(abs(a - coef[0]) for a in f0_alt)),
            "series_truncation_estimate_at_fit_lo": trunc,
            "cheb_last_coeff_max": tail,
        }
        print(f"{name}: F0={coef[0]: .10f} fit_resid={resid:.1e} "
              f"F0 spread={stats[name]['f0_spread_K_pm1']:.1e} trunc={trunc:.1e} cheb_tail={tail:.1e}")

    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                             text=True, check=False).stdout.strip()
    except OSError:
        sha = ""
    meta = {
        "generator": "tools/generate_two_sphere_tables.py",
        "git_head_at_generation": sha,
        "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "M": M,
        "recurrence_seconds": round(t_rec, 1),
        "normalisation": "Kim & Karrila (= Jeffrey & Onishi for equal spheres)",
        "names": list(SCALAR_NAMES),
        "xi_switch": xi_switch,
        "near_basis": "[1, xi L, xi, xi^2 L, xi^2, ..., xi^K L, xi^K], L = ln(1/xi)",
        "free_xi_log": list(FREE_XI_LOG),
        "K_near": K_NEAR,
        "fit_window": [XI_FIT_LO, XI_FIT_HI, N_FIT],
        "n_cheb": N_CHEB,
        "panels": "dyadic [2^-(p+1), 2^-p] * 2 for p = 0..n_panels-1, i.e. [1,2], [0.5,1], ...",
        "n_far": N_FAR,
        "far_region": "r >= 4 (xi >= 2): sum_{m<N_FAR} C_m t^m",
        "stats": stats,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        args.out,
        coeffs=coeffs, g=g, near=near, panels=panels, far=np.ascontiguousarray(coeffs[:, :N_FAR].T),
        xi_switch=np.float64(xi_switch), meta=np.array(json.dumps(meta, indent=1)),
    )
    print(f"wrote {args.out} (M={M}, recurrences {t_rec:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
