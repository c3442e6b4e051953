"""Evaluation protocols for arousal: LOSO, LOCO, aggregate; LSTM (multi/single-task) vs SVM anchor.

Usage (from the repository root; features come from the shared cache)::

    python recipes/protocols.py loso --corpus emodb --model lstm
    python recipes/protocols.py loso --corpus ravdess --model svm
    python recipes/protocols.py loco --model lstm --single-task
    python recipes/protocols.py aggregate --model lstm --folds 5
    python recipes/protocols.py all          # everything below, results in runs/protocols/
    python recipes/protocols.py ensemble --inputs runs/x-seed0.json runs/x-seed1.json
    python recipes/protocols.py ensemble --inputs runs/y-s*.json --against runs/x-s*.json
    python recipes/protocols.py errors --inputs runs/y-s*.json [--against ...] [--by gender]

Protocols:

- ``loso``: leave speakers out within one corpus. ``--folds 0`` is true
  leave-one-speaker-out; ``--folds K`` groups speakers into K folds
  (speaker-grouped K-fold: each speaker is tested exactly once, by a model that
  never heard them), used where one LSTM per speaker costs too much CPU.
  ``--with-others`` trains each fold on the other corpora as well (the paper's
  aggregated training; the held-out speakers stay unheard).
- ``loco``: leave one corpus out: train on the others, test on it (``--corpora``
  names the corpora, default all five with manifests here; ``--held-out`` runs
  only some folds). ASED and emotiontts need ``SER_DATA_ROOT`` (data_manifests/README.md).
- ``stream``: LOCO trainings scored as deployment sees them: per held-out
  speaker, utterances in a fixed shuffled order, normalised with running
  statistics primed by the global ones and updated utterance by utterance
  (``StreamRecognizer.classify``), for each ``--stream-priors`` value of
  ``prior_frames``; the batch (whole-speaker) LOCO score comes with it, and
  ``file``: every test file alone, a fresh stream each (lone files).
- ``ensemble``: no training; averages the per-item P(high) that every result
  file keeps (``predictions``) over several runs of one protocol (seeds,
  variants) and reports the ensemble beside its members, with a 95 % interval
  from bootstrap draws of whole test speakers. ``--against`` names the result
  files of a baseline ensemble: the difference and its paired interval (the
  same speakers drawn for both) then say whether a variant's gain is more than
  the spread of which speakers a corpus happens to have. Neither interval
  covers training randomness: compare two seed sets of one recipe for that.
- ``errors``: no training; where the ensemble of ``--inputs`` errs (batch
  predictions): per corpus, per value of a manifest column (``--by``, default
  ``emotion``) and class, the files and how many are wrong, beside the
  ``--against`` ensemble's count.
- ``aggregate``: train-on-all, test-on-other-speakers: folds hold out a
  group of speakers of every corpus at once and train on all the rest of all
  three corpora (the paper's aggregated-corpora setting), reported per corpus.

Models: ``lstm`` (the config of ``--config``, default recipes/aggregate/train.yaml;
``--single-task`` zeroes the auxiliary task weights) and ``svm``, the anchor:
utterance functionals (mean, std, 20/50/80th percentiles of every descriptor
over active frames) with per-speaker z-normalisation and a linear SVM
(:mod:`ser.anchor`: scikit-learn ``LinearSVC``, balanced class weights); ``--svm-stream N0`` gives each
test speaker the statistics a stream has instead (the utterances heard so far,
shrunk towards the training utterances' by N0). Where the config's ``anchor.weight``
is above 0 (the shipped recipe), the LSTM's predictions are already fused with the
anchor, as the runtime does: ``--set anchor.weight=0`` gives the networks alone. Each LSTM fold draws
its early-stopping split from its own training speakers only.

Folds run side by side in ``train.workers`` forked processes of one thread each
(default ``auto``: one per core; ``--set train.workers=1``, or ``train.threads``
above 1, runs them in turn): every fold depends only on
its seed and data, so the results are the same either way, and each fold's line is
printed as it ends.

Test-time normalisation is per speaker (unsupervised, labels never read),
the ``--adapt speaker`` of ``ser-eval``. There the speaker members answer, so
``loso``, ``loco`` and ``aggregate`` train no file members
(``train.file_ensemble`` is set to 0); ``stream`` trains them, since a young
stream's first utterances are theirs. ``--answer both`` trains them for the other
protocols too and averages them with the speaker members on whole speakers (a
candidate rule, not the deployed one).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from ser import evaluate as ev  # noqa: E402
from ser.errors import InputError, need_extra, report  # noqa: E402
from ser.heap import retain_freed_memory  # noqa: E402

CORPORA = ("ravdess", "emodb", "emovo", "ased", "emotiontts")  # every corpus with a manifest here
DEFAULT_CONFIG = REPO / "recipes" / "aggregate" / "train.yaml"


def load(cfg: dict, corpora=CORPORA, copies: int | None = None):
    from ser import train

    manifests = [REPO / "data_manifests" / f"{c}.jsonl" for c in corpora]
    rows = train.read_manifests(manifests)
    rows = [(r, p) for r, p in rows if r.get("arousal") in ev.CLASSES]
    items, errors = train.load_items(rows, cfg, progress=sys.stderr.isatty(), copies=copies)
    for e in errors:
        print(f"protocols: skipped {e}", file=sys.stderr)
    return items


def speaker_folds(speakers: list[str], k: int, seed: int = 0) -> list[list[str]]:
    """Speakers into k folds (0 or >= len: one speaker per fold), deterministic."""
    spk = sorted(set(speakers))
    if k <= 0 or k >= len(spk):
        return [[s] for s in spk]
    rng = np.random.default_rng(seed)
    order = [spk[i] for i in rng.permutation(len(spk))]
    return [order[i::k] for i in range(k)]


# --------------------------------------------------------------------------- models


def lstm_fold(items, train_idx, test_idx, cfg, stream_priors=(), answer="speaker"):
    """P(high) for test items from an LSTM (or ``train.ensemble`` members, averaged)
    trained on train items, each member early-stopped on its own held-out speakers.

    With ``stream_priors`` also returns ``{label: P(high)}``: ``"300"`` etc., the
    streaming protocol (:func:`stream_p_high`) on the same test items, and with an
    anchor the networks alone beside them (``"batch-networks"``, ``"300-networks"``),
    so one run gives the paired comparison. ``answer="both"``
    averages the file members too over the whole-speaker inputs (a candidate rule)."""
    import torch

    from ser import train

    torch.set_num_threads(int(cfg["train"]["threads"]))
    prior = train.pool_prior(items, train_idx)
    inputs = train.normalise_items(items, cfg, prior)
    members = train.fit_ensemble(items, inputs, list(train_idx), cfg, progress=False, prior=prior)
    fitted = train.fit_anchor(items, train_idx, cfg)
    keep = float(cfg["normalization"].get("keep_offset") or 0.0)
    if keep > 0:  # test speakers keep that share of their offset from their corpus (ser-eval's rule)
        inputs = session_inputs(items, inputs, test_idx, cfg, prior, keep)
    # whole speakers' statistics: the speaker members answer (ser.runtime)
    p = np.mean([torch.softmax(train._logits(m.model, inputs, list(test_idx))["arousal"]
                               / m.temperature, 1)[:, 1].numpy()
                 for m in members if answer == "both" or m.context == "speaker"], axis=0)
    alone = p
    if fitted is not None:  # late fusion, as the runtime does where the speaker is known
        w = float(cfg["anchor"]["weight"])
        p = (1.0 - w) * p + w * fitted.p_high([items[i].x for i in test_idx],
                                              _speaker_functional_stats(items, test_idx, fitted))
    if not stream_priors:
        return p
    test = [items[i] for i in test_idx]
    args = ([m.model for m in members], prior, cfg, [m.temperature for m in members],
            [m.context for m in members])
    runtime = train.runtime_of(*args, fitted)
    out = {f"{pf:g}": stream_p_high(runtime, test, pf) for pf in stream_priors}
    out["file"] = lone_p_high(runtime, test)
    if fitted is not None:
        out["batch-networks"] = alone
        networks = train.runtime_of(*args)
        out.update({f"{pf:g}-networks": stream_p_high(networks, test, pf) for pf in stream_priors})
    return p, out


def session_inputs(items, inputs, test_idx, cfg, prior, keep: float) -> list:
    """``inputs`` with the test items re-normalised: each test speaker keeps ``keep`` of
    its mean offset from its corpus's clean files pooled (``--keep-offset`` of ser-eval)."""
    from ser.normalize import fit_session_groups
    from ser.runtime import prepare

    corpora = {items[i].corpus for i in test_idx}
    pool = [i for i, it in enumerate(items) if it.corpus in corpora and "#aug" not in it.group]
    table = fit_session_groups([items[i].x for i in pool], [items[i].group for i in pool],
                               [items[i].corpus for i in pool], prior,
                               cfg["normalization"]["prior_frames"], 1.0 - keep)
    f = cfg["features"]
    out = list(inputs)
    for i in test_idx:
        out[i] = prepare(items[i].x, table[items[i].group], f["decimate"], f["clip"],
                         f.get("trim_margin"))
    return out


