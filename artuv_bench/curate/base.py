"""What every curation stage shares: its declaration and its result."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
import pyarrow as pa

OK, DROPPED, ERROR = "ok", "dropped", "error"

STATUS_FIELDS = [
    pa.field("status", pa.string(), nullable=False),  # ok | dropped | error
    pa.field("reason", pa.string(), nullable=False),  # stable code, "" when ok
    pa.field("error", pa.string(), nullable=False),   # human detail, "" when ok
]

TIMING_SCHEMA = pa.schema([("row_id", pa.string()), ("seconds", pa.float64()), ("call_seconds", pa.float64())])


@dataclass
class StageResult:
    rows: list[dict]
    timings: list[dict] = field(default_factory=list)
    #: extra tables written beside the stage's own: name -> (schema, rows)
    extra: dict[str, tuple[pa.Schema, list[dict]]] = field(default_factory=dict)


@dataclass(frozen=True)
class Shard:
    """The shard a stage is run on by the runner: the run folder, the shard's number and its part's fingerprint."""
    out: Path
    index: int
    fingerprint: str


class Stage:
    """A typed step from a shard of earlier tables to a shard of its own table.

    ``inputs`` names the earlier stages whose shard parts ``process`` receives
    (as DataFrames keyed by stage name).  Bump ``version`` when outputs change:
    it is part of every part's fingerprint, so old parts are redone.
    """

    name: str = ""
    version: str = "1"
    inputs: tuple[str, ...] = ()
    schema: pa.Schema
    #: the column that identifies a row (used by stats and timing sidecars)
    key: str = "island_id"

    def process(self, inputs: dict[str, pd.DataFrame], cfg: dict) -> StageResult:
        raise NotImplementedError

    def process_shard(self, inputs: dict[str, pd.DataFrame], cfg: dict, shard: Shard) -> StageResult:
        """What the runner calls: :meth:`process`, unless the stage uses files of the run folder besides
        its input parts (ingest and split share a parse: :mod:`.parsed`).  Its rows must not depend on them."""
        return self.process(inputs, cfg)

    def shard_done(self, shard: Shard) -> None:
        """Called by the runner once the shard's part and marker are written."""


def status(reason: str = "", error: str = "", dropped: bool = True) -> dict:
    """Status columns for a row: ok when ``reason`` is empty."""
    if not reason:
        return {"status": OK, "reason": "", "error": ""}
    return {"status": DROPPED if dropped else ERROR, "reason": reason, "error": error}


def ok_rows(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["status"] == OK] if len(df) else df
