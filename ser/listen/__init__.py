"""Listening stage: who speaks on this microphone, and when.

The GMM VAD (``ser.vad``) answers "is anyone speaking?"; a lapel microphone
in a playroom also hears the other children, so the chain needs "does *this
microphone's wearer* speak?".  This subpackage holds the parts that answer it:

* :mod:`ser.listen.levels` — per-frame level descriptors relative to the
  recording's own running statistics (gain-free by construction);
* :mod:`ser.listen.wearer` — the wearer gate: a small network over those
  descriptors that keeps the VAD's speech frames where the wearer speaks;
* :mod:`ser.listen.frontend` — :class:`Listener`, VAD + wearer gate as one
  stream of 20 ms decisions, what the segmenter and recogniser consume;
* :mod:`ser.listen.crosstalk` — several microphones together: an utterance
  loudest on another child's microphone belongs to that child;
* :mod:`ser.listen.bandwidth` — telling band-limited (8 kHz, telephone)
  input apart, so the user is told.
"""

from ser.listen.frontend import Listener, ListenerStream

__all__ = ["Listener", "ListenerStream"]