def stream_order(speakers: list[str], seed: int = 0) -> list[int]:
    """Positions of the utterances (one speaker each) per speaker (sorted), each
    speaker's in a fixed shuffled order: the order their streams hear them."""
    rng = np.random.default_rng(seed)
    by_speaker: dict[str, list[int]] = {}
    for n, spk in enumerate(speakers):
        by_speaker.setdefault(spk, []).append(n)
    return [by_speaker[s][j] for s in sorted(by_speaker)
            for j in rng.permutation(len(by_speaker[s]))]


def stream_p_high(runtime, test_items, prior_frames: float, seed: int = 0) -> np.ndarray:
    """P(high) per test item as a deployed stream gives it: one stream per speaker,
    statistics primed by the model's global ones with ``prior_frames`` pseudo-frames and
    updated with each utterance before it is classified (``StreamRecognizer.classify``)."""
    streams: dict = {}
    stats = [None] * len(test_items)
    for n in stream_order([it.speaker for it in test_items], seed):
        it = test_items[n]
        s = streams.setdefault(it.speaker, runtime.stream_normalizer(prior_frames))
        s.update(it.x)
        stats[n] = s.stats()
    return runtime.p_high([it.x for it in test_items], stats)


def lone_p_high(runtime, test_items) -> np.ndarray:
    """P(high) per test item as ``ser-infer`` gives a lone file: every file a fresh
    stream with the model's deployed prior (the file members answer it)."""
    stats = []
    for it in test_items:
        s = runtime.normalizer()
        s.update(it.x)
        stats.append(s.stats())
    return runtime.p_high([it.x for it in test_items], stats)


