"""Utterance manifests: one row per file, in JSON Lines (primary) or CSV.

A manifest is the contract between the corpus recipes that write it and
training / evaluation that read it. Paths are relative to a *data root* so
that the same committed manifest works wherever the user keeps the corpora.
Columns (documented in ``data_manifests/README.md``)::

    id, path, duration, speaker, gender, corpus, language,
    emotion, arousal, valence, naturalness

Reading validates every row and raises one ``InputError("file:line", ...)``
on the first bad one. Partial manifests (e.g. only ``path`` and ``arousal``
for ``ser-eval``) are accepted by narrowing ``require``; missing columns read
as ``None``. Numpy-free on purpose: the runtime path may import it.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Iterable
from pathlib import Path

from ser.errors import InputError
from ser.labels import AROUSAL_CLASSES, EMOTIONS, GENDERS, VALENCE_CLASSES

COLUMNS = (
    "id",
    "path",
    "duration",
    "speaker",
    "gender",
    "corpus",
    "language",
    "emotion",
    "arousal",
    "valence",
    "naturalness",
)
# Columns a full manifest (one written by a recipe) must fill in every row.
FULL = ("id", "path", "duration", "speaker", "corpus", "language")
NUMERIC = ("duration", "naturalness")
# Label columns where null is a value ("unknown" / "left out", e.g. disgust
# for arousal): requiring them means the column must be there, not filled.
NULLABLE = ("gender", "emotion", "arousal", "valence", "naturalness")
CHOICES = {
    "gender": GENDERS,
    "emotion": EMOTIONS,
    "arousal": AROUSAL_CLASSES,
    "valence": VALENCE_CLASSES,
}
DATA_ROOT_ENV = "SER_DATA_ROOT"
REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_DATA_ROOT = REPO_ROOT.parent / "shared" / "corpora"


def format_of(path: Path) -> str:
    """"jsonl" or "csv" from the suffix; InputError for anything else."""
    suffix = path.suffix.lower()
    if suffix in (".jsonl", ".json", ".ndjson"):
        return "jsonl"
    if suffix in (".csv", ".tsv"):
        return "csv"
    raise InputError(path, f"unknown manifest format {suffix!r} (use .jsonl or .csv)")


def _number(value, where: str, column: str) -> float | None:
    if value is None or value == "":
        return None
    if isinstance(value, bool):
        raise InputError(where, f"{column} must be a number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InputError(where, f"{column} must be a number, got {value!r}") from None
    if not math.isfinite(number):
        raise InputError(where, f"{column} must be finite, got {value!r}")
    return number


def validate_row(
    raw: dict, where: str, require: Iterable[str] = FULL, strict: bool = True
) -> dict:
    """A clean row with every column (``None`` where absent); InputError(where) if bad.

    Every column in ``require`` must be present; identifying columns must also
    be filled, label columns (``NULLABLE``) may be null.

    ``strict=False`` keeps label values outside the vocabularies instead of
    refusing them (``ser-eval`` skips arousal values other than high/low).
    """
    if not isinstance(raw, dict):
        raise InputError(where, f"a row must be an object, got {type(raw).__name__}")
    row: dict = {}
    for column in COLUMNS:
        value = raw.get(column)
        if isinstance(value, str):
            value = value.strip()
            if value == "":
                value = None
        if column in NUMERIC:
            value = _number(value, where, column)
        elif value is not None and not isinstance(value, str):
            raise InputError(where, f"{column} must be text, got {value!r}")
        row[column] = value
    for column in require:
        if column not in raw:
            raise InputError(where, f"missing column {column}")
        if row[column] is None and column not in NULLABLE:
            raise InputError(where, f"missing {column}")
    if row["duration"] is not None and row["duration"] <= 0:
        raise InputError(where, f"duration must be positive, got {row['duration']}")
    if row["naturalness"] is not None and not 0.0 <= row["naturalness"] <= 1.0:
        raise InputError(where, f"naturalness must be in [0, 1], got {row['naturalness']}")
    if strict:
        for column, allowed in CHOICES.items():
            if row[column] is not None and row[column] not in allowed:
                raise InputError(
                    where, f"{column} {row[column]!r} is not one of {', '.join(allowed)}"
                )
        language = row["language"]
        if language is not None and not (len(language) == 2 and language.isalpha() and language.islower()):
            raise InputError(where, f"language must be an ISO 639-1 code, got {language!r}")
    return row


def _json_rows(path: Path, text: str):
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            yield number, json.loads(line)
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}:{number}", f"not valid JSON ({exc.msg})") from None


def _csv_rows(path: Path, text: str):
    delimiter = "\t" if path.suffix.lower() == ".tsv" else ","
    reader = csv.DictReader(io.StringIO(text), delimiter=delimiter)
    if reader.fieldnames is None:
        return
    names = [name.strip() for name in reader.fieldnames]
    if "" in names or len(set(names)) != len(names):
        raise InputError(f"{path}:1", "header has empty or repeated column names")
    reader.fieldnames = names
    for raw in reader:
        if None in raw:
            raise InputError(f"{path}:{reader.line_num}", "more cells than header columns")
        yield reader.line_num, raw


def read(
    path: str | os.PathLike, require: Iterable[str] = FULL, strict: bool = True
) -> list[dict]:
    """Rows of a .jsonl or .csv manifest, validated; ids (when given) must be unique."""
    path = Path(path)
    kind = format_of(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(path, "no such manifest") from None
    except UnicodeDecodeError:
        raise InputError(path, "not UTF-8 text") from None
    require = tuple(require)
    rows, seen = [], {}
    source = _json_rows(path, text) if kind == "jsonl" else _csv_rows(path, text)
    for number, raw in source:
        where = f"{path}:{number}"
        row = validate_row(raw, where, require, strict)
        if row["id"] is not None:
            if row["id"] in seen:
                raise InputError(where, f"id {row['id']!r} repeats line {seen[row['id']]}")
            seen[row["id"]] = number
        rows.append(row)
    return rows


def _csv_cell(value) -> str:
    return "" if value is None else str(value)


def write(rows: Iterable[dict], path: str | os.PathLike) -> int:
    """Write rows (validated as full rows) to .jsonl or .csv; returns the row count."""
    path = Path(path)
    kind = format_of(path)
    clean = []
    seen: set[str] = set()
    for index, raw in enumerate(rows, start=1):
        row = validate_row(raw, f"{path}: row {index}")
        if row["id"] in seen:
            raise InputError(f"{path}: row {index}", f"id {row['id']!r} repeats")
        seen.add(row["id"])
        clean.append(row)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8", newline="") as out:
        if kind == "jsonl":
            for row in clean:
                out.write(json.dumps(row, ensure_ascii=False) + "\n")
        else:
            writer = csv.writer(out, delimiter="\t" if path.suffix.lower() == ".tsv" else ",")
            writer.writerow(COLUMNS)
            for row in clean:
                writer.writerow([_csv_cell(row[c]) for c in COLUMNS])
    os.replace(tmp, path)
    return len(clean)


def data_root(explicit: str | os.PathLike | None = None) -> Path | None:
    """The root the user chose: ``--data-root``, else $SER_DATA_ROOT, else None."""
    if explicit:
        return Path(explicit)
    env = os.environ.get(DATA_ROOT_ENV)
    return Path(env) if env else None


def resolve(
    row_path: str,
    manifest_path: str | os.PathLike,
    root: str | os.PathLike | None = None,
) -> Path:
    """Where a manifest's ``path`` points.

    Absolute paths stand. A root the user chose (``root``, else
    $SER_DATA_ROOT) is used alone. Otherwise ``<repo>/../shared/corpora/<path>``
    if that file exists, else ``<manifest folder>/<path>`` (which then names
    the missing file in the caller's error).
    """
    path = Path(row_path)
    if path.is_absolute():
        return path
    chosen = data_root(root)
    if chosen is not None:
        return chosen / path
    beside = Path(manifest_path).resolve().parent / path
    default = DEFAULT_DATA_ROOT / path
    return default if default.exists() else beside


def resolve_all(
    rows: Iterable[dict], manifest_path: str | os.PathLike, root: str | os.PathLike | None = None
) -> list[Path]:
    """``resolve`` for every row, in order."""
    return [resolve(row["path"], manifest_path, root) for row in rows]
