"""Reading a text log into columns: CSV / TSV / ``;`` with decimal commas / whitespace, with or
without a header, a comment header (``# t ax ay az``), a units row, an Excel ``sep=,`` line, a
UTF-8 byte-order mark. The body is parsed by pandas (numpy's ``loadtxt`` without pandas); rows
whose field count differs are reported by line number, a bad cell by line and column."""

from __future__ import annotations

import codecs
import csv
import io
import os
import re
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._imports import _sigint_deferred, optional_import

__all__ = ["MAX_COLUMNS", "MAX_FILE_BYTES", "TextTable", "read_text_table"]

#: More fields than this in a row is refused (lines that lost their newlines, binary files).
MAX_COLUMNS: int = 1000
#: Larger files are refused before they are read.
MAX_FILE_BYTES: int = 4 * 2**30
_SAMPLE_LINES = 50
#: The head the layout (preamble, header, delimiter, units row) is read from.
_HEAD_LINES = 4 * 50 + 64
_HEAD_CHARS = 1 << 20
#: A file larger than this has only its head decoded until pandas has tried the body.
_HEAD_BYTES = 2 * _HEAD_CHARS
#: A line longer than this is never tokenised (a row of MAX_COLUMNS numbers fits easily).
_MAX_LINE_CHARS = 64 * MAX_COLUMNS
_DELIMITERS = ("\t", ";", "|", ",")  # preference when several split the sample consistently
_DECIMAL_COMMA = re.compile(r"^[+-]?\d+,\d+(?:[eE][+-]?\d+)?$")


@dataclass
class TextTable:
    """A text log's ``names`` (None without a header), its ``columns`` (float64 arrays, NaN in
    empty or bad cells, or object arrays of text), the ``delimiter`` (None: whitespace), the
    ``decimal`` mark, ``bad_cells`` {column: [(line, text), ...]} of numeric columns, the data's
    file ``lines`` (1-based, one per row) and the rows ``skipped``."""

    names: list[str] | None
    columns: list[np.ndarray]
    delimiter: str | None
    decimal: str = "."
    bad_cells: dict[int, list[tuple[int, str]]] = field(default_factory=dict)
    lines: np.ndarray | None = None
    skipped: list[int] = field(default_factory=list)


def _decode(path: str) -> str:
    with open(path, "rb") as fh:
        raw = fh.read(MAX_FILE_BYTES + 1)
    if len(raw) > MAX_FILE_BYTES:
        raise ValueError(f"path: {path!r} is larger than {MAX_FILE_BYTES} bytes, expected a log of at most that size")
    for bom, enc in (
        (b"\x00\x00\xfe\xff", "UTF-32"),
        (b"\xff\xfe\x00\x00", "UTF-32"),
        (b"\xff\xfe", "UTF-16"),
        (b"\xfe\xff", "UTF-16"),
    ):
        if raw.startswith(bom):
            raise ValueError(f"path: {path!r} is {enc} encoded, expected UTF-8 text (re-save it as UTF-8)")
    if b"\x00" in raw[:4096]:
        enc = "UTF-16" if raw[:4096].count(b"\x00") > len(raw[:4096]) // 4 else "binary"
        raise ValueError(f"path: {path!r} looks {enc} (NUL bytes), expected UTF-8 text")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        warnings.warn(f"{path!r} is not valid UTF-8 (byte {exc.start}); read as Latin-1", stacklevel=4)
        return raw.decode("latin-1")


def _tokens(line: str, delim: str | None) -> list[str]:
    if delim is None:
        return line.split()
    return [t.strip() for t in next(csv.reader([line], delimiter=delim))]


def _sniff(sample: list[str]) -> str | None:
    """The delimiter that splits nearly every sample line (90 %, so one broken line does not
    decide) into the same number (> 1) of fields, by the preference tab, ``;``, ``|``, ``,``;
    None (whitespace) when none does."""
    sample = [s for s in sample if len(s) <= _MAX_LINE_CHARS] or sample[:1]
    for d in _DELIMITERS:
        counts = [s.count(d) for s in sample]
        top = max(set(counts), key=counts.count)
        if top > 0 and counts.count(top) >= 0.9 * len(counts):
            return d
    return None


def _is_number(tok: str, decimal: str) -> bool:
    try:
        float(tok.replace(decimal, ".") if decimal != "." else tok)
        return True
    except ValueError:
        return False


def _preamble(lines: list[str]) -> tuple[int, str | None, str | None]:
    """(index of the first header/data line, delimiter of an Excel ``sep=`` line, the last
    comment line's text)."""
    i, sep, comment = 0, None, None
    while i < len(lines):
        s = lines[i].strip()
        if s.lower().startswith("sep=") and len(s) == 5:
            sep = s[4]
        elif s.startswith("#"):
            comment = s[1:].strip() or comment
        elif s:
            break
        i += 1
    return i, sep, comment