def _speaker_functional_stats(items, test_idx, fitted) -> list:
    """Each test item's speaker functional statistics from all of its speaker's test
    items, shrunk towards the anchor's training ones (``ArousalModel.group_stats``'s rule)."""
    from ser.normalize import fit_functional_groups

    groups = [items[i].group for i in test_idx]
    table = fit_functional_groups([items[i].x for i in test_idx], groups, fitted.prior,
                                  fitted.prior_utterances)
    return [table[g] for g in groups]


def _stream_functional_stats(xs, speakers: list[str], fitted) -> list:
    """Each utterance's speaker functional statistics as a stream has them: the
    utterances heard so far in :func:`stream_order` (itself included), shrunk towards
    the anchor's training statistics by its ``prior_utterances``."""
    from ser.normalize import RunningStats, functionals

    heard: dict[str, RunningStats] = {}
    out = [None] * len(xs)
    for n in stream_order(speakers):
        r = heard.setdefault(speakers[n], RunningStats(len(fitted.prior.mean)))
        r.update(functionals(xs[n])[None], active_only=False)
        out[n] = r.stats(fitted.prior, fitted.prior_utterances)
    return out


def svm_fold(items, train_idx, test_idx, cfg) -> np.ndarray:
    """The anchor (:mod:`ser.anchor`, config ``anchor``; ``svm_c`` overrides its C) on
    the clean training items; each test speaker's functionals z-normalised with all of
    its utterances, or with ``cfg["svm_stream"]`` (pseudo-utterances of the training
    statistics) as its stream has them (:func:`_stream_functional_stats`)."""
    from ser import anchor

    tr = [items[i] for i in train_idx if "#aug" not in items[i].group]
    stream = cfg.get("svm_stream")
    prior_count = float(cfg["anchor"]["prior_utterances"] if stream is None else stream)
    fitted = anchor.fit([it.x for it in tr], [it.group for it in tr],
                        [it.labels["arousal"] for it in tr],
                        float(cfg.get("svm_c", cfg["anchor"]["c"])), prior_count)
    xs = [items[i].x for i in test_idx]
    if stream is None:
        stats = _speaker_functional_stats(items, test_idx, fitted)
    else:
        stats = _stream_functional_stats(xs, [items[i].speaker for i in test_idx], fitted)
    return fitted.p_high(xs, stats)


# --------------------------------------------------------------------------- protocols


