"""What the shipped model and its recipe promise about deployment settings."""

from __future__ import annotations

from pathlib import Path

from conftest import need_extra

yaml = need_extra("yaml", "train")
need_extra("torch", "train")

from ser.runtime import ArousalModel  # noqa: E402
from ser.train import deployed_normalization  # noqa: E402

RECIPE = Path(__file__).resolve().parent.parent / "recipes" / "aggregate" / "train.yaml"
SHIPPED = RECIPE.with_name("train5.yaml")  # the shipped model's recipe: five corpora


def test_stream_prior_replaces_the_training_prior_in_the_export():
    cfg = {"normalization": {"mode": "speaker", "prior_frames": 3000, "stream_prior_frames": 1000}}
    norm = deployed_normalization(cfg)
    assert norm["prior_frames"] == 1000.0 and "stream_prior_frames" not in norm
    assert norm["adapt"] == "speaker"
    plain = deployed_normalization({"normalization": {"mode": "global", "prior_frames": 3000}})
    assert plain["prior_frames"] == 3000 and plain["adapt"] == "none"


def test_shipped_model_matches_its_recipe():
    recipe = yaml.safe_load(SHIPPED.read_text())
    model = ArousalModel.load()
    trained = model.config["training"]["config"]
    assert trained["data"]["train"] == recipe["data"]["train"]
    # the session bench's report speakers stay unheard (bench/bench_sessions.py)
    assert trained["data"]["exclude_speakers"] == recipe["data"]["exclude_speakers"]
    assert trained["train"]["epoch_items"] == recipe["train"]["epoch_items"]
    assert model.prior_frames == float(recipe["normalization"]["stream_prior_frames"])
    assert model.hidden == recipe["model"]["hidden"] == 128
    assert model.layers == recipe["model"]["layers"] == 2
    assert model.classes == ("low", "high")
    speaker, file = int(recipe["train"].get("ensemble", 1)), int(recipe["train"].get("file_ensemble", 0))
    assert model.members == speaker + file
    assert model.member_context == ("speaker",) * speaker + ("file",) * file
    if file:
        assert model.file_switch_frames == float(recipe["normalization"]["file_switch_frames"])
    assert len(model.temperatures) == model.members
    trained = {name for name, weight in recipe["tasks"].items() if weight > 0}
    assert "arousal" in trained and trained <= set(model.heads)
    fused = float((recipe.get("anchor") or {}).get("weight", 0.0))
    assert (model.anchor is not None) == (fused > 0)
    if fused:
        assert model.anchor_weight == fused
        assert model.anchor.prior_utterances == float(recipe["anchor"]["prior_utterances"])


def test_five_corpus_recipe_is_the_three_corpus_one_but_for_its_data():
    """train5.yaml's header promises train.yaml's recipe on more data."""
    from ser.train import load_config

    three, five = load_config(RECIPE), load_config(SHIPPED)
    for section in ("features", "normalization", "augment", "model", "tasks", "anchor"):
        assert five[section] == three[section], section
    assert {k: v for k, v in five["train"].items() if k != "epoch_items"} == {
        k: v for k, v in three["train"].items() if k != "epoch_items"}
    assert five["data"]["train"][:3] == three["data"]["train"]
    assert five["data"]["val_fraction"] == three["data"]["val_fraction"]


def test_single_corpus_recipes_train_what_the_aggregate_recipe_trains():
    """Their headers promise the aggregate recipe's model and features."""
    from ser.train import load_config

    base = load_config(RECIPE)
    for corpus in ("ravdess", "emodb", "emovo"):
        cfg = load_config(RECIPE.parent.parent / corpus / "train.yaml")
        for section in ("features", "normalization", "augment", "model", "tasks", "train", "anchor"):
            assert cfg[section] == base[section], (corpus, section)
        assert cfg["data"]["train"] == [f"data_manifests/{corpus}.jsonl"]
