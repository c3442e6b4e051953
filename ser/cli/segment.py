"""``ser-segment FILE_OR_DIR... [--json] [--frames]``: utterances found by the GMM VAD.

Each file is streamed block by block (memory flat in file length) through
the VAD and the segmenter.  Text output per file::

    FILE: duration 12.340 s, speech ratio 0.412, 2 utterances
      0.420 2.180
      4.100 7.560

``--json`` prints one object per file per line:
``{"file", "duration", "utterances": [{"start", "end"}], "speech_ratio"}``;
``--frames`` adds the 20 ms decisions as a string of 0 and 1 (``"frames"``).
Folders are walked for audio files, as ``ser-infer`` does. A bad file gets one
line on stderr; the other files are still processed and the exit status is 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings

import numpy as np

from ser import audio, segment
from ser.cli.common import add_common, expand_paths
from ser.errors import EXIT_INPUT_ERROR, InputError, cli_guard, report
from ser.heap import retain_freed_memory
from ser.vad import GMMVad

COMMAND = "ser-segment"


def segment_file(path: str, vad: GMMVad, min_silence: float = 0.5, min_utterance: float = 1.0,
                 want_frames: bool = False) -> dict:
    """Stream one file through VAD + segmenter; the JSON-ready result."""
    info = audio.info(path)
    vs = vad.stream()
    seg = segment.StreamSegmenter(min_silence=min_silence, min_utterance=min_utterance)
    utts: list[segment.Utterance] = []
    frames: list[str] = []
    n_frames = n_speech = 0

    def take(d):
        nonlocal n_frames, n_speech
        n_frames += len(d)
        n_speech += int(d.sum())
        if want_frames:
            frames.append((d.astype(np.uint8) + 48).tobytes().decode("ascii"))
        utts.extend(seg.push(d))

    for block in audio.iter_blocks(path, block_seconds=10.0):
        take(vs.push(block))
    take(vs.flush())
    utts.extend(seg.flush())
    out = {
        "file": path,
        "duration": round(info.duration, 3),
        "utterances": [{"start": round(u.start, 3), "end": round(u.end, 3)} for u in utts],
        "speech_ratio": round(n_speech / n_frames, 3) if n_frames else 0.0,
    }
    if want_frames:
        out["frames"] = "".join(frames)
    return out


def format_text(r: dict) -> str:
    n = len(r["utterances"])
    lines = [f"{r['file']}: duration {r['duration']:.3f} s, speech ratio {r['speech_ratio']:.3f}, "
             f"{n} utterance{'s' if n != 1 else ''}"]
    lines += [f"  {u['start']:.3f} {u['end']:.3f}" for u in r["utterances"]]
    if "frames" in r:
        lines.append(f"  frames {r['frames']}")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=COMMAND, description="Find utterances in audio files "
                                 "with the GMM voice-activity detector.")
    ap.add_argument("files", nargs="+", metavar="FILE_OR_DIR", help="audio files or folders")
    ap.add_argument("--json", action="store_true", help="one JSON object per file per line")
    ap.add_argument("--frames", action="store_true",
                    help="add the 20 ms speech/non-speech decisions as a 0/1 string")
    ap.add_argument("--min-silence", type=float, default=0.5,
                    help="silence (s) that ends an utterance (default 0.5)")
    ap.add_argument("--min-utterance", type=float, default=1.0,
                    help="shortest utterance kept (s, default 1.0)")
    ap.add_argument("--vad-model", help="VAD parameters (.npz; default: the shipped model)")
    add_common(ap)
    return ap


@cli_guard(COMMAND)
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    retain_freed_memory()
    if args.min_silence <= 0 or args.min_utterance < 0:
        raise InputError("arguments", "--min-silence must be > 0 and --min-utterance >= 0")
    vad = GMMVad.load(args.vad_model) if args.vad_model else GMMVad.default()
    status = 0
    for path in list(expand_paths(args.files)):  # an empty path fails before any work
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", audio.ClippingWarning)
                r = segment_file(path, vad, args.min_silence, args.min_utterance, args.frames)
            for w in caught:
                report(COMMAND, f"warning: {w.message}")
        except InputError as exc:
            report(COMMAND, exc)
            status = EXIT_INPUT_ERROR
            continue
        except OSError as exc:
            report(COMMAND, f"{path}: {exc.strerror or exc}")
            status = EXIT_INPUT_ERROR
            continue
        print(json.dumps(r) if args.json else format_text(r), flush=True)
    return status


if __name__ == "__main__":
    sys.exit(main())
