"""A sweep's output folder: result rows as Parquet parts, written as they arrive.

Layout of ``DIR``::

    spec.toml          the spec as run (the report reads its axes and [report] from it)
    sweep.json         name, source, number of points, varied keys, metric columns
    parts/part-*.parquet   result rows, one file per flush (atomic: temporary file + rename)
    results.csv        all rows as CSV (``--csv``, or ``vatc sweep report DIR --csv``)

Rows are flushed every ``FLUSH_SECONDS`` (and at the end, and on Ctrl-C), so a sweep killed
any way loses at most the points finished in the last flush interval; ``--resume`` reads the
hashes of every part and skips those points. Every part has the same schema, derived from
the spec: ``point`` (int64), ``hash`` (string), one column per varied key (float64, int64,
string, or an array as JSON text), the metric columns (float64, null where a metric has no
value, e.g. a settling time never reached), ``status``, ``reason``, ``worker`` (string) and
``wall_time`` (float64, seconds).
"""

from __future__ import annotations

import json
import os
import time
import uuid
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from vatc.errors import VatcInputError
from vatc.outputs import atomic_path, atomic_write_text
from vatc.sweep.definition import SweepSpec
from vatc.sweep.options import HEAD, TAIL

if TYPE_CHECKING:  # pyarrow is imported when rows are written or read
    import pyarrow as pa

FLUSH_SECONDS = 0.5
PARTS = "parts"


def _key_type(values: Sequence):
    import pyarrow as pa

    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return pa.int64()
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return pa.float64()
    if all(isinstance(v, str) for v in values):
        return pa.string()
    return pa.string()  # arrays, booleans, mixed: JSON text


def schema(spec: SweepSpec, draws: Sequence[Sequence] = ()) -> pa.Schema:
    """The Parquet schema of ``spec``'s rows (``draws``: the values of each random key)."""
    import pyarrow as pa

    fields = [pa.field(name, getattr(pa, kind)()) for name, kind in HEAD]
    for axis in spec.axes:
        fields.append(pa.field(axis.key, _key_type(axis.values)))
    for i, draw in enumerate(spec.draws):
        values = [row[i] for row in draws] if draws else [0.0]
        fields.append(pa.field(draw.key, _key_type(values)))
    fields += [pa.field(c, pa.float64()) for c in spec.metric_columns()]
    fields += [pa.field(name, getattr(pa, kind)()) for name, kind in TAIL]
    return pa.schema(fields)


def _cell(value: object, kind) -> object:
    import pyarrow as pa

    if value is None:
        return None
    if kind == pa.string() and not isinstance(value, str):
        return json.dumps(value)
    return value


def manifest_of(spec: SweepSpec) -> dict:
    """What ``sweep.json`` records: enough for ``vatc sweep report DIR`` without the spec's
    base scenario (name, points, axes with their values and labels, draws, laws, metric
    columns, the ``[report]`` table)."""
    return {
        "name": spec.name,
        "description": spec.description,
        "source": spec.source,
        "points": spec.size,
        "what": spec.run.what,
        "laws": spec.laws(),
        "axes": [{"key": a.key, "label": a.label, "values": list(a.values)} for a in spec.axes],
        "draws": [{"key": d.key, "label": d.label} for d in spec.draws],
        "samples": spec.samples,
        "metrics": spec.metric_columns(),
        "report": dict(spec.report),
    }


def read_manifest(folder: str | os.PathLike) -> dict:
    """``DIR/sweep.json`` (see :func:`manifest_of`)."""
    path = Path(folder) / "sweep.json"
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raise VatcInputError(
            "DIR", "a sweep output folder (with sweep.json)", str(folder)
        ) from None


class ResultStore:
    """Writes rows of one sweep into ``folder`` (see the module docstring)."""

    def __init__(self, folder: str | os.PathLike, spec: SweepSpec, draws: Sequence = ()) -> None:
        self.folder = Path(folder)
        self.spec = spec
        self.schema = schema(spec, draws)
        self.pending: list[dict] = []
        self.written = 0
        self._last = time.monotonic()
        # unique per store: a resumed sweep never overwrites an earlier part
        self._run_id = f"{time.strftime('%Y%m%dT%H%M%S')}-{uuid.uuid4().hex[:8]}"
        self._seq = 0

    def open(self, *, resume: bool) -> set[str]:
        """Check the folder (a folder with results needs ``resume``); the hashes already in
        it. Nothing is written yet: a sweep that fails to start leaves no folder behind."""
        parts = self.folder / PARTS
        if parts.is_dir() and any(parts.glob("part-*.parquet")) and not resume:
            raise VatcInputError(
                "--out", "a folder without results (or --resume to continue it)", str(self.folder)
            )
        if self.folder.exists() and not self.folder.is_dir():
            raise VatcInputError("--out", "a folder", str(self.folder))
        return done_hashes(self.folder) if resume and parts.is_dir() else set()

    def start(self) -> None:
        """Create the folder and write ``spec.toml`` and ``sweep.json``."""
        try:
            (self.folder / PARTS).mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise VatcInputError("--out", "a folder that can be created", str(err)) from None
        atomic_write_text(self.folder / "spec.toml", lambda f: f.write(self.spec.text))
        text = json.dumps(manifest_of(self.spec), indent=2)
        atomic_write_text(self.folder / "sweep.json", lambda f: f.write(text))

    def add(self, row: Mapping) -> None:
        """Queue one row; flush if the last flush is ``FLUSH_SECONDS`` old."""
        self.pending.append(dict(row))
        if time.monotonic() - self._last >= FLUSH_SECONDS:
            self.flush()

    def flush(self) -> None:
        """Write the queued rows as one new part."""
        self._last = time.monotonic()
        if not self.pending:
            return
        import pyarrow as pa
        import pyarrow.parquet as pq

        columns = {
            f.name: [_cell(r.get(f.name), f.type) for r in self.pending] for f in self.schema
        }
        table = pa.table(columns, schema=self.schema)
        self._seq += 1
        target = self.folder / PARTS / f"part-{self._run_id}-{self._seq:05d}.parquet"
        with atomic_path(target) as tmp:
            pq.write_table(table, tmp)
        self.written += len(self.pending)
        self.pending = []


def read_results(folder: str | os.PathLike) -> pa.Table:
    """Every row in ``folder`` as one pyarrow Table (a point computed twice: the last row)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    files = sorted((Path(folder) / PARTS).glob("part-*.parquet"))
    if not files:
        raise VatcInputError("DIR", "a sweep output folder with results", str(folder))
    table = pa.concat_tables([pq.read_table(f) for f in files], promote_options="default")
    hashes = table.column("hash").to_pylist()
    last = {h: i for i, h in enumerate(hashes)}
    if len(last) < len(hashes):
        table = table.take(sorted(last.values()))
    return table.sort_by("point")


def done_hashes(folder: str | os.PathLike) -> set[str]:
    """The hashes of the points already in ``folder``."""
    import pyarrow.parquet as pq

    out: set[str] = set()
    for f in (Path(folder) / PARTS).glob("part-*.parquet"):
        out.update(pq.read_table(f, columns=["hash"]).column("hash").to_pylist())
    return out


def write_csv(table, path: str | os.PathLike) -> None:
    """``table`` as CSV (header row; empty cells for nulls), written atomically."""
    import pyarrow.csv as pcsv

    with atomic_path(path) as tmp:
        pcsv.write_csv(table, tmp)


def rows(table) -> Iterable[dict]:
    """The rows of a results table as dicts."""
    return table.to_pylist()
