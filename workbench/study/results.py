"""The results folder: atomic writes, resume, the cases table, manifest and limits.

Layout of ``results/<study>/``::

    config.resolved.yaml   the validated study with every default filled in
    manifest.json          package versions, git SHA, config hash, case count, wall time
    cases.csv              one row per case, in expansion order (``execution.tables``)
    cases.parquet          the same table in Parquet (large sweeps; the report reads it first)
    trajectories.npz       the kept sampled trajectories (``execution.trajectories``), keyed
                           ``<case id>/<array>``
    trajectories.csv       case id -> the file holding its trajectory (trajectories.npz)
    limits.json            stability limits
    linear.json, noise.json, robust.json
                           the analyses a study asks for
    chunks/                per-chunk rows (CSV) and trajectories (NPZ) as they finish; the
                           trajectories move into trajectories.npz when the run ends. Only
                           for resuming: not needed by reports, not committed
    chunks/origin.json     config hash and code fingerprint of the run that wrote the chunks
    run.lock               present while a run holds the folder (see workbench.study.lock)

Re-runs write the same bytes. Every number in ``cases.csv`` (and so ``cases.parquet``), the
chunk tables and the JSON documents is written rounded to :data:`SIGNIFICANT_DIGITS`
significant digits (:func:`stable_values`, the one place), so last-bit differences between
machines or BLAS builds rarely reach the text. Measured times are not results: the run record
``manifest.json`` holds them (wall time, and under ``timings_s`` each JSON document's
``wall_s`` / ``solve_time_s`` entries, taken out of the document), except the MPC's per-step
solve times, which stay where the report reads them — the columns in
:data:`MEASURED_COLUMNS` of ``cases.csv``, rounded to :data:`MEASURED_DIGITS` digits, and the
``solve_time_s`` arrays of ``trajectories.npz``. A study without an optimizing controller
therefore gives byte-identical tables on every run; one with an MPC differs only there.
"""

from __future__ import annotations

import contextlib
import csv as _csv
import functools
import hashlib
import io
import json
import math
import os
import platform
import subprocess
import tempfile
import zipfile
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import yaml

from workbench.sim.metrics import MEASURED_METRIC_NAMES

if TYPE_CHECKING:
    from workbench.study.evaluate import CaseRow, ChunkResult

__all__ = ["ResultStore", "ResultsConflict", "atomic_write_text", "atomic_write_bytes",
           "config_hash", "config_differences", "stable_number", "stable_values",
           "split_wall_clock", "SIGNIFICANT_DIGITS", "MEASURED_DIGITS", "MEASURED_COLUMNS",
           "WALL_CLOCK_KEYS", "chunk_text"]

# Significant digits of every number written to a result table or JSON document. Fixed digits
# make the text a function of the value, so a re-run writes the same bytes. 11 digits: the
# rounding moves a value by at most 5e-11 of itself, and two runs whose values straddle a
# rounding boundary differ by one unit in the 11th digit (<= 1e-10 relative) — ten times inside
# the 1e-9 relative tolerance of ``python -m bench.results_check``, which stays meaningful
# (10 digits would put one unit at 1e-9 itself). A last-bit difference of relative size e
# (~1e-13 between BLAS builds) changes the text of a value with mantissa m in [1, 10) with
# probability e * m * 1e10: 0.1-1 % of the values at 1e-13, against 1-10 % with 12 digits.
SIGNIFICANT_DIGITS = 11
# Measured times scatter by percents between runs: more digits would be noise.
MEASURED_DIGITS = 2
# cases.csv columns that are measured (perf_counter around each MPC solve), not computed.
MEASURED_COLUMNS = MEASURED_METRIC_NAMES
# Keys of JSON documents whose values are measured times; they move to manifest.json.
WALL_CLOCK_KEYS = ("wall_s", "solve_time_s")


def stable_number(value: float, digits: int = SIGNIFICANT_DIGITS) -> float:
    """``value`` rounded to ``digits`` significant digits (NaN, infinities and zeros unchanged).

    Parameters
    ----------
    value : float
        Any float, in any unit (the unit is kept).
    digits : int
        Significant digits, >= 1.

    Returns
    -------
    float
        The float nearest the decimal rounding; its shortest text (``repr``, what the CSV and
        JSON writers print) has at most ``digits`` digits.
    """
    value = float(value)
    if not math.isfinite(value) or value == 0.0:
        return value
    # Python's formatting rounds the exact binary value correctly: the same float, the same text.
    return float(f"{value:.{digits}g}")


