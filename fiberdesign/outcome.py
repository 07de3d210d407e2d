"""Outcome of a bridging run: none, temporary or permanent, from the observed time series.

Criteria (:class:`OutcomeCriteria`, recorded in every result):

* a **plug** is present at an observation when at least ``plug_fibers``
  fibers are held in the plug zone (centre in the taper or throat, speed
  below ``hold_speed_fraction`` of the mean pipe speed; see observers);
* the run **bridged** at the first time the plug had been present without a
  break for ``hold_time`` (that time minus ``hold_time`` is the time to
  bridge, counted from the start of injection);
* a bridged plug **cleared** when it then stayed absent for ``clear_time``;
* **permanent**: the plug is present at the end, or has held for
  ``confirm_time`` (0.3 s) while fibers were still being injected, or (after
  injection) while every fiber left in the pipe is held in it (the run may
  stop there); **temporary**: it bridged and cleared and did not bridge again to
  the end; **none**: it never bridged.
* a plug **blocks at the end of injection** (:attr:`OutcomeTracker.blocking_at_end`,
  the definition of a permanent plug that issue 21 measures the rules
  against) when it is bridged then and no fiber has passed since it formed or
  over the end window (:func:`end_window`), whichever is shorter.
* three further readings, on by default since the relabel (issue 21;
  ``studies/label_rule.py`` scored them against that definition): with ``quiet_outlet`` a plug is confirmed
  only when no fiber passed during its ``confirm_time`` either; with
  ``quiet_end`` a run still unconfirmed when injection ends is permanent only
  if its plug blocks then (else temporary when it bridged, or none), and is
  decided there; with ``full_pipe`` a bridged plug is confirmed as soon as
  the simulated pipe behind it is full: a fiber due at an injection finds no
  room at the entrance. From then on the run no longer injects at the design
  loading (its fibers wait), so a later reading is of a system that the scene
  does not describe; ``studies/relabel.py`` checks it against the end of
  injection (``full_pipe_check.csv``).

A run's outcome is decided early (``decided``) when it is permanent as above,
or when injection is over and no fiber is left in the pipe.
"""

from __future__ import annotations

from bisect import bisect_left
from dataclasses import asdict, dataclass

from .errors import InputError


# The vocabulary, in one place. A run's outcome is one of OUTCOMES. It *formed a plug* (the tracker's "bridged"
# event, time_to_bridge) when it is temporary or permanent; it *ends plugged* when it is permanent: that is
# what the surrogate's label and its P(bridge) mean (the dataset's "bridged" column is ends_plugged).
OUTCOMES = ("none", "temporary", "permanent")
FORMED_PLUG = ("temporary", "permanent")
ENDS_PLUGGED = ("permanent",)


def formed_plug(outcome):
    """True where a plug formed at some time (an outcome, or a pandas Series of them)."""
    return outcome.isin(FORMED_PLUG) if hasattr(outcome, "isin") else outcome in FORMED_PLUG


def ends_plugged(outcome):
    """True where the run ends plugged: the surrogate's label, P(bridge) (an outcome, or a pandas Series)."""
    return outcome.isin(ENDS_PLUGGED) if hasattr(outcome, "isin") else outcome in ENDS_PLUGGED
END_QUIET_TIME = 0.1  # s: the end window spans at least this long ...
WINDOW_FIBERS = 10  # ... and at least the time in which this many fibers are injected


def end_window(scene) -> float:
    """Seconds at the end of injection over which no fiber may pass for a plug to block: END_QUIET_TIME, or
    the time WINDOW_FIBERS fibers take to be injected when longer (a quiet outlet means nothing when no fiber
    could reach it), at most the injection itself. It belongs to the definition, not to a rule: every rule,
    whatever its ``confirm_time``, reads the end of injection with it (the label study measured the rules
    against it)."""
    return min(scene.operation.injection_time, max(END_QUIET_TIME, WINDOW_FIBERS / scene.body_injection_rate))


