"""The tracking error per trajectory segment (metrics.segment_errors, goal_outcome) on an
analytic error signal, and the matching of recorded trajectories with the controller's
statuses (extract.trajectories.accepted_windows)."""

from __future__ import annotations

import math
from itertools import pairwise

import numpy as np
import pytest

from arm2dof_control.analysis.extract.trajectories import (
    ControllerStatus,
    TrajectoryMessage,
    accepted_windows,
    controller_status,
)
from arm2dof_control.analysis.metrics import (
    GOAL_MISSED,
    GOAL_REACHED,
    GOAL_REPLACED,
    GOAL_UNKNOWN,
    MetricError,
    TrajectoryWindow,
    goal_outcome,
    segment_errors,
)
from arm2dof_control.bag import cdr

DT = 1e-3
KNOTS = (0.5, 1.5, 2.0, 3.0)
#: Amplitude of the sine error in each segment, per joint (rad).
AMPS = ((0.02, 0.01), (0.004, 0.03), (0.05, 0.002))


def _window(
    knots: tuple[float, ...] = KNOTS,
    end: float | None = None,
    path: tuple[float, float] = (0.0, 0.0),
    goal: tuple[float, float] = (0.01, 0.01),
    goal_time: float = 0.5,
) -> TrajectoryWindow:
    return TrajectoryWindow(0, knots, end, path, goal, goal_time)


def _sine_error(t: np.ndarray) -> np.ndarray:
    """A_k,j sin(2 pi 2 (t - knot_k)) in segment k (whole periods: every segment is 0.5 s
    or 1 s long at 2 Hz), 0 outside the trajectory: its time RMS over a segment is A/sqrt 2
    exactly (the trapezoid rule is exact for a sine over whole periods) and its largest
    |e| A (the peak is a sample: 1 ms steps, quarter period 125 ms)."""
    e = np.zeros((t.size, 2))
    for k, (a, b) in enumerate(pairwise(KNOTS)):
        m = (t >= a) & (t <= b)
        for j in range(2):
            e[m, j] = AMPS[k][j] * np.sin(2 * math.pi * 2.0 * (t[m] - a))
    return e


def test_segment_rmse_and_max_of_a_sine_error_are_known_per_segment() -> None:
    t = np.round(np.arange(0, 4001) * DT, 12)
    e = _sine_error(t)
    got = segment_errors(t, e, _window())
    assert [(g.segment, g.t_start, g.t_end) for g in got] == [
        (0, 0.5, 1.5),
        (1, 1.5, 2.0),
        (2, 2.0, 3.0),
    ]
    for g, amp in zip(got, AMPS, strict=True):
        assert g.rmse is not None and g.max_abs is not None
        assert g.rmse == pytest.approx([a / math.sqrt(2) for a in amp], rel=1e-9)
        assert g.max_abs == pytest.approx(amp, rel=1e-12)
        assert g.n_samples == round((g.t_end - g.t_start) / DT) + 1  # both ends included
        assert not g.cut and g.path_violated is None  # no path tolerance checked


def test_path_tolerance_is_judged_per_segment_and_per_checked_joint() -> None:
    t = np.round(np.arange(0, 4001) * DT, 12)
    e = _sine_error(t)
    # Joint 1 within 0.03 in segments 0 and 1, not in 2 (0.05); joint 2 not checked.
    got = segment_errors(t, e, _window(path=(0.03, 0.0)))
    assert [g.path_violated for g in got] == [False, False, True]
    # Joint 2 checked at 0.02: segment 1 (0.03) breaks it.
    got = segment_errors(t, e, _window(path=(0.0, 0.02)))
    assert [g.path_violated for g in got] == [False, True, False]


def test_a_replaced_trajectory_ends_where_the_next_one_starts() -> None:
    t = np.round(np.arange(0, 4001) * DT, 12)
    e = _sine_error(t)
    got = segment_errors(t, e, _window(end=1.75))
    assert [(g.segment, g.t_to, g.cut) for g in got] == [(0, 1.5, False), (1, 1.75, True)]
    # The cut segment's RMSE is over its first half period: A / sqrt 2 again.
    assert got[1].rmse == pytest.approx([a / math.sqrt(2) for a in AMPS[1]], rel=1e-9)
    assert goal_outcome(t, e, _window(end=1.75)) == (GOAL_REPLACED, None)


