"""Speech arousal recognition for child-robot interaction.

The runtime chain (audio -> vad -> segment -> features -> runtime model ->
recognize) depends on numpy and soundfile only, so that `ser-infer` starts
fast on a robot; torch, scikit-learn and librosa are needed for training.
"""

__version__ = "0.1.0"
