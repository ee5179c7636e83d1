"""What a line of ``results.jsonl`` must hold to be a record the report can use, and a line of
``samples.jsonl`` (``geosparse sample-dataset``) to be an entry its manifest can use.

Every record names its unit (``frame``, ``k``, ``sampler``, ``seed``, ``backend``) and its
``status``. A successful record (``status: ok``) holds numbers otherwise: metrics, measures,
counts and timings (``null`` where a metric is undefined), besides the text fields of
:data:`TEXT_FIELDS`. A failed record may hold anything else (its stage, error, traceback).

Every sample entry names its unit (``frame``, ``k``, ``seed``, ``sampler``) and its ``status``;
a successful one (``status: ok``) names its ``file`` and holds its size in ``bytes``, its
``sha256``, the points drawn (``k_drawn``) and whether it has ``weights``.
"""

from __future__ import annotations

__all__ = [
    "record_problem",
    "sample_entry_problem",
    "UNIT_FIELDS",
    "TEXT_FIELDS",
    "SAMPLE_FIELDS",
    "SAMPLE_FILE_FIELDS",
]

#: The fields that name a unit, with their JSON types.
UNIT_FIELDS = {"frame": str, "k": int, "sampler": str, "seed": int, "backend": str, "status": str}
#: Fields that may hold text in a successful record.
TEXT_FIELDS = frozenset({"frame", "sampler", "backend", "status", "stage", "error", "traceback"})
#: The fields of every sample entry, and of a successful one, with their JSON types.
SAMPLE_FIELDS = {"frame": str, "k": int, "seed": int, "sampler": str, "status": str}
SAMPLE_FILE_FIELDS = {"file": str, "bytes": int, "sha256": str, "k_drawn": int, "weights": bool}


def record_problem(record) -> str | None:
    """Why ``record`` (a parsed JSON value) is not a results record, or None if it is one."""
    problem = _fields_problem(record, UNIT_FIELDS)
    if problem or record["status"] != "ok":
        return problem
    for name, value in record.items():
        if name in TEXT_FIELDS or value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"{name!r} is {value!r}, not a number"
    return None


def sample_entry_problem(entry) -> str | None:
    """Why ``entry`` (a parsed JSON value) is not a ``samples.jsonl`` entry, or None if it is one."""
    problem = _fields_problem(entry, SAMPLE_FIELDS)
    if problem or entry["status"] != "ok":
        return problem
    return _fields_problem(entry, SAMPLE_FILE_FIELDS)


def _fields_problem(value, fields: dict[str, type]) -> str | None:
    """Why ``value`` is not a JSON object holding ``fields`` with their types, or None."""
    if not isinstance(value, dict):
        return f"a JSON {_json_type(value)}, not an object"
    for name, kind in fields.items():
        if name not in value:
            return f"no {name!r} field"
        if not isinstance(value[name], kind) or (kind is int and isinstance(value[name], bool)):
            return f"{name!r} is {value[name]!r}, not {_KIND_WORDS[kind]}"
    return None


_KIND_WORDS = {int: "an integer", str: "text", bool: "true or false"}


def _json_type(value) -> str:
    names = {
        list: "array",
        str: "string",
        bool: "boolean",
        type(None): "null",
        int: "number",
        float: "number",
    }
    return names.get(type(value), type(value).__name__)
