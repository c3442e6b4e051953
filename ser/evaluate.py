"""Evaluation: arousal metrics and the evaluation of a model on a manifest (numpy only).

Metrics (binary arousal, classes low/high):

- UA, unweighted accuracy: the mean of per-class recalls (chance is 0.5
  whatever the class balance; the issue's headline metric);
- WA, weighted accuracy: plain accuracy;
- macro-F1 over the two classes; the confusion matrix (rows true, columns
  predicted); ECE, expected calibration error of P(high) in 15 equal bins.

:func:`evaluate_manifest` runs an exported model (:class:`ser.runtime.ArousalModel`)
over every file of a manifest that carries an arousal label, each file one
utterance. ``adapt="speaker"`` normalises each speaker's files with that
speaker's own unsupervised statistics (grouped on the ``speaker`` column,
shrunk towards the model's global statistics); rows without a speaker are
grouped by their corpus (the ``corpus`` column, else the manifest), since one
file's own statistics would erase its arousal; ``none`` uses the global ones.
A model with file members (:mod:`ser.runtime`) answers with those members the
rows without a speaker, speakers with little speech, and everything under
``none`` (the global statistics know nothing of any speaker).
Unreadable files are reported and skipped, never silently.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ser.errors import InputError

CLASSES = ("low", "high")


def confusion(y_true: Sequence[int], y_pred: Sequence[int], n_classes: int = 2) -> np.ndarray:
    cm = np.zeros((n_classes, n_classes), dtype=np.int64)
    np.add.at(cm, (np.asarray(y_true, int), np.asarray(y_pred, int)), 1)
    return cm


def scores(y_true: Sequence[int], y_pred: Sequence[int], n_classes: int = 2) -> dict:
    """UA, WA, macro-F1 (fractions in [0, 1]), n and the confusion matrix."""
    cm = confusion(y_true, y_pred, n_classes)
    n = int(cm.sum())
    support = cm.sum(axis=1)
    predicted = cm.sum(axis=0)
    diag = np.diag(cm).astype(float)
    present = support > 0
    recall = np.divide(diag, support, out=np.zeros(n_classes), where=present)
    precision = np.divide(diag, predicted, out=np.zeros(n_classes), where=predicted > 0)
    denom = precision + recall
    f1 = np.divide(2 * precision * recall, denom, out=np.zeros(n_classes), where=denom > 0)
    return {
        "ua": float(recall[present].mean()) if present.any() else float("nan"),
        "wa": float(diag.sum() / n) if n else float("nan"),
        "f1": float(f1[present].mean()) if present.any() else float("nan"),
        "n": n,
        "confusion": cm.tolist(),
    }


def ece(p_high: Sequence[float], y_true: Sequence[int], bins: int = 15) -> float:
    """Expected calibration error of the predicted class's confidence."""
    p = np.asarray(p_high, float)
    y = np.asarray(y_true, int)
    if len(p) == 0:
        return float("nan")
    pred = (p >= 0.5).astype(int)
    conf = np.where(pred == 1, p, 1 - p)
    correct = (pred == y).astype(float)
    edges = np.linspace(0.5, 1.0, bins + 1)
    which = np.clip(np.searchsorted(edges, conf, side="right") - 1, 0, bins - 1)
    total = 0.0
    for b in range(bins):
        sel = which == b
        if sel.any():
            total += sel.mean() * abs(correct[sel].mean() - conf[sel].mean())
    return float(total)


def report(y_true, p_high, groups: Sequence[str] | None = None) -> dict:
    """Metrics overall and per group (corpus), plus ECE; p_high >= 0.5 means high."""
    y = np.asarray(y_true, int)
    p = np.asarray(p_high, float)
    pred = (p >= 0.5).astype(int)
    out = scores(y, pred)
    out["ece"] = ece(p, y)
    if groups is not None:
        g = np.asarray(groups)
        out["per_corpus"] = {}
        for name in sorted(set(g.tolist())):
            sel = g == name
            part = scores(y[sel], pred[sel])
            part["ece"] = ece(p[sel], y[sel])
            out["per_corpus"][name] = part
    return out


