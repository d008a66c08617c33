"""``python -m sdrepro stability``: the linear stability analysis of paper section 3.3.

Usage::

    python -m sdrepro stability [--json] [--lubrication NAME] [--rotation translational|torque_free]
    python -m sdrepro stability map [--tau-min 10] [--tau-max 200] [--n-tau 20]
        [--phi-min 0.55] [--phi-max 0.78] [--n-phi 24] [--lubrication NAME]
        [--out results/stability] [--no-plot] [--json]
        [--phi-v 0.57 --radius 0.805e-6 --eta-s 0.14 --debye-length 16.9e-9
         --psi0 0.031 --dielectric 48.65]

The first form prints the summary of :func:`sdrepro.stability.stability_summary`
(``--json``: the full JSON). ``map`` computes gdot_c*(tau, phi_a), writes
``stability_map.{csv,json,png}`` under ``--out`` and, when any SI option is
given (Table-1 style, unspecified fields from Table 1), the critical shear rate
of that suspension in 1/s. Exit codes: 0 success, 2 bad input (the message
names the field).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

#: SI options of ``stability map`` -> SuspensionParameters field.
_SI_FIELDS = {
    "phi_v": "volume fraction [-]",
    "radius": "particle radius a [m]",
    "eta_s": "solvent viscosity [Pa s]",
    "debye_length": "Debye length 1/kappa [m]",
    "psi0": "surface potential [V]",
    "dielectric": "relative dielectric constant [-]",
}


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _clean(value):
    """NaN/inf -> None so that the output is strict JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def dumps(data: dict) -> str:
    """Strict JSON (NaN as null) of a summary."""
    return json.dumps(_clean(json.loads(json.dumps(data, default=_json_default))), indent=2)


def _format_summary(s: dict) -> str:
    lines = [
        "Linear stability of a sliding layer (Dratler et al. 1997, section 3.3)",
        f"  rotation reading       : {s['rotation_reading']['name']} "
        f"({s['rotation_reading']['description']})",
        f"  lubrication model      : {s['lubrication_model']['name']} "
        f"({s['lubrication_model']['description']})",
        f"  integral (14) / R0     : {s['integral_over_R0']:.9f}  (check {s['integral_over_R0_check']:.9f};"
        " paper -29.653358)",
        f"  critical shear rate    : {s['critical_shear_rate']:.4f} 1/s  "
        f"(gdot* = {s['critical_gdot_star']:.4f}; paper ~40 1/s, gdot* ~26.3)",
        f"  neutral mode max |sigma|: {s['neutral_mode_max_abs']:.3e}",
        f"  eigenvector at 100 1/s : {np.round(s['most_unstable_eigenvector_at_100'], 6).tolist()}"
        f"  (sigma = {s['most_unstable_eigenvalue_at_100']:.6f})",
        f"  Jacobian vs 4th-order FD (h=1e-4): {s['jacobian_check']['max']}",
        "  critical shear rate per rotation reading (this lubrication model): "
        + ", ".join(f"{k} {v['critical_shear_rate']:.3f} 1/s" for k, v in s.get("readings", {}).items()),
        "  sensitivity (critical shear rate [1/s] per rotation reading and lubrication model):",
    ]
    for row in s.get("sensitivity", []):
        mark = " (default)" if row["default"] else ""
        val = row["critical_shear_rate"]
        text = f"{val:9.3f}" if isinstance(val, float) and math.isfinite(val) else "      n/a"
        lines.append(f"    {row.get('rotation', ''):14s} {row['model']:22s} {text}  {row['status']}{mark}")
    return "\n".join(lines)


def _parser_summary() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sdrepro stability", description="linear stability, paper 3.3")
    p.add_argument("--json", action="store_true", help="print the full summary as JSON")
    p.add_argument("--lubrication", default=None, help="lubrication model (default: near_field)")
    p.add_argument("--rotation", default=None,
                   help="rotation reading: translational (default, the 4 x 4 of eqs. 15-17) or torque_free")
    return p