@dataclass(frozen=True)
class OutcomeCriteria:
    hold_speed_fraction: float = 0.05  # of the mean fluid speed in the pipe
    plug_fibers: int = 3
    hold_time: float = 0.02  # s
    clear_time: float = 0.02  # s
    # the defaults are the rule "0.3 s, quiet outlet and end, or a full pipe" that the label study chose and
    # the relabel applied to every shipped run (issue 21, studies/results/relabel): new runs and shipped
    # labels mean the same
    confirm_time: float = 0.3  # s
    quiet_outlet: bool = True  # confirm a plug only when no fiber passed while it held for confirm_time
    quiet_end: bool = True  # unconfirmed at the end of injection: permanent only if the plug blocks then
    full_pipe: bool = True  # confirm a bridged plug once the simulated pipe is full: a fiber due finds no room

    def as_dict(self) -> dict:
        return asdict(self)

    def meaning(self) -> str:
        """What a "permanent" label means under these criteria, in one line (``check`` prints it beside P)."""
        quiet = " with none passing" if self.quiet_outlet else ""
        readings = [f"held {self.confirm_time:g} s while fibers were injected{quiet}"]
        if self.full_pipe:
            readings.append("filled the pipe to its entrance")
        readings.append("blocks at the end of injection (no fiber passing then)" if self.quiet_end
                        else "is still there at the end of injection")
        return (f"a permanent plug ({self.plug_fibers} or more fibers held for {self.hold_time:g} s) that "
                + ", or ".join(readings))

    @classmethod
    def from_record(cls, record: dict) -> "OutcomeCriteria":
        """The criteria a result recorded (``metadata.criteria``); a record written before the quiet and
        full-pipe readings existed lacks them, and they were off."""
        return cls(**{"quiet_outlet": False, "quiet_end": False, "full_pipe": False, **record})


# the rule every shipped label was first made by (the campaign's): a result that records no rule (an export
# that predates the record) was labelled by it
FIRST_RULE = OutcomeCriteria(confirm_time=0.1, quiet_outlet=False, quiet_end=False, full_pipe=False)


class OutcomeTracker:
    """Feeds on (time, held fibers, injecting?, fibers present, fibers passed so far); knows the outcome so far.

    ``end_window`` (s, :func:`end_window`) and the fibers passed at each update let it tell whether the plug
    blocks at the end of injection (:attr:`blocking_at_end`); the quiet criteria need both."""

    def __init__(self, criteria: OutcomeCriteria, end_window: float | None = None):
        if (criteria.quiet_outlet or criteria.quiet_end) and end_window is None:
            raise InputError("end_window", "seconds at the end of injection for a quiet-outlet rule", "none")
        self.c = criteria
        self.end_window = end_window
        self.times: list[float] = []  # of the updates that fed the fibers passed
        self.passed: list[int] = []  # fibers passed so far, at those times
        self.blocking_at_end: bool | None = None  # set at the first update after injection, when passed is fed
        self.open_at_end = False  # quiet_end: injection ended without a blocking plug
        self.plug_since: float | None = None  # start of the current uninterrupted plug
        self.absent_since: float | None = None
        self.bridged_at: float | None = None  # time to bridge (start of the confirming plug)
        self.cleared_at: float | None = None
        self.bridged = False  # a plug is currently counted as bridged
        self.events: list[tuple[str, float]] = []
        self.fibers_in_plug = 0
        self.decided = False
        self.confirmed = False

    def passed_since(self, start: float) -> int:
        """Fibers passed from the first update at or after ``start`` (s) to the last (0 if none is)."""
        first = bisect_left(self.times, start - 1e-9)
        return self.passed[-1] - self.passed[first] if first < len(self.times) else 0

    def end_injection(self, time: float) -> None:
        """Read the state at the end of injection (``time``, s): :attr:`blocking_at_end`, and with
        ``quiet_end`` the outcome of a run not confirmed before. Called by the first update after injection;
        call it directly when the observations stop before one."""
        if self.blocking_at_end is not None or not self.times or self.end_window is None:
            return
        self.blocking_at_end = bool(self.bridged and self.plug_since is not None
                                    and self.passed_since(max(self.plug_since, time - self.end_window)) == 0)
        if self.c.quiet_end and not self.confirmed:
            self.confirmed, self.open_at_end, self.decided = self.blocking_at_end, not self.blocking_at_end, True

    def update(self, time: float, held: int, injecting: bool, present: int, passed: int | None = None,
               backlog: int | None = None) -> None:
        """One observation at ``time`` (s): fibers ``held`` in the plug zone and ``present`` in the pipe,
        whether fibers are still ``injecting``, the fibers ``passed`` so far (the quiet readings need it) and
        the fibers due that found no room at the last injection (``backlog``; the full-pipe reading needs it)."""
        c = self.c
        if passed is not None:
            self.times.append(time)
            self.passed.append(passed)
        elif c.quiet_outlet or c.quiet_end:
            raise InputError("passed", "the fibers passed at every update for a quiet-outlet rule", "none")
        if c.full_pipe and backlog is None:
            raise InputError("backlog", "the injection backlog at every update for a full-pipe rule", "none")
        if held >= c.plug_fibers:
            self.absent_since = None
            if self.plug_since is None:
                self.plug_since = time
            if not self.bridged and time - self.plug_since >= c.hold_time:
                self.bridged = True
                if self.bridged_at is None:
                    self.bridged_at = self.plug_since
                self.events.append(("bridged", self.plug_since))
            if self.bridged:
                self.fibers_in_plug = max(self.fibers_in_plug, held)
                settled = injecting or held >= present  # nothing left that could still move
                quiet = not c.quiet_outlet or self.passed_since(self.plug_since) == 0
                if settled and time - self.plug_since >= c.confirm_time and quiet:
                    self.confirmed = self.decided = True
                if c.full_pipe and injecting and backlog > 0:
                    self.confirmed = self.decided = True
        else:
            self.plug_since = None
            if self.absent_since is None:
                self.absent_since = time
            if self.bridged and time - self.absent_since >= c.clear_time:
                self.bridged = False
                self.cleared_at = self.absent_since
                self.events.append(("cleared", self.absent_since))
        if not injecting:
            self.end_injection(time)
            if present == 0:
                self.decided = True

    @property
    def outcome(self) -> str:
        if self.open_at_end:
            return "temporary" if self.bridged_at is not None else "none"
        if self.confirmed or self.bridged:
            return "permanent"
        if self.bridged_at is not None:
            return "temporary"
        return "none"