def _header(
    first: list[str], nfield: int, delim: str | None, comment: str | None, decimal: str
) -> tuple[list[str] | None, bool]:
    """(header names or None, whether the first line is the header)."""
    if any(t and not _is_number(t, decimal) for t in first):
        return [t.strip().strip('"').strip("'") for t in first], True
    if comment is not None:
        for d in (delim, None, ","):
            names = _tokens(comment, d)
            if len(names) == nfield and any(not _is_number(t, decimal) for t in names):
                return names, False
    return None, False


def _decode_head(path: str) -> tuple[str, bool]:
    """(text, whether it is the whole file): a large file's first :data:`_HEAD_BYTES` up to a line
    break, enough for its layout, so the body is decoded only when pandas cannot parse the file
    itself; the whole text (see :func:`_decode`) otherwise."""
    size = os.path.getsize(path)
    if size > MAX_FILE_BYTES or size <= _HEAD_BYTES:
        return _decode(path), True
    with open(path, "rb") as fh:
        raw = fh.read(_HEAD_BYTES)
    cut = raw.rfind(b"\n")
    if b"\x00" in raw[:4096] or cut < 0 or raw.startswith((b"\xff\xfe", b"\xfe\xff", b"\x00\x00\xfe\xff")):
        return _decode(path), True
    try:
        return raw[: cut + 1].decode("utf-8-sig"), False
    except UnicodeDecodeError:
        return _decode(path), True


def _layout(lines: list[str], delimiter: str | None, path: str) -> tuple[int, list[str] | None, str | None, str, int]:
    """(index of the first data line, header names, delimiter, decimal mark, fields per row)."""
    i, sep, comment = _preamble(lines)
    if i == len(lines):
        raise ValueError(f"path: {path!r} holds no data lines")
    rest = [ln for ln in lines[i + 1 : i + 1 + 4 * _SAMPLE_LINES] if ln.strip() and not ln.lstrip().startswith("#")]
    delim = delimiter or sep
    probe = rest[:_SAMPLE_LINES] or [lines[i]]
    if delim is None:
        delim = _sniff(probe)
    toks = [t for s in probe for t in _tokens(s, delim)]
    decimal = "," if delim != "," and toks and any(_DECIMAL_COMMA.match(t) for t in toks) else "."
    counts = [len(_tokens(p, delim)) for p in probe if len(p) <= _MAX_LINE_CHARS] or [1]
    nfield = max(set(counts), key=counts.count)
    first = _tokens(lines[i].strip(), delim)
    if len(first) != nfield and rest:
        first = next((f for f in (_tokens(lines[i], None), _tokens(lines[i], ",")) if len(f) == nfield), first)
    names, is_header = _header(first, nfield, delim, comment, decimal)
    start = i + 1 if is_header else i
    if names is not None and is_header and rest:
        # a units row under the header ("s, m/s^2, ..."): every field text, none a number
        j = next(k for k in range(start, len(lines)) if lines[k].strip())
        units = _tokens(lines[j].strip(), delim)
        if len(units) == len(names) and not any(_is_number(u, decimal) for u in units if u):
            names = [f"{n} ({u.strip('[]()')})" if u else n for n, u in zip(names, units, strict=False)]
            start = j + 1
    return start, names, delim, decimal, (len(names) if names is not None else nfield)


def _pandas() -> Any:
    """pandas, or None when it is not installed (imported with Ctrl-C held: see ``_imports``)."""
    return optional_import("pandas")


def _fast_file(path: str, start: int, delim: str | None, decimal: str, nfield: int) -> list[np.ndarray] | None:
    """pandas' C parser on the file itself (not a copy of its text), from line ``start``; None
    when pandas is missing or the body is not all numbers in ``nfield`` columns (else the columns,
    each contiguous). Comment lines
    are looked for only when the plain parse fails (looking costs a third of the parse)."""
    pd = _pandas()
    if pd is None:
        return None
    for comment in (None, "#"):
        try:
            columns = _parsed_columns(pd, path, start, delim, decimal, comment)
        except (ValueError, IndexError, UnicodeDecodeError) as exc:
            if type(exc).__name__ not in (
                "ValueError",
                "ParserError",
                "IndexError",
                "UnicodeDecodeError",
                "EmptyDataError",
            ):
                raise
            continue
        if len(columns) == nfield and all(np.isfinite(c).all() for c in columns):
            return columns
    return None


