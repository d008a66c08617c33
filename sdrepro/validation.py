"""Paper claims, their acceptance bands, and verdicts.

The claims of the paper live in ``reference_data/claims.toml`` (one table per
claim, grouped by topic, each with the paper's value, the acceptance band, the
section and a quote). Bands are copied from the project brief and never
widened. Every reproduction script and test turns measured values into
verdicts through :func:`judge` and writes them with :class:`VerdictTable`, so
all results share one layout::

    {"verdicts": {"S3_critical_shear_rate": {"value": 21.3, "band": [32, 48],
                  "verdict": "deviation", "reason": "..."}}, ...}

Verdicts:

* ``pass``: the measured value lies in the band (inclusive), or a qualitative
  claim's rule holds;
* ``miss``: it does not, and no documented deviation exists;
* ``deviation``: it does not, and ``reference_data/deviations.toml`` documents
  why (measured value, evidence). A deviation is still not a pass; it is a
  finding that has been investigated;
* ``not run``: the runs this claim needs were not part of this run set (e.g. Z1
  without N = 81 and 100); neither a pass nor a miss (see :func:`not_run`).

The rules that turn runs into measured values (the disorder and critical-rate
rules, psi thresholds, T_e tolerance, fit floors, ...) live beside the claims in
``reference_data/rules.toml``, one entry per parameter with its value, unit,
meaning and source, read by :func:`load_rules` (the only loader) and used by the
protocols (:mod:`sdrepro.protocols`) and the evaluators (:mod:`sdrepro.evaluate`).
"""
from __future__ import annotations

import importlib.resources
import functools
import json
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from sdrepro.io import atomic_write_text  # the one atomic writer (0666 less the umask); re-exported
from sdrepro.paths import checkout_root

VERDICTS = ("pass", "miss", "deviation", "not run")


#: Where a non-editable install carries ``reference_data/`` (copied there by ``setup.py``'s
#: build hook; the repository keeps one copy, at its top level).
PACKAGED_REFERENCE = ("data", "reference")


def reference_dir() -> Path:
    """Location of the claims tables (``claims.toml``, ``deviations.toml``, ...).

    In this order:

    1. ``$SDREPRO_REFERENCE_DATA``, when set (it must hold ``claims.toml``);
    2. ``reference_data/`` of the checkout this package was imported from (an
       editable install, or running from the repository);
    3. ``sdrepro/data/reference/`` inside an installed (non-editable) package,
       found with :mod:`importlib.resources`.
    """
    env = os.environ.get("SDREPRO_REFERENCE_DATA")
    if env:
        path = Path(env)
        if not (path / "claims.toml").is_file():
            raise FileNotFoundError(
                f"SDREPRO_REFERENCE_DATA={env!r} holds no claims.toml: point it at a folder "
                "holding claims.toml (such as the repository's reference_data/) or unset it"
            )
        return path
    root = checkout_root()
    if root is not None and (root / "reference_data" / "claims.toml").is_file():
        return root / "reference_data"
    packaged = importlib.resources.files("sdrepro").joinpath(*PACKAGED_REFERENCE)
    if packaged.joinpath("claims.toml").is_file():
        if not isinstance(packaged, Path):
            raise FileNotFoundError(
                f"the installed sdrepro's reference data ({packaged}) is not on the file system "
                "(a zipped install): install sdrepro unzipped or set SDREPRO_REFERENCE_DATA"
            )
        return packaged
    where = f"the checkout's {root / 'reference_data'}" if root is not None else "no checkout"
    raise FileNotFoundError(
        f"reference data not found: {where}, and the installed package's {packaged} holds no "
        "claims.toml; reinstall sdrepro (pip install .) or set SDREPRO_REFERENCE_DATA to the "
        "folder holding claims.toml"
    )


