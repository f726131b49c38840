"""Trial records (nested dicts, as the studies return them) to Arrow tables and back, one row per trial.

Nested dicts become dotted columns (``params.fov_x_deg``, ``match_truth.right_star``); lists of numbers stay Arrow
lists (``error_over_sigma``: ``list<double>``); anything Arrow cannot type as one column (lists of dicts such as
``wrong_matches``, mixed types) is stored as JSON text, marked by the field metadata ``{"json": "1"}``. Reading
back gives the same records, except that keys whose value is None (or absent from a record: null in its row) are
left out.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

import pyarrow as pa

from startrack.campaign.scoring import jsonable

JSON_FIELD = {b"json": b"1"}


def flatten(rec: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """The columns of one record: nested dicts joined with dots."""
    out: dict[str, Any] = {}
    for k, v in rec.items():
        name = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, name + "."))
        else:
            out[name] = v
    return out


def _needs_json(values: Sequence[Any]) -> bool:
    return any(isinstance(v, (list, tuple)) and any(isinstance(x, (Mapping, list, tuple)) for x in v)
               for v in values)


def to_table(records: Sequence[Mapping[str, Any]]) -> pa.Table:
    """One row per record; columns in first-seen order."""
    rows = [flatten(r) for r in records]
    names: dict[str, None] = {}
    for r in rows:
        names.update(dict.fromkeys(r))
    arrays, fields = [], []
    for n in names:
        vals = [r.get(n) for r in rows]
        arr = None
        if not _needs_json(vals):
            try:
                arr = pa.array(vals)
            except (pa.ArrowInvalid, pa.ArrowTypeError, OverflowError):
                arr = None
        if arr is None:
            arr = pa.array([None if v is None else json.dumps(jsonable(v)) for v in vals], pa.string())
            fields.append(pa.field(n, pa.string(), metadata=JSON_FIELD))
        else:
            fields.append(pa.field(n, arr.type))
        arrays.append(arr)
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields))


def _set(d: dict[str, Any], path: list[str], v: Any) -> None:
    for p in path[:-1]:
        d = d.setdefault(p, {})
    d[path[-1]] = v


def from_table(table: pa.Table) -> list[dict[str, Any]]:
    """The records of a table written by :func:`to_table`."""
    json_cols = {f.name for f in table.schema if f.metadata and f.metadata.get(b"json") == b"1"}
    cols = {n: table.column(n).to_pylist() for n in table.column_names}
    out: list[dict[str, Any]] = []
    for i in range(table.num_rows):
        rec: dict[str, Any] = {}
        for n, vals in cols.items():
            v = vals[i]
            if v is not None and n in json_cols:
                v = json.loads(v)
            if v is not None:
                _set(rec, n.split("."), v)
        out.append(rec)
    return out