#: Rows per pandas chunk: a Ctrl-C during a chunk is raised when it ends (tens of milliseconds).
_PARSE_CHUNK_ROWS = 250_000


def _parsed_columns(pd: Any, path: str, start: int, delim: str | None, decimal: str, comment: str | None) -> list:
    """The body's columns, by pandas' C parser in chunks, Ctrl-C raised between two chunks only.

    Why: a KeyboardInterrupt raised inside pandas 3.1's reader leaves its C parser in a state in
    which the next ``read_csv`` can crash the interpreter (a segmentation fault, seen in the Ctrl-C
    tests); chunks also keep pandas off its parallel reader, whose worker threads go on parsing
    after an interrupt. The bytes are decoded by the C parser itself (a Python decoder, which
    "utf-8-sig" needs, is used only when the first line read has a byte-order mark)."""
    with open(path, "rb") as f:
        bom = f.read(3) == codecs.BOM_UTF8
    with _sigint_deferred() as deliver:
        reader = pd.read_csv(
            path,
            sep=delim if delim else r"\s+",
            header=None,
            skiprows=start,
            decimal=decimal,
            comment=comment,
            skip_blank_lines=True,
            dtype=np.float64,
            engine="c",
            encoding="utf-8-sig" if bom and start == 0 else "utf-8",
            chunksize=_PARSE_CHUNK_ROWS,
        )
        chunks = []
        with reader:  # each chunk's columns as pandas holds them (no copy), then one copy per column
            for chunk in reader:
                chunks.append([chunk.iloc[:, j].to_numpy(dtype=np.float64) for j in range(chunk.shape[1])])
                deliver()
    if not chunks:
        return []
    return [np.concatenate([chunk[j] for chunk in chunks]) for j in range(len(chunks[0]))]


def _fast_body(text: str, delim: str | None, decimal: str, nfield: int) -> np.ndarray | None:
    """The body text as an (n, nfield) float64 array when it is all numbers and rectangular, else None."""
    pd = _pandas()
    try:
        if pd is not None:
            frame = pd.read_csv(
                io.StringIO(text),
                sep=delim if delim else r"\s+",
                header=None,
                decimal=decimal,
                comment="#",
                skip_blank_lines=True,
                dtype=np.float64,
                engine="c",
            )
            data = frame.to_numpy(dtype=np.float64)
        else:
            src = text.replace(",", ".") if decimal == "," else text
            data = np.loadtxt(io.StringIO(src), delimiter=delim, comments="#", ndmin=2, dtype=np.float64)
    except (ValueError, IndexError) as exc:
        if type(exc).__name__ not in ("ValueError", "ParserError", "IndexError"):
            raise
        return None
    if data.ndim != 2 or data.shape[1] != nfield or not np.isfinite(data).all():
        return None
    return data


def _offset_of_line(text: str, line: int) -> int:
    """Where line ``line`` (0-based, as ``splitlines`` counts) starts in ``text``."""
    pos = 0
    for _ in range(line):
        nxt = text.find("\n", pos)
        pos = len(text) if nxt < 0 else nxt + 1
    if len(text[:pos].splitlines()) != line:  # other line breaks (a lone \r...): count them as splitlines does
        return len("".join(text.splitlines(keepends=True)[:line]))
    return pos


def _rows(
    lines: list[str], start: int, delim: str | None, nfield: int, path: str, bad_rows: str
) -> tuple[list[list[str]], np.ndarray, list[int]]:
    """Tokenised data rows, their 1-based line numbers, and the line numbers skipped for a wrong
    field count (refused unless ``bad_rows="skip"``)."""
    rows, numbers, bad = [], [], []
    for k in range(start, len(lines)):
        s = lines[k].strip()
        if not s or s.startswith("#"):
            continue
        if len(s) > _MAX_LINE_CHARS or (delim is not None and s.count(delim) >= MAX_COLUMNS):
            bad.append((k + 1, s.count(delim) + 1 if delim else len(s.split())))
            continue
        toks = _tokens(s, delim)
        while len(toks) > nfield and toks[-1] == "":  # trailing separators
            toks.pop()
        if len(toks) != nfield:
            bad.append((k + 1, len(toks)))
            continue
        rows.append(toks)
        numbers.append(k + 1)
    if bad:
        shown = ", ".join(f"line {ln} ({nf} fields)" for ln, nf in bad[:5]) + (", ..." if len(bad) > 5 else "")
        msg = f"{len(bad)} row(s) of {path!r} do not have the {nfield} fields of the header/first row: {shown}"
        if bad_rows != "skip":
            raise ValueError(f"path: {msg}; fix the file or pass bad_rows='skip'")
        warnings.warn(f"{msg}; skipped", UserWarning, stacklevel=4)
    return rows, np.array(numbers, dtype=np.int64), [ln for ln, _ in bad]