@dataclass(frozen=True)
class Claim:
    """One quantitative or qualitative claim of the paper.

    Attributes:
        id: claim identifier, e.g. ``"S3_critical_shear_rate"``.
        group: topic table it belongs to (``"stability"``, ``"viscosity"``, ...).
        paper: the paper's value or statement.
        band: inclusive acceptance interval ``(lo, hi)``, or None for qualitative claims.
        unit: unit of the compared value ("" if dimensionless).
        kind: what exactly is compared.
        section: where in the paper.
        quote: the paper's words.
        extra: any further fields (``gdot``, ``band_halfwidth``, ...).
    """

    id: str
    group: str
    paper: Any
    band: tuple[float, float] | None
    unit: str
    kind: str
    section: str
    quote: str
    extra: dict = field(default_factory=dict)


_KNOWN = {"paper", "band", "unit", "kind", "section", "quote"}


def load_claims(path: str | Path | None = None) -> dict[str, Claim]:
    """Read every claim of ``claims.toml`` into a mapping id -> :class:`Claim`."""
    path = Path(path) if path is not None else reference_dir() / "claims.toml"
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    claims: dict[str, Claim] = {}
    for group, table in data.items():
        for cid, entry in table.items():
            band = entry.get("band")
            if band is not None:
                if len(band) != 2 or not band[0] <= band[1]:
                    raise ValueError(f"{path}: claim {cid}: band must be [lo, hi] with lo <= hi")
                band = (float(band[0]), float(band[1]))
            claims[cid] = Claim(
                id=cid,
                group=group,
                paper=entry.get("paper"),
                band=band,
                unit=entry.get("unit", ""),
                kind=entry.get("kind", ""),
                section=entry.get("section", ""),
                quote=entry.get("quote", ""),
                extra={k: v for k, v in entry.items() if k not in _KNOWN},
            )
    return claims


def load_deviations(path: str | Path | None = None) -> dict[str, dict]:
    """Documented deviations: claim id -> {"reason": ..., "evidence": ...}."""
    path = Path(path) if path is not None else reference_dir() / "deviations.toml"
    if not Path(path).is_file():
        return {}
    with open(path, "rb") as fh:
        return tomllib.load(fh)


@dataclass(frozen=True)
class Rule:
    """One rule parameter of ``reference_data/rules.toml``: how a value is measured.

    Attributes:
        id: entry name, e.g. ``"psi_disordered"``.
        table: the table it belongs to (``"sequential"``, ``"system_size"``,
            ``"evaluators"``, ``"onset"``).
        value: the parameter (number, string, bool or list).
        unit: its unit ("" if dimensionless).
        meaning: what it controls.
        source: the paper section it comes from, or the project's reason.
    """

    id: str
    table: str
    value: Any
    unit: str
    meaning: str
    source: str


_RULE_FIELDS = ("value", "unit", "meaning", "source")


def load_rules(path: str | Path | None = None) -> dict[str, dict[str, Rule]]:
    """Every rule of ``rules.toml``: table -> entry name -> :class:`Rule`.

    The protocols (:mod:`sdrepro.protocols`) and the evaluators
    (:mod:`sdrepro.evaluate`) take their rule parameters from here and
    nowhere else. Read once per path and cached (the file is reference data).

    Raises:
        ValueError: naming the entry when a field is missing or unknown.
    """
    path = Path(path) if path is not None else reference_dir() / "rules.toml"
    return _load_rules_cached(str(path.resolve()))


@functools.lru_cache(maxsize=8)
def _load_rules_cached(path: str) -> dict[str, dict[str, Rule]]:
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    rules: dict[str, dict[str, Rule]] = {}
    for table, entries in data.items():
        if not isinstance(entries, dict):
            raise ValueError(f"{path}: {table}: expected a table of rule entries, got "
                             f"{type(entries).__name__}")
        rules[table] = {}
        for name, entry in entries.items():
            if not isinstance(entry, dict):
                raise ValueError(f"{path}: [{table}.{name}]: expected a table with fields "
                                 f"{', '.join(_RULE_FIELDS)}")
            missing = [f for f in _RULE_FIELDS if f not in entry]
            extra = sorted(set(entry) - set(_RULE_FIELDS))
            if missing or extra:
                raise ValueError(f"{path}: [{table}.{name}]: "
                                 + (f"missing field(s) {', '.join(missing)}" if missing else "")
                                 + ("; " if missing and extra else "")
                                 + (f"unknown field(s) {', '.join(extra)}" if extra else "")
                                 + f"; each rule has exactly {', '.join(_RULE_FIELDS)}")
            rules[table][name] = Rule(name, table, entry["value"], str(entry["unit"]),
                                      str(entry["meaning"]), str(entry["source"]))
    return rules


