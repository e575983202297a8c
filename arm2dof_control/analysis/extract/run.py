"""What extraction makes of a bag: a :class:`Run` (its law :class:`Segment` list), the
topics it reads and the types they must have, and :class:`ExtractError`."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from arm2dof_control import ros_interface as ifc
from arm2dof_control.analysis.metrics import LoopTiming, TrajectoryWindow
from arm2dof_control.core.laws import law_id, law_names
from arm2dof_control.errors import Arm2dofError

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
Record = tuple[str, str, int, int, Any]

JOINTS: tuple[str, str] = ifc.DEFAULT_JOINTS
TOPIC_JOINT_STATES = ifc.JOINT_STATES.path
TOPIC_EFFORT = ifc.EFFORT_COMMANDS.path
TOPIC_COMMAND = ifc.COMMAND.path
TOPIC_CURRENT = ifc.CURRENT_COMMANDS.path
TOPIC_REFERENCE = ifc.REFERENCE.path
TOPIC_STATE = ifc.STATE.path
TOPIC_DIAGNOSTICS = ifc.DIAGNOSTICS.path
TOPIC_TRUE = ifc.TRUE_JOINT_STATES.path
#: The controller's trajectory input (decoded from the bag's own schema: cdr.py does not
#: carry its type).
TOPIC_TRAJECTORY = ifc.JOINT_TRAJECTORY.path
#: The drive node's twins of ``~/command``, ``~/reference``, ``~/state`` (``control:
#: internal``), read as the controller's when the bag has those instead.
DRIVE_TWINS: dict[str, str] = {
    ifc.DRIVE_COMMAND.path: TOPIC_COMMAND,
    ifc.DRIVE_REFERENCE.path: TOPIC_REFERENCE,
    ifc.DRIVE_CONTROL_STATE.path: TOPIC_STATE,
}
JOINT_STATE = ifc.JOINT_STATE_TYPE
MULTI_ARRAY = ifc.FLOAT64_MULTI_ARRAY_TYPE

#: Topics the analysis reads and the type each must have.
EXPECTED_TYPES: dict[str, str] = {
    TOPIC_JOINT_STATES: JOINT_STATE,
    TOPIC_EFFORT: MULTI_ARRAY,
    TOPIC_COMMAND: JOINT_STATE,
    TOPIC_REFERENCE: JOINT_STATE,
    TOPIC_STATE: MULTI_ARRAY,
    TOPIC_TRUE: JOINT_STATE,
    TOPIC_DIAGNOSTICS: ifc.DIAGNOSTIC_ARRAY_TYPE,
    ifc.DRIVE_COMMAND.path: JOINT_STATE,
    ifc.DRIVE_REFERENCE.path: JOINT_STATE,
    ifc.DRIVE_CONTROL_STATE.path: MULTI_ARRAY,
}


def law_name(ident: int) -> str:
    """The registered law with ``law_id`` ``ident`` (``law<N>`` if none)."""
    names = law_names()
    return (
        names[ident - 1]
        if 1 <= ident <= len(names) and law_id(names[ident - 1]) == ident
        else f"law{ident}"
    )


class ExtractError(Arm2dofError, ValueError):
    """A bag the analysis cannot use; the message is one line for the user."""


@dataclass(frozen=True)
class Segment:
    """A stretch of one run under one law and gain set, ``t_start <= t < t_end`` (s)."""

    index: int
    law: str
    switch_count: int
    t_start: float
    t_end: float

    def mask(self, t: FloatArray, last: bool) -> BoolArray:
        """Samples of ``t`` inside the segment (the last one includes ``t_end``)."""
        hi = t <= self.t_end if last else t < self.t_end
        return np.asarray((t >= self.t_start) & hi, dtype=np.bool_)


@dataclass
class Run:
    """Everything the report needs from one bag, on the run's time base (s since t0_ns).

    Tracking arrays are on the samples where the reference is known (``t``); torque on
    the command times (``t_cmd``); saturation flags on the ``~/state`` times (``t_sat``).
    Arrays of two columns are (shoulder, elbow). Optional parts are None when absent.
    """

    name: str
    path: str
    law: str
    law_source: str
    t0_ns: int
    t_all: FloatArray
    q_all: FloatArray
    t: FloatArray
    q: FloatArray
    q_d: FloatArray
    e: FloatArray
    t_cmd: FloatArray | None
    tau: FloatArray | None
    tau_source: str | None
    t_sat: FloatArray | None
    sat: BoolArray | None
    e_true: FloatArray | None
    segments: list[Segment]
    timing: LoopTiming | None
    topics: dict[str, str]
    counts: dict[str, int]
    lost: str | None = None
    notes: list[str] = field(default_factory=list)
    #: What the bag itself says is missing: truncation, write errors, sequence gaps.
    warnings: list[str] = field(default_factory=list)
    #: The accepted trajectories (recorded ``~/joint_trajectory`` and the controller's
    #: /diagnostics; :mod:`~arm2dof_control.analysis.extract.trajectories`).
    trajectories: list[TrajectoryWindow] = field(default_factory=list)
    #: ``~/state``'s trajectory columns (``TRAJECTORY_STATE_LABELS``: the tolerance
    #: monitor's state code and path violation count) on their times, as ``t_sat``; None
    #: for a bag recorded before them.
    t_monitor: FloatArray | None = None
    monitor: FloatArray | None = None

    @property
    def laws(self) -> list[str]:
        """Law of each segment, in order."""
        return [s.law for s in self.segments]

    @property
    def duration(self) -> float:
        """Span of the joint-state samples (s)."""
        return float(self.t_all[-1] - self.t_all[0])


def law_from_name(text: str) -> str | None:
    """Law named by a label or file name (a whole token ``smc``/``nismc``/``hnismc``)."""
    tokens = re.split(r"[^a-z0-9]+", text.lower())
    found = [tok for tok in tokens if tok in law_names()]
    return found[-1] if found else None