def _parser_map() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sdrepro stability map",
                                description="critical dimensionless shear rate gdot_c*(tau, phi_a)")
    p.add_argument("--tau-min", type=float, default=10.0)
    p.add_argument("--tau-max", type=float, default=200.0)
    p.add_argument("--n-tau", type=int, default=20)
    p.add_argument("--phi-min", type=float, default=0.55)
    p.add_argument("--phi-max", type=float, default=0.78)
    p.add_argument("--n-phi", type=int, default=24)
    p.add_argument("--lubrication", default=None)
    p.add_argument("--out", default="results/stability")
    p.add_argument("--no-plot", action="store_true")
    p.add_argument("--json", action="store_true", help="print the map summary as JSON")
    for name, help_text in _SI_FIELDS.items():
        p.add_argument("--" + name.replace("_", "-"), type=float, default=None, help=help_text)
    return p


def _bad(message: str) -> int:
    print(f"sdrepro stability: {message}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    """Entry point (``sdrepro.__main__`` routes ``stability`` here)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "map":
        return _main_map(argv[1:])
    args = _parser_summary().parse_args(argv)
    from sdrepro import stability as st

    try:
        summary = st.stability_summary(args.lubrication or st.DEFAULT_LUBRICATION,
                                       rotation=args.rotation or st.DEFAULT_ROTATION)
    except ValueError as exc:
        return _bad(str(exc))
    print(dumps(summary) if args.json else _format_summary(summary))
    return 0


def map_findings(tau: np.ndarray, phi: np.ndarray, gc: np.ndarray) -> dict:
    """Where the section-3.3 conjectures hold on a gdot_c*(tau, phi_a) grid.

    The dimensional critical rate at fixed suspension properties is
    ``gdot_c*/(gdot*/gdot)`` and ``gdot*/gdot`` depends on neither tau (through
    the Debye length) nor phi_a, so the monotonicity of gdot_c* is that of
    gdot_c. Counts only neighbouring grid points where both values are finite.
    """
    d_tau = np.diff(gc, axis=0)
    d_phi = np.diff(gc, axis=1)
    ok_tau = np.isfinite(d_tau)
    ok_phi = np.isfinite(d_phi)
    dec_tau = (d_tau < 0) & ok_tau
    dec_phi = (d_phi < 0) & ok_phi
    cols_tau = [bool(np.all(d_tau[ok_tau[:, j], j] < 0)) if np.any(ok_tau[:, j]) else None
                for j in range(gc.shape[1])]
    rows_phi = [bool(np.all(d_phi[i, ok_phi[i]] < 0)) if np.any(ok_phi[i]) else None
                for i in range(gc.shape[0])]
    return {
        "decreasing_with_tau_fraction": float(dec_tau.sum() / max(ok_tau.sum(), 1)),
        "decreasing_with_phi_fraction": float(dec_phi.sum() / max(ok_phi.sum(), 1)),
        "decreasing_with_tau_at_phi": dict(zip([f"{p:.4f}" for p in phi], cols_tau)),
        "decreasing_with_phi_at_tau": dict(zip([f"{t:.3f}" for t in tau], rows_phi)),
    }


def _main_map(argv: list[str]) -> int:
    args = _parser_map().parse_args(argv)
    from sdrepro import stability as st
    from sdrepro.parameters import TABLE1, SuspensionParameters
    from sdrepro.validation import atomic_write_text

    if not (0 < args.tau_min <= args.tau_max):
        return _bad(f"--tau-min/--tau-max must satisfy 0 < min <= max, got {args.tau_min}, {args.tau_max}")
    if not (0 < args.phi_min <= args.phi_max < math.pi / 4):
        return _bad(f"--phi-min/--phi-max must satisfy 0 < min <= max < pi/4, got "
                    f"{args.phi_min}, {args.phi_max}")
    if args.n_tau < 1 or args.n_phi < 1:
        return _bad("--n-tau and --n-phi must be >= 1")
    lubrication = args.lubrication or st.DEFAULT_LUBRICATION
    if lubrication not in st.LUBRICATION_MODELS:
        return _bad(f"--lubrication {lubrication!r} is not known; use one of {sorted(st.LUBRICATION_MODELS)}")
    si = {name: getattr(args, name) for name in _SI_FIELDS if getattr(args, name) is not None}
    suspension = None
    if si:
        try:
            suspension = SuspensionParameters(**{**TABLE1.as_dict(), **si})
        except ValueError as exc:
            return _bad(str(exc))
    taus = np.geomspace(args.tau_min, args.tau_max, args.n_tau)
    phis = np.linspace(args.phi_min, args.phi_max, args.n_phi)
    smap = st.stability_map(taus, phis, lubrication)
    out = Path(args.out)
    rows = ["tau,phi_a,critical_gdot_star,status"]
    for i, t in enumerate(taus):
        for j, p in enumerate(phis):
            rows.append(f"{t:.6g},{p:.6g},{smap.critical_gdot_star[i, j]:.10g},{smap.status[i, j]}")
    atomic_write_text(out / "stability_map.csv", "\n".join(rows) + "\n")
    result = {
        "lubrication_model": smap.lubrication,
        "rotation_reading": st.DEFAULT_ROTATION,
        "tau": taus.tolist(),
        "phi_a": phis.tolist(),
        "critical_gdot_star": smap.critical_gdot_star.tolist(),
        "status": smap.status.tolist(),
        "findings": map_findings(taus, phis, smap.critical_gdot_star),
        "scaling": ("gdot_c = gdot_c*(tau, phi_a) * 2 pi eps eps0 psi0^2 / (6 pi eta_s a^2): at fixed "
                    "tau and phi_a proportional to eps psi0^2 / (eta_s a^2) (exact in this model)"),
    }
    if suspension is not None:
        result["suspension"] = {**suspension.as_dict(),
                                **st.critical_shear_rate_si(suspension, lubrication)}
    atomic_write_text(out / "stability_map.json", dumps(result) + "\n")
    if not args.no_plot:
        plot_map(smap, out / "stability_map.png",
                 point=(result["suspension"]["tau"], result["suspension"]["phi_a"]) if suspension else None)
    if args.json:
        print(dumps(result))
    else:
        f = result["findings"]
        print(f"stability map ({smap.lubrication}) written to {out}/stability_map.{{csv,json,png}}")
        print(f"  gdot_c* decreasing with tau at {100 * f['decreasing_with_tau_fraction']:.0f}% of grid steps, "
              f"with phi_a at {100 * f['decreasing_with_phi_fraction']:.0f}%")
        if suspension is not None:
            s = result["suspension"]
            print(f"  suspension: tau = {s['tau']:.4g}, phi_a = {s['phi_a']:.4g}, "
                  f"gdot_c* = {s['critical_gdot_star']:.5g}, gdot_c = {s['critical_shear_rate']:.5g} 1/s "
                  f"({s['status']})")
    return 0


def plot_map(smap, path: Path, point=None) -> Path:
    """Contour plot of log10 gdot_c*(tau, phi_a); hatched where unstable at all rates."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sdrepro.analysis.plots import plain_log_ticks

    gc = smap.critical_gdot_star
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    if smap.tau.size > 1 and smap.phi_a.size > 1:
        P, T = np.meshgrid(smap.phi_a, smap.tau)
        levels = np.arange(-3.0, 3.51, 0.25)
        cs = ax.contourf(P, T, np.log10(np.where(np.isfinite(gc), gc, np.nan)), levels=levels,
                         cmap="viridis", extend="both")
        ax.contour(P, T, np.log10(np.where(np.isfinite(gc), gc, np.nan)), levels=levels[::4],
                   colors="k", linewidths=0.5)
        fig.colorbar(cs, ax=ax, label=r"$\log_{10}\,\dot\gamma_c^*$")
        below = np.array(smap.status == "unstable_below_range", dtype=float)
        if below.any():
            ax.contourf(P, T, below, levels=[0.5, 1.5], colors="none", hatches=["//"])
        ax.set_yscale("log")
        plain_log_ticks(ax)
    if point is not None:
        ax.plot([point[1]], [point[0]], "r*", ms=12, label="given suspension")
        ax.legend(loc="lower right")
    ax.set_xlabel(r"$\phi_a$")
    ax.set_ylabel(r"$\tau = a\kappa$")
    ax.set_title(f"critical shear rate of a sliding layer ({smap.lubrication})\n"
                 "hatched: unstable at every $\\dot\\gamma^* \\geq 10^{-3}$", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