def _run_folds(items, folds, model_name, cfg, label, stream_priors=(), answer="speaker"):
    """folds: list of (train_idx, test_idx); returns aggregated report over all test items
    (with ``stream_priors``, LSTM only: ``rep["stream"][label]`` reports too, labels of
    :func:`lstm_fold`)."""
    from ser import parallel

    def one(n: int, send):
        tr, te = folds[n]
        t0 = time.perf_counter()
        ps: dict = {}
        if model_name == "svm":
            p = svm_fold(items, [i for i in tr if "#aug" not in items[i].group], te, cfg)
        else:
            p = lstm_fold(items, tr, te, cfg, stream_priors, answer)
            if stream_priors:
                p, ps = p
        return p, ps, time.perf_counter() - t0

    def done(n: int, result) -> None:
        p, _, seconds = result
        y = [items[i].labels["arousal"] for i in folds[n][1]]
        fold_ua = ev.scores(y, (np.asarray(p) >= 0.5).astype(int))["ua"]
        print(f"  {label} fold {n + 1}/{len(folds)}: test {len(y)} UA {100 * fold_ua:.1f} "
              f"({seconds:.0f}s)", file=sys.stderr, flush=True)

    started = time.perf_counter()
    # folds are independent: side by side in train.workers processes (ser.parallel),
    # each the same as run in turn
    n_workers = parallel.workers(cfg["train"].get("workers", "auto"), len(folds),
                                 int(cfg["train"].get("threads", 1)))
    results = parallel.fork_map(one, len(folds), n_workers, on_result=done)
    y_all, p_all, g_all, uid_all, spk_all = [], [], [], [], []
    ps_all: dict = {}
    for (_, te), (p, ps, _) in zip(folds, results, strict=True):
        for key, v in ps.items():
            ps_all.setdefault(key, []).extend(v)
        y_all += [items[i].labels["arousal"] for i in te]
        p_all += list(p)
        g_all += [items[i].corpus for i in te]
        uid_all += [items[i].uid for i in te]
        spk_all += [items[i].speaker for i in te]
    rep = ev.report(y_all, p_all, g_all)
    # per-item P(high), so that runs (seeds, variants) can be ensembled afterwards
    rep["predictions"] = {"uid": uid_all, "corpus": g_all, "y": [int(v) for v in y_all],
                          "p": [round(float(v), 6) for v in p_all], "speaker": spk_all}
    if stream_priors:
        rep["stream"] = {key: ev.report(y_all, v, g_all) for key, v in ps_all.items()}
        for key, v in ps_all.items():
            rep["stream"][key]["predictions"] = {"uid": uid_all,
                                                 "p": [round(float(q), 6) for q in v]}
    rep["seconds"] = round(time.perf_counter() - started, 1)
    rep["folds"] = len(folds)
    return rep


def loso(items, corpus, model_name, cfg, k, with_others: bool = False, answer="speaker"):
    """Speaker folds within ``corpus``; ``with_others`` adds every other corpus to
    each fold's training set (aggregated corpora; the test speakers stay unheard)."""
    idx = [i for i, it in enumerate(items) if it.corpus == corpus]
    others = [i for i, it in enumerate(items) if it.corpus != corpus] if with_others else []
    folds = []
    for held in speaker_folds([items[i].speaker for i in idx], k):
        held = set(held)
        tr = [i for i in idx if items[i].speaker not in held] + others
        te = [i for i in idx if items[i].speaker in held and "#aug" not in items[i].group]
        folds.append((tr, te))
    return _run_folds(items, folds, model_name, cfg, f"loso {corpus}", answer=answer)


def loco(items, model_name, cfg, stream_priors=(), answer="speaker", held_out=()):
    """One fold per corpus (train on the others, test it); ``held_out`` runs only those folds."""
    out = {}
    corpora = sorted({it.corpus for it in items} & set(held_out or CORPORA))
    for corpus in corpora:
        tr = [i for i, it in enumerate(items) if it.corpus != corpus]
        te = [i for i, it in enumerate(items) if it.corpus == corpus and "#aug" not in it.group]
        out[corpus] = _run_folds(items, [(tr, te)], model_name, cfg, f"loco {corpus}",
                                 stream_priors, answer)
    out["mean_ua"] = float(np.mean([out[c]["ua"] for c in corpora]))
    if stream_priors:
        out["stream_mean_ua"] = {key: float(np.mean([out[c]["stream"][key]["ua"]
                                                    for c in corpora]))
                                 for key in out[corpora[0]]["stream"]}
    return out


def _set(cfg: dict, assignment: str) -> None:
    """``section.key=value`` (value parsed as YAML) into cfg; ``tasks.x=0`` drops task x."""
    import yaml

    key, sep, value = assignment.partition("=")
    parts = key.strip().split(".")
    if not sep or len(parts) != 2:
        raise SystemExit(f"protocols: --set wants section.key=value, not {assignment!r}")
    if parts[0] not in cfg:
        raise SystemExit(f"protocols: unknown config section {parts[0]!r}")
    cfg[parts[0]][parts[1]] = yaml.safe_load(value)


