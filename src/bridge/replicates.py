"""Replicates: DEM runs of one particle model at one R_n with different seeds, aggregated.

``dembc sweep --seeds 1,2,3`` (and ``dembc pipeline``) runs every (model, R_n) case once per
seed.  :func:`aggregate` groups runs by (model, R_n) and gives, for every numeric result of
``stats.json`` (``phi_peak_deg``, ``phi_res_deg``, ``B``, ``A``, ``C``, ``t_s_d50``,
``eps_v_res``, ... and any key the DEM adds), over the n runs that have a number there:

    mean  = (1/n) sum x_i
    sd    = sqrt( sum (x_i - mean)^2 / (n - 1) )      (sample standard deviation)
    s.e.  = sd / sqrt(n)                              (standard error of the mean)

A null (None) or non-finite value is skipped and counted (``missing``); with n = 1 the
sd and s.e. are None (one seed says nothing about the seed-to-seed scatter), not 0.  Units
are those of the result (degrees, fractions, multiples of d50, SI).  Booleans, strings and
the per-run ``<name>_err`` keys are not aggregated.

:meth:`Aggregate.write` writes ``aggregate.json`` (schema ``dembc.aggregate``) and
``aggregate.csv`` (one row per group and result) atomically.  This module imports only the
standard library, so the report can use it without numpy.
"""
from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping

from dembc_common.files import atomic_write_text, to_jsonable

__all__ = ["SCHEMA", "SCHEMA_VERSION", "JSON_NAME", "CSV_NAME", "ReplicatesError", "Summary",
           "Group", "Aggregate", "summarize", "aggregate", "numeric_results", "read_runs"]

SCHEMA = "dembc.aggregate"
SCHEMA_VERSION = 1
JSON_NAME = "aggregate.json"
CSV_NAME = "aggregate.csv"

#: configuration entries that must agree between the replicates of one group (the seed and
#: the measured void ratio e0 differ by design; the thread count does not change the physics
#: setting); "resolved" is the full ShearBoxConfig the DEM records
_SETTINGS = ("d50", "sigma_n", "box", "mode", "velocity", "density_scaling")
_NOT_SETTINGS = ("seed", "threads")


class ReplicatesError(ValueError):
    """Runs that cannot be aggregated (one line: which runs, why)."""


@dataclass(frozen=True)
class Summary:
    """One result over the replicates of a group: mean, sample sd, s.e. = sd/sqrt(n) (None for
    n < 2), n (runs with a number) and missing (runs with null or no value)."""

    mean: float | None
    sd: float | None
    se: float | None
    n: int
    missing: int = 0

    def to_dict(self) -> dict:
        return {"mean": self.mean, "sd": self.sd, "se": self.se, "n": self.n,
                "missing": self.missing}


@dataclass(frozen=True)
class Group:
    """The replicates of one (model, R_n): their seeds, where they came from, the results."""

    model: str
    Rn: float
    seeds: tuple
    runs: tuple                                              #: labels (paths) of the runs
    values: Mapping[str, Summary] = field(default_factory=dict)

    @property
    def n_runs(self) -> int:
        return len(self.runs)

    def get(self, name: str) -> Summary:
        """The summary of result ``name``; one with n = 0 when no run has it."""
        return self.values.get(name) or Summary(None, None, None, 0, self.n_runs)

    def to_dict(self) -> dict:
        return {"model": self.model, "Rn": self.Rn, "n_runs": self.n_runs,
                "seeds": list(self.seeds), "runs": list(self.runs),
                "results": {k: v.to_dict() for k, v in self.values.items()}}


@dataclass(frozen=True)
class Aggregate:
    """Every (model, R_n) group, by model then rough to smooth; ``names`` the results."""

    groups: tuple
    names: tuple

    @property
    def has_replicates(self) -> bool:
        """Some group holds more than one run."""
        return any(g.n_runs > 1 for g in self.groups)

    def group(self, model: str, Rn: float) -> Group | None:
        for g in self.groups:
            if g.model == model and g.Rn == Rn:
                return g
        return None

    def of_model(self, model: str) -> list[Group]:
        return [g for g in self.groups if g.model == model]

    def to_dict(self) -> dict:
        return {"schema": SCHEMA, "schema_version": SCHEMA_VERSION,
                "statistics": "mean, sample standard deviation sd (n - 1), standard error "
                              "se = sd/sqrt(n) over the runs (seeds) of one model and R_n; "
                              "null values skipped and counted in 'missing'; sd, se null "
                              "for n < 2",
                "groups": [g.to_dict() for g in self.groups]}

    def json_text(self) -> str:
        """``aggregate.json``'s text (strict JSON: a missing value is null)."""
        return json.dumps(to_jsonable(self.to_dict()), indent=2, allow_nan=False) + "\n"

    def csv_text(self) -> str:
        """One row per group and result: model, Rn, quantity, mean, sd, se, n, missing."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["model", "Rn", "quantity", "mean", "sd", "se", "n", "missing", "seeds"])
        for g in self.groups:
            seeds = " ".join(str(s) for s in g.seeds)
            for name in self.names:
                s = g.get(name)
                w.writerow([g.model, repr(g.Rn), name, *(_cell(v) for v in (s.mean, s.sd, s.se)),
                            s.n, s.missing, seeds])
        return buf.getvalue()

    def write(self, folder) -> tuple[Path, Path]:
        """``folder/aggregate.json`` and ``folder/aggregate.csv``, each atomically and only
        when its content changed (a rerun that adds nothing touches neither)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        pj, pc = folder / JSON_NAME, folder / CSV_NAME
        for path, text in ((pj, self.json_text()), (pc, self.csv_text())):
            if _read_text(path) != text:
                atomic_write_text(path, text)
        return pj, pc