def stable_values(obj, digits: int = SIGNIFICANT_DIGITS):
    """A copy of a table row or JSON document with every float rounded by :func:`stable_number`.

    Dicts, lists and tuples are walked (tuples become lists, as in JSON); NumPy scalars and
    arrays become Python numbers and lists; bools, ints, strings and None pass unchanged.
    """
    kind = type(obj)  # the common cells first: this runs for every cell of every case
    if kind is float:
        return stable_number(obj, digits)
    if kind is str or obj is None:
        return obj
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return stable_number(obj, digits)
    if isinstance(obj, dict):
        return {key: stable_values(value, digits) for key, value in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [stable_values(value, digits) for value in obj]
    if isinstance(obj, np.ndarray):
        return stable_values(obj.tolist(), digits)
    return obj


def split_wall_clock(obj, keys: tuple[str, ...] = WALL_CLOCK_KEYS, where: str = ""):
    """Take measured times out of a JSON document.

    Returns
    -------
    document
        ``obj`` without the entries whose key is in ``keys`` (at any depth).
    times : dict of str to float
        The removed values [s] by their place in the document, e.g. ``[0].wall_s`` or
        ``certificate.solve.solve_time_s``, rounded to :data:`MEASURED_DIGITS` digits.
    """
    times: dict[str, float] = {}
    if isinstance(obj, dict):
        out = {}
        for key, value in obj.items():
            place = f"{where}.{key}" if where else str(key)
            measured = isinstance(value, (int, float, np.number)) and not isinstance(value, bool)
            if key in keys and measured:
                times[place] = stable_number(value, MEASURED_DIGITS)
                continue
            out[key], inner = split_wall_clock(value, keys, place)
            times.update(inner)
        return out, times
    if isinstance(obj, (list, tuple)):
        out = []
        for i, value in enumerate(obj):
            kept, inner = split_wall_clock(value, keys, f"{where}[{i}]")
            out.append(kept)
            times.update(inner)
        return out, times
    return obj, times


def _stable_row(row: dict) -> dict:
    """A ``cases.csv`` row as written: results to :data:`SIGNIFICANT_DIGITS`, measured times
    to :data:`MEASURED_DIGITS` significant digits."""
    out = {}
    for key, value in row.items():
        # A finite nonzero float is most cells of a row: rounded here as stable_number does.
        if type(value) is float and value != 0.0 and math.isfinite(value) \
                and key not in _MEASURED:
            out[key] = float(format(value, _ROUND_FORMAT))
        else:
            out[key] = stable_values(value, MEASURED_DIGITS if key in _MEASURED
                                     else SIGNIFICANT_DIGITS)
    return out


_MEASURED = frozenset(MEASURED_COLUMNS)
_ROUND_FORMAT = f".{SIGNIFICANT_DIGITS}g"


def _csv_cell(value) -> str:
    """One cell as pandas writes it (None and NaN empty, floats by ``repr``), but decided per
    value: an int column stays ``0`` in a chunk where another row's metrics are missing, where
    pandas would turn the whole column to ``0.0`` — the text does not depend on the chunking."""
    if type(value) is float:  # most cells
        return "" if value != value else repr(value)
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


def chunk_text(rows: list["CaseRow"]) -> str:
    """The text of a chunk file of these rows (what :meth:`ResultStore.write_chunk` writes)."""
    return _rows_csv([_stable_row(row.table_row()) for row in rows])


def _rows_csv(rows: list[dict]) -> str:
    """CSV text of rows (columns in order of first appearance; a missing key is empty)."""
    columns: list[str] = []
    for row in rows:
        columns += [key for key in row if key not in columns]
    out = io.StringIO()
    writer = _csv.writer(out, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_csv_cell(row.get(column)) for column in columns])
    return out.getvalue()


class ResultsConflict(ValueError):
    """The results folder holds results of another configuration of a study with this name.

    Raised instead of replacing them: results are deleted only when asked (``--fresh``).
    """


@functools.cache
def _umask() -> int:
    # Read once: os.umask can only be read by setting it, which races with other threads.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _usual_mode(path: str) -> None:
    # mkstemp creates 0600 files; results are ordinary files (0644 under umask 022).
    os.chmod(path, 0o666 & ~_umask())


