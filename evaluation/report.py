"""Write results: profile CSV, metrics JSON, metrics tables (all written atomically)."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from problems.files import atomic_write_text


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, np.generic):
        return _clean(value.item())
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    return value


def profile_csv(result) -> str:
    """``s,v,a,jerk,t`` rows; ``nan`` for a jerk the model does not define, ``inf`` after a stall."""
    buf = io.StringIO()
    buf.write("s,v,a,jerk,t\n")
    for row in zip(result.s, result.v, result.a, result.jerk, result.t):
        buf.write(",".join(_fmt(x) for x in row) + "\n")
    return buf.getvalue()


def _fmt(x: float) -> str:
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return repr(float(x))


def write_profile(result, path: str | Path) -> Path:
    """Write ``result``'s profile as CSV (header ``s,v,a,jerk,t``)."""
    return atomic_write_text(path, profile_csv(result))


def write_metrics_json(result, path: str | Path) -> Path:
    """Write ``result.summary()`` as JSON (inf/NaN as ``null``)."""
    return atomic_write_text(path, json.dumps(_clean(result.summary()), indent=2) + "\n")


#: Columns of metrics.csv, in order.
METRIC_COLUMNS = (
    "scenario", "formulation", "solver", "status", "safe", "objective", "travel_time_s", "moving_time_s", "max_v_violation",
    "max_a_violation", "max_jerk_violation", "max_dynamics_residual", "max_jerk", "min_jerk", "max_abs_a",
    "min_obstacle_gap_m", "standstill_accel_jumps", "stalled_at_s", "build_time_s", "filter_time_s",
    "precheck_time_s", "solve_time_s", "iterations", "message",
)


def metrics_rows(results: Iterable) -> list[dict[str, Any]]:
    """One flat row per result with :data:`METRIC_COLUMNS` (gaps joined with ';')."""
    rows = []
    for r in results:
        summary = _clean(r.summary())
        gaps = summary.get("min_obstacle_gap_m") or []
        summary["min_obstacle_gap_m"] = ";".join("" if g is None else f"{g:.6g}" for g in gaps)
        rows.append({k: summary.get(k) for k in METRIC_COLUMNS})
    return rows


def write_csv(rows: Sequence[dict[str, Any]], path: str | Path, columns: Sequence[str] | None = None) -> Path:
    """Write dict rows as CSV; ``None`` becomes an empty cell."""
    columns = list(columns or (rows[0].keys() if rows else []))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    w.writeheader()
    for row in rows:
        w.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in columns})
    return atomic_write_text(path, buf.getvalue())


def markdown_table(rows: Sequence[dict[str, Any]], columns: Sequence[str], floatfmt: str = ".4g") -> str:
    """A GitHub-flavoured Markdown table of ``rows``."""
    def cell(v: Any) -> str:
        if v is None:
            return "-"
        if isinstance(v, float):
            return format(v, floatfmt)
        return str(v).replace("|", "\\|")

    lines = ["| " + " | ".join(columns) + " |", "|" + "|".join("---" for _ in columns) + "|"]
    lines += ["| " + " | ".join(cell(r.get(c)) for c in columns) + " |" for r in rows]
    return "\n".join(lines) + "\n"
