"""The one table from each corpus's emotion codes to arousal and valence.

Every corpus names its emotions its own way (RAVDESS ``05``, EmoDB ``W``,
EMOVO ``rab``, CREMA-D ``ANG`` ...). ``CORPUS_EMOTIONS`` maps each code to a
normalised English label; ``AROUSAL`` and ``VALENCE`` map the normalised
label to the binary classes the model learns. Keeping the two steps apart
means one decision per emotion, made once, for every corpus.

Decisions (also in ``data_manifests/README.md``):

* Arousal high: angry, happy, fearful, surprised, excited.
  Arousal low: neutral, calm, sad, boredom.
* **Disgust is left out of binary arousal** (``AROUSAL["disgust"] is None``):
  acted disgust sits between the two classes (low energy, but tense voice
  quality), and the literature on binary arousal mostly drops it. Its rows
  stay in the manifests (valence negative) and are masked for arousal.
* Frustrated and contempt (IEMOCAP, MSP-Podcast) are likewise ambiguous in
  arousal and left out; "other" and annotator disagreement (emotion ``None``)
  carry no arousal or valence.
* Valence positive: happy, calm, excited, surprised (debatable, as the
  corpora README says; taken positive as in most binary-valence work).
  Valence negative: angry, fearful, sad, disgust, boredom, frustrated,
  contempt. Neutral has no valence class.

Naturalness is not an emotion; see ``NATURALNESS_THRESHOLD``.
"""

from __future__ import annotations

EMOTIONS = (
    "neutral",
    "calm",
    "happy",
    "sad",
    "angry",
    "fearful",
    "disgust",
    "surprised",
    "boredom",
    "excited",
    "frustrated",
    "contempt",
    "other",
)
AROUSAL_CLASSES = ("low", "high")
VALENCE_CLASSES = ("negative", "positive")
GENDERS = ("female", "male")

AROUSAL: dict[str, str | None] = {
    "neutral": "low",
    "calm": "low",
    "happy": "high",
    "sad": "low",
    "angry": "high",
    "fearful": "high",
    "disgust": None,
    "surprised": "high",
    "boredom": "low",
    "excited": "high",
    "frustrated": None,
    "contempt": None,
    "other": None,
}

VALENCE: dict[str, str | None] = {
    "neutral": None,
    "calm": "positive",
    "happy": "positive",
    "sad": "negative",
    "angry": "negative",
    "fearful": "negative",
    "disgust": "negative",
    "surprised": "positive",
    "boredom": "negative",
    "excited": "positive",
    "frustrated": "negative",
    "contempt": "negative",
    "other": None,
}

# Corpus code -> normalised emotion. ``None`` means "annotators did not agree".
CORPUS_EMOTIONS: dict[str, dict[str, str | None]] = {
    # file-name field 3
    "ravdess": {
        "01": "neutral", "02": "calm", "03": "happy", "04": "sad",
        "05": "angry", "06": "fearful", "07": "disgust", "08": "surprised",
    },
    # letter 6 of the file name (German initials)
    "emodb": {
        "W": "angry", "L": "boredom", "E": "disgust", "A": "fearful",
        "F": "happy", "T": "sad", "N": "neutral",
    },
    "emovo": {
        "dis": "disgust", "gio": "happy", "neu": "neutral", "pau": "fearful",
        "rab": "angry", "sor": "surprised", "tri": "sad",
    },
    # EmoEvaluation consensus labels
    "iemocap": {
        "neu": "neutral", "hap": "happy", "exc": "excited", "sad": "sad",
        "ang": "angry", "fru": "frustrated", "fea": "fearful", "sur": "surprised",
        "dis": "disgust", "oth": "other", "xxx": None,
    },
    # Evaluation.txt consensus labels
    "msp_improv": {
        "A": "angry", "H": "happy", "S": "sad", "N": "neutral", "O": "other", "X": None,
    },
    # labels_consensus.csv EmoClass
    "msp_podcast": {
        "A": "angry", "S": "sad", "H": "happy", "U": "surprised", "F": "fearful",
        "D": "disgust", "C": "contempt", "N": "neutral", "O": "other", "X": None,
    },
    "crema_d": {
        "ANG": "angry", "DIS": "disgust", "FEA": "fearful", "HAP": "happy",
        "NEU": "neutral", "SAD": "sad",
    },
    "savee": {
        "a": "angry", "d": "disgust", "f": "fearful", "h": "happy",
        "n": "neutral", "sa": "sad", "su": "surprised",
    },
    # last part of the file name; "ps" is pleasant surprise
    "tess": {
        "angry": "angry", "disgust": "disgust", "fear": "fearful", "happy": "happy",
        "neutral": "neutral", "ps": "surprised", "sad": "sad",
    },
    # folder names and the two-letter file-name code
    "enterface": {
        "an": "angry", "di": "disgust", "fe": "fearful", "ha": "happy",
        "sa": "sad", "su": "surprised",
    },
    # the emotion folder's letter (01Neutral -> n); file names repeat it
    "ased": {"n": "neutral", "f": "fearful", "h": "happy", "s": "sad", "a": "angry"},
    # the file number's block of 100 (00001-00100 -> "0"). The README lists the blocks
    # as neutral, joy, anger, sad, but in the public sample block 2 holds the sad
    # scripts and block 3 the angry ones, and their pitch agrees (recipes/emotiontts)
    "emotiontts": {"0": "neutral", "1": "happy", "2": "sad", "3": "angry"},
}

# Scores in [0, 1] (EmoDB: share of listeners who judged the file natural).
# At or above this an utterance counts as "natural" for a binary naturalness
# head. 0.8 is the median of EmoDB's 535 files and splits them 267 / 268;
# EmoDB's own selection rule (0.6) would leave only 42 "less natural" files.
# The score itself also serves as a soft target. See data_manifests/README.md.
NATURALNESS_THRESHOLD = 0.8


def normalise(corpus: str, code: str) -> str | None:
    """The normalised emotion for ``code`` in ``corpus``; KeyError if unknown."""
    return CORPUS_EMOTIONS[corpus][code]


def arousal_of(emotion: str | None) -> str | None:
    """"high", "low" or None (disgust, ambiguous or unlabelled)."""
    return None if emotion is None else AROUSAL[emotion]


def valence_of(emotion: str | None) -> str | None:
    """"positive", "negative" or None (neutral, other or unlabelled)."""
    return None if emotion is None else VALENCE[emotion]


def naturalness_class(score: float | None, threshold: float = NATURALNESS_THRESHOLD) -> int | None:
    """1 (natural) / 0 (less natural) / None for a score in [0, 1]."""
    if score is None:
        return None
    return int(score >= threshold)