@contextlib.contextmanager
def _replacing(path: Path, prefix: str | None = None, suffix: str = ".tmp"):
    """A temporary file in ``path``'s folder that replaces ``path`` when the block succeeds
    (with the usual mode, not mkstemp's 0600) and is removed when it fails."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=prefix or f".{path.name}.", suffix=suffix)
    os.close(fd)
    try:
        yield tmp
        _usual_mode(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


class _DropTable(Exception):
    """Raised inside :func:`_replacing` to discard the temporary CSV (``tables`` without CSV)."""


def _column_kind(values) -> str:
    """pandas' reading of a CSV column: bool, int, float or str (empty cells are missing)."""
    present = [v for v in values if v != ""]
    if not present:
        return "float"
    if all(v in ("True", "False") for v in present):
        return "bool"
    try:
        numbers = [float(v) for v in present]
    except ValueError:
        return "str"
    integral = len(present) == len(values) and all(
        v.lstrip("-").isdigit() for v in present) and all(math.isfinite(x) for x in numbers)
    return "int" if integral else "float"


def _csv_to_parquet(source: Path, target: Path, rows_per_group: int = 20_000) -> None:
    """``cases.csv`` as Parquet, streaming: column types from one pass over the text (as pandas
    would read the whole file), then row groups of ``rows_per_group`` rows."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    with open(source, newline="", encoding="utf-8") as handle:
        reader = _csv.reader(handle)
        header = next(reader)
        kinds = ["?"] * len(header)
        samples: list[list[str]] = [[] for _ in header]
        for row in reader:
            for j, value in enumerate(row):
                samples[j].append(value)
            if len(samples[0]) >= rows_per_group:
                kinds = [_merge_kind(k, _column_kind(v)) for k, v in zip(kinds, samples)]
                samples = [[] for _ in header]
        if samples[0] or all(k == "?" for k in kinds):
            kinds = [_merge_kind(k, _column_kind(v)) for k, v in zip(kinds, samples)]
    arrow = {"bool": pa.bool_(), "int": pa.int64(), "float": pa.float64(), "str": pa.string()}
    schema = pa.schema([(name, arrow[kind]) for name, kind in zip(header, kinds)])
    with _replacing(target, suffix=".parquet") as tmp:
        with pq.ParquetWriter(tmp, schema) as writer:
            for frame in pd.read_csv(source, dtype=str, keep_default_na=False,
                                     chunksize=rows_per_group):
                arrays = [_arrow_column(frame[name], kind, arrow[kind])
                          for name, kind in zip(header, kinds)]
                writer.write_table(pa.Table.from_arrays(arrays, schema=schema))


def _merge_kind(a: str, b: str) -> str:
    if a == "?":
        return b
    if a == b:
        return a
    if {a, b} <= {"int", "float"}:
        return "float"
    return "str"


def _arrow_column(values: pd.Series, kind: str, arrow_type):
    import pyarrow as pa

    missing = values == ""
    if kind == "bool":
        data = [None if m else v == "True" for v, m in zip(values, missing)]
    elif kind == "int":
        data = values.astype("int64")
    elif kind == "float":
        data = np.array([math.nan if m else float(v) for v, m in zip(values, missing)], float)
    else:
        data = [None if m else v for v, m in zip(values, missing)]
    return pa.array(data, type=arrow_type)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write via a temporary file in the same folder and rename: readers never see half a file.

    The file gets the usual mode (0666 less the umask), not the temporary file's 0600.
    """
    with _replacing(path) as tmp, open(tmp, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())


def atomic_write_text(path: Path, text: str) -> None:
    """Text version of :func:`atomic_write_bytes` (UTF-8)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def config_hash(resolved: dict) -> str:
    """SHA-256 of the canonical JSON of the resolved study."""
    return hashlib.sha256(json.dumps(resolved, sort_keys=True).encode()).hexdigest()


def _versions() -> dict:
    out = {}
    for name in ("ballbot-workbench", "casadi", "numpy", "scipy", "control", "cvxpy", "pydantic",
                 "pandas", "dask", "distributed"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    out["python"] = platform.python_version()
    return out


def _git(*args: str) -> str | None:
    # The repository the user runs from (the package may be installed elsewhere).
    try:
        proc = subprocess.run(["git", *args], capture_output=True, text=True, check=False, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return proc.stdout.strip() if proc.returncode == 0 else None


def code_fingerprint() -> str:
    """SHA-256 over the workbench package's source files: results of other code are not resumed."""
    digest = hashlib.sha256()
    root = Path(__file__).resolve().parents[1]  # the workbench package
    for path in sorted(root.rglob("*.py")):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


