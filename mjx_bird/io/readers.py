"""Bounded, strict reads of the files the command line is given: path CSVs, JSON specs, plans and
air files, GA settings, records and model.xml.

Every file is checked before it is opened: a regular file (a FIFO, a device such as
``/dev/full`` or a folder is refused at once, never read and never waited on) of at most
``MAX_TEXT_BYTES`` (JSON, CSV, XML: 64 MiB) or ``MAX_RECORD_BYTES`` (records: 16 GiB). JSON is
read strictly (``read_json``): nesting at most ``MAX_JSON_DEPTH`` (64) deep, no ``NaN`` /
``Infinity`` (nor a number that overflows to one, ``1e400``), every number within float32's
range (``FLOAT32_MAX``), no key twice in one object, each refusal naming the file and the key.
CSV numbers are read by ``parse_number``: decimal notation only (no ``1_00``, no hex, no words
such as ``nan`` or ``inf``), finite and within float32's range. Failures are ``InputError`` (a
ValueError: exit code 2, one line) or FileNotFoundError.
"""

from __future__ import annotations

import errno
import json
import math
import os
import re
import stat

import numpy as np

#: Largest JSON, CSV or XML input, bytes.
MAX_TEXT_BYTES = 64 * 2**20
#: Largest record.npz, bytes (the memory bound of a flight's record, flight.MAX_RECORD_BYTES,
#: is 4 GiB uncompressed; a record may hold more arrays).
MAX_RECORD_BYTES = 16 * 2**30
#: Deepest nesting of JSON arrays and objects.
MAX_JSON_DEPTH = 64
#: Largest magnitude of a number in a JSON input (float32's largest finite value).
FLOAT32_MAX = float(np.finfo(np.float32).max)


class InputError(ValueError):
    """A bad input file: one line naming it, exit code 2."""


def check_file(path, what: str, limit: int = MAX_TEXT_BYTES) -> int:
    """Refuse (InputError, FileNotFoundError) ``path`` unless it is a regular file of at most
    ``limit`` bytes; returns its size. Never opens it."""
    path = os.fspath(path)
    if not path:
        raise InputError(f"{what} file: an empty name")
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"{what} file {path!r} does not exist") from None
    except OSError as e:
        why = "a loop of symbolic links" if e.errno == errno.ELOOP else e.strerror or str(e)
        raise InputError(f"{what} file {path}: cannot be read ({why})") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"{what} file {path} is a folder, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{what} file {path} is not a regular file (a pipe, socket or device)")
    if st.st_size > limit:
        raise InputError(
            f"{what} file {path}: {st.st_size / 2**20:,.1f} MiB, more than the "
            f"{limit / 2**20:,.0f} MiB a {what} file may have"
        )
    return st.st_size


