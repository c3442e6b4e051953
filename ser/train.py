"""Training of the multi-task LSTM from manifests: data, normalisation, loop, calibration.

The pieces, each reusable by the protocol runners in ``recipes/protocols.py``:

- :func:`load_config` reads a YAML config (``yaml.safe_load``) over :data:`DEFAULTS`;
- :func:`load_items` turns manifest rows into cached features (clean, plus
  ``augment.copies`` perturbed copies: speed/pitch, gain, additive noise);
- :func:`normalise_items` z-normalises with global, per-corpus or per-speaker
  statistics (unsupervised; augmented copies form their own groups, like a
  different microphone) and prepares the model input (:func:`ser.runtime.prepare`);
- :func:`fit` trains with early stopping on a speaker-disjoint validation
  split, then fits a temperature on that split (calibration; ECE reported);
- :func:`fit_ensemble` trains ``train.ensemble`` such members, each with its
  own seed and its own validation speakers (seed noise is as large as the
  differences between configurations; averaging members removes much of it),
  then ``train.file_ensemble`` file members that learn from every file
  normalised alone, for utterances whose speaker is unheard
  (:mod:`ser.runtime`); members train side by side in ``train.workers``
  forked processes of one thread each (``auto``: one per core, where
  ``train.threads`` is 1; :mod:`ser.parallel`), each the same as trained alone;
- :func:`fit_anchor` fits the linear anchor (:mod:`ser.anchor`) on the clean
  training files when ``anchor.weight`` > 0, for late fusion where the speaker is
  known;
- :func:`run` is ``ser-train``: all of the above plus checkpoints
  (``torch.save`` of state_dicts), a JSON Lines log per epoch and the exported
  ``model.npz``. Under ``torchrun`` it trains with DistributedDataParallel
  (gloo on CPU, NCCL on CUDA): each rank takes its share of every epoch's
  batches; every rank validates on the whole split so all take the same
  early-stopping decision without talking.

The LSTM's input is decimated in time: ``features.decimate`` frames of 10 ms
are averaged into one step (default 4: 40 ms steps), which keeps CPU training
tractable and loses little for utterance-level arousal.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
import random
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import yaml

from ser import anchor, parallel
from ser import evaluate as ev
from ser import features as feat
from ser import manifest as mf
from ser.anchor import LinearAnchor
from ser.errors import InputError
from ser.export import export, to_runtime
from ser.model import CLASS_HEADS, MultiTaskLSTM, multitask_loss
from ser.normalize import Stats, fit_groups
from ser.normalize import fit as fit_stats
from ser.runtime import prepare

REPO = Path(__file__).resolve().parent.parent

DEFAULTS: dict = {
    "data": {"train": [], "data_root": None, "val_fraction": 0.2, "exclude_speakers": []},
    "features": {"decimate": 4, "clip": 6.0, "trim_margin": None},
    "normalization": {"mode": "speaker", "prior_frames": 3000.0, "mean_weight": 1.0,
                      "stream_prior_frames": None, "file_switch_frames": 1000.0,
                      "speaker_answer": "speaker", "keep_offset": 0.0,
                      "stream_answer": "auto", "f0_rank_weight": 0.0, "f0_rank_prior": 2.0},
    "augment": {"copies": 0, "speed": [0.9, 1.1], "gain_db": [-6.0, 6.0], "snr_db": [10.0, 30.0]},
    "model": {"hidden": 128, "layers": 2, "dropout": 0.3, "pooling": "attention",
              "attention_dim": 64, "input_stats": False},
    "tasks": {"arousal": 1.0, "gender": 0.3, "valence": 0.3, "naturalness": 0.3},
    "train": {"epochs": 30, "batch_size": 32, "lr": 2e-3, "weight_decay": 1e-4, "patience": 6,
              "seed": 0, "threads": 1, "grad_clip": 1.0, "balance": True, "min_epochs": 3,
              "aux_decay": 1.0, "ensemble": 1, "file_ensemble": 0, "workers": "auto",
              "epoch_items": None},
    "anchor": {"weight": 0.0, "c": 0.01, "prior_utterances": 1.0},
    "output": "runs/model",
}


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in (over or {}).items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def load_config(path: str | Path | None, overrides: dict | None = None) -> dict:
    """DEFAULTS updated by the YAML file (paths in it are relative to the repo root)."""
    cfg = DEFAULTS
    if path is not None:
        try:
            raw = yaml.safe_load(Path(path).read_text(encoding="utf-8")) or {}
        except FileNotFoundError:
            raise InputError(path, "no such config file") from None
        except yaml.YAMLError as exc:
            raise InputError(path, f"not valid YAML ({str(exc).splitlines()[0]})") from None
        if not isinstance(raw, dict):
            raise InputError(path, "config must be a mapping")
        unknown = set(raw) - set(DEFAULTS)
        if unknown:
            raise InputError(path, f"unknown config section(s): {', '.join(sorted(unknown))}")
        cfg = _merge(cfg, raw)
        if "tasks" in raw:  # the task list is replaced, not merged: absent tasks are off
            cfg["tasks"] = dict(raw["tasks"] or {})
    cfg = _merge(cfg, overrides or {})
    if cfg["normalization"]["mode"] not in ("global", "corpus", "speaker"):
        raise InputError(path or "config", "normalization.mode must be global, corpus or speaker")
    if cfg["normalization"]["speaker_answer"] not in ("speaker", "both"):
        raise InputError(path or "config", "normalization.speaker_answer must be speaker or both")
    if cfg["normalization"]["stream_answer"] not in ("auto", "speaker", "file", "both"):
        raise InputError(path or "config",
                         "normalization.stream_answer must be auto, speaker, file or both")
    rank = cfg["normalization"]["f0_rank_weight"]
    if isinstance(rank, bool) or not isinstance(rank, (int, float)) or not 0 <= rank <= 1:
        raise InputError(path or "config", "normalization.f0_rank_weight must be in [0, 1]")
    keep = cfg["normalization"]["keep_offset"]
    if isinstance(keep, bool) or not isinstance(keep, (int, float)) or not 0 <= keep < 1:
        raise InputError(path or "config", "normalization.keep_offset must be in [0, 1)")
    if cfg["train"]["balance"] not in (True, False, "corpus"):
        raise InputError(path or "config", "train.balance must be true, false or corpus")
    for key, low in (("ensemble", 1), ("file_ensemble", 0)):
        value = cfg["train"][key]
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise InputError(path or "config", f"train.{key} must be a whole number >= {low}")
    workers = cfg["train"]["workers"]
    if workers != "auto" and (isinstance(workers, bool) or not isinstance(workers, int)
                              or workers < 1):
        raise InputError(path or "config", "train.workers must be auto or a whole number >= 1")
    if workers != "auto" and workers > 1 and int(cfg["train"]["threads"]) > 1:
        raise InputError(path or "config", "train.workers above 1 needs train.threads: 1 "
                         "(each worker runs one thread)")
    if "arousal" not in cfg["tasks"]:
        raise InputError(path or "config", "tasks must include arousal")
    for key, low, high in (("weight", 0.0, 1.0), ("c", 1e-9, None), ("prior_utterances", 0.0, None)):
        value = cfg["anchor"][key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value < low \
                or (high is not None and value > high):
            bounds = f"in [{low:g}, {high:g}]" if high is not None else "above 0" if low else ">= 0"
            raise InputError(path or "config", f"anchor.{key} must be a number {bounds}")
    return cfg


# --------------------------------------------------------------------------- data


@dataclass
class Item:
    """One utterance (or augmented copy): frames, labels, grouping keys."""

    x: np.ndarray
    labels: dict
    speaker: str
    corpus: str
    group: str  # normalisation group: speaker, plus "#augN" for augmented copies
    uid: str


def _labels(row: dict) -> dict:
    out = {}
    for name, classes in CLASS_HEADS.items():
        value = row.get(name if name != "gender" else "gender")
        out[name] = classes.index(value) if value in classes else -1
    nat = row.get("naturalness")
    out["naturalness"] = float(nat) if nat is not None else math.nan
    return out


def _augmenter(cfg_aug: dict, copy_index: int, seed: int):
    """y -> perturbed y: speed (tempo and pitch together), gain, white noise at an SNR."""

    def transform(y: np.ndarray, index: int) -> np.ndarray:
        rng = np.random.default_rng([seed, copy_index, index])
        speed = rng.uniform(*cfg_aug["speed"])
        n_out = max(1, int(round(len(y) / speed)))
        y = np.interp(np.arange(n_out) * speed, np.arange(len(y)), y).astype(np.float32)
        y = y * np.float32(10 ** (rng.uniform(*cfg_aug["gain_db"]) / 20))
        power = float(np.mean(y**2)) + 1e-12
        snr = rng.uniform(*cfg_aug["snr_db"])
        noise = rng.standard_normal(len(y)).astype(np.float32) * np.float32(
            math.sqrt(power / 10 ** (snr / 10)))
        return np.clip(y + noise, -1.0, 1.0)

    return transform


def read_manifests(paths: list[str | Path]) -> list[tuple[dict, Path]]:
    """(row, resolved audio path) for every row of every manifest."""
    out = []
    for p in paths:
        p = Path(p)
        if not p.is_absolute() and not p.exists():
            p = REPO / p
        rows = mf.read(p)
        out.extend(zip(rows, mf.resolve_all(rows, p), strict=True))
    return out


def load_items(rows: list[tuple[dict, Path]], cfg: dict, cache=None, progress: bool = False,
               copies: int | None = None) -> tuple[list[Item], list[str]]:
    """Features of each row (clean, plus augmented copies); errors are returned, not hidden."""
    cache = cache or feat.FeatureCache()
    copies = cfg["augment"]["copies"] if copies is None else copies
    by_corpus: dict[str, list[int]] = {}
    for i, (row, _) in enumerate(rows):
        by_corpus.setdefault(row.get("corpus") or "unknown", []).append(i)
    items: list[Item] = []
    errors: list[str] = []
    seed = int(cfg["train"]["seed"])
    for corpus, idx in by_corpus.items():
        paths = [rows[i][1] for i in idx]
        for c in range(copies + 1):
            if c == 0:
                got, errs = cache.get(paths, name=corpus, progress=progress)
            else:
                a = cfg["augment"]
                variant = f"aug{c}-s{seed}-{a['speed']}-{a['gain_db']}-{a['snr_db']}".replace(" ", "")
                got, errs = cache.get(paths, name=corpus, variant=variant,
                                      transform=_augmenter(a, c, seed), progress=progress)
            errors.extend(e for e in errs if e is not None and c == 0)
            for i, x in zip(idx, got, strict=True):
                if x is None:
                    continue
                row = rows[i][0]
                spk = row.get("speaker") or f"file:{row['path']}"
                items.append(Item(x, _labels(row), spk, corpus,
                                  spk if c == 0 else f"{spk}#aug{c}", f"{row['id']}#{c}"))
    return items, errors


def normalise_items(items: list[Item], cfg: dict, prior: Stats,
                    mode: str | None = None) -> list[np.ndarray]:
    """Prepared model inputs (normalised, clipped, decimated), one per item.

    ``mode`` overrides ``normalization.mode``; ``"file"`` normalises every item alone,
    shrunk towards ``prior`` by the deployed per-stream prior: what a fresh stream
    does with a lone file (the input of file members)."""
    norm = cfg["normalization"]
    mode = mode or norm["mode"]
    feats = [it.x for it in items]
    if mode == "global":
        per = [prior] * len(items)
    elif mode == "file":
        frames = norm.get("stream_prior_frames") or norm["prior_frames"]
        per = [fit_groups([x], [0], prior=prior, prior_frames=frames,
                          mean_weight=norm["mean_weight"])[0] for x in feats]
    else:
        keys = [it.group if mode == "speaker" else f"{it.corpus}#{it.group.partition('#')[2]}"
                for it in items]
        table = fit_groups(feats, keys, prior=prior, prior_frames=norm["prior_frames"],
                           mean_weight=norm["mean_weight"])
        per = [table[k] for k in keys]
    f = cfg["features"]
    return [prepare(x, s, f["decimate"], f["clip"], f.get("trim_margin"))
            for x, s in zip(feats, per, strict=True)]


def speaker_split(items: list[Item], fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """Indices (train, validation): whole speakers held out, per corpus, at least one each."""
    rng = random.Random(seed)
    val_speakers: set[str] = set()
    by_corpus: dict[str, list[str]] = {}
    for it in items:
        lst = by_corpus.setdefault(it.corpus, [])
        if it.speaker not in lst:
            lst.append(it.speaker)
    for spks in by_corpus.values():
        spks = sorted(spks)
        if len(spks) < 2 or fraction <= 0:
            continue
        k = max(1, int(round(fraction * len(spks))))
        val_speakers.update(rng.sample(spks, min(k, len(spks) - 1)))
    val = [i for i, it in enumerate(items) if it.speaker in val_speakers and "#aug" not in it.group]
    train = [i for i, it in enumerate(items) if it.speaker not in val_speakers]
    return train, val


def file_split(items: list[Item], fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """Indices (train, validation): whole files (with their augmented copies) held out,
    per corpus. File members validate this way: held-out speakers stopped them after a
    few epochs, and they answer lone files, where knowing the speaker does not apply."""
    as_files = [dataclasses.replace(it, speaker="file:" + it.uid.partition("#")[0])
                for it in items]
    return speaker_split(as_files, fraction, seed)


# --------------------------------------------------------------------------- loop


def _targets(items: list[Item], idx) -> dict[str, torch.Tensor]:
    out = {}
    for name in CLASS_HEADS:
        out[name] = torch.tensor([items[i].labels[name] for i in idx], dtype=torch.long)
    out["naturalness"] = torch.tensor([items[i].labels["naturalness"] for i in idx],
                                      dtype=torch.float32)
    return out


def corpus_class_weights(items: list[Item], idx) -> dict[int, float]:
    """Arousal loss weight per training item: every (corpus, class) cell weighs the same
    in total, so a large corpus does not drown a small one (mean weight 1)."""
    cells: dict[tuple[str, int], int] = {}
    for i in idx:
        y = items[i].labels["arousal"]
        if y >= 0:
            cells[(items[i].corpus, y)] = cells.get((items[i].corpus, y), 0) + 1
    n = sum(cells.values())
    return {i: n / (len(cells) * cells[(items[i].corpus, items[i].labels["arousal"])])
            if items[i].labels["arousal"] >= 0 else 0.0 for i in idx}


def _pad(inputs: list[np.ndarray], idx) -> tuple[torch.Tensor, torch.Tensor]:
    lengths = torch.tensor([len(inputs[i]) for i in idx])
    x = torch.zeros(len(idx), int(lengths.max()), inputs[idx[0]].shape[1])
    for row, i in enumerate(idx):
        x[row, : len(inputs[i])] = torch.from_numpy(inputs[i])
    return x, lengths


def _batches(lengths: list[int], idx: list[int], batch_size: int, rng: random.Random):
    """Length-bucketed shuffled batches: similar lengths together, little padding."""
    idx = list(idx)
    rng.shuffle(idx)
    chunk = batch_size * 20
    batches = []
    for s in range(0, len(idx), chunk):
        part = sorted(idx[s : s + chunk], key=lambda i: lengths[i])
        batches.extend(part[j : j + batch_size] for j in range(0, len(part), batch_size))
    rng.shuffle(batches)
    return batches


def _epoch_draw(train_idx: list[int], cap, rng: random.Random) -> list[int]:
    """The items of one epoch: all of them, or a fresh draw of ``cap`` where there are
    more (``train.epoch_items``). Why: an aggregate of five corpora is 2.5 times the
    three, and early stopping wants to look more often than once per pass; a training
    set under the cap (one corpus's LOSO, the three corpora) trains exactly as before."""
    if not cap or len(train_idx) <= int(cap):
        return train_idx
    return rng.sample(list(train_idx), int(cap))


def _logits(model, inputs, idx, batch_size=128) -> dict[str, torch.Tensor]:
    model.eval()
    outs: dict[str, list] = {}
    order = sorted(idx, key=lambda i: len(inputs[i]))
    with torch.no_grad():
        for s in range(0, len(order), batch_size):
            b = order[s : s + batch_size]
            x, lengths = _pad(inputs, b)
            for k, v in model(x, lengths).items():
                outs.setdefault(k, []).append(v)
    pos = {i: n for n, i in enumerate(order)}
    back = torch.tensor([pos[i] for i in idx])
    return {k: torch.cat(v)[back] for k, v in outs.items()}


def fit_temperature(logits: torch.Tensor, y: torch.Tensor) -> float:
    """Temperature minimising the validation NLL of the arousal head (grid then refine)."""
    keep = y >= 0
    if keep.sum() < 2:
        return 1.0
    logits, y = logits[keep].double(), y[keep]

    def nll(t):
        return float(torch.nn.functional.cross_entropy(logits / t, y))

    grid = np.exp(np.linspace(np.log(0.25), np.log(8.0), 61))
    best = min(grid, key=nll)
    fine = best * np.exp(np.linspace(-0.06, 0.06, 25))
    return float(min(fine, key=nll))


def _ddp():
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return None, 0, 1
    import torch.distributed as dist

    if not dist.is_initialized():
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    return dist, dist.get_rank(), dist.get_world_size()


def fit(items: list[Item], inputs: list[np.ndarray], train_idx: list[int], val_idx: list[int],
        cfg: dict, out_dir: Path | None = None, progress: bool = True, log=None,
        member: int | None = None):
    """Train; return (best model, temperature, history). Early stopping on validation UA.
    ``member`` (ensemble index) is written into each log record."""
    t = cfg["train"]
    seed = int(t["seed"])
    torch.manual_seed(seed)
    random.seed(seed)
    np.random.seed(seed)
    dist, rank, world = _ddp()
    tasks = {k: float(v) for k, v in cfg["tasks"].items() if float(v) > 0 or k == "arousal"}
    m = cfg["model"]
    model = MultiTaskLSTM(inputs[0].shape[1], m["hidden"], m["layers"], m["dropout"],
                          m["pooling"], m["attention_dim"], tuple(tasks), m["input_stats"])
    train_model = model
    if dist is not None:
        from torch.nn.parallel import DistributedDataParallel

        train_model = DistributedDataParallel(model)
    opt = torch.optim.AdamW(model.parameters(), lr=t["lr"], weight_decay=t["weight_decay"])
    class_weights = None
    sample_weight = None
    if t["balance"] == "corpus":
        sample_weight = corpus_class_weights(items, train_idx)
    elif t["balance"]:
        ys = np.array([items[i].labels["arousal"] for i in train_idx])
        counts = np.array([(ys == c).sum() for c in (0, 1)], float)
        if counts.min() > 0:
            class_weights = {"arousal": torch.tensor(counts.sum() / (2 * counts), dtype=torch.float32)}
    lengths = [len(x) for x in inputs]
    rng = random.Random(seed)
    best = (-1.0, math.inf)
    best_state = copy.deepcopy(model.state_dict())
    history = []
    bad_epochs = 0
    val_y = _targets(items, val_idx)["arousal"] if val_idx else None
    bar = None
    if progress and rank == 0:
        from tqdm import tqdm

        bar = tqdm(total=int(t["epochs"]), desc="epochs", unit="ep", file=sys.stderr, leave=False,
                   mininterval=1.0)
    for epoch in range(1, int(t["epochs"]) + 1):
        start = time.perf_counter()
        train_model.train()
        batches = _batches(lengths, _epoch_draw(train_idx, t.get("epoch_items"), rng),
                           int(t["batch_size"]), rng)
        if world > 1:
            per = len(batches) // world
            batches = batches[rank * per : (rank + 1) * per]
        total, parts_sum, n_b = 0.0, {}, 0
        # auxiliary weights decay by train.aux_decay per epoch (1.0: constant), so the
        # auxiliary tasks shape the early representation and arousal owns the end
        decay = float(t["aux_decay"]) ** (epoch - 1)
        weights = {k: v if k == "arousal" else v * decay for k, v in tasks.items()}
        for b in batches:
            x, lens = _pad(inputs, b)
            sw = None if sample_weight is None else torch.tensor([sample_weight[i] for i in b])
            loss, parts = multitask_loss(train_model(x, lens), _targets(items, b), weights,
                                         class_weights, sw)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), t["grad_clip"])
            opt.step()
            total += float(loss.detach())
            n_b += 1
            for k, v in parts.items():
                parts_sum[k] = parts_sum.get(k, 0.0) + v
        record = {**({"member": member} if member is not None else {}),
                  "epoch": epoch, "train_loss": total / max(n_b, 1),
                  **{f"train_{k}": v / max(n_b, 1) for k, v in parts_sum.items()}}
        if val_idx:
            logits = _logits(model, inputs, val_idx)["arousal"]
            keep = val_y >= 0
            val_loss = float(torch.nn.functional.cross_entropy(logits[keep], val_y[keep]))
            pred = logits.argmax(1)
            sc = ev.scores(val_y[keep].numpy(), pred[keep].numpy())
            record.update(val_ua=sc["ua"], val_wa=sc["wa"], val_loss=val_loss)
            key = (round(sc["ua"], 4), -val_loss)
            improved = key > (round(best[0], 4), -best[1])
            if improved:
                best = (sc["ua"], val_loss)
                best_state = copy.deepcopy(model.state_dict())
                bad_epochs = 0
            else:
                bad_epochs += 1
        else:
            best_state = copy.deepcopy(model.state_dict())
            improved = True
        record["seconds"] = round(time.perf_counter() - start, 2)
        history.append(record)
        if rank == 0:
            if log is not None:
                log.write(json.dumps(record) + "\n")
                log.flush()
            if out_dir is not None:
                torch.save(model.state_dict(), out_dir / "last.pt")
                if improved:
                    torch.save(model.state_dict(), out_dir / "best.pt")
            if bar is not None:
                bar.set_postfix({k: round(v, 3) for k, v in record.items()
                                 if k in ("train_loss", "val_ua", "val_loss")})
                bar.update(1)
        if val_idx and bad_epochs >= int(t["patience"]) and epoch >= int(t["min_epochs"]):
            break
    if bar is not None:
        bar.close()
    model.load_state_dict(best_state)
    model.eval()
    temperature = 1.0
    if val_idx:
        temperature = fit_temperature(_logits(model, inputs, val_idx)["arousal"], val_y)
    return model, temperature, history