# Keys that say how a study runs, not what it computes, and a description: changing them is not
# another configuration (the run may still start over, but replaces nothing of value).
_HOW_TO_RUN = ("description", "execution.executor", "execution.workers", "execution.scheduler",
               "execution.chunk_size", "execution.disk_budget_MB")


def config_differences(old: object, new: object) -> list[str]:
    """Dotted paths at which two resolved study configurations differ (lists by index)."""
    return [".".join(path) or "(the whole study)" for path, _ in _differences(old, new, ())]


def _differences(old: object, new: object, path: tuple[str, ...]):
    # (path, whether the path exists in ``old``): fields newer code added are absent there.
    if isinstance(old, dict) and isinstance(new, dict):
        for key in sorted(set(old) | set(new), key=str):
            if key not in old or key not in new:
                yield (*path, str(key)), key in old
            else:
                yield from _differences(old[key], new[key], (*path, str(key)))
    elif isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        for i, (a, b) in enumerate(zip(old, new)):
            yield from _differences(a, b, (*path, str(i)))
    elif old != new:
        yield path, True


class ResultStore:
    """Reads and writes one study's results folder.

    Parameters
    ----------
    root : Path
        The results base folder (``results/``).
    name : str
        Study name; validated by the schema to be a plain folder name, checked again here so a
        study can never write outside ``root``.
    """

    def __init__(self, root: Path, name: str):
        self.root = Path(root).resolve()
        self.dir = (self.root / name).resolve()
        if self.dir.parent != self.root:
            raise ValueError(f"study name {name!r} would write outside {self.root}")
        self.chunks = self.dir / "chunks"
        self.origin = self.chunks / "origin.json"
        self._origin: dict | None = None
        # Measured times taken out of the JSON documents written so far (for the manifest).
        self._timings: dict[str, dict[str, float]] = {}

    def remove_stale_temporaries(self) -> int:
        """Delete temporary files a killed run left behind (never visible as results)."""
        removed = 0
        for folder in (self.dir, self.chunks):
            if folder.exists():
                for f in list(folder.glob(".*.tmp")) + list(folder.glob(".traj.*")):
                    f.unlink(missing_ok=True)
                    removed += 1
        return removed

    def clear(self) -> None:
        """Remove earlier results of this study (``--fresh``)."""
        # The origin stamp goes first: chunks left by a kill during clearing are then judged by
        # the manifest that is still there.
        self.origin.unlink(missing_ok=True)
        if self.chunks.exists():
            for f in self.chunks.iterdir():
                f.unlink()
        for name in ("cases.csv", "cases.parquet", "trajectories.csv", "trajectories.npz",
                     "limits.json", "manifest.json", "config.resolved.yaml", "report.md",
                     "report.html", "optimize.json", "uncertainty.json", "sensitivity.json"):
            (self.dir / name).unlink(missing_ok=True)
        # The report of the results just removed goes with them: an old report.html and
        # figures/ beside a folder without cases.csv would describe a run that is gone.
        figures = self.dir / "figures"
        if figures.is_dir():
            for f in figures.iterdir():
                if f.is_file():
                    f.unlink()

    def resumable(self, resolved: dict) -> tuple[bool, str]:
        """Whether finished chunks here came from this configuration and this code.

        The chunks' origin stamp decides (a killed run leaves chunks but no manifest), then the
        manifest of a finished run; chunks with neither are of unknown origin and never resumed.
        """
        fingerprint = code_fingerprint()
        for path, label in ((self.origin, "chunk origin"), (self.dir / "manifest.json", "manifest")):
            if not path.exists():
                continue
            try:
                record = json.loads(path.read_text())
            except (OSError, ValueError):
                return False, f"unreadable {label}"
            if not isinstance(record, dict):
                return False, f"unreadable {label}"
            if record.get("config_hash") != config_hash(resolved):
                return False, "the study configuration changed"
            if record.get("code_fingerprint") != fingerprint:
                return False, "the workbench code changed"
        if not self.origin.exists() and not (self.dir / "manifest.json").exists():
            if self.chunks.exists() and any(self.chunks.glob("chunk-*.csv")):
                return False, "chunks of unknown origin"
        return True, ""

    def check_not_replacing(self, resolved: dict) -> None:
        """Refuse to touch results of another configuration of this study (finished or killed).

        Results of the same configuration made by other workbench code are not guarded: re-running
        the same study after an update is how a user asks for them again. Differences only in
        how the study runs (executor, workers, scheduler, chunk size, disk budget), in its
        description, or in fields that newer code added are not another configuration.

        Raises
        ------
        ResultsConflict
            Naming the folder, the first differing keys, and the ways on (``--fresh``, another
            ``name``, ``--out``).
        """
        stamps = [p for p in (self.origin, self.dir / "manifest.json") if p.exists()]
        if not stamps:
            return
        changed = False
        for path in stamps:
            try:
                record = json.loads(path.read_text())
            except (OSError, ValueError):
                return  # an unreadable stamp: resumable() reports it and the run replaces it
            if isinstance(record, dict) and record.get("config_hash") != config_hash(resolved):
                changed = True
        if not changed:
            return
        where = ""
        try:
            old = yaml.safe_load((self.dir / "config.resolved.yaml").read_text())
        except (OSError, yaml.YAMLError):
            old = None
        if isinstance(old, dict):
            keys = [".".join(path) for path, in_old in _differences(old, resolved, ())
                    if in_old and ".".join(path) not in _HOW_TO_RUN]
            if not keys:
                return  # only how it runs, or fields newer code added: the same study
            shown = ", ".join(keys[:5]) + (f" and {len(keys) - 5} more" if len(keys) > 5 else "")
            where = f" (it differs in {shown})"
        raise ResultsConflict(
            f"{self.dir} holds results of another configuration of study {resolved['name']!r}"
            f"{where}; they were left untouched. Run with --fresh to replace them, give the study "
            "another name, or write elsewhere with --out DIR.")

    def write_config(self, resolved: dict) -> None:
        """Write ``config.resolved.yaml``; chunks written from now on are stamped with its hash."""
        self._origin = {"config_hash": config_hash(resolved), "code_fingerprint": code_fingerprint()}
        atomic_write_text(self.dir / "config.resolved.yaml", yaml.safe_dump(resolved, sort_keys=False))

    def finished_case_ids(self) -> set[str]:
        """Ids of cases whose chunk file is complete (resume skips them)."""
        done: set[str] = set()
        if self.chunks.exists():
            for f in sorted(self.chunks.glob("chunk-*.csv")):
                done.update(pd.read_csv(f, usecols=["case_id"], dtype=str)["case_id"])
        return done

    def write_chunk(self, result: "ChunkResult") -> None:
        """Persist one finished chunk: trajectories first, then the rows that mark it done."""
        rows = [_stable_row(row.table_row()) for row in result.rows]
        if not rows:
            return
        if not self.origin.exists():
            # Stamped before the first chunk, so that no chunk exists without its origin.
            if self._origin is None:
                raise RuntimeError("write_config must come before write_chunk (origin stamp)")
            atomic_write_text(self.origin, json.dumps(self._origin, indent=2) + "\n")
        tag = _tag(r["case_id"] for r in rows)
        self._write_npz(result, self.chunks / f"chunk-{tag}.npz")
        # The CSV is written last: its presence marks the chunk's cases as done.
        atomic_write_text(self.chunks / f"chunk-{tag}.csv", _rows_csv(rows))

    def write_trajectories(self, result: "ChunkResult") -> None:
        """Persist trajectories of cases whose rows are already written (the runner's second
        pass over failing runs); gathered into ``trajectories.npz`` like the chunks'."""
        if result.trajectories:
            self._write_npz(result, self.chunks / f"extra-{_tag(result.trajectories)}.npz")

    def _write_npz(self, result: "ChunkResult", path: Path) -> None:
        if not result.trajectories:
            return
        arrays = {f"{cid}/{key}": value for cid, stored in result.trajectories.items()
                  for key, value in stored.arrays().items()}
        with _replacing(path, prefix=".traj.", suffix=".npz") as tmp:
            np.savez_compressed(tmp, **arrays)

    def _trajectory_sources(self) -> list[Path]:
        # Chunk files without their rows belong to a chunk killed before it finished.
        chunks = [f for f in sorted(self.chunks.glob("chunk-*.npz")) if f.with_suffix(".csv").exists()]
        extra = sorted(self.chunks.glob("extra-*.npz"))
        gathered = [self.dir / "trajectories.npz"] if (self.dir / "trajectories.npz").exists() else []
        return chunks + extra + gathered

    def stored_trajectory_ids(self) -> set[str]:
        """Ids of cases with a stored sampled trajectory (not solve times only)."""
        ids: set[str] = set()
        for source in self._trajectory_sources():
            with zipfile.ZipFile(source) as archive:
                ids.update(n.split("/", 1)[0] for n in archive.namelist() if n.endswith("/x.npy"))
        return ids

    def assemble_cases(self, n_cases: int, *, csv: bool = True, parquet: bool = False) -> None:
        """Gather the chunk rows into ``cases.csv`` (and/or ``cases.parquet``) in expansion order,
        one row per case, streaming: memory does not grow with the number of cases.

        The chunk files are read twice: once for their headers and row indices (which file
        holds each case's row — the last one in file order, should a case appear twice), then
        merged in index order with only the files whose rows are being written open (about one
        per group of cases that shared a loop). Values are copied as the chunks wrote them.
        :meth:`gather_trajectories` does the trajectories.

        Raises
        ------
        RuntimeError
            When a case has no row.
        """
        files = sorted(self.chunks.glob("chunk-*.csv"))
        columns: list[str] = []
        holder = np.full(n_cases, -1, dtype=np.int32)
        for k, path in enumerate(files):
            with open(path, newline="") as handle:
                reader = _csv.reader(handle)
                header = next(reader)
                columns += [c for c in header if c not in columns]
                at = header.index("index")
                for row in reader:
                    index = int(row[at])
                    if 0 <= index < n_cases:
                        holder[index] = k
        missing = np.flatnonzero(holder < 0)
        if missing.size:
            raise RuntimeError(f"{missing.size} cases have no result (first: case {missing[0]})")
        columns = [c for c in columns if c != "index"]
        last = np.full(len(files), -1, dtype=np.int64)
        np.maximum.at(last, holder, np.arange(n_cases))  # each file's last wanted row
        target = self.dir / "cases.csv"
        try:
            with _replacing(target) as tmp:
                self._merge_rows(files, holder, last, columns, Path(tmp))
                if parquet:
                    _csv_to_parquet(Path(tmp), self.dir / "cases.parquet")
                if not csv:
                    raise _DropTable  # the Parquet table only: the CSV was its source
        except _DropTable:
            target.unlink(missing_ok=True)
        if not parquet:
            (self.dir / "cases.parquet").unlink(missing_ok=True)

    @staticmethod
    def _merge_rows(files: list[Path], holder: np.ndarray, last: np.ndarray, columns: list[str],
                    target: Path) -> None:
        """Write the rows of ``files`` in index order (see :meth:`assemble_cases`)."""
        with open(target, "w", newline="", encoding="utf-8") as out:
            writer = _csv.writer(out, lineterminator="\n")
            writer.writerow(columns)
            open_files: dict[int, tuple] = {}
            for i in range(holder.size):
                k = int(holder[i])
                if k not in open_files:
                    handle = open(files[k], newline="")
                    reader = _csv.reader(handle)
                    header = next(reader)
                    picks = [header.index(c) if c in header else -1 for c in columns]
                    open_files[k] = (handle, reader, header.index("index"), picks)
                handle, reader, at, picks = open_files[k]
                for row in reader:  # rows another file supersedes are skipped
                    if int(row[at]) == i:
                        break
                writer.writerow([row[p] if p >= 0 else "" for p in picks])
                if last[k] == i:
                    handle.close()
                    del open_files[k]

    def gather_trajectories(self, order: list[str] | None = None) -> None:
        """Stream the kept trajectories of the cases in ``order`` (None: every case of the
        folder, which holds only this configuration's) into ``trajectories.npz``
        (one array at a time: memory does not grow with the study) and index them in
        ``trajectories.csv``; the chunk files' copies are then removed.

        Chunk composition depends on what a resumed run still had to do, so the case -> file
        map lives in its own table and cases.csv stays identical between runs.
        """
        for orphan in self.chunks.glob("chunk-*.npz"):
            if not orphan.with_suffix(".csv").exists():
                orphan.unlink()  # trajectories of a chunk killed before its rows were written
        wanted = None if order is None else set(order)
        best: dict[str, tuple[Path, bool]] = {}  # case -> (source, whole trajectory)
        sources = self._trajectory_sources()
        for source in sources:
            with zipfile.ZipFile(source) as archive:
                names = archive.namelist()
            whole = {n.split("/", 1)[0] for n in names if n.endswith("/x.npy")}
            for cid in {n.split("/", 1)[0] for n in names}:
                if (wanted is None or cid in wanted) and (cid not in best
                                                          or (cid in whole and not best[cid][1])):
                    best[cid] = (source, cid in whole)
        target = self.dir / "trajectories.npz"
        # LZMA: a sixth smaller than deflate on these float arrays, and still an ordinary .npz
        # (numpy.load reads any zip method the standard library does).
        with _replacing(target) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_LZMA) as out:
            for source in sources:
                with zipfile.ZipFile(source) as archive:
                    for name in archive.namelist():
                        if best.get(name.split("/", 1)[0], (None,))[0] == source:
                            # A fixed date: the same trajectories give the same bytes.
                            entry = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
                            entry.compress_type = zipfile.ZIP_LZMA
                            out.writestr(entry, archive.read(name))
        if not best:
            target.unlink()
        index = pd.DataFrame(sorted((cid, "trajectories.npz") for cid in best),
                             columns=["case_id", "file"])
        atomic_write_text(self.dir / "trajectories.csv", index.to_csv(index=False))
        for source in sources:  # now in trajectories.npz (a kill before this is harmless)
            if source != target:
                source.unlink(missing_ok=True)

    def write_json(self, name: str, document, *, allow_nan: bool = True) -> None:
        """Write a JSON document of the study (``limits.json``, ``linear.json``, …) so that the
        same results give the same bytes: numbers by :func:`stable_values`, measured times
        (:data:`WALL_CLOCK_KEYS`) moved to the manifest's ``timings_s`` (see
        :meth:`write_manifest`). ``allow_nan=False`` refuses NaN and infinities (ValueError)."""
        document, times = split_wall_clock(document)
        if times:
            self._timings[name] = times
        else:
            self._timings.pop(name, None)
        atomic_write_text(self.dir / name,
                          json.dumps(stable_values(document), indent=2, allow_nan=allow_nan) + "\n")

    def write_limits(self, limits: list[dict]) -> None:
        """Write ``limits.json`` (:meth:`write_json`; each search's ``wall_s`` goes to the manifest)."""
        self.write_json("limits.json", limits)

    def write_manifest(self, resolved: dict, *, n_cases: int, wall_s: float, executor: str,
                       workers: int, resumed: int, limits_only: bool = False) -> None:
        # Code changes only: the results being written are always new.
        dirty = _git("status", "--porcelain", "--untracked-files=no", "--", ".", ":!results")
        manifest = {
            "study": resolved["name"],
            "config_hash": config_hash(resolved),
            "code_fingerprint": code_fingerprint(),
            "git_sha": _git("rev-parse", "HEAD"),
            "git_dirty": None if dirty is None else bool(dirty),
            "versions": _versions(),
            "platform": platform.platform(),
            "cases": n_cases,
            "resumed_cases": resumed,
            "wall_time_s": wall_s,
            "executor": executor,
            "workers": workers,
            # Measured times of the documents this run wrote, by file and place in it.
            "timings_s": dict(sorted(self._timings.items())),
        }
        path = self.dir / "manifest.json"
        if limits_only and path.exists():
            # `workbench limits` leaves the record of the cases alone and adds its own.
            previous = json.loads(path.read_text())
            previous["limits_run"] = {k: manifest[k] for k in ("code_fingerprint", "git_sha", "git_dirty",
                                                               "wall_time_s", "timings_s")}
            manifest = previous
        atomic_write_text(path, json.dumps(manifest, indent=2) + "\n")

    def trajectory(self, case_id: str) -> dict[str, np.ndarray]:
        """The stored trajectory of one case (for reports)."""
        index = pd.read_csv(self.dir / "trajectories.csv", dtype=str)
        matches = index.loc[index["case_id"] == case_id, "file"]
        if matches.empty:
            raise KeyError(f"no stored trajectory for case {case_id}")
        with np.load(self.dir / matches.iloc[0]) as data:
            return {key.split("/", 1)[1]: data[key] for key in data.files if key.startswith(case_id + "/")}


def _tag(case_ids) -> str:
    return hashlib.sha256(",".join(sorted(case_ids)).encode()).hexdigest()[:16]