def read_text(path, what: str, limit: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text (a byte-order mark dropped) of a checked file."""
    check_file(path, what, limit)
    with open(path, "rb") as f:
        data = f.read(limit + 1)
    if len(data) > limit:
        raise InputError(f"{what} file {path}: more than {limit / 2**20:,.0f} MiB")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise InputError(f"{what} file {path}: not a UTF-8 text file (byte {e.start})") from None


class _NonFinite:
    def __init__(self, text):
        self.text = text


def _depth(text: str) -> int:
    """The deepest nesting of [ and { outside strings."""
    # mask out strings: a quote not escaped toggles; escapes are handled by dropping \" and \\
    cleaned = text.replace("\\\\", "").replace('\\"', "")
    b = np.frombuffer(cleaned.encode("utf-8", "surrogatepass"), np.uint8)
    if not len(b):
        return 0
    quotes = np.cumsum(b == ord('"')) % 2
    outside = (quotes == 0) & (b != ord('"'))
    step = (np.isin(b, (ord("["), ord("{"))).astype(np.int64)) - np.isin(b, (ord("]"), ord("}")))
    step = np.where(outside, step, 0)
    return int(np.cumsum(step).max(initial=0))


def _where(keys) -> str:
    out = ""
    for k in keys:
        out += f"[{k}]" if isinstance(k, int) else (f".{k}" if out else str(k))
    return out or "the top level"


def check_numbers(obj, source: str, keys=()) -> None:
    """Refuse a non-finite number, or one beyond float32's range, anywhere in ``obj``."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            check_numbers(v, source, keys + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            check_numbers(v, source, keys + (i,))
    elif isinstance(obj, _NonFinite):
        raise InputError(f"{source}: {_where(keys)} is {obj.text}; every number must be finite")
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        if isinstance(obj, float) and not math.isfinite(obj):
            raise InputError(f"{source}: {_where(keys)} is not finite")
        if abs(obj) > FLOAT32_MAX:
            raise InputError(
                f"{source}: {_where(keys)} = {obj:.6g} is outside the range of float32 "
                f"numbers, [-{FLOAT32_MAX:.4g}, {FLOAT32_MAX:.4g}]"
            )


def parse_json(text: str, source: str, strict: bool = True):
    """Strict JSON of ``text`` (see the module's note); ``source`` names it in errors. With
    ``strict`` False (a file this package wrote: a manifest, a sweep's chunk, which may hold
    ``NaN``), numbers and repeated keys are read as ``json`` reads them; the size and the
    nesting stay bounded."""
    depth = _depth(text)
    if depth > MAX_JSON_DEPTH:
        raise InputError(
            f"{source}: JSON nested {depth} deep, more than the {MAX_JSON_DEPTH} allowed"
        )

    def number(s):
        v = float(s)
        return v if math.isfinite(v) else _NonFinite(s)

    def pairs(items):
        seen = set()
        for k, _ in items:
            if k in seen:
                raise InputError(f"{source}: the key {k!r} appears twice in one object")
            seen.add(k)
        return dict(items)

    try:
        if not strict:
            return json.loads(text)
        obj = json.loads(
            text, parse_constant=_NonFinite, parse_float=number, object_pairs_hook=pairs
        )
    except InputError:
        raise
    except json.JSONDecodeError as e:
        raise InputError(
            f"{source}: not a JSON file (not valid JSON: {e.msg} at line {e.lineno} column "
            f"{e.colno})"
        ) from None
    except (RecursionError, OverflowError, ValueError, MemoryError) as e:
        raise InputError(f"{source}: not a readable JSON file ({type(e).__name__})") from None
    check_numbers(obj, source)
    return obj


def read_json(path, what: str, limit: int = MAX_TEXT_BYTES, strict: bool = True):
    """The JSON value of the ``what`` file at ``path`` (``check_file``, ``parse_json``)."""
    return parse_json(read_text(path, what, limit), os.fspath(path), strict)


def reject_booleans(obj, source: str, keys=(), allowed=()) -> None:
    """Refuse a boolean anywhere in ``obj`` (JSON's true/false are not numbers) except under a
    key of ``allowed``."""
    if isinstance(obj, bool):
        raise InputError(f"{source}: {_where(keys)} is {str(obj).lower()}, not a number")
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k not in allowed:
                reject_booleans(v, source, keys + (k,), allowed)
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            reject_booleans(v, source, keys + (i,), allowed)


#: A number as a CSV cell may spell it: decimal digits, an optional point and exponent.
DECIMAL = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?")


def parse_number(text: str, source: str, where: str) -> float:
    """The float of the CSV cell ``text`` (surrounding blanks allowed), strictly: decimal
    notation only, finite, within float32's range; InputError naming ``source`` and ``where``
    (e.g. ``row 3 column x``) otherwise."""
    s = text.strip()
    if not DECIMAL.fullmatch(s):
        raise InputError(f"{source}: {where} = {text!r} is not a number")
    v = float(s)
    if not math.isfinite(v) or abs(v) > FLOAT32_MAX:
        raise InputError(
            f"{source}: {where} = {s} is outside the range of float32 numbers, "
            f"[-{FLOAT32_MAX:.4g}, {FLOAT32_MAX:.4g}]"
        )
    return v


def csv_header(row: list[str], source: str) -> list[str]:
    """The column names of a CSV header (blanks stripped, lower case), refusing a name that
    appears twice."""
    names = [h.strip().lower() for h in row]
    seen = set()
    for n in names:
        if n and n in seen:
            raise InputError(f"{source}: the header names column {n!r} twice")
        seen.add(n)
    return names
