"""The accuracy atlas (issue 17 items 1-2; ``make accuracy``): error and cost of every
numerical knob, the N1/N2 verdicts, and the standard the atlas picks.

The protocol is :mod:`sdrepro.protocols.atlas` (knobs, reference, observables, run lengths,
the standard's rule). Outputs in ``results/accuracy/`` (``--results DIR``, or ``--out``):
``atlas.json`` (the points), ``pareto_<observable>.png``, ``verdicts.json`` (N1, N2),
``standard.json`` (the rule's thresholds and choice), ``results/accuracy/atlas.md`` (the README table);
``--readme README.md`` also writes that table into the README's "Accuracy atlas" section.
An interrupted run resumes: rerun the same command. ``--full``: the long version.
Exit status 1 when N1 or N2 misses.
"""
from __future__ import annotations

import os

# before numpy: small matrices, busy cores. Without it OpenBLAS threads the 6N x 6N far-field
# inversion, which then costs ~50 ms instead of ~2 ms at N = 25 on a loaded 2-core machine,
# and the atlas's wall times measure the thread contention (T_inv 0.01 most of all).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import asdict  # noqa: E402
from pathlib import Path  # noqa: E402

from sdrepro.paths import figure_dir  # noqa: E402
from sdrepro.protocols import atlas  # noqa: E402
from sdrepro.validation import atomic_write_text  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="accuracy.py", description=__doc__.splitlines()[0])
    p.add_argument("--results", default=None, help="results root (default: sdrepro.paths)")
    p.add_argument("--out", default=None, help="this target's folder (overrides --results)")
    p.add_argument("--full", action="store_true", help="the long version (hours)")
    p.add_argument("--observables", default=None,
                   help="comma-separated subset of " + ", ".join(atlas.OBSERVABLES) +
                        " (default: " + ", ".join(atlas.DEFAULT_OBSERVABLES) + "; --full: all)")
    p.add_argument("--knobs", default=None, help="comma-separated subset of the knobs "
                   "(default: all): " + ", ".join(k.name for k in atlas.KNOBS))
    p.add_argument("--readme", default=None, help="write the table into this README")
    p.add_argument("--ensembles", default=None, help="results root holding the ensembles whose "
                   "spreads set the standard's thresholds (ensemble/figure3, ensemble/figure6; "
                   "default: --results)")
    args = p.parse_args(argv)
    out = Path(args.out).resolve() if args.out else figure_dir("accuracy", "standard", args.results)
    cfg = atlas.AtlasConfig.long(out) if args.full else atlas.AtlasConfig(out)
    obs = cfg.observables if args.observables is None else \
        tuple(o for o in args.observables.split(",") if o)
    knobs = None if args.knobs is None else tuple(k for k in args.knobs.split(",") if k)
    cfg = atlas.AtlasConfig(**{**asdict(cfg), "out": out, "observables": obs, "knobs": knobs})
    t0 = time.time()
    computed = []

    def log(line: str) -> None:
        if line.startswith("  "):  # a point measured now (not read from disk)
            computed.append(line)
        print(line, flush=True)

    table = atlas.numerics_verdicts(cfg)
    points = atlas.run_atlas(cfg, log=log)
    stat = atlas.eta_statistical_error(cfg)
    ens = atlas.ensemble_statistics(args.ensembles if args.ensembles else args.results)
    standard = atlas.choose_standard(points, stat, ensemble=ens)
    standard["eta_only"] = atlas.choose_standard(points, stat, atlas.ETA_OBSERVABLES, ens)["cheapest"]
    atomic_write_text(out / "standard.json", json.dumps(standard, indent=1, default=str) + "\n")
    wall = time.time() - t0
    present = {p.observable for p in points}  # this invocation's and earlier ones' (atlas.json)
    # wall time of the invocations that measured points (a resumed atlas adds its parts)
    timing_path = out / "timing.json"
    timing = json.loads(timing_path.read_text()) if timing_path.is_file() else []
    timing.append({"wall_s": wall, "points_computed": len(computed), "full": args.full,
                   "observables": list(obs)})
    atomic_write_text(timing_path, json.dumps(timing, indent=1) + "\n")
    meta = {"run": f"{'--full' if args.full else 'default'} make accuracy, {len(points)} points; "
                   f"engine wall time of the distinct runs behind them "
                   f"{atlas.distinct_wall_s(points) / 60:.1f} min (every invocation's wall time: "
                   f"timing.json)",
            "run lengths": f"N = 25; eta_ordered {cfg.ordered_duration:g} strain (mean over t >= "
                           f"{cfg.ordered_t_e:g}) at 10 1/s; eta_disordered {cfg.disordered_duration:g} "
                           f"strain at 20 1/s; "
                           + (f"growth_rate {cfg.growth_duration:g} strain at 20 1/s (perturbation "
                              f"{cfg.growth_perturbation:g} a, one history); " if "growth_rate" in present
                              else "growth_rate not run (--full); ")
                           + (f"onset_time {cfg.onset_duration:g} strain, {cfg.histories} histories "
                              f"({cfg.reference_histories} for the reference), perturbation "
                              f"{cfg.onset_perturbation:g} a; " if "onset_time" in present else
                              "onset_time not run (--full); ")
                           + "floquet: lattice, 3 flow maps of one strain period"}
    text = atlas.render_markdown(points, standard, meta)
    atomic_write_text((out / "atlas").with_suffix(".md"), text)  # results/accuracy/atlas.md
    if args.readme:
        atlas.update_readme(Path(args.readme), text)
    print(text)
    print(f"outputs in {out}/ ({wall:.0f} s)")
    return table.exit_code


if __name__ == "__main__":
    sys.exit(main())