@dataclass
class Member:
    """One trained network of an ensemble, with the speakers it was validated on."""

    model: MultiTaskLSTM
    temperature: float
    history: list
    train_idx: list[int]
    val_idx: list[int]
    context: str = "speaker"  # how its inputs were normalised: "speaker" or "file"
    report: dict | None = None  # validation metrics on its own inputs


def fit_ensemble(items: list[Item], inputs: list[np.ndarray], pool_idx: list[int], cfg: dict,
                 out_dir: Path | None = None, progress: bool = True, log=None,
                 prior: Stats | None = None) -> list[Member]:
    """Train ``train.ensemble`` members on ``pool_idx``. Member k uses seed ``seed + k``
    for its initialisation, batch order and validation speakers (:func:`speaker_split`
    of the pool), so members differ in which speakers stop and calibrate them, and
    together use every speaker for training.

    Then ``train.file_ensemble`` file members (seeds ``seed + j``): inputs normalised
    file by file (:func:`normalise_items` mode ``file``, which needs ``prior``),
    validated on held-out files (:func:`file_split`).

    Members are independent, so ``train.workers`` processes train them side by side
    (:func:`ser.parallel.fork_map`); each member depends only on its seed and data,
    so the networks are the same as when trained one after another."""
    k_members = int(cfg["train"].get("ensemble", 1))
    n_file = int(cfg["train"].get("file_ensemble", 0))
    if k_members < 1:
        raise ValueError(f"train.ensemble must be >= 1, not {k_members}")
    if n_file and prior is None:
        raise ValueError("file members need the normalisation prior")
    file_inputs = normalise_items(items, cfg, prior, mode="file") if n_file else None
    pool = [items[i] for i in pool_idx]
    fraction = float(cfg["data"]["val_fraction"])
    plan = [("speaker", k) for k in range(k_members)] + [("file", j) for j in range(n_file)]
    jobs = []
    for n, (context, k) in enumerate(plan):
        sub = copy.deepcopy(cfg)
        sub["train"]["seed"] = int(cfg["train"]["seed"]) + k
        split = speaker_split if context == "speaker" else file_split
        tr, va = split(pool, fraction, sub["train"]["seed"])
        member_dir = None
        if out_dir is not None:
            member_dir = out_dir if len(plan) == 1 else out_dir / f"member{n}"
            member_dir.mkdir(parents=True, exist_ok=True)
        jobs.append(_Job(n if len(plan) > 1 else None, context, sub,
                         [pool_idx[i] for i in tr], [pool_idx[i] for i in va], member_dir))
    own = {"speaker": inputs, "file": file_inputs}
    n_workers = parallel.workers(cfg["train"]["workers"], len(jobs), int(cfg["train"]["threads"]))
    bar = None
    if progress and n_workers > 1:  # one bar for all; in turn, each member has its own
        from tqdm import tqdm

        bar = tqdm(total=sum(int(j.cfg["train"]["epochs"]) for j in jobs), unit="ep",
                   desc=f"epochs ({n_workers} members at a time)", file=sys.stderr,
                   leave=False, mininterval=1.0)

    def member(n: int, send) -> Member:
        job = jobs[n]
        torch.set_num_threads(int(job.cfg["train"]["threads"]))
        model, temperature, history = fit(
            items, own[job.context], job.train_idx, job.val_idx, job.cfg, job.out_dir,
            progress and n_workers == 1, _Relay(send) if n_workers > 1 else log,
            member=job.member)
        report = validation_report(model, own[job.context], items, job.val_idx,
                                   temperature) if job.val_idx else None
        return Member(model, temperature, history, job.train_idx, job.val_idx, job.context,
                      report)

    def record(line: str) -> None:
        if log is not None:
            log.write(line)
            log.flush()
        if bar is not None:
            bar.update(1)

    order = None
    if n_workers > 1:  # file members first: held-out files stop them later than held-out
        # speakers stop speaker members, so the long jobs start first and the tail is short
        order = sorted(range(len(jobs)), key=lambda n: jobs[n].context != "file")
    try:
        return parallel.fork_map(member, len(jobs), n_workers, on_message=record, order=order)
    finally:
        if bar is not None:
            bar.close()


