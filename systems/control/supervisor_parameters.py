"""The safety supervisor's parameters (a scenario's ``supervisor`` block): its limits, its
estimator-health test, its safe modes and its resume, checked where they are made; and the
modes as the supervisor's ``mode`` output gives them. The supervisor itself is
:mod:`active_damping.systems.control.supervisor`."""

from dataclasses import dataclass
from typing import Optional

from active_damping.systems.estimation.filter_state import NIS_HISTORY
from active_damping.systems.parameters import (ParameterError, require_non_negative,
                                               require_optional_positive, require_positive)

# The modes, as the ``mode`` output gives them.
NORMAL, FORCE_HOLD, RETREAT = 0.0, 1.0, 2.0
SAFE_MODES = {"force_hold": FORCE_HOLD, "retreat": RETREAT}
# The most resumes a run may have (the supervisor remembers two trips for each episode: the
# first and an escalation).
MAX_RESUMES = 3


@dataclass
class SupervisorParameters:
    """The supervisor's limits, its estimator-health test and its safe modes.

    ``max_force`` (N): a measured contact force above it trips the supervisor; so does a tool
    speed along the normal above ``max_speed`` (m/s; None: no limit). ``safe_mode``: what
    a trip switches to, ``force_hold`` (hold ``hold_force`` on the force sensor alone) or
    ``retreat`` (leave the surface by ``retreat_distance`` at ``retreat_speed`` at most, yielding
    at ``yield_speed`` to any contact on the way). The estimator's health, checked from the
    damping law's start (nothing uses the estimate before): at least ``nis_fraction`` of the last
    ``nis_window`` frames with a normalised innovation squared above ``nis_threshold`` (the recent
    frames far from the estimate; None: no test), or no frame fused for ``max_frame_age`` s
    (None: no test). In force hold the tool moves at ``hold_gain`` (m/s per N) times the force
    error, closing in at ``hold_speed`` (m/s) and yielding at ``yield_speed`` at most (at once
    above ``max_force``), through a velocity loop of ``velocity_gain`` (1/s); a force above
    ``max_force`` for longer than ``escalate_after`` s in force hold, or above it again once it
    had fallen below, escalates to the retreat. With ``resume_after`` (s; None: a trip latches,
    as a protective stop that a person clears) a trip that came once the task had settled (the
    measured force within a tenth of the hold force for that long, since the start or the last
    resume: the controller had shown that it holds the contact, so the trip came from outside)
    hands the command back to the controller once the safe mode has been calm for that long:
    the measured force at or below ``max_force`` and, with an observer to watch, the health
    test passing at each of its checks. At most ``max_resumes`` times a run. A trip before the
    task settled (a controller that cannot hold the contact: a wrong model, a biased camera, a
    clock far off) latches.
    """

    # 60 N: a third above the 45 N that a run off its nominal model may peak at and still meet
    # its criteria, so a run that meets them never trips on force, and well under the quasi-static
    # contact forces ISO/TS 15066 allows on the hands and arms (140 N and more).
    max_force: float = 60.0
    # 0.75 m/s along the normal: 1.7 times the fastest nominal run (the paper as written, 0.44 m/s,
    # the tool following the box's 0.28 m/s swing); a tool that fast is chasing an estimate
    # that has lost the box, and its impact would be several hundred newtons.
    max_speed: Optional[float] = 0.75
    safe_mode: str = "force_hold"
    nis_window: Optional[int] = 16
    # An innovation of ten standard deviations: the estimate far from a frame, by far more than it
    # believes (a 20 mm outlier against a 0.2 mm tracker is 10^4). Not the 0.999 gate (16.27): the
    # rendered runs' filter is over-confident in contact, some frames at NIS 17-80 while its error
    # stays under 0.2 mm, and a supervisor must not stop a task that works.
    nis_threshold: float = 100.0
    # A lost estimate is far from every frame; one that rejects outliers is far from some: with
    # 30 % outliers, 13 or more of 16 frames beyond the threshold has a chance of about 1e-5.
    nis_fraction: float = 0.8
    max_frame_age: Optional[float] = 0.5
    # None: the controller's stationary force.
    hold_force: Optional[float] = None
    # 0.002 m/s per N against a 10 kN/m contact: a force loop of 20 1/s under the 100 1/s
    # velocity loop (damping ratio 1.1), both slow beside the 4 ms sampling (100 1/s * 4 ms = 0.4).
    hold_gain: float = 0.002
    # Closing in at 50 mm/s at most (an impact of about 0.05 m/s * sqrt(10 kN/m * 10 kg) = 16 N);
    # yielding to a force above the hold force at up to 1 m/s, faster than the box moves even
    # after a law has pumped it to a 60 mm swing (0.85 m/s at 14 rad/s).
    hold_speed: float = 0.05
    yield_speed: float = 1.0
    velocity_gain: float = 100.0
    retreat_speed: float = 0.05
    retreat_distance: float = 0.05
    escalate_after: float = 0.05
    # None: a trip latches. A time (s): a trip that came once the task had settled (the
    # measured force within a tenth of the hold force for that long) hands the command back to
    # the controller once the safe mode has been calm that long; at most max_resumes times.
    resume_after: Optional[float] = None
    max_resumes: int = 2

    def validate(self):
        require_positive("max_force", self.max_force)
        require_optional_positive("max_speed", self.max_speed)
        if self.safe_mode not in SAFE_MODES:
            raise ParameterError("safe_mode", f"must be one of {', '.join(SAFE_MODES)}, got "
                                 f"{self.safe_mode!r}")
        if self.nis_window is not None and not (
                isinstance(self.nis_window, int) and 1 <= self.nis_window <= NIS_HISTORY):
            raise ParameterError("nis_window", f"must be an integer from 1 to {NIS_HISTORY} or "
                                 f"None, got {self.nis_window}")
        require_positive("nis_threshold", self.nis_threshold)
        if not 0.0 < self.nis_fraction <= 1.0:
            raise ParameterError("nis_fraction", f"must be in (0, 1], got {self.nis_fraction:g}")
        require_optional_positive("max_frame_age", self.max_frame_age)
        if self.hold_force is not None:
            require_non_negative("hold_force", self.hold_force)
            if not self.hold_force < self.max_force:
                raise ParameterError("hold_force", f"must be below max_force "
                                     f"({self.max_force:g} N), got {self.hold_force:g} N")
        for name in ("hold_gain", "hold_speed", "yield_speed", "velocity_gain", "retreat_speed",
                     "retreat_distance", "escalate_after"):
            require_positive(name, getattr(self, name))
        require_optional_positive("resume_after", self.resume_after)
        if not (isinstance(self.max_resumes, int) and 0 <= self.max_resumes <= MAX_RESUMES):
            raise ParameterError("max_resumes", f"must be an integer from 0 to {MAX_RESUMES}, "
                                 f"got {self.max_resumes}")
        return self