def rule(table: str, name: str) -> Any:
    """The value of rule ``[table.name]`` of ``rules.toml`` (:func:`load_rules`)."""
    rules = load_rules()
    if table not in rules or name not in rules[table]:
        raise KeyError(f"unknown rule [{table}.{name}]; see reference_data/rules.toml")
    return rules[table][name].value


@dataclass(frozen=True)
class Verdict:
    """The verdict on one claim."""

    claim_id: str
    value: Any
    band: tuple[float, float] | None
    verdict: str
    reason: str = ""

    def as_dict(self) -> dict:
        return {
            "value": _jsonable(self.value),
            "band": list(self.band) if self.band is not None else None,
            "verdict": self.verdict,
            "reason": self.reason,
        }


def in_band(value: float, band: tuple[float, float]) -> bool:
    """True when ``band[0] <= value <= band[1]`` (False for NaN)."""
    return bool(math.isfinite(value) and band[0] <= value <= band[1])


def judge(
    claim_id: str,
    value: Any,
    *,
    passed: bool | None = None,
    reason: str = "",
    claims: dict[str, Claim] | None = None,
    deviations: dict[str, dict] | None = None,
) -> Verdict:
    """Turn a measured value into a verdict on claim ``claim_id``.

    Args:
        claim_id: an id of ``claims.toml``.
        value: the measured value (a number for banded claims; anything
            JSON-serialisable for qualitative ones).
        passed: for claims without a band, whether the claim's rule (its
            ``kind``) holds. Leave it None for a banded claim measured once
            (the band decides); for a banded claim measured at several points
            (``value`` a mapping or list) use :func:`judge_all_in_band`.
        reason: how the value was obtained / why it passed or failed.
        claims, deviations: preloaded tables (default: read reference_data/).

    Returns:
        A :class:`Verdict`; a miss becomes ``deviation`` only when
        ``deviations.toml`` documents that claim AND the new value matches the
        value recorded there (:func:`matches_record`); otherwise it stays a miss
        whose reason gives the recorded and the new value.
    """
    claims = load_claims() if claims is None else claims
    if claim_id not in claims:
        raise KeyError(f"unknown claim id {claim_id!r}; see reference_data/claims.toml")
    claim = claims[claim_id]
    if claim.band is not None and passed is None:
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise TypeError(f"claim {claim_id} has a band; value must be a number, got {value!r}")
        ok = in_band(number, claim.band)
    elif passed is not None:
        ok = bool(passed)
    else:
        raise ValueError(f"claim {claim_id} has no band: pass passed=True/False from its rule")
    if ok:
        return Verdict(claim_id, value, claim.band, "pass", reason)
    deviations = load_deviations() if deviations is None else deviations
    if claim_id in deviations:
        entry = deviations[claim_id]
        matched, why = matches_record(entry, value)
        if matched:
            note = entry.get("reason", "")
            return Verdict(claim_id, value, claim.band, "deviation", "; ".join(x for x in (reason, note) if x))
        return Verdict(claim_id, value, claim.band, "miss",
                       "; ".join(x for x in (reason, f"not the documented deviation: {why}") if x))
    return Verdict(claim_id, value, claim.band, "miss", reason)


def normalise_key(k: Any) -> str:
    """Normalised mapping key: numbers (and numeric strings) as ``%g``, so 30.0 == "30"."""
    try:
        return f"{float(k):g}"
    except (TypeError, ValueError):
        return str(k)


