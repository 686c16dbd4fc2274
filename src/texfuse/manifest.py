"""Batch manifests: the jobs of ``texfuse batch``, read and checked before any runs.

A manifest is a TOML file with a ``[defaults]`` table and one ``[[job]]``
table per job, or a CSV file with one row per job
(``name,images,mesh,primitive,...``, images separated by ``;``). Each job
has a ``name``, ``images``, ``mesh`` or ``primitive``, and any option of
``texfuse run`` under the keys of ``run --config`` (``texfuse.config``).
Relative paths are relative to the manifest's folder. :func:`read_manifest`
checks every job (its keys, values and files) and names the job and key of
the first fault; ``texfuse.batch`` runs them.

Only the standard library is imported at module level (as ``texfuse.batch``).
"""

from __future__ import annotations

import collections
import csv
import io
import os
from dataclasses import dataclass
from pathlib import Path

from .errors import TexfuseError

__all__ = ["BatchJob", "read_manifest", "RESERVED"]

#: file names in OUT that a job may not take
RESERVED = ("batch.csv", "batch.json")
#: keys a manifest job may not set: batch chooses them
BATCH_KEYS = {"output": "the job's folder is OUT/<name>",
              "overwrite": "batch redoes a job when its inputs change, or with --force"}

#: a manifest larger than this is refused unread (64 MiB: hundreds of thousands of jobs)
MAX_MANIFEST_BYTES = 64 << 20


@dataclass(frozen=True)
class BatchJob:
    """One checked job of a manifest: its name, its :class:`texfuse.config.Job` (no output yet) and where it was."""

    name: str
    job: object
    where: str


def _check_name(name, where: str) -> str:
    """A job name that is a safe folder name in OUT, or a TexfuseError."""
    if not isinstance(name, str) or not name:
        raise TexfuseError(f"{where}: key 'name' must be a non-empty string, got {name!r}")
    why = None
    if "/" in name or "\\" in name:
        why = "must not hold '/' or '\\'"
    elif name.startswith("."):
        why = "must not start with '.'"
    elif name != name.strip():
        why = "must not start or end with a space"
    elif any(ord(c) < 32 or ord(c) == 127 for c in name):
        why = "must not hold control characters"
    elif len(os.fsencode(name)) > 200:
        why = "is too long (at most 200 bytes)"
    elif name.lower() in RESERVED:
        why = f"is taken by the batch's own {name.lower()}"
    if why:
        raise TexfuseError(f"{where}: key 'name' {name!r} {why} (it names the job's folder OUT/<name>)")
    return name


def _refuse_batch_keys(options: dict, where: str) -> None:
    for key, why in BATCH_KEYS.items():
        if key in options:
            raise TexfuseError(f"{where}: key '{key}' is not allowed in a manifest ({why})")


def _toml_tables(path: Path):
    """(defaults table, [(index, job table)]) of a TOML manifest."""
    from .config import read_toml

    data = read_toml(path, "manifest", MAX_MANIFEST_BYTES)
    unknown = sorted(set(data) - {"defaults", "job"})
    if unknown:
        raise TexfuseError(f"manifest '{path}': unknown top-level key '{unknown[0]}' "
                           "(a manifest has a [defaults] table and [[job]] tables)")
    defaults = data.get("defaults", {})
    if not isinstance(defaults, dict):
        raise TexfuseError(f"manifest '{path}': 'defaults' must be a table ([defaults])")
    jobs = data.get("job", [])
    if not isinstance(jobs, list) or not all(isinstance(j, dict) for j in jobs):
        raise TexfuseError(f"manifest '{path}': 'job' must be an array of tables: write [[job]], not [job]")
    return defaults, [(k + 1, None, table) for k, table in enumerate(jobs)]