def _column(tokens: list[str], numbers: np.ndarray, decimal: str) -> tuple[np.ndarray, list[tuple[int, str]]]:
    """A numeric column (NaN for empty and bad cells, the bad ones listed with their line) when
    most non-empty cells are numbers; else the text."""
    out = np.full(len(tokens), np.nan)
    bad = []
    for r, tok in enumerate(tokens):
        t = tok.strip().strip('"').strip("'")
        if not t:
            continue
        try:
            out[r] = float(t.replace(decimal, ".") if decimal != "." else t)
        except ValueError:
            bad.append((int(numbers[r]), t))
    filled = sum(1 for t in tokens if t.strip())
    if filled and len(bad) > filled // 2:
        return np.array([t.strip().strip('"').strip("'") for t in tokens], dtype=object), []
    return out, bad


def _has_wide_line(body: str, delim: str | None, nfield: int) -> bool:
    """Whether a line of ``body`` has more fields than ``nfield`` (with a one-character
    delimiter: counted exactly; with whitespace: a line longer than 64 characters a field), in
    one vectorised pass over its bytes."""
    buf = np.frombuffer(body.encode("utf-8", errors="replace"), dtype=np.uint8)
    bounds = np.r_[-1, np.flatnonzero(buf == ord("\n")), buf.size]
    if delim is None or len(delim) != 1 or ord(delim) > 127:
        return bool(np.diff(bounds).max(initial=0) > 64 * nfield)
    per_line = np.diff(np.searchsorted(np.flatnonzero(buf == ord(delim)), bounds))
    return bool(per_line.max(initial=0) > nfield - 1)


#: What ``bad_rows`` may be: refuse a bad row, or skip it with a warning.
BAD_ROWS = ("raise", "skip")


def check_bad_rows(bad_rows: str) -> str:
    """``bad_rows`` itself, or a ValueError naming what it may be."""
    if bad_rows not in BAD_ROWS:
        raise ValueError(f"bad_rows: got {bad_rows!r}, expected 'raise' or 'skip'")
    return bad_rows


def read_text_table(path: str, delimiter: str | None = None, bad_rows: str = "raise") -> TextTable:
    """Read a text log's table (see the module's doc). ``bad_rows``: "raise" (default) or
    "skip" rows whose field count differs, with a warning naming their lines."""
    check_bad_rows(bad_rows)
    text, complete = _decode_head(path)
    head = text[:_HEAD_CHARS].splitlines()[:_HEAD_LINES]  # the layout is read from the head only
    start, names, delim, decimal, nfield = _layout(head, delimiter, path)
    if nfield > MAX_COLUMNS:
        raise ValueError(f"path: {path!r} has {nfield} fields per row, expected at most {MAX_COLUMNS}")
    offset = _offset_of_line(text, start)
    if not any(
        ln.strip() and not ln.lstrip().startswith("#") for ln in text[offset : offset + _HEAD_CHARS].splitlines()
    ):
        raise ValueError(f"path: {path!r} has a header line but no data lines")
    plain_breaks = offset == sum(len(s) + 1 for s in text[:offset].split("\n")[:start])
    # pandas makes every row as wide as the widest line: one line of 20 000 fields (rows that
    # lost their newlines) took minutes and gigabytes. Such a body goes to the line reader (the
    # head is looked at first; a wide line past it fails pandas' parse, and the whole text is).
    rectangular = not _has_wide_line(text[offset:], delim, nfield)
    fast = _fast_file(path, start, delim, decimal, nfield) if plain_breaks and rectangular else None
    if fast is not None:
        return TextTable(names, fast, delim, decimal)
    if not complete:
        text = _decode(path)
        rectangular = not _has_wide_line(text[offset:], delim, nfield)
    data = _fast_body(text[offset:], delim, decimal, nfield) if rectangular else None
    if data is not None:
        return TextTable(names, [data[:, j] for j in range(nfield)], delim, decimal)
    lines = text.splitlines()
    rows, numbers, skipped = _rows(lines, start, delim, nfield, path, bad_rows)
    if not rows:
        raise ValueError(f"path: {path!r} has no data row with {nfield} fields")
    cols, bad_cells = [], {}
    for j in range(nfield):
        col, bad = _column([r[j] for r in rows], numbers, decimal)
        cols.append(col)
        if bad:
            bad_cells[j] = bad
    return TextTable(names, cols, delim, decimal, bad_cells, numbers, skipped)