def aggregate(items, model_name, cfg, k, answer="speaker"):
    folds_per_corpus = {}
    for corpus in sorted({it.corpus for it in items}):
        spk = [it.speaker for it in items if it.corpus == corpus]
        folds_per_corpus[corpus] = speaker_folds(spk, k)
    folds = []
    for f in range(k):
        held = set()
        for corpus_folds in folds_per_corpus.values():
            if f < len(corpus_folds):
                held.update(corpus_folds[f])
        tr = [i for i, it in enumerate(items) if it.speaker not in held]
        te = [i for i, it in enumerate(items) if it.speaker in held and "#aug" not in it.group]
        folds.append((tr, te))
    return _run_folds(items, folds, model_name, cfg, "aggregate", answer=answer)


def _config(path, single_task: bool, epochs: int | None, copies: int | None, sets=()):
    from ser import train

    cfg = train.load_config(path)
    for assignment in sets:
        _set(cfg, assignment)
    if single_task:
        cfg["tasks"] = {"arousal": 1.0}
    if epochs is not None:
        cfg["train"]["epochs"] = epochs
    if copies is not None:
        cfg["augment"]["copies"] = copies
    return cfg


def _summary_line(name, rep):
    per = rep.get("per_corpus", {})
    parts = " ".join(f"{c}={100 * v['ua']:.1f}" for c, v in per.items()) if len(per) > 1 else ""
    return f"{name:<40} UA {100 * rep['ua']:5.1f}  WA {100 * rep['wa']:5.1f}  F1 {100 * rep['f1']:5.1f} {parts}"


def table(out_dir: Path) -> str:
    """Markdown table of every result file in out_dir (UA in %)."""
    lines = ["| protocol | model | UA | WA | F1 | per corpus UA | folds | epochs | copies |",
             "|---|---|---|---|---|---|---|---|---|"]
    for f in sorted(out_dir.glob("*.json")):
        r = json.loads(f.read_text())
        res = r["result"]
        if r["protocol"] in ("loco", "stream"):
            corpora = [c for c in sorted(res) if c in CORPORA]
            per = ", ".join(f"{c} {100 * res[c]['ua']:.1f}" for c in corpora)
            wa = np.mean([res[c]["wa"] for c in corpora])
            f1 = np.mean([res[c]["f1"] for c in corpora])
            model = r["model"] + (f" {r['tag']}" if r.get("tag") else "")
            lines.append(f"| LOCO (mean) | {model} | {100 * res['mean_ua']:.1f} | {100 * wa:.1f} | "
                         f"{100 * f1:.1f} | {per} | {len(corpora)} | {r['epochs']} | {r['copies']} |")
            for pf, ua in res.get("stream_mean_ua", {}).items():
                per = ", ".join(f"{c} {100 * res[c]['stream'][pf]['ua']:.1f}" for c in corpora)
                name = "lone files" if pf == "file" else f"stream prior {pf}"
                lines.append(f"| {name} | {model} | {100 * ua:.1f} | | | {per} "
                             f"| {len(corpora)} | {r['epochs']} | {r['copies']} |")
        else:
            per = ", ".join(f"{c} {100 * v['ua']:.1f}" for c, v in res.get("per_corpus", {}).items())
            r["model"] += f" {r['tag']}" if r.get("tag") else ""
            name = f"LOSO {r['corpus']}" if r["protocol"] == "loso" else "aggregate"
            lines.append(f"| {name} | {r['model']} | {100 * res['ua']:.1f} | {100 * res['wa']:.1f} | "
                         f"{100 * res['f1']:.1f} | {per} | {res['folds']} | {r['epochs']} | "
                         f"{r['copies']} |")
    return "\n".join(lines)


def _parts(record: dict) -> list[dict]:
    """The reports of a result file that hold predictions: one per held-out corpus
    (loco, stream) or the one report (loso, aggregate)."""
    res = record["result"]
    if record["protocol"] in ("loco", "stream"):
        return [res[c] for c in CORPORA if c in res]
    return [res]