def test_goal_outcome_as_the_controller_judges_it() -> None:
    t = np.round(np.arange(0, 5001) * DT, 12)
    e = np.zeros((t.size, 2))
    # After the last point (3.0 s) the error decays from 0.05 as 0.05 exp(-(t - 3) / 0.1):
    # within 0.01 from 3 + 0.1 ln 5 = 3.161 s on.
    after = t >= 3.0
    e[after, 0] = 0.05 * np.exp(-(t[after] - 3.0) / 0.1)
    status, when = goal_outcome(t, e, _window())
    assert status == GOAL_REACHED and when == pytest.approx(3.0 + 0.1 * math.log(5), abs=DT)
    assert goal_outcome(t, e, _window(goal_time=0.1)) == (GOAL_MISSED, None)
    assert goal_outcome(t, e, _window(goal=(0.0, 0.01))) == (GOAL_REACHED, 3.0)  # unchecked
    assert goal_outcome(t[t < 3.1], e[t < 3.1], _window()) == (GOAL_UNKNOWN, None)


def test_bad_windows_and_arrays_are_one_line_errors() -> None:
    with pytest.raises(MetricError, match="knots must increase"):
        _window(knots=(1.0, 1.0, 2.0))
    with pytest.raises(MetricError, match="2 or more finite knots"):
        _window(knots=(1.0,))
    with pytest.raises(MetricError, match=r"e \(n, 2\)"):
        segment_errors(np.arange(3.0), np.zeros(3), _window())


# --- matching recorded trajectories with the controller's statuses ------------------------

S_LOG = np.arange(0, 10_001, dtype=np.int64) * 1_000_000  # a sample every ms, logged then
S_T = (S_LOG * 1e-9).astype(np.float64)


def _msg(log_s: float, *times: float) -> TrajectoryMessage:
    return TrajectoryMessage(round(log_s * 1e9), 0, times)


def _status(log_s: float, accepted: int, refused: int, t0: float | None) -> ControllerStatus:
    return ControllerStatus(
        round(log_s * 1e9), accepted, refused, t0, (0.1, 0.2), (0.01, 0.02), 0.5
    )


def _law(x: float) -> float:
    return x + 0.25  # law time 0 is run time 0.25 s


def test_accepted_refused_and_aborted_trajectories_are_told_apart() -> None:
    msgs = [
        _msg(1.0, 1.0, 2.0),  # accepted (its status: law time 0.75 s)
        _msg(2.0, 0.1),  # refused
        _msg(2.5, 1.0),  # accepted, replaces the first at its t0
        _msg(3.0),  # abort
        _msg(4.0, 0.5),  # accepted, its status came *before* it in the bag (tie order)
    ]
    statuses = [
        _status(0.1, 3, 7, None),  # the baseline: counts before the recording
        _status(1.0, 4, 7, 0.75),
        _status(2.0, 4, 8, 0.75),
        _status(2.5, 5, 8, 2.25),
        _status(3.99, 6, 8, 3.75),
    ]
    notes: list[str] = []
    got = accepted_windows(msgs, statuses, _law, S_LOG, S_T, notes)
    assert [w.index for w in got] == [0, 1, 2]
    assert got[0].knots == (1.0, 2.0, 3.0) and got[0].end == 2.5
    assert got[1].knots == (2.5, 3.5) and got[1].end == 3.0  # ended by the abort at 3.0 s
    assert got[2].knots == (4.0, 4.5) and got[2].end is None
    assert got[0].path_tolerance == (0.1, 0.2) and got[0].goal_time == 0.5
    assert notes == []


def test_without_a_status_start_the_start_is_the_log_time_with_a_note() -> None:
    notes: list[str] = []
    got = accepted_windows(
        [_msg(1.2345, 1.0)], [_status(0.0, 0, 0, None), _status(1.3, 1, 0, None)], None,
        S_LOG, S_T, notes,
    )  # fmt: skip
    assert got[0].knots == (1.234, 2.234)  # the latest sample logged before it
    assert notes == ["1 trajectory starts estimated from their log time"]