def _compare(recorded: Any, new: Any, tol: float, rtol: float, path: str) -> str | None:
    """None when ``new`` matches ``recorded`` (numbers within ``tol + rtol |recorded|``;
    booleans and strings exactly; mappings on every recorded key; lists elementwise and of
    equal length), else the first difference as text."""
    where = path or "value"
    if isinstance(recorded, dict):
        if not isinstance(new, dict):
            return f"{where}: recorded a mapping, got {new!r}"
        got = {normalise_key(k): v for k, v in new.items()}
        for k, rv in recorded.items():
            if normalise_key(k) not in got:
                return f"{where}[{k}]: recorded {rv!r}, not measured"
            diff = _compare(rv, got[normalise_key(k)], tol, rtol, f"{where}[{k}]")
            if diff:
                return diff
        return None
    if isinstance(recorded, (list, tuple)):
        if not isinstance(new, (list, tuple)) or len(new) != len(recorded):
            return f"{where}: recorded {list(recorded)!r}, got {new!r}"
        for i, (rv, nv) in enumerate(zip(recorded, new)):
            diff = _compare(rv, nv, tol, rtol, f"{where}[{i}]")
            if diff:
                return diff
        return None
    if isinstance(recorded, bool) or isinstance(recorded, str):
        return None if new == recorded else f"{where}: recorded {recorded!r}, got {new!r}"
    try:
        r, n = float(recorded), float(new)
    except (TypeError, ValueError):
        return f"{where}: recorded {recorded!r}, got {new!r}"
    if math.isfinite(n) and abs(n - r) <= tol + rtol * abs(r):
        return None
    return f"{where}: recorded {r:.6g} (tolerance {tol:g} + {rtol:g} x |recorded|), got {n:.6g}"


def matches_record(entry: dict, value: Any) -> tuple[bool, str]:
    """Whether ``value`` is the value a deviation entry documents.

    A deviation documents one measured value, not a region: an entry of
    ``deviations.toml`` records it as ``value`` (a number, list or table shaped like the
    judged value, or a subset of its keys) with ``tolerance`` (absolute) and/or
    ``rel_tolerance``, or as ``range = [lo, hi]`` for a number. A value far from the
    record is a miss, not the documented deviation. Returns ``(matched, reason)``.
    """
    if "range" in entry:
        lo, hi = (float(x) for x in entry["range"])
        try:
            n = float(value)
        except (TypeError, ValueError):
            return False, f"recorded range [{lo:g}, {hi:g}], got {value!r}"
        ok = math.isfinite(n) and lo <= n <= hi
        return ok, f"recorded range [{lo:g}, {hi:g}], got {n:.6g}"
    if "value" not in entry:
        return False, "the deviation entry records no measured value ('value' or 'range')"
    tol = float(entry.get("tolerance", 0.0))
    rtol = float(entry.get("rel_tolerance", 0.0))
    diff = _compare(entry["value"], value, tol, rtol, "")
    return diff is None, diff or "matches the recorded value"


def not_run(claim_id: str, reason: str, *, claims: dict[str, Claim] | None = None) -> Verdict:
    """Verdict for a claim whose runs are not in this run set (``reason`` says which)."""
    claims = load_claims() if claims is None else claims
    if claim_id not in claims:
        raise KeyError(f"unknown claim id {claim_id!r}; see reference_data/claims.toml")
    return Verdict(claim_id, None, claims[claim_id].band, "not run", reason)


def judge_all_in_band(claim_id: str, values: dict, *, reason: str = "", claims=None, deviations=None) -> Verdict:
    """Verdict on a banded claim that must hold at every point of ``values``.

    ``values`` maps a label (e.g. a shear rate) to the measured number; the
    claim passes when every number lies in the claim's band.
    """
    claims = load_claims() if claims is None else claims
    if claim_id not in claims:
        raise KeyError(f"unknown claim id {claim_id!r}; see reference_data/claims.toml")
    band = claims[claim_id].band
    if band is None:
        raise ValueError(f"claim {claim_id} has no band; use judge(..., passed=...)")
    if not values:
        raise ValueError(f"claim {claim_id}: no values to judge")
    ok = all(in_band(float(v), band) for v in values.values())
    return judge(claim_id, dict(values), passed=ok, reason=reason, claims=claims, deviations=deviations)