@dataclass
class _Job:
    """One member to train: its index in the log, inputs, seeded config and split."""

    member: int | None
    context: str
    cfg: dict
    train_idx: list[int]
    val_idx: list[int]
    out_dir: Path | None


class _Relay:
    """A worker's metrics log: each record line goes to the parent, which writes it."""

    def __init__(self, send):
        self.write = send

    def flush(self) -> None:
        pass


def pool_prior(items: list[Item], idx) -> Stats:
    """Global statistics of the clean (not augmented) items of idx: the normalisation
    prior all members share (unsupervised, so validation speakers may take part)."""
    return fit_stats(items[i].x for i in idx if "#aug" not in items[i].group)


def validation_report(model, inputs, items, val_idx, temperature) -> dict:
    """Validation metrics with ECE before and after temperature scaling."""
    logits = _logits(model, inputs, val_idx)["arousal"]
    y = _targets(items, val_idx)["arousal"]
    keep = (y >= 0).numpy()
    p_raw = torch.softmax(logits, 1)[:, 1].numpy()[keep]
    p_cal = torch.softmax(logits / temperature, 1)[:, 1].numpy()[keep]
    rep = ev.report(y.numpy()[keep], p_cal)
    rep["ece_uncalibrated"] = ev.ece(p_raw, y.numpy()[keep])
    rep["temperature"] = temperature
    return rep