def _prediction_sets(record: dict) -> dict[str, dict]:
    """Per-item predictions of a result file: {"" or "stream P": {corpus: {uid: (y, p)}}}."""
    out: dict[str, dict] = {}
    for part in _parts(record):
        pred = part.get("predictions")
        if pred is None:
            raise SystemExit("protocols: a result file without per-item predictions "
                             "(written before 2026-12-12); rerun it")
        y = dict(zip(pred["uid"], pred["y"]))
        for uid, corpus, yv, pv in zip(pred["uid"], pred["corpus"], pred["y"], pred["p"]):
            out.setdefault("", {}).setdefault(corpus, {})[uid] = (yv, pv)
        for pf, sp in part.get("stream", {}).items():
            for uid, corpus, pv in zip(sp["predictions"]["uid"], pred["corpus"],
                                       sp["predictions"]["p"]):
                out.setdefault(f"stream {pf}", {}).setdefault(corpus, {})[uid] = (y[uid], pv)
    return out


def _item_speakers(records: list[dict]) -> dict[str, str]:
    """uid -> speaker: from the result files, or (files written before they kept
    speakers) from the committed manifests, a uid being a manifest id + ``#segment``."""
    speakers: dict[str, str] = {}
    for record in records:
        for part in _parts(record):
            pred = part["predictions"]
            speakers.update(zip(pred["uid"], pred.get("speaker") or []))
    return speakers


def _manifest_column(uids, column: str, manifests: Path = REPO / "data_manifests") -> dict:
    """uid -> the committed manifests' ``column`` of its row (a uid being a manifest id +
    ``#segment``); a uid without a row is an error, an empty cell ``None``."""
    from ser import manifest as mf

    wanted = {u.split("#")[0] for u in uids}
    ids: dict[str, object] = {}
    for path in sorted(manifests.glob("*.jsonl")):
        for row in mf.read(path):
            if row["id"] in wanted:
                ids[row["id"]] = row.get(column)
    missing = sorted(wanted - set(ids))
    if missing:
        raise SystemExit(f"protocols: no {column} for {missing[0]} (and {len(missing) - 1} more) "
                         f"in the result files or {manifests}")
    return {u: ids[u.split("#")[0]] for u in uids}


def _same_items(sets, kind, corpus) -> list[str]:
    """The uids that the first prediction set scores; every other set must score the same."""
    uids = sorted(sets[0][kind][corpus])
    for s in sets[1:]:
        if sorted(s.get(kind, {}).get(corpus, {})) != uids:
            raise SystemExit(f"protocols: {kind or 'batch'} {corpus}: the files do not "
                             "score the same items")
    return uids


def _ensemble_p(sets, kind, corpus, uids) -> np.ndarray:
    return np.mean([[s[kind][corpus][u][1] for u in uids] for s in sets], axis=0)


def _interval(lo: float, hi: float, signed: bool = False) -> str:
    f = "{:+.1f}" if signed else "{:.1f}"
    return f"[{f.format(100 * lo)}, {f.format(100 * hi)}]"


def _read_result(path: Path) -> dict:
    try:
        record = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SystemExit(f"protocols: {path}: no such result file") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise SystemExit(f"protocols: {path}: not a result file ({err})") from None
    if not isinstance(record, dict) or not isinstance(record.get("result"), dict) \
            or "protocol" not in record:
        raise SystemExit(f"protocols: {path}: not a result file (no protocol and result)")
    return record


def ensemble(paths: list[Path], against: list[Path] = ()) -> str:
    """Mean P(high) over result files of the same protocol (seeds, variants), per item,
    with a speaker-bootstrap interval; ``against``: a baseline ensemble, compared paired."""
    records = [_read_result(f) for f in paths]
    base_records = [_read_result(f) for f in against]
    sets = [_prediction_sets(r) for r in records]
    base = [_prediction_sets(r) for r in base_records]
    speakers = _item_speakers(records + base_records)
    lines = []
    for kind in sets[0]:
        per = {}
        for corpus in sorted(sets[0][kind]):
            uids = _same_items(sets + base, kind, corpus)
            if any(u not in speakers for u in uids):
                speakers.update(_manifest_column([u for u in uids if u not in speakers], "speaker"))
            y = [sets[0][kind][corpus][u][0] for u in uids]
            p = _ensemble_p(sets, kind, corpus, uids)
            single = [ev.report(y, [s[kind][corpus][u][1] for u in uids])["ua"] for s in sets]
            rep = ev.report(y, p)
            spk = [speakers[u] for u in uids]
            text = f"{corpus}={100 * rep['ua']:.1f} {_interval(*ev.speaker_bootstrap(y, p, spk))}"
            if base:
                q = _ensemble_p(base, kind, corpus, uids)
                base_ua = ev.report(y, q)["ua"]
                text += (f" vs {100 * base_ua:.1f}: {100 * (rep['ua'] - base_ua):+.1f} "
                         f"{_interval(*ev.speaker_bootstrap(y, p, spk, p_other=q), signed=True)}")
            per[corpus] = (rep["ua"], single, rep["ece"], text)
        mean = np.mean([v[0] for v in per.values()])
        singles = np.mean([v[1] for v in per.values()], axis=0)
        text = " ".join(v[3] for v in per.values())
        lines.append(f"{(kind or 'batch') + f' ensemble of {len(sets)}':<28} mean UA {100 * mean:5.1f}"
                     f"  {text}  ECE {np.mean([v[2] for v in per.values()]):.3f}"
                     f"  (members {' '.join(f'{100 * v:.1f}' for v in singles)})")
    return "\n".join(lines)