class VerdictTable:
    """An ordered collection of verdicts for one reproduction, with writers."""

    def __init__(self, name: str, verdicts: Iterable[Verdict] = (), meta: dict | None = None):
        self.name = name
        self.verdicts: list[Verdict] = list(verdicts)
        self.meta = dict(meta or {})

    def add(self, verdict: Verdict) -> Verdict:
        self.verdicts.append(verdict)
        return verdict

    @property
    def all_passed(self) -> bool:
        return all(v.verdict == "pass" for v in self.verdicts)

    @property
    def misses(self) -> list[Verdict]:
        return [v for v in self.verdicts if v.verdict == "miss"]

    def finish(self, out: str | Path, note: str = "") -> int:
        """The end of every reproduction script: write ``out/verdicts.json``, print the table
        and where the outputs are (after ``note``), and return :attr:`exit_code`."""
        out = Path(out)
        self.write_json(out / "verdicts.json")
        print(self.format())
        print(f"{note}outputs in {out}/")
        return self.exit_code

    @property
    def exit_code(self) -> int:
        """1 when any claim misses, else 0 (pass, deviation and not run are not misses)."""
        return 1 if self.misses else 0

    def as_dict(self) -> dict:
        return {
            "name": self.name,
            "meta": _jsonable(self.meta),
            "verdicts": {v.claim_id: v.as_dict() for v in self.verdicts},
        }

    def write_json(self, path: str | Path) -> Path:
        return atomic_write_text(path, json.dumps(self.as_dict(), indent=2) + "\n")

    def format(self) -> str:
        """Plain-text table, one line per claim."""
        lines = [f"{self.name}: verdicts"]
        for v in self.verdicts:
            band = "" if v.band is None else f"[{v.band[0]:g}, {v.band[1]:g}]"
            lines.append(f"  {v.claim_id:32s} {v.verdict.upper():9s} value={_short(v.value):>14s} band={band:18s} {v.reason}")
        return "\n".join(lines)


#: Order of the verdict columns of the report's totals.
REPORT_ORDER = ("pass", "deviation", "miss", "not run")

#: Longest reason shown in the report's table (the full text stays in the verdict JSON).
REPORT_REASON_CHARS = 90