# how a two-way run's two readings make one verdict
VERDICT_RULE = ("the run's outcome is its fibers' (OutcomeCriteria, the reading the surrogate's labels and every "
                "study use); a two-way run's pressure signal (pressure_outcome, the experiments' reading) is shown "
                "beside it, and a disagreement is named")


def two_way_verdict(fibers: str, pressure: str) -> dict:
    """The one verdict of a two-way run (:data:`VERDICT_RULE`) with both readings: the fibers' outcome and the
    pressure signal's, and whether they agree."""
    return {"outcome": fibers, "fibers": fibers, "pressure_signal": pressure, "agree": fibers == pressure,
            "rule": VERDICT_RULE}


def pressure_outcome(time, pressure_drop, baseline: float, rise: float = 0.25, keep: float = 0.5) -> dict:
    """The outcome read from the inlet-outlet pressure drop, as in the experiments (paper Figs. 15-16):

    * **none**: it never rose above (1 + ``rise``) x ``baseline`` (the clean flow's drop);
    * **permanent**: it rose, and at the end still holds at least ``keep`` of its peak excess over the
      baseline (rise, then plateau);
    * **temporary**: it rose, peaked and fell back below that (rise, peak, fall).

    Returns the outcome, the time it first rose (s, None if never), the peak drop and its time.
    """
    import numpy as np

    t, dp = np.asarray(time, float), np.asarray(pressure_drop, float)
    if t.shape != dp.shape or t.ndim != 1 or len(t) == 0:
        raise InputError("pressure_drop", "a series as long as time (one value per observation)",
                         f"{dp.shape} against {t.shape}")
    if not (np.isfinite(baseline) and baseline > 0):
        raise InputError("baseline", "the clean flow's pressure drop, a finite number > 0 (Pa)", baseline)
    above = dp > (1 + rise) * baseline
    peak = int(np.argmax(dp))
    result = {"rose_at_s": None, "peak_Pa": float(dp[peak]), "peak_at_s": float(t[peak])}
    if not above.any():
        return {"outcome": "none", **result}
    result["rose_at_s"] = float(t[np.argmax(above)])
    held = dp[-1] - baseline >= keep * (dp[peak] - baseline)
    return {"outcome": "permanent" if held else "temporary", **result}