def _csv_value(raw: str, key: str, spec, where: str):
    """A CSV cell as the command line would give it: ``;`` separates list items, bools are words."""
    if spec.kind == "texts":
        return [item.strip() for item in raw.split(";") if item.strip()]
    if spec.kind == "bool":
        word = raw.strip().lower()
        if word in ("true", "yes", "on", "1"):
            return True
        if word in ("false", "no", "off", "0"):
            return False
        raise TexfuseError(f"{where}: key '{key}' must be true or false, got {raw!r}")
    return raw.strip()


def _csv_tables(path: Path):
    """(no defaults, [(index, line, job table)]) of a CSV manifest; cells as the command line gives them."""
    from .config import schema

    try:
        if not path.is_file():
            raise TexfuseError(f"manifest '{path}' " + ("does not exist" if not path.exists()
                                                         else "is not a regular file"))
        if path.stat().st_size > MAX_MANIFEST_BYTES:
            raise TexfuseError(f"manifest '{path}' is larger than {MAX_MANIFEST_BYTES} bytes")
        text = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError:
        raise TexfuseError(f"manifest '{path}' is not UTF-8 text") from None
    except OSError as exc:
        raise TexfuseError(f"manifest '{path}' could not be read: {exc.strerror or exc}") from None
    sch = schema()
    rows = []
    try:
        reader = csv.reader(io.StringIO(text, newline=""))
        header = None
        for cells in reader:
            line = reader.line_num
            if not any(c.strip() for c in cells) or cells[0].lstrip().startswith("#"):
                continue  # blank lines and comments
            if header is None:
                header = [c.strip() for c in cells]
                keys = [c.replace("-", "_") for c in header]
                for col, key in zip(header, keys):
                    if not col:
                        raise TexfuseError(f"manifest '{path}' line {line}: an empty column name")
                    if key in BATCH_KEYS:
                        raise TexfuseError(f"manifest '{path}': column '{col}' is not allowed ({BATCH_KEYS[key]})")
                    if key != "name" and key not in sch:
                        raise TexfuseError(f"manifest '{path}': unknown column '{col}'")
                dup = [k for k, n in collections.Counter(keys).items() if n > 1]
                if dup:
                    raise TexfuseError(f"manifest '{path}': column '{dup[0]}' appears twice")
                if "name" not in keys:
                    raise TexfuseError(f"manifest '{path}': no 'name' column (the first line names the columns)")
                continue
            if len(cells) > len(header):
                raise TexfuseError(f"manifest '{path}' line {line}: {len(cells)} cells, but the header names "
                                   f"{len(header)} columns")
            given = {col: cell for col, cell in zip(header, cells) if cell.strip()}
            name = given.get(header[keys.index("name")], "").strip()
            where = f"manifest '{path}' job '{name}' (line {line})" if name else f"manifest '{path}' line {line}"
            table = {}
            for col, cell in given.items():
                key = col.replace("-", "_")
                table[col] = cell.strip() if key == "name" else _csv_value(cell, col, sch[key][1], where)
            rows.append((len(rows) + 1, line, table))
    except csv.Error as exc:
        raise TexfuseError(f"manifest '{path}' is not valid CSV: {exc}") from None
    return {}, rows


#: keys that name the object; a job that gives mesh or primitive takes none of them from [defaults]
_OBJECT_KEYS = ("mesh", "primitive", "primitive_size")


