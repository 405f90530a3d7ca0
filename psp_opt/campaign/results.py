"""The campaign's results on disk: ``DIR/trials.parquet``, one row per trial.

While a campaign runs, finished trials are appended in batches to
``DIR/parts/part-NNNNNN.parquet`` (each a complete Parquet file); at the end every row
is gathered into ``DIR/trials.parquet`` (sorted by trial, one row per trial, written to a
temporary file and renamed) and the parts are removed. A campaign that stopped (killed,
interrupted, ``--limit``) leaves its parts; the next run reads ``trials.parquet`` and the
parts, skips the trials they hold and gathers everything again.

Every file carries the key ``psp_sweep`` in its Parquet schema metadata: a JSON object with
``format`` (``psp-sweep/1``), ``config`` (the canonical config), and ``versions`` (Python,
psp-opt and its main libraries). A directory written by another campaign (another config
apart from the number of trials) is refused.
"""

from __future__ import annotations

import json
import platform
from dataclasses import fields
from importlib import metadata
from pathlib import Path

from psp_opt.campaign.config import CampaignConfig
from psp_opt.campaign.runner import TrialResult
from psp_opt.campaign.trials import TrialSpec
from psp_opt.errors import FileFormatError, InvalidParameterError
from psp_opt.files import atomic_path

FORMAT = "psp-sweep/1"
META_KEY = b"psp_sweep"
TRIALS_FILE = "trials.parquet"
PARTS_DIR = "parts"
_ARROW_TYPES = {"int": "int64", "float": "float64", "str": "string", "str | None": "string"}
_VERSIONED = ("psp-opt", "numpy", "scipy", "casadi", "dask", "distributed", "pyarrow", "drake")


def schema():
    """The pyarrow schema of a result row (spec columns, then the measurements)."""
    import pyarrow as pa

    cols = []
    for cls in (TrialSpec, TrialResult):
        for f in fields(cls):
            if f.name in ("spec", "height_offsets_m", "robot"):
                continue
            kind = "bool" if f.type == "bool" else _ARROW_TYPES[str(f.type)]
            cols.append(pa.field(f.name, pa.bool_() if kind == "bool" else pa.type_for_alias(kind)))
    return pa.schema(cols)


def package_versions() -> dict:
    """Versions of Python and of the packages that shape the results."""
    out = {"python": platform.python_version()}
    for name in _VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def file_metadata(config: CampaignConfig) -> dict:
    """The ``psp_sweep`` metadata object of a campaign's files."""
    return {"format": FORMAT, "config": config.to_dict(), "versions": package_versions()}


def _table(rows: list[dict], meta: dict):
    import pyarrow as pa

    sch = schema().with_metadata({META_KEY: json.dumps(meta, sort_keys=True).encode()})
    return pa.Table.from_pylist(rows, schema=sch)


def _write(table, path: Path) -> None:
    import pyarrow.parquet as pq

    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def read_metadata(path: str | Path) -> dict:
    """The ``psp_sweep`` metadata of a Parquet file of a campaign."""
    import pyarrow.parquet as pq

    try:
        meta = pq.read_schema(path).metadata or {}
    except (OSError, ValueError) as exc:
        raise FileFormatError(f"{path} is not a readable Parquet file: {exc}") from exc
    if META_KEY not in meta:
        raise FileFormatError(f"{path} is not a psp sweep result (no psp_sweep metadata)")
    doc = json.loads(meta[META_KEY])
    if doc.get("format") != FORMAT:
        raise FileFormatError(f"{path}: unknown format {doc.get('format')!r}")
    return doc


class ResultStore:
    """A campaign directory: read what is there, append batches, gather at the end."""

    def __init__(self, out: str | Path, config: CampaignConfig) -> None:
        self.dir = Path(out)
        self.config = config
        self.meta = file_metadata(config)
        self.parts = self.dir / PARTS_DIR
        self._next = 0

    def _files(self) -> list[Path]:
        main = [self.dir / TRIALS_FILE] if (self.dir / TRIALS_FILE).exists() else []
        return main + sorted(self.parts.glob("part-*.parquet"))

    def _check(self, path: Path) -> None:
        from psp_opt.campaign.config import config_from_dict

        stored = config_from_dict(read_metadata(path)["config"])
        if stored.campaign_key() != self.config.campaign_key():
            raise InvalidParameterError(
                f"{self.dir} holds another campaign (config differs from {path.name}'s "
                f"apart from the number of trials); use a new --out directory"
            )

    def existing_rows(self) -> list[dict]:
        """Rows already in the directory (first occurrence of each trial), by trial."""
        import pyarrow.parquet as pq

        seen: dict[int, dict] = {}
        for path in self._files():
            self._check(path)
            for row in pq.read_table(path).to_pylist():
                seen.setdefault(int(row["trial"]), row)
        return [seen[k] for k in sorted(seen)]

    def append(self, rows: list[dict]) -> None:
        """Write a batch of rows as a new part file."""
        if not rows:
            return
        self.parts.mkdir(parents=True, exist_ok=True)
        while True:
            path = self.parts / f"part-{self._next:06d}.parquet"
            self._next += 1
            if not path.exists():
                break
        _write(_table(rows, self.meta), path)

    def gather(self) -> Path:
        """Write every row into ``trials.parquet`` (by trial, no duplicates); drop parts."""
        self.dir.mkdir(parents=True, exist_ok=True)
        parts = sorted(self.parts.glob("part-*.parquet"))
        rows = self.existing_rows()
        path = self.dir / TRIALS_FILE
        _write(_table(rows, self.meta), path)
        for p in parts:
            p.unlink()
        if self.parts.exists() and not any(self.parts.iterdir()):
            self.parts.rmdir()
        return path


def read_trials(out: str | Path) -> tuple[list[dict], dict]:
    """``(rows, metadata)`` of a finished or stopped campaign directory (every row with
    every column of :func:`schema`: None where a file written before a column existed has
    none).

    Raises:
        FileFormatError: no results in the directory, or not a campaign's files.
    """
    d = Path(out)
    files = [d / TRIALS_FILE] if (d / TRIALS_FILE).exists() else []
    files += sorted((d / PARTS_DIR).glob("part-*.parquet"))
    if not files:
        raise FileFormatError(f"no {TRIALS_FILE} (or parts) in {str(d)!r}")
    import pyarrow.parquet as pq

    meta = read_metadata(files[0])
    seen: dict[int, dict] = {}
    for path in files:
        for row in pq.read_table(path).to_pylist():
            seen.setdefault(int(row["trial"]), row)
    names = schema().names  # an earlier campaign's file lacks the newer columns: None
    return [{n: None for n in names} | seen[k] for k in sorted(seen)], meta