def speaker_bootstrap(y_true, p_high, speakers: Sequence[str], p_other=None,
                      n_boot: int = 2000, level: float = 0.95, seed: int = 0) -> tuple[float, float]:
    """Percentile interval of UA (or, with ``p_other``, of UA minus ``p_other``'s UA on
    the same items) over bootstrap draws of whole speakers.

    Why speakers and not files: in speaker-independent protocols a test speaker's
    files err together (one acted neutral heard high throughout), so resampling
    files would make a 6-speaker corpus look as certain as a 6000-file one.
    Drawing the same speakers for both predictions makes the difference paired.
    The interval covers which speakers a corpus happens to have, not training
    randomness: two trainings of one recipe with other seeds differ on top of it
    (measure that by comparing such runs with each other).
    """
    y = np.asarray(y_true, int)
    preds = [(np.asarray(p_high, float) >= 0.5).astype(int)]
    if p_other is not None:
        preds.append((np.asarray(p_other, float) >= 0.5).astype(int))
    spk = np.asarray(speakers)
    if not (len(y) == len(preds[0]) == len(spk)) or any(len(p) != len(y) for p in preds):
        raise ValueError("speaker_bootstrap: labels, predictions and speakers differ in length")
    names, codes = np.unique(spk, return_inverse=True)
    members = [np.flatnonzero(codes == k) for k in range(len(names))]
    rng = np.random.default_rng(seed)
    draws = np.empty(n_boot)
    for b in range(n_boot):
        idx = np.concatenate([members[k] for k in rng.integers(0, len(names), len(names))])
        values = [scores(y[idx], p[idx])["ua"] for p in preds]
        draws[b] = values[0] - values[1] if p_other is not None else values[0]
    draws = draws[~np.isnan(draws)]
    if len(draws) == 0:
        return float("nan"), float("nan")
    tail = 100 * (1 - level) / 2
    lo, hi = np.percentile(draws, [tail, 100 - tail])
    return float(lo), float(hi)


def format_report(result: dict) -> str:
    """Readable text: headline metrics, confusion matrix, per-corpus lines."""
    lines = [
        f"utterances: {result['n']}",
        f"UA {100 * result['ua']:.1f}  WA {100 * result['wa']:.1f}  "
        f"macro-F1 {100 * result['f1']:.1f}  ECE {result.get('ece', float('nan')):.3f}",
        "confusion (rows true, columns predicted):",
        f"{'':>10}{'low':>8}{'high':>8}",
    ]
    for name, row in zip(CLASSES, result["confusion"]):
        lines.append(f"{name:>10}{row[0]:>8}{row[1]:>8}")
    per = result.get("per_corpus") or {}
    if per:
        lines.append(f"{'corpus':<14}{'n':>6}{'UA':>7}{'WA':>7}{'F1':>7}")
        for name, part in per.items():
            lines.append(f"{name:<14}{part['n']:>6}{100 * part['ua']:>7.1f}"
                         f"{100 * part['wa']:>7.1f}{100 * part['f1']:>7.1f}")
    return "\n".join(lines)


@dataclass
class Evaluation:
    result: dict
    failures: list[str] = field(default_factory=list)  # files there but unreadable
    skipped_unlabelled: int = 0
    grouped_by_corpus: int = 0  # rows without a speaker, normalised with their corpus
    missing: list[Path] = field(default_factory=list)  # files not found where the rows point
    labelled: int = 0  # rows with a high/low label
    in_training: int = 0  # of the scored files, how many the model was trained on
    training_manifests: list[str] = field(default_factory=list)  # which manifests say so


def training_files(config: dict, data_root: str | Path | None = None) -> dict[str, set | None]:
    """The files a model was trained on, per manifest its config names
    (``training.config.data.train``, relative to the repository where ser-train ran), as
    resolved paths; None for a manifest that is not here (its name still says which
    corpus the model knows)."""
    from ser import manifest as mf

    data = ((config.get("training") or {}).get("config") or {}).get("data") or {}
    excluded = {str(s) for s in data.get("exclude_speakers") or []}
    table: dict[str, set | None] = {}
    for name in data.get("train") or []:
        path = Path(name) if Path(name).is_absolute() else mf.REPO_ROOT / name
        try:
            rows = mf.read(path, require=("path",), strict=False)
        except InputError:
            table[str(name)] = None
            continue
        root = data_root or data.get("data_root")
        table[str(name)] = {str(p.resolve()) for r, p in
                            zip(rows, mf.resolve_all(rows, path, root), strict=True)
                            if str(r.get("speaker")) not in excluded}
    return table