def collect_report(results_dir: str | Path) -> str:
    """Markdown report of every ``verdicts.json`` under ``results_dir``.

    It opens with the totals: one row per result folder (a figure at one fidelity)
    with its counts of pass / deviation / miss / not run, and a row of the grand
    totals. Then one row per claim: result, claim, paper value, band, ours,
    verdict, the fidelity and wall time of the runs behind it (from the table's
    ``meta``: ``fidelity`` and ``wall_s_total_runs`` or ``wall_s``), and the
    reason. Values are short numbers (:func:`short_value`: a mapping or list of
    numbers as its min–max), reasons their first line cut to
    :data:`REPORT_REASON_CHARS` (:func:`one_line`); the full values and reasons
    are in each folder's ``verdicts.json``, named under the table.
    """
    results_dir = Path(results_dir)
    claims = load_claims()
    tables = []
    for path in sorted(results_dir.glob("*/verdicts.json")):
        data = json.loads(path.read_text())
        meta = data.get("meta", {}) or {}
        tables.append((path, meta, data.get("verdicts", {}) or {}))

    totals_head = "| result | fidelity | " + " | ".join(REPORT_ORDER) + " | claims |"
    rows = ["# sdrepro report", "", "## Totals", "", totals_head,
            "|---|---|" + "---:|" * (len(REPORT_ORDER) + 1)]
    grand = {k: 0 for k in REPORT_ORDER}
    other = 0
    for path, meta, verdicts in tables:
        counts = {k: 0 for k in REPORT_ORDER}
        for v in verdicts.values():
            if v.get("verdict") in counts:
                counts[v.get("verdict")] += 1
            else:
                other += 1
        for k in REPORT_ORDER:
            grand[k] += counts[k]
        rows.append(f"| {path.parent.name} | {meta.get('fidelity', '')} | "
                    + " | ".join(str(counts[k]) for k in REPORT_ORDER) + f" | {len(verdicts)} |")
    rows.append("| **all** | | " + " | ".join(f"**{grand[k]}**" for k in REPORT_ORDER)
                + f" | **{sum(grand.values()) + other}** |")
    if other:
        rows.append("")
        rows.append(f"{other} verdict(s) with an unknown verdict string (not one of {', '.join(REPORT_ORDER)}).")
    rows += ["", "## Claims", "",
             "| result | claim | paper | band | ours | verdict | fidelity | wall [s] | reason |",
             "|---|---|---|---|---|---|---|---|---|"]
    for path, meta, verdicts in tables:
        fidelity = meta.get("fidelity", "")
        wall = meta.get("wall_s_total_runs", meta.get("wall_s", ""))
        wall = f"{wall:.0f}" if isinstance(wall, (int, float)) else str(wall)
        for cid, v in verdicts.items():
            paper = claims[cid].paper if cid in claims else "?"
            band = "" if v.get("band") is None else f"[{v['band'][0]:g}, {v['band'][1]:g}]"
            rows.append(f"| {path.parent.name} | {cid} | {_cell(short_value(paper))} | {band} "
                        f"| {_cell(short_value(v.get('value')))} | {v.get('verdict')} | {fidelity} | {wall} "
                        f"| {_cell(one_line(v.get('reason', '')))} |")
    rows += ["", "Values and reasons in full: "
             + (", ".join(f"`{p.parent.name}/{p.name}`" for p, _, _ in tables) or "(no verdicts found)") + "."]
    rows += _ensemble_report(results_dir, {p.parent.name: v for p, _, v in tables})
    return "\n".join(rows) + "\n"


#: Folder of the ensembles under the results root (sdrepro.protocols.histories.ENSEMBLE_FOLDER).
ENSEMBLE_FOLDER = "ensemble"