def test_mixed_credit_and_unjudged_messages_are_left_out_with_notes() -> None:
    notes: list[str] = []
    msgs = [_msg(1.0, 1.0), _msg(1.1, 1.0), _msg(5.0, 1.0)]
    statuses = [_status(0.0, 0, 0, None), _status(2.0, 1, 1, 0.9)]
    assert accepted_windows(msgs, statuses, _law, S_LOG, S_T, notes) == []
    assert notes == [
        "1 recorded trajectories not judged by a recorded controller status",
        "2 recorded trajectories of unknown acceptance (accepted and refused between two "
        "statuses)",
    ]


def test_controller_status_reads_the_diagnostics_keys() -> None:
    kv = {
        "trajectories_accepted": "2",
        "trajectories_refused": "1",
        "path_tolerance": "0,0.05",
        "goal_tolerance": "0.02,0.02",
        "goal_time": "0.5",
        "trajectory_t0": repr(0.1 + 0.2),
    }
    st = cdr.DiagnosticStatus(
        0, "arm2dof_controller: control loop", "", "arm2dof",
        [cdr.KeyValue(k, v) for k, v in kv.items()],
    )  # fmt: skip
    other = cdr.DiagnosticStatus(0, "arm2dof_sim: sim", "", "", [])
    arr = cdr.DiagnosticArray(cdr.Header(cdr.Time(0, 0), ""), [other, st])
    got = controller_status(7, arr)
    assert got == ControllerStatus(7, 2, 1, 0.1 + 0.2, (0.0, 0.05), (0.02, 0.02), 0.5)
    arr.status = [other]
    assert controller_status(7, arr) is None


def test_the_tables_show_every_segment_and_escape_markdown() -> None:
    from arm2dof_control.analysis.report import html_text, trajectory_markdown

    seg = {"t_end": 0.6, "cut": False, "n_samples": 480, "path_violated": None}
    joints = ("shoulder", "elbow")
    tr = {
        "index": 0, "t0": 0.0, "t_end": 1.2, "end": None, "path_tolerance": [0.0, 0.0],
        "goal_tolerance": [0.03, 0.0], "goal_time": 0.4, "goal": "reached", "goal_t": 1.25,
        "segments": [
            {**seg, "segment": 0, "t_start": 0.0, "t_to": 0.6,
             "rmse": dict.fromkeys(joints, 1e-3), "max_abs_error": dict.fromkeys(joints, 2e-3)},
            {**seg, "segment": 1, "t_start": 0.6, "t_end": 1.2, "t_to": 1.2,
             "rmse": dict.fromkeys(joints, None), "max_abs_error": dict.fromkeys(joints, None)},
        ],
    }  # fmt: skip
    md = trajectory_markdown({"runs": [{"name": "a|b", "trajectories": [tr]}]})
    rows = [ln for ln in md.splitlines() if ln.startswith("| a")]
    assert len(rows) == 2 and rows[0].startswith("| a\\|b | 0 | 0 | 0–0.6 | 0.001 |")
    assert rows[1].endswith("| – | – | – | – | not checked | reached at 1.25 s |")
    # Every row has the header's number of cells (pipes inside cells are escaped).
    n = md.splitlines()[0].replace("\\|", "").count("|")
    assert all(r.replace("\\|", "").count("|") == n for r in rows)
    assert "goal tolerance 0.03 rad, not checked within 0.4 s" in md
    assert trajectory_markdown({"runs": [{"name": "x", "trajectories": []}]}) == ""
    report = {
        "runs": [{"name": "a<b", "path": "", "law_source": "state", "tau_source": None,
                  "notes": [], "segments": [], "timing": None, "trajectories": [tr]}],
        "transient_s": 1.0, "hf_cutoff_hz": 20.0, "ordering": {"sentence": "s"},
    }  # fmt: skip
    page = html_text(report)
    assert "Tracking error per trajectory segment" in page and "a&lt;b" in page
    assert page.count("<tr><td>a&lt;b</td><td>0</td>") == 2
