"""Plan execution for the robot: dispatch, monitor, replan (knows no audio).

Sensors feed :class:`Observation` objects; the :class:`Loop` dispatches a
:class:`Model`'s plan on a clock (simulated or wall), compares observations
with the plan's prediction, replans when they disagree, and writes every
event to a JSON Lines :class:`EventLog`.
"""

from planner.loop.clock import SimClock, WallClock, make_clock
from planner.loop.core import Loop, LoopConfig, percentile
from planner.loop.dispatch import Dispatcher, FailureSpec
from planner.loop.events import EventLog, read_events
from planner.loop.model import Model, NoPlan, Step, WorldState
from planner.loop.monitor import Monitor, Prediction, simulate
from planner.loop.observations import (
    Observation,
    ObservationFile,
    Sensor,
    SensorNote,
    StreamEnded,
    StreamLost,
)

__all__ = [
    "Dispatcher", "EventLog", "FailureSpec", "Loop", "LoopConfig", "Model", "Monitor",
    "NoPlan", "Observation", "ObservationFile", "Prediction", "Sensor", "SensorNote", "SimClock", "Step", "StreamEnded",
    "StreamLost", "WallClock", "WorldState", "make_clock", "percentile", "read_events",
    "simulate",
]