def read_manifest(path) -> list[BatchJob]:
    """Read and check every job of a manifest (TOML or CSV, by the suffix); raise on the first bad one.

    Parameters
    ----------
    path : str or Path
        ``.toml``: a ``[defaults]`` table and ``[[job]]`` tables; ``.csv``: a
        header line naming the columns, then one row per job (list items
        separated by ``;``, empty cells not given). Relative paths are taken
        from the manifest's folder.

    Returns
    -------
    list of BatchJob
        In manifest order. A job's keys override ``[defaults]``; a job that
        names its object (``mesh`` or ``primitive``) takes none of the
        object keys from ``[defaults]``.

    Raises
    ------
    TexfuseError
        The manifest cannot be read, or a job is bad: no or a bad ``name``, a
        duplicate name, an unknown key, a bad value, ``output`` or
        ``overwrite`` (batch sets them), missing images or mesh file, an input
        inside another job's output folder. The message names the job and key.
    """
    from .config import job_from_options, options_from_table

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        defaults, tables = _csv_tables(path)
    elif suffix == ".toml":
        defaults, tables = _toml_tables(path)
    else:
        raise TexfuseError(f"manifest '{path}' must be a .toml or a .csv file")
    if not tables:
        raise TexfuseError(f"manifest '{path}' has no jobs" + (" ([[job]] tables)" if suffix == ".toml" else ""))
    base = path.absolute().parent  # absolute: workers may run in another folder
    base_options = options_from_table(defaults, f"manifest '{path}' [defaults]", base=base)
    _refuse_batch_keys(base_options, f"manifest '{path}' [defaults]")
    jobs, seen = [], {}
    sizes_checked = {}
    for index, line, table in tables:
        raw_name = table.get("name")
        at = f" (line {line})" if line else ""
        where = (f"manifest '{path}' job '{raw_name}'{at}" if isinstance(raw_name, str) and raw_name
                 else f"manifest '{path}' job {index}{at}")
        if "name" not in table:
            raise TexfuseError(f"{where}: no 'name' (each job needs one: it names its folder OUT/<name>)")
        name = _check_name(raw_name, where)
        if name.lower() in seen:
            raise TexfuseError(f"{where}: key 'name' {name!r} is used by job {seen[name.lower()]!r} too "
                               "(names must differ in more than case)")
        seen[name.lower()] = name
        options = options_from_table(table, where, base=base, allowed={"name"})
        options.pop("name")
        _refuse_batch_keys(options, where)
        merged = dict(base_options)
        if any(options.get(k) is not None for k in ("mesh", "primitive")):
            for k in _OBJECT_KEYS:
                merged.pop(k, None)
        merged.update(options)
        job = job_from_options(merged, where)
        _check_job(job, where, sizes_checked)
        jobs.append(BatchJob(name=name, job=job, where=where))
    return jobs


def _check_job(job, where: str, sizes_checked: dict) -> None:
    """What ``run_job`` would refuse only once it runs: no images, no object, missing files, bad sizes.

    A primitive is built and its size checked once per (primitive, sizes). Nothing here imports numba:
    the batch process does not need it, and its workers set their thread counts before they load it.
    """
    from .config import parse_primitive_size

    if not job.images:
        raise TexfuseError(f"{where}: no 'images' (images = [\"a.png\", \"b.png\"])")
    if len(job.images) < 2 and not job.fusion.allow_single:
        raise TexfuseError(f"{where}: key 'images' holds one image; fusion needs at least two "
                           "(or allow_single = true)")
    for p in job.images:
        if not Path(p).is_file():
            raise TexfuseError(f"{where}: key 'images': '{p}' " + ("is not a file" if Path(p).exists()
                                                                   else "does not exist"))
    if job.mesh.mesh is None and job.mesh.primitive is None:
        raise TexfuseError(f"{where}: no object: give key 'mesh' (a file) or 'primitive' (a built-in)")
    if job.mesh.mesh is not None and not Path(job.mesh.mesh).is_file():
        raise TexfuseError(f"{where}: key 'mesh': '{job.mesh.mesh}' " + (
            "is not a file" if Path(job.mesh.mesh).exists() else "does not exist"))
    if job.mesh.primitive is not None:
        key = (job.mesh.primitive, job.mesh.primitive_size)
        if key not in sizes_checked:
            from .camera import check_extent
            from .geometry import MAX_MODEL_COORDINATE
            from .mesh import primitive

            try:
                mesh = primitive(job.mesh.primitive, **parse_primitive_size(job.mesh.primitive_size, "primitive_size"))
                check_extent(mesh.vertices, f"mesh '{mesh.name}': the mesh", MAX_MODEL_COORDINATE, "export")  # as check_mesh
            except TexfuseError as exc:
                raise TexfuseError(f"{where}: key 'primitive_size': {exc}") from None
            sizes_checked[key] = True
