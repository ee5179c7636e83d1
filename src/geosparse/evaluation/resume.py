"""Whether an output folder's results may be resumed with a configuration.

``config.json`` records the settings that change what a record means
(:data:`~geosparse.evaluation.config.FIXED_SETTINGS`). A rerun is compared with them as *resolved* settings:
every dataset
option the reader takes by default is written out first, so that a run made without
``--protocol`` resumes with ``--protocol gt`` when ``gt`` is the reader's default, and
``--dataset-option width=640`` matches a run that left the width at its default of 640.
"""

from __future__ import annotations

import inspect
import json
from pathlib import Path

from ..datasets import dataset_factory
from ..errors import ConfigError, PluginError, UnknownNameError

__all__ = ["read_settings", "resolved_dataset_options", "changed_settings"]

_PLAIN = (type(None), bool, int, float, str)


def read_settings(path: Path) -> dict:
    """The settings stored in ``config.json``; :class:`ConfigError` if it is not such a file."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        raise ConfigError(
            f"{path} is not readable JSON ({exc}); it records the settings of the results beside "
            "it: restore it, or use another --out"
        ) from None
    if not isinstance(data, dict) or not isinstance(data.get("dataset_options", {}), dict):
        raise ConfigError(
            f"{path} does not hold evaluation settings (a JSON object with 'dataset' and "
            "'dataset_options'); restore it, or use another --out"
        )
    return data


def resolved_dataset_options(dataset, options: dict) -> dict:
    """``options`` with the plain (JSON scalar) defaults of the reader's other parameters added."""
    try:
        factory = dataset_factory(dataset)
    except (UnknownNameError, PluginError, TypeError):  # what the dataset check reports on its own
        return dict(options)
    try:
        parameters = inspect.signature(factory).parameters.values()
    except (TypeError, ValueError):  # a reader without an inspectable signature
        return dict(options)
    defaults = {
        p.name: p.default
        for p in parameters
        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and isinstance(p.default, _PLAIN)
    }
    return {**defaults, **options}


def changed_settings(stored: dict, wanted: dict, names) -> list[str]:
    """``name: was X, now Y`` for every one of ``names`` whose resolved value differs."""
    stored, wanted = _resolved(stored), _resolved(wanted)
    changes = []
    for name in names:
        before, after = stored.get(name), wanted.get(name)
        if name == "dataset_options" and isinstance(before, dict) and isinstance(after, dict):
            changes += [
                f"dataset_options.{key}: was {before.get(key)!r}, now {after.get(key)!r}"
                for key in sorted(before.keys() | after.keys())
                if before.get(key) != after.get(key)
            ]
        elif before != after:
            changes.append(f"{name}: was {before!r}, now {after!r}")
    return changes


def _resolved(settings: dict) -> dict:
    options = settings.get("dataset_options")
    if not isinstance(options, dict):
        return settings
    resolved = resolved_dataset_options(settings.get("dataset"), options)
    return {**settings, "dataset_options": json.loads(json.dumps(resolved, default=str))}
