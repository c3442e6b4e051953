"""The arousal/valence table: complete, consistent, and the disgust decision held."""

from __future__ import annotations

import pytest

from ser import labels


def test_every_corpus_code_maps_to_a_known_emotion_or_none():
    for corpus, table in labels.CORPUS_EMOTIONS.items():
        assert table, corpus
        for code, emotion in table.items():
            assert emotion is None or emotion in labels.EMOTIONS, (corpus, code)


def test_every_emotion_has_an_arousal_and_valence_entry():
    assert set(labels.AROUSAL) == set(labels.EMOTIONS)
    assert set(labels.VALENCE) == set(labels.EMOTIONS)
    assert set(labels.AROUSAL.values()) <= {"high", "low", None}
    assert set(labels.VALENCE.values()) <= {"positive", "negative", None}


@pytest.mark.parametrize(
    "corpus, code, arousal",
    [
        ("ravdess", "05", "high"), ("ravdess", "02", "low"), ("ravdess", "07", None),
        ("emodb", "W", "high"), ("emodb", "L", "low"), ("emodb", "E", None),
        ("emovo", "gio", "high"), ("emovo", "tri", "low"), ("emovo", "dis", None),
        ("iemocap", "exc", "high"), ("iemocap", "xxx", None),
        ("crema_d", "NEU", "low"), ("tess", "ps", "high"), ("savee", "sa", "low"),
    ],
)
def test_arousal_of_corpus_codes(corpus, code, arousal):
    assert labels.arousal_of(labels.normalise(corpus, code)) == arousal


def test_disgust_is_out_of_arousal_but_negative_in_valence():
    assert labels.arousal_of("disgust") is None
    assert labels.valence_of("disgust") == "negative"


def test_neutral_is_low_arousal_without_valence():
    assert labels.arousal_of("neutral") == "low"
    assert labels.valence_of("neutral") is None


def test_unknown_code_raises():
    with pytest.raises(KeyError):
        labels.normalise("emodb", "Q")


def test_naturalness_class_threshold():
    assert labels.naturalness_class(None) is None
    assert labels.naturalness_class(labels.NATURALNESS_THRESHOLD) == 1
    assert labels.naturalness_class(labels.NATURALNESS_THRESHOLD - 0.01) == 0
    assert labels.naturalness_class(0.5, threshold=0.4) == 1