def run(config_path: str | Path | None, overrides: dict | None = None,
        progress: bool = True) -> dict:
    """``ser-train``: train on the config's manifests, write checkpoints, log and model.npz."""
    cfg = load_config(config_path, overrides)
    torch.set_num_threads(int(cfg["train"]["threads"]))
    out_dir = Path(cfg["output"])
    if not out_dir.is_absolute():
        out_dir = Path.cwd() / out_dir
    dist, rank, world = _ddp()
    if not cfg["data"]["train"]:
        raise InputError(config_path or "config", "data.train lists no manifest")
    rows = read_manifests(cfg["data"]["train"])
    exclude = set(cfg["data"]["exclude_speakers"])
    rows = [(r, p) for r, p in rows if r.get("speaker") not in exclude]
    rows = [(r, p) for r, p in rows if r.get("arousal") in ev.CLASSES]
    if rank == 0:
        out_dir.mkdir(parents=True, exist_ok=True)
    if dist is not None:
        dist.barrier()
    items, errors = load_items(rows, cfg, progress=progress and rank == 0)
    for e in errors:
        if rank == 0:
            print(f"ser-train: skipped {e}", file=sys.stderr)
    if not items:
        raise InputError(config_path or "config", "no readable labelled utterance")
    if float(cfg["anchor"]["weight"]) > 0 and len({it.labels["arousal"] for it in items}) < 2:
        # checked before training: the anchor is fitted after the networks, at export
        raise InputError(config_path or "config", "the anchor (anchor.weight > 0) needs both "
                         "arousal classes in the training data; set anchor.weight: 0")
    every = list(range(len(items)))
    prior = pool_prior(items, every)
    inputs = normalise_items(items, cfg, prior)
    started = time.perf_counter()
    log = open(out_dir / "metrics.jsonl", "w", encoding="utf-8") if rank == 0 else None
    try:
        members = fit_ensemble(items, inputs, every, cfg, out_dir if rank == 0 else None,
                               progress, log, prior)
    finally:
        if log is not None:
            log.close()
    summary: dict = {
        "members": len(members), "file_members": sum(m.context == "file" for m in members),
        "train_utterances": len(members[0].train_idx), "val_utterances": len(members[0].val_idx),
        "epochs": [len(m.history) for m in members],
        "seconds": round(time.perf_counter() - started, 1),
        "world_size": world, "skipped_files": len(errors)}
    if len(members) == 1:
        summary["epochs"] = summary["epochs"][0]
    # each member on its own held-out speakers (the others may have trained on them);
    # file members on their held-out files, reported apart: their speakers were heard
    for key, kind in (("validation", "speaker"), ("validation_file", "file")):
        reports = [m.report for m in members if m.report is not None and m.context == kind]
        if reports:
            summary[key] = _mean_report(reports)
    norm = deployed_normalization(cfg)
    if rank == 0:
        fitted = fit_anchor(items, every, cfg)
        record = {"training": {"config": cfg, **{k: v for k, v in summary.items()
                                                 if not k.startswith("validation")}},
                  "metrics": summary.get("validation", {})}
        if "validation_file" in summary:
            record["metrics_file"] = summary["validation_file"]
        export([m.model for m in members], out_dir / "model.npz", prior,
               cfg["features"]["decimate"], cfg["features"]["clip"],
               [m.temperature for m in members], norm, cfg["features"].get("trim_margin"),
               anchor=fitted, anchor_weight=float(cfg["anchor"]["weight"]),
               member_context=[m.context for m in members], **record)
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if dist is not None:
        dist.barrier()
        dist.destroy_process_group()
    return summary


