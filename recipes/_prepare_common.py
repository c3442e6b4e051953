"""What every ``recipes/<corpus>/prepare.py`` shares: arguments, rows, reporting.

A prepare script only knows its corpus's layout and file naming; it hands
each utterance to a ``Collector``, which measures the duration, looks the
emotion up in ``ser.labels``, makes the path relative to the data root and
keeps a list of problems. ``run`` then writes the manifest and reports: every
unparseable audio file is one line on stderr naming the file (exit 2, the good
rows are still written), every unexpected non-audio file is a note (exit 0).
"""

from __future__ import annotations

import argparse
import collections
import csv
import os
import sys
from collections.abc import Callable, Iterable
from pathlib import Path

RECIPES = Path(__file__).resolve().parent
if str(RECIPES.parent) not in sys.path:  # run from a checkout without installing
    sys.path.insert(1, str(RECIPES.parent))

import soundfile  # noqa: E402

from ser import labels, manifest  # noqa: E402
from ser.errors import EXIT_INPUT_ERROR, InputError, cli_guard  # noqa: E402

AUDIO_SUFFIXES = (".wav", ".flac")
MAX_NOTES = 20


def _absolute(path: Path) -> Path:
    """Absolute and normalised, but symlinks kept: a linked corpus stays under its root."""
    return Path(os.path.abspath(path))


class Collector:
    """Rows of one corpus, plus the problems and notes met while walking it."""

    def __init__(self, corpus: str, root: Path, naturalness: float | None = None):
        self.corpus = corpus
        self.root = _absolute(root)
        self.default_naturalness = naturalness
        self.rows: list[dict] = []
        self.problems: list[str] = []
        self.notes: list[str] = []
        self._ids: dict[str, Path] = {}

    def problem(self, path: object, what: str) -> None:
        """A file the recipe cannot use although it should (bad name, unreadable)."""
        self.problems.append(f"{path}: {what}")

    def note(self, path: object, what: str) -> None:
        """A file the recipe skips on purpose (not audio, not speech)."""
        self.notes.append(f"{path}: {what}")

    def relative(self, path: Path) -> str:
        """``path`` relative to the data root, with forward slashes."""
        try:
            return _absolute(path).relative_to(self.root).as_posix()
        except ValueError:
            raise InputError(path, f"is not inside the data root {self.root}") from None

    def add(
        self,
        audio: Path,
        *,
        utt_id: str,
        speaker: str,
        gender: str | None,
        language: str,
        emotion: str | None,
        naturalness: float | None = None,
    ) -> dict | None:
        """Measure ``audio`` and keep its row; a problem (not an exception) if unreadable."""
        utt_id = f"{self.corpus}_{utt_id}"
        if utt_id in self._ids:
            self.problem(audio, f"id {utt_id} already used by {self._ids[utt_id]}")
            return None
        try:
            duration = soundfile.info(str(audio)).duration
        except RuntimeError as exc:  # soundfile.LibsndfileError and kin
            self.problem(audio, f"unreadable audio ({str(exc).splitlines()[0]})")
            return None
        if duration <= 0:
            self.problem(audio, "empty audio")
            return None
        if naturalness is None:
            naturalness = self.default_naturalness
        row = {
            "id": utt_id,
            "path": self.relative(audio),
            "duration": round(duration, 6),
            "speaker": f"{self.corpus}_{speaker}",
            "gender": gender,
            "corpus": self.corpus,
            "language": language,
            "emotion": emotion,
            "arousal": labels.arousal_of(emotion),
            "valence": labels.valence_of(emotion),
            "naturalness": naturalness,
        }
        self._ids[utt_id] = audio
        self.rows.append(row)
        return row


def files_under(folder: Path) -> list[Path]:
    """Every file below ``folder``, sorted, so manifests are reproducible."""
    return sorted(p for p in folder.rglob("*") if p.is_file())


def is_audio(path: Path) -> bool:
    return path.suffix.lower() in AUDIO_SUFFIXES and not path.name.startswith(".")