def errors(paths: list[Path], against: list[Path] = (), by: str = "emotion") -> str:
    """Where an ensemble errs: per corpus and value of a manifest column (the emotion by
    default), the files and how many the ensemble gets wrong (and ``against``'s)."""
    sets = [_prediction_sets(_read_result(f)) for f in paths]
    base = [_prediction_sets(_read_result(f)) for f in against]
    lines = [f"{'corpus':<10} {by:<12} {'class':<5} {'files':>5} {'wrong':>6}"
             + (f" {'baseline':>8}" if base else "")]
    items = {corpus: _same_items(sets + base, "", corpus) for corpus in sorted(sets[0][""])}
    value = _manifest_column([u for uids in items.values() for u in uids], by)  # one read
    for corpus, uids in items.items():
        if all(value[u] is None for u in uids):
            raise SystemExit(f"protocols: the manifests have no {by!r} for the {corpus} files")
        y = np.array([sets[0][""][corpus][u][0] for u in uids])
        wrong = (_ensemble_p(sets, "", corpus, uids) >= 0.5) != y
        wrong_base = (_ensemble_p(base, "", corpus, uids) >= 0.5) != y if base else None
        cells = sorted({(str(value[u]), int(c)) for u, c in zip(uids, y)})
        for v, c in cells:
            sel = np.array([str(value[u]) == v for u in uids]) & (y == c)
            line = (f"{corpus:<10} {v:<12} {ev.CLASSES[c]:<5} {int(sel.sum()):>5} "
                    f"{int(wrong[sel].sum()):>6}")
            if base:
                line += f" {int(wrong_base[sel].sum()):>8}"
            lines.append(line)
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="arousal evaluation protocols")
    p.add_argument("protocol", choices=("loso", "loco", "stream", "aggregate", "all", "table",
                                          "ensemble", "errors"))
    p.add_argument("--corpus", choices=CORPORA, help="for loso (default: each)")
    p.add_argument("--corpora", default=",".join(CORPORA),
                   help="comma-separated corpora to load (default: all five)")
    p.add_argument("--held-out", default="", metavar="CORPUS[,CORPUS]",
                   help="loco / stream: run only these corpora's folds (default: every one)")
    p.add_argument("--model", choices=("lstm", "svm"), default="lstm")
    p.add_argument("--single-task", action="store_true", help="arousal head only")
    p.add_argument("--config", default=str(DEFAULT_CONFIG))
    p.add_argument("--folds", type=int, default=None,
                   help="speaker folds (0 = one per speaker); default: loso 0 for emodb/emovo, "
                        "6 for ravdess; aggregate 5")
    p.add_argument("--with-others", action="store_true",
                   help="loso: train each fold on the other corpora too (aggregated corpora)")
    p.add_argument("--epochs", type=int)
    p.add_argument("--copies", type=int, help="augmented copies (override the config)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one config value (repeatable), e.g. tasks.gender=0.1")
    p.add_argument("--stream-priors", default="300,1000,3000",
                   help="prior_frames values scored by the stream protocol (comma-separated)")
    p.add_argument("--answer", choices=("speaker", "both"), default="speaker",
                   help="loso/loco/aggregate: members scored on whole speakers: the speaker "
                        "members (as deployed) or both kinds averaged (trains file members)")
    p.add_argument("--svm-stream", type=float, default=None, metavar="N0",
                   help="svm: normalise each test speaker's functionals as a stream does "
                        "(utterances so far, shrunk towards the training ones by N0 utterances)")
    p.add_argument("--tag", default="", help="suffix of the result file name (variants)")
    p.add_argument("--out", default=str(REPO / "runs" / "protocols"))
    p.add_argument("--inputs", nargs="+", default=[], metavar="RESULT.json",
                   help="for ensemble: result files of one protocol whose P(high) are averaged")
    p.add_argument("--against", nargs="+", default=[], metavar="RESULT.json",
                   help="for ensemble: a baseline's result files; prints the paired difference")
    p.add_argument("--by", default="emotion", metavar="COLUMN",
                   help="for errors: the manifest column that groups the files (default emotion)")
    args = p.parse_args(argv)
    corpora = tuple(c for c in args.corpora.split(",") if c)
    held_out = tuple(c for c in args.held_out.split(",") if c)
    for c in corpora + held_out:
        if c not in CORPORA:
            raise SystemExit(f"protocols: unknown corpus {c!r} (known: {', '.join(CORPORA)})")
    retain_freed_memory()
    if args.protocol == "ensemble":
        if not args.inputs:
            raise SystemExit("protocols: ensemble wants --inputs RESULT.json ...")
        print(ensemble([Path(f) for f in args.inputs], [Path(f) for f in args.against]))
        return 0
    if args.protocol == "errors":
        if not args.inputs:
            raise SystemExit("protocols: errors wants --inputs RESULT.json ...")
        print(errors([Path(f) for f in args.inputs], [Path(f) for f in args.against], args.by))
        return 0
    try:  # the protocols train: torch, PyYAML, scikit-learn
        for module in ("torch", "yaml", "sklearn"):
            need_extra(module, "train", "recipes/protocols.py")
    except InputError as exc:
        report("protocols", exc)
        return 2
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    if args.protocol == "table":
        print(table(out_dir))
        return 0
    jobs = []
    if args.protocol == "all":
        for model_name, single in (("svm", False), ("lstm", False), ("lstm", True)):
            for c in corpora:
                jobs.append(("loso", c, model_name, single))
            jobs.append(("loco", None, model_name, single))
    elif args.protocol == "loso":
        for c in [args.corpus] if args.corpus else corpora:
            jobs.append(("loso", c, args.model, args.single_task))
    else:
        jobs.append((args.protocol, None, args.model, args.single_task))
    loaded: dict = {}
    for proto, corpus, model_name, single in jobs:
        cfg = _config(args.config, single, args.epochs, args.copies, args.set)
        cfg["svm_stream"] = args.svm_stream
        if proto != "stream" and args.answer == "speaker":
            cfg["train"]["file_ensemble"] = 0  # whole-speaker statistics: they never answer
        copies = 0 if model_name == "svm" else cfg["augment"]["copies"]
        if copies not in loaded:
            loaded[copies] = load(cfg, corpora, copies=copies)
        items = loaded[copies]
        arousal_only = [k for k, v in cfg["tasks"].items() if float(v) > 0] == ["arousal"]
        variant = "svm" if model_name == "svm" else ("lstm-single" if arousal_only else "lstm-multi")
        name = f"{proto}-{corpus}-{variant}" if corpus else f"{proto}-{variant}"
        name += "-with-others" if proto == "loso" and args.with_others else ""
        name += f"-{args.tag}" if args.tag else ""
        if proto == "loso":
            k = args.folds if args.folds is not None else (6 if corpus in ("ravdess", "ased") else 0)
            rep = loso(items, corpus, model_name, cfg, k, args.with_others, args.answer)
        elif proto == "loco":
            rep = loco(items, model_name, cfg, answer=args.answer, held_out=held_out)
        elif proto == "stream":
            priors = [float(v) for v in args.stream_priors.split(",") if v.strip()]
            rep = loco(items, model_name, cfg, priors if model_name == "lstm" else (), args.answer,
                       held_out)
        else:
            rep = aggregate(items, model_name, cfg, args.folds or 5, args.answer)
        record = {"protocol": proto, "corpus": corpus, "model": variant, "config": args.config,
                  "with_others": bool(args.with_others and proto == "loso"),
                  "epochs": cfg["train"]["epochs"], "copies": copies, "sets": args.set,
                  "svm_stream": args.svm_stream if model_name == "svm" else None,
                  "tag": args.tag, "tasks": cfg["tasks"], "result": rep}
        (out_dir / f"{name}.json").write_text(json.dumps(record, indent=1) + "\n")
        if proto in ("loco", "stream"):
            per = " ".join(f"{c}={100 * rep[c]['ua']:.1f}" for c in sorted(rep) if c in CORPORA)
            print(f"{name:<40} mean UA {100 * rep['mean_ua']:5.1f}  {per}", flush=True)
            for pf, ua in rep.get("stream_mean_ua", {}).items():
                per = " ".join(f"{c}={100 * rep[c]['stream'][pf]['ua']:.1f}"
                               for c in sorted(rep) if c in CORPORA)
                name = "  lone files" if pf == "file" else "  stream prior " + pf
                print(f"{name:<40} mean UA {100 * ua:5.1f}  {per}", flush=True)
        else:
            print(_summary_line(name, rep), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