def _mean_report(reports: list[dict]) -> dict:
    """Members' validation reports as one: means, and each member's temperature."""
    if len(reports) == 1:
        return reports[0]
    out = {k: float(np.mean([r[k] for r in reports]))
           for k in ("ua", "wa", "ece", "ece_uncalibrated")}
    return {**out, "temperature": [r["temperature"] for r in reports], "members": reports}


def fit_anchor(items: list[Item], idx, cfg: dict) -> LinearAnchor | None:
    """The linear anchor on the clean items of idx (augmented copies left out: it needs
    no more data, and their groups are not speakers), or None where ``anchor.weight`` is 0."""
    spec = cfg["anchor"]
    if float(spec["weight"]) <= 0:
        return None
    clean = [items[i] for i in idx if "#aug" not in items[i].group]
    return anchor.fit([it.x for it in clean], [it.group for it in clean],
                      [it.labels["arousal"] for it in clean], float(spec["c"]),
                      float(spec["prior_utterances"]))


def deployed_normalization(cfg: dict) -> dict:
    """The exported model's normalisation: ``stream_prior_frames``, when set, replaces
    ``prior_frames`` (training's per-speaker prior) as the per-stream prior."""
    norm = dict(cfg["normalization"])
    stream_prior = norm.pop("stream_prior_frames", None)
    if stream_prior is not None:
        norm["prior_frames"] = float(stream_prior)
    norm["adapt"] = "speaker" if norm["mode"] == "speaker" else "none"
    return norm


def runtime_of(model, prior: Stats, cfg: dict, temperature, member_context=None,
               fitted_anchor: LinearAnchor | None = None):
    """The numpy runtime for a freshly trained model or ensemble (a list of models,
    one temperature each, and their ``member_context``; used by the protocol runners)."""
    norm = deployed_normalization(cfg)
    return to_runtime(model, prior, cfg["features"]["decimate"], cfg["features"]["clip"],
                      temperature, norm, cfg["features"].get("trim_margin"),
                      anchor=fitted_anchor, anchor_weight=float(cfg["anchor"]["weight"]),
                      member_context=member_context)
