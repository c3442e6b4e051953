"""What the commands share: audio paths from files and folders, the --plot check,
--version and the exit status. Numpy-free and cheap to import: every command's start pays for it.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Iterator
from pathlib import Path

from ser import __version__
from ser.errors import InputError

AUDIO_SUFFIXES = {".wav", ".flac", ".ogg", ".oga", ".aif", ".aiff", ".au", ".w64", ".caf", ".mp3"}
#: file types matplotlib's Agg canvas writes (tests/test_cli_common.py checks them against it)
PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".svgz", ".jpg", ".jpeg", ".tif", ".tiff", ".webp",
                 ".eps", ".ps", ".gif")


#: the convention of every command (README, "Exit status"); 1 is a command's "no"
EXIT_STATUS = ("exit status: 0 success, 2 bad input (an argument, or any input file: the "
               "others are still processed), 130 interrupted")


def add_common(parser: argparse.ArgumentParser, exit_status: str = EXIT_STATUS) -> None:
    """``--version`` (the command's name and the package's version), and the exit
    status convention under ``--help``."""
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.epilog = exit_status


def expand_paths(paths: list[str]) -> Iterator[str]:
    """Files as given; folders walked (sorted) for audio files by suffix. An empty
    path is an error (``Path('')`` is the current folder, which would be walked)."""
    for raw in paths:
        if not raw.strip():
            raise InputError(repr(raw), "empty path (give a file or a folder)")
        path = Path(raw)
        if path.is_dir():
            found = sorted(
                p for p in path.rglob("*") if p.is_file() and p.suffix.lower() in AUDIO_SUFFIXES
            )
            if not found:
                yield str(path)  # reported as an error: a folder with no audio
            yield from (str(p) for p in found)
        else:
            yield raw


def check_plot_path(path: str | None) -> None:
    """Before the run: the picture's type is one matplotlib writes and its folder exists
    (after the run, a bad name would throw away the work with a traceback)."""
    if path is None:
        return
    suffix = Path(path).suffix.lower()
    if suffix not in PLOT_SUFFIXES:
        ends = f"ends in {suffix!r}" if suffix else "has no suffix"
        raise InputError(path, f"--plot writes {', '.join(s[1:] for s in PLOT_SUFFIXES)} "
                               f"pictures; the name {ends}")
    folder = Path(path).parent
    if not folder.is_dir():
        raise InputError(path, f"--plot: no such folder {str(folder)!r}")
    if not os.access(folder, os.W_OK):
        raise InputError(path, f"--plot: the folder {str(folder)!r} is not writable")