def require_dir(path: Path) -> Path:
    if not path.is_dir():
        raise InputError(path, "no such folder" if not path.exists() else "not a folder")
    return path


def skip_others(out: Collector, files: Iterable[Path], known: Iterable[str] = ()) -> None:
    """Note every non-audio file except the corpus's documented companions."""
    known = {k.lower() for k in known}
    for path in files:
        if not is_audio(path) and path.name.lower() not in known:
            out.note(path, "not audio of this corpus, skipped")


def summary(rows: list[dict]) -> str:
    counts = collections.Counter(row["arousal"] for row in rows)
    return ", ".join(f"{k or 'none'} {counts[k]}" for k in ("high", "low", None))


def parser(description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description.strip().splitlines()[0])
    p.add_argument("--corpus-dir", required=True, type=Path, help="the corpus as distributed")
    p.add_argument("--out", required=True, type=Path, help="manifest to write (.jsonl or .csv)")
    p.add_argument(
        "--data-root",
        type=Path,
        help="paths in the manifest are relative to this "
        f"(default: ${manifest.DATA_ROOT_ENV}, else the corpus folder's parent)",
    )
    p.add_argument(
        "--naturalness",
        type=float,
        help="naturalness in [0, 1] for rows the corpus does not rate (default: none)",
    )
    return p


def run(
    corpus: str,
    scan: Callable[[Path, Collector], None],
    description: str,
    argv: list[str] | None = None,
) -> int:
    """Parse arguments, walk the corpus with ``scan``, write and report."""

    @cli_guard(f"prepare-{corpus}")
    def main() -> int:
        args = parser(description).parse_args(argv)
        manifest.format_of(args.out)
        corpus_dir = require_dir(args.corpus_dir)
        root = manifest.data_root(args.data_root) or _absolute(corpus_dir).parent
        require_dir(root)
        if args.naturalness is not None and not 0.0 <= args.naturalness <= 1.0:
            raise InputError("--naturalness", f"must be in [0, 1], got {args.naturalness}")
        out = Collector(corpus, root, args.naturalness)
        out.relative(corpus_dir)  # fails early if the corpus is outside the root
        scan(corpus_dir, out)
        command = f"prepare-{corpus}"
        for line in out.notes[:MAX_NOTES]:
            print(f"{command}: note: {line}", file=sys.stderr)
        if len(out.notes) > MAX_NOTES:
            print(f"{command}: note: ... and {len(out.notes) - MAX_NOTES} more skipped files",
                  file=sys.stderr)
        for line in out.problems:
            print(f"{command}: {line}", file=sys.stderr)
        if not out.rows:
            raise InputError(corpus_dir, "no usable utterances found")
        rows = sorted(out.rows, key=lambda r: r["id"])
        n = manifest.write(rows, args.out)
        print(f"{command}: wrote {n} rows to {args.out} (arousal {summary(rows)}; "
              f"{len(out.problems)} problems, {len(out.notes)} skipped)")
        return EXIT_INPUT_ERROR if out.problems else 0

    return main()



def read_table(path: Path, required: Iterable[str]) -> list[tuple[int, dict]]:
    """Rows of a corpus's CSV label file as (line number, row); InputError if unusable."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        text = path.read_text(encoding="latin-1")
    reader = csv.DictReader(text.splitlines())
    missing = [c for c in required if c not in (reader.fieldnames or [])]
    if missing:
        raise InputError(f"{path}:1", f"missing column(s) {', '.join(missing)}")
    rows = []
    for raw in reader:
        rows.append((reader.line_num, {k: (v or "").strip() for k, v in raw.items() if k}))
    return rows


def first_existing(folder: Path, names: Iterable[str]) -> Path:
    """The first of ``names`` present in ``folder``; InputError naming the first if none."""
    names = list(names)
    for name in names:
        if (folder / name).is_file():
            return folder / name
    raise InputError(folder / names[0], "no such file")