def _cell(v) -> str:
    return "" if v is None else repr(float(v))


def _read_text(p: Path) -> str | None:
    try:
        return p.read_text()
    except OSError:
        return None


# ---------------------------------------------------------------------------- statistics
def summarize(values: Iterable) -> Summary:
    """Mean, sample sd, s.e. = sd/sqrt(n) of the finite numbers in ``values``; None and
    non-finite entries are skipped and counted in ``missing``."""
    xs, missing = [], 0
    for v in values:
        if _is_number(v) and math.isfinite(float(v)):
            xs.append(float(v))
        else:
            missing += 1
    n = len(xs)
    if n == 0:
        return Summary(None, None, None, 0, missing)
    mean = math.fsum(xs) / n
    if n == 1:
        return Summary(mean, None, None, 1, missing)
    sd = math.sqrt(math.fsum((x - mean) ** 2 for x in xs) / (n - 1))
    return Summary(mean, sd, sd / math.sqrt(n), n, missing)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def numeric_results(results: Mapping) -> dict:
    """The entries of a stats.json ``results`` section that are aggregated: numbers and
    nulls (a null A, C or t_s is a missing value), not booleans, strings, lists or the per-run
    standard errors ``<name>_err``."""
    return {k: v for k, v in results.items()
            if not k.endswith("_err") and (v is None or _is_number(v))}


# ---------------------------------------------------------------------------- grouping
def _as_dict(run) -> tuple[dict, str]:
    """(stats.json dict, label) of an InterfaceStats (duck-typed) or a stats.json dict."""
    if hasattr(run, "to_dict"):
        return run.to_dict(), str(getattr(run, "label", "") or "")
    if isinstance(run, Mapping):
        return dict(run), str(run.get("path", "") or "")
    raise ReplicatesError(f"not a run: {type(run).__name__}")


def _settings(config: Mapping) -> dict:
    out = {k: config.get(k) for k in _SETTINGS}
    resolved = config.get("resolved")
    if isinstance(resolved, Mapping):
        out["resolved"] = {k: v for k, v in resolved.items() if k not in _NOT_SETTINGS}
    return out


def _check_group(model, rn, members) -> None:
    """Replicates differ in their seed only: the same seed twice, or other settings, is
    refused (ReplicatesError, one line naming both runs)."""
    seen = {}
    first_label, first_settings = members[0][1], _settings(members[0][0]["config"])
    for d, label in members:
        cfg = d["config"]
        seed = cfg.get("seed")
        if seed in seen:
            raise ReplicatesError(f"{model} R_n = {rn:g}: {seen[seed]} and {label} both have "
                                  f"seed {seed}; replicates need different seeds")
        seen[seed] = label
        s = _settings(cfg)
        if s != first_settings:
            diff = sorted(k for k in set(s) | set(first_settings)
                          if s.get(k) != first_settings.get(k))
            if "resolved" in diff:
                r0, r1 = first_settings.get("resolved") or {}, s.get("resolved") or {}
                diff.remove("resolved")
                diff += sorted(k for k in set(r0) | set(r1) if r0.get(k) != r1.get(k))
            raise ReplicatesError(f"{model} R_n = {rn:g}: {first_label} and {label} differ in "
                                  f"{', '.join(diff)}; replicates may differ in the seed only")


def aggregate(runs: Iterable, *, check: bool = True) -> Aggregate:
    """Group ``runs`` (InterfaceStats or stats.json dicts) by (model, R_n) and summarize every
    numeric result (:func:`summarize`).  ``check``: the replicates of a group must have
    different seeds and the same settings (:class:`ReplicatesError` otherwise); the report,
    which must never fail, passes False."""
    groups: dict = {}
    names: dict = {}
    for run in runs:
        d, label = _as_dict(run)
        cfg = d.get("config") or {}
        try:
            key = (str(cfg["model"]), float(cfg["Rn"]))
        except (KeyError, TypeError, ValueError):
            raise ReplicatesError(f"{label or 'a run'}: config has no model and R_n") from None
        groups.setdefault(key, []).append((d, label))
        for k in numeric_results(d.get("results") or {}):
            names.setdefault(k, None)
    out = []
    for (model, rn), members in sorted(groups.items(), key=lambda t: (t[0][0], -t[0][1])):
        if check:
            _check_group(model, rn, members)
        members = sorted(members, key=lambda t: (_seed_key(t[0]), t[1]))
        values = {k: summarize((m[0].get("results") or {}).get(k) for m in members)
                  for k in names}
        out.append(Group(model, rn, tuple(m[0]["config"].get("seed") for m in members),
                         tuple(m[1] for m in members), values))
    return Aggregate(tuple(out), tuple(names))


def _seed_key(d) -> tuple:
    s = (d.get("config") or {}).get("seed")
    return (0, s) if _is_number(s) else (1, 0)


def read_runs(paths: Iterable) -> tuple[list, list[dict]]:
    """The runs (:class:`~bridge.stats.InterfaceStats`) of the ``stats.json`` files (or run
    folders) in ``paths`` that exist, and those breaking the contract as ``{"path", "error"}``
    (one line each): unfinished cases are not runs, broken ones are left out, named."""
    from .stats import InterfaceStats

    runs, bad = [], []
    for p in paths:
        p = Path(p)
        if p.is_dir():
            p = p / "stats.json"
        if not p.is_file():
            continue
        try:
            runs.append(InterfaceStats.read(p))
        except ValueError as exc:                   # StatsError (one line), bad JSON
            bad.append({"path": str(p), "error": str(exc).strip().splitlines()[0]})
    return runs, bad