def _ensemble_report(results_dir: Path, single: dict) -> list[str]:
    """The report's ensemble section (issue 14): for each ``ensemble/<result>/verdicts.json``
    (:func:`sdrepro.ensemble.ensemble_table`), one row per claim with the single-history
    verdict of ``<result>/verdicts.json`` (else of the ensemble's history 0, the same
    run) beside the ensemble's median, 16-84 % interval,
    pass fraction, verdict and history-dependent flag; then the critical-rate
    distributions (V4, Z3: the fraction of histories whose critical rate is each rate,
    and the fraction disordering at each rate). Nothing when there is no ensemble."""
    paths = sorted((results_dir / ENSEMBLE_FOLDER).glob("*/verdicts.json"))
    if not paths:
        return []
    rows = ["", "## Ensembles", "",
            "Verdicts over K histories (`reference_data/ensemble.toml`: pass when the band holds "
            "the median and at least half the histories pass; history-dependent when the pass "
            "fraction is in [0.2, 0.8]), beside the single-history verdict of the same result.", "",
            "| result | claim | single history | ours (single) | K | median | 16-84 % | pass fraction "
            "| ensemble | history-dependent |",
            "|---|---|---|---|---:|---|---|---:|---|---|"]
    dists = []
    for path in paths:
        data = json.loads(path.read_text())
        name = path.parent.name
        one = single.get(name)
        meta = data.get("meta") or {}
        label = f"{name} (partial: {meta.get('histories')} of {meta.get('histories_requested')})" \
            if meta.get("partial") else name
        if one is None and (path.parent / "h00" / "verdicts.json").is_file():
            # history 0 is the single-history path (same scenes and seeds)
            one = json.loads((path.parent / "h00" / "verdicts.json").read_text()).get("verdicts", {})
        one = one or {}
        for cid, v in (data.get("verdicts") or {}).items():
            s1 = one.get(cid, {})
            interval = v.get("interval")
            cell = "" if not interval else f"[{short_value(interval[0])}, {short_value(interval[1])}]"
            med = v.get("median")
            if med is None and v.get("per_key"):
                med = {k: s["median"] for k, s in v["per_key"].items() if s}
            frac = v.get("pass_fraction")
            rows.append(f"| {label} | {cid} | {s1.get('verdict', '—')} | {_cell(short_value(s1.get('value')))} "
                        f"| {v.get('histories', '')} | {_cell(short_value(med))} | {cell} "
                        f"| {'' if frac is None else f'{frac:.2f}'} | {v.get('verdict')} "
                        f"| {'yes' if v.get('history_dependent') else 'no'} |")
            if v.get("distribution"):
                dists.append((name, cid, v["distribution"]))
    for name, cid, d in dists:
        grid = d["grid"]
        rows += ["", f"### {name}: {cid} over {d['histories']} histories", "",
                 "| rate [1/s] | " + " | ".join(f"{g:g}" for g in grid) + " | none |",
                 "|---|" + "---:|" * (len(grid) + 1),
                 "| critical rate (fraction of histories) | "
                 + " | ".join(f"{d['critical_fraction'].get(f'{g:g}', 0.0):.2f}" for g in grid)
                 + f" | {d['none_fraction']:.2f} |",
                 "| run disorders (fraction of histories) | "
                 + " | ".join(f"{d['disordering_fraction'][f'{g:g}']:.2f}" if f"{g:g}" in d["disordering_fraction"]
                              else "" for g in grid) + " | |"]
    rows += ["", "Ensembles in full: " + ", ".join(f"`{ENSEMBLE_FOLDER}/{p.parent.name}/{p.name}`" for p in paths) + "."]
    return rows


def short_value(value: Any, digits: int = 4) -> str:
    """A value as a short string for a table cell.

    A number: ``digits`` significant digits. A mapping or list whose values are
    all numbers: ``min–max (n values)`` (one value: that number). Anything else:
    its JSON text, cut to 40 characters with an ellipsis.
    """
    value = _jsonable(value)
    if isinstance(value, bool) or value is None:
        return json.dumps(value)
    if isinstance(value, (int, float)):
        return f"{value:.{digits}g}"
    numbers = None
    if isinstance(value, dict):
        numbers = list(value.values())
    elif isinstance(value, list):
        numbers = value
    if numbers and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in numbers):
        lo, hi = min(numbers), max(numbers)
        if len(numbers) == 1:
            return f"{lo:.{digits}g}"
        return f"{lo:.{digits}g}–{hi:.{digits}g} ({len(numbers)} values)"
    text = value if isinstance(value, str) else json.dumps(value)
    return one_line(text, 40)


def one_line(text: Any, limit: int | None = None) -> str:
    """The first line of ``text`` cut to ``limit`` characters (default
    :data:`REPORT_REASON_CHARS`), ending in an ellipsis when anything was cut."""
    limit = REPORT_REASON_CHARS if limit is None else limit
    text = "" if text is None else str(text)
    lines = text.strip().splitlines()
    first = lines[0].strip() if lines else ""
    cut = len(lines) > 1
    if len(first) > limit:
        first, cut = first[: limit - 1].rstrip(), True
    return first + "…" if cut else first


def _cell(text: str) -> str:
    """Escape a markdown table cell (a '|' would split it)."""
    return text.replace("|", "\\|")


def _short(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    text = json.dumps(_jsonable(value)) if not isinstance(value, str) else value
    return text if len(text) <= 60 else text[:57] + "..."


def _jsonable(value: Any) -> Any:
    try:
        import numpy as np
    except ImportError:  # pragma: no cover
        np = None
    if np is not None and isinstance(value, np.ndarray):
        return value.tolist()
    if np is not None and isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value
