"""Reading ``.rrd`` files back (for tests and the evaluator), behind one adapter.

Rerun's read API moves between versions (``rerun.chunk.RrdReader`` in 0.41); only this module
touches it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class EntitySummary:
    """Rows logged to one entity path: static rows, temporal rows and the steps they cover."""

    static_rows: int = 0
    temporal_rows: int = 0
    steps: set[int] = field(default_factory=set)


def summarize_rrd(path: str | Path) -> dict[str, EntitySummary]:
    """Entity path -> what was logged there, over every chunk of the file's recording."""
    from rerun.chunk import RrdReader

    out: dict[str, EntitySummary] = {}
    for chunk in RrdReader(str(path)).stream():
        s = out.setdefault(chunk.entity_path, EntitySummary())
        if chunk.is_static:
            s.static_rows += chunk.num_rows
            continue
        s.temporal_rows += chunk.num_rows
        if "step" in chunk.timeline_names:
            s.steps.update(chunk.to_record_batch().column("step").to_pylist())
    return out
