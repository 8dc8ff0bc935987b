"""A campaign's results directory: ``spec.json`` and Parquet batches of rows, nothing else.

Each batch of finished rows is one small Parquet file ``rows-<time>-<random>.parquet``
written durably (``ecoswarm_common.durable.write_durably``: temporary file, fsync, rename), so
a killed client leaves whole files only and loses at most the rows not yet written. The
reader unions every batch and keeps one row per ``key`` (the first written): a task that two
clients ran, or that ran again after a crash between its write and the client's bookkeeping,
appears once.
"""

from __future__ import annotations

import io
import json
import os
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from ecoswarm.campaign.task import RESULT_COLUMNS
from ecoswarm_common.durable import remove_temporaries, write_durably

SCHEMA = pa.schema([(name, getattr(pa, kind)()) for name, (kind, _) in RESULT_COLUMNS.items()])
SPEC_FILE = "spec.json"
BATCH_GLOB = "rows-*.parquet"


class ResultsError(RuntimeError):
    """A results directory that is not one (no spec.json), or a batch that cannot be read."""


def open_directory(directory: Path, spec_doc: dict[str, Any]) -> Path:
    """Create (or reopen) ``directory`` for the spec ``spec_doc``; clears cut-short temporaries.
    A directory written for another spec is refused (the spec hash names it)."""
    directory.mkdir(parents=True, exist_ok=True)
    remove_temporaries(directory)
    path = directory / SPEC_FILE
    text = json.dumps(spec_doc, sort_keys=True, indent=2) + "\n"
    if path.exists():
        if json.loads(path.read_text(encoding="utf-8")) != json.loads(text):
            raise ResultsError(f"{directory} holds the results of another spec")
    else:
        write_durably(path, text.encode())
    return directory


def read_spec(directory: Path) -> dict[str, Any]:
    path = directory / SPEC_FILE
    if not path.is_file():
        raise ResultsError(f"{directory} is not a campaign results directory (no {SPEC_FILE})")
    return json.loads(path.read_text(encoding="utf-8"))


def write_batch(directory: Path, rows: Iterable[dict[str, Any]]) -> Path | None:
    """One durable Parquet file of ``rows`` (exactly the RESULT_COLUMNS keys); None if empty."""
    rows = list(rows)
    if not rows:
        return None
    table = pa.Table.from_pylist(rows, schema=SCHEMA)
    buf = io.BytesIO()
    pq.write_table(table, buf)
    name = f"rows-{time.time_ns():020d}-{os.urandom(4).hex()}.parquet"
    path = directory / name
    write_durably(path, buf.getvalue())
    return path


def read_table(directory: Path) -> pa.Table:
    """Every row of the directory, one per key (the earliest batch wins), batch order."""
    files = sorted(directory.glob(BATCH_GLOB))
    tables = []
    for f in files:
        try:
            tables.append(pq.read_table(f, schema=SCHEMA))
        except (OSError, pa.ArrowInvalid) as exc:
            raise ResultsError(f"cannot read {f.name}: {exc}") from exc
    if not tables:
        return SCHEMA.empty_table()
    table = pa.concat_tables(tables)
    seen: set[str] = set()
    keep = []
    for i, key in enumerate(table.column("key").to_pylist()):
        if key not in seen:
            seen.add(key)
            keep.append(i)
    return table.take(keep) if len(keep) != table.num_rows else table


def read_rows(directory: Path) -> list[dict[str, Any]]:
    return read_table(directory).to_pylist()


def done_keys(directory: Path) -> set[str]:
    if not directory.exists():
        return set()
    return set(read_table(directory).column("key").to_pylist())
