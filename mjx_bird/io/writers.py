"""Result writers: CSV, JSON and markdown tables, every one atomic.

Each file is written to a temporary file in the same folder and moved over its name with
``os.replace``, so a reader (or a run killed half-way) never sees half a file.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import tempfile
from collections.abc import Iterable, Sequence

import numpy as np


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


#: Mode of a result file: what ``open`` would give (mkstemp makes its files private, 0600).
FILE_MODE = 0o666 & ~_umask()


@contextlib.contextmanager
def atomic_path(path: str):
    """A temporary name beside ``path`` (same extension, so writers that infer the format from it
    still do) for a writer that takes a file name; moved over ``path`` when the block succeeds,
    removed when it fails (an OSError then names ``path``)."""
    folder = os.path.dirname(os.path.abspath(path))
    base = os.path.basename(path)
    stem, ext = os.path.splitext(base)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{stem}.", suffix=f".tmp{ext}")
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, FILE_MODE)
        os.replace(tmp, path)
    except OSError as e:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if e.filename in (None, tmp) and e.strerror:  # a full disk: name the file, not its tmp
            raise type(e)(e.errno, e.strerror, path) from None
        raise
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_open(path: str, newline: str | None = None):
    """A text file opened for writing that replaces ``path`` only when the block succeeds."""
    with atomic_path(path) as tmp, open(tmp, "w", newline=newline) as f:
        yield f


def write_npz(path: str, arrays: dict) -> str:
    """A compressed ``.npz`` of ``arrays`` (name -> array), atomic."""
    with atomic_path(path) as tmp:
        np.savez_compressed(tmp, **arrays)
    return path


def write_text(path: str, text: str) -> str:
    with atomic_open(path) as f:
        f.write(text)
    return path


def write_json(path: str, obj, indent: int = 2, default=float) -> str:
    """``obj`` as JSON (NumPy scalars and other numbers through ``default``)."""
    return write_text(path, json.dumps(obj, indent=indent, default=default))


def write_rows(path: str, header: Sequence[str], rows: Iterable[Sequence]) -> str:
    """A CSV file: ``header`` then ``rows``."""
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(header)
    w.writerows(rows)
    with atomic_open(path, newline="") as f:
        f.write(buf.getvalue())
    return path


def write_columns(path: str, cols: dict, fmt: str = "%.6g") -> str:
    """A CSV of numeric columns (name -> 1-D array), each value formatted by ``fmt``."""
    keys = list(cols)
    data = np.column_stack([np.asarray(cols[k], float) for k in keys])
    return write_rows(path, keys, ([fmt % v for v in row] for row in data))


def write_dicts(path: str, rows: Sequence[dict], float_fmt: str | None = None) -> str:
    """A CSV of records (the first one's keys as header); floats through ``float_fmt``."""
    cols = list(rows[0])

    def cell(v):
        return float_fmt % v if float_fmt and isinstance(v, float) else v

    return write_rows(path, cols, ([cell(r[c]) for c in cols] for r in rows))


def markdown_cell(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, int):
        return f"{v:,}"
    return str(v)


def markdown_table(rows: Sequence[dict]) -> str:
    """A markdown table of records (the first one's keys as header)."""
    cols = list(rows[0])
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(markdown_cell(r[c]) for c in cols) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def write_table(out: str, rows: list[dict], name: str) -> tuple[str, str]:
    """``name``.csv and ``name``.md of the records ``rows`` in the folder ``out``."""
    os.makedirs(out, exist_ok=True)
    p_csv = write_dicts(os.path.join(out, f"{name}.csv"), rows)
    p_md = write_text(os.path.join(out, f"{name}.md"), markdown_table(rows))
    return p_csv, p_md


def write_path_csv(path: str, points) -> str:
    """Way-points (n, 3) as a CSV with header ``x,y,z`` (m), written atomically (the format
    ``cosine.paths.load_csv`` reads)."""
    return write_rows(path, ["x", "y", "z"], ([f"{v:.6f}" for v in p] for p in np.asarray(points)))