def in_training(config: dict, scored: dict[str, dict], manifest: str | Path,
                data_root: str | Path | None = None) -> tuple[int, list[str]]:
    """How many of the ``scored`` files (resolved path -> manifest row) the model was
    trained on, and the training manifests that hold them. Where a training manifest is
    not here (an installed package), its name stands for its corpus: rows of that
    corpus (``corpus`` column, or the first folder of ``path``) or a manifest of that
    name count as seen."""
    seen: set[str] = set()
    sources = []
    for name, files in training_files(config, data_root).items():
        if files is None:
            corpus = Path(name).stem
            hit = set(scored) if Path(manifest).stem == corpus else {
                path for path, row in scored.items()
                if corpus in (row.get("corpus"), Path(str(row.get("path", ""))).parts[0]
                              if row.get("path") else None)}
        else:
            hit = files & set(scored)
        if hit:
            seen |= hit
            sources.append(name)
    return len(seen), sources


def evaluate_manifest(manifest: str | Path, model=None, adapt: str = "speaker",
                      data_root: str | Path | None = None, cache=None,
                      progress: bool = False) -> Evaluation:
    """Run ``model`` (an ArousalModel; default: the shipped one) over ``manifest``."""
    from ser import manifest as mf
    from ser.features import FeatureCache
    from ser.runtime import ArousalModel

    if adapt not in ("none", "speaker"):
        raise ValueError(f"adapt must be none or speaker, not {adapt!r}")
    model = model if model is not None else ArousalModel.load()
    rows = mf.read(manifest, require=("path", "arousal"), strict=False)
    if not rows:
        raise InputError(manifest, "empty manifest: no rows to score")
    labelled = [r for r in rows if r.get("arousal") in CLASSES]
    if not labelled:
        raise InputError(manifest, "no row has an arousal label high or low: nothing to score")
    skipped = len(rows) - len(labelled)
    n_labelled = len(labelled)
    paths = mf.resolve_all(labelled, manifest, data_root)
    found = [i for i, p in enumerate(paths) if p.exists()]
    missing = [p for p in paths if not p.exists()]
    labelled, paths = [labelled[i] for i in found], [paths[i] for i in found]
    cache = cache if cache is not None else FeatureCache()
    feats, errors = cache.get(paths, name=Path(manifest).stem, progress=progress)
    failures = [e for e in errors if e is not None]
    keep = [i for i, f in enumerate(feats) if f is not None]
    feats = [feats[i] for i in keep]
    labelled = [labelled[i] for i in keep]
    overlap, sources = in_training(getattr(model, "config", {}),
                                   {str(paths[i].resolve()): rows_kept for i, rows_kept in
                                    zip(keep, labelled, strict=True)}, manifest, data_root)
    corpora = [r.get("corpus") or Path(manifest).stem for r in labelled]
    no_speaker = 0
    heard = None
    if adapt == "speaker" and feats:
        speakers = [r.get("speaker") or f"corpus:{c}" for r, c in zip(labelled, corpora)]
        no_speaker = sum(not r.get("speaker") for r in labelled)
        stats = model.group_stats(feats, speakers, sessions=corpora)  # a corpus: one session
        # a corpus group's statistics are not a speaker's: nothing of the speaker is heard
        heard = model.heard_frames(feats, stats)
        heard[[not r.get("speaker") for r in labelled]] = 0.0
    else:
        stats = None
    p_high = model.p_high(feats, stats, heard) if feats else np.zeros(0)
    y = [CLASSES.index(r["arousal"]) for r in labelled]
    result = report(y, p_high, corpora)
    return Evaluation(result, failures, skipped, no_speaker, missing, n_labelled, overlap,
                      sources)
