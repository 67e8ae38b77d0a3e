# Copyright 2026 The ib_abstraction_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.


"""
The verification ladder: the thresholds of the exact runs that prove or find the optimum.

A run at a threshold t finds the optimum if it reaches t, and proves that it does not
otherwise. Runs near the bound prune far more, so the rungs' windows (from the bound to the
threshold) grow from a share of the gap (``Tuning.first_share``) out towards the incumbent,
each by the factor that should make its run take ``Tuning.run_growth`` times as long, the time
taken as a power of the window measured on the last two rungs. A try at the incumbent (less the
gap allowed) ends the solve whichever way it goes, as it finds the optimum if the incumbent is
not: its time is predicted the same way, and it is tried between the rungs once that is no more
than the time they took, given ``Tuning.prediction_slack`` times the prediction and at most
``Tuning.incumbent_share`` of the time of the rungs in all; once such a try runs out of its
time, the next is the ladder's last.
The ladder may also be a try alone, with all the time there is.

The ladder hands out its steps one at a time, and also while others are still running (in
worker processes): a rung then goes a step beyond the widest that failed, or beyond the widest
running if one runs there already, and a try is not made while another runs.
"""

import math
from typing import NamedTuple, Sequence

from .bounds import bound_gap
from .tuning import Tuning


def at_incumbent(value: float, rate: bool, rel_gap: float) -> float:
    """Return the threshold of a try at the incumbent's value: less the gap allowed."""
    return value + rel_gap * abs(value) if rate else value - rel_gap * abs(value)


class Step(NamedTuple):
    """
    A threshold run of the ladder.

    Attributes
    ----------
    threshold : float
        The threshold of the run.
    window : float
        Its distance from the bound.
    at_incumbent : bool
        Whether it is a try at the incumbent, less the gap allowed.
    seconds : float
        The time the run is given: inf for a rung and for the ladder's last try.

    """

    threshold: float
    window: float
    at_incumbent: bool
    seconds: float


class Ladder:
    """
    The steps of a verification, from the bound out to the incumbent.

    Parameters
    ----------
    bound : float
        The proven bound on the optimum.
    value : float
        The incumbent's value.
    rate : bool
        The form: True for the rate form (bounds above), False for the relevance form.
    rel_gap : float
        The relative gap allowed.
    try_only : bool
        Whether the ladder is a try at the incumbent alone, with no rung before it.
    tuning : Tuning
        The solver's tuning: the ladder's steps and predictions.

    """

    def __init__(self, bound: float, value: float, rate: bool, rel_gap: float,
                 try_only: bool, tuning: Tuning) -> None:
        self._bound, self._value, self._rate, self._rel_gap = bound, value, rate, rel_gap
        self._tuning = tuning
        self._at_incumbent = at_incumbent(value, rate, rel_gap)
        self._incumbent_window = abs(self._at_incumbent - bound)
        self._first_window = tuning.first_share * bound_gap(bound, value, rate)
        # The rungs that found nothing: (window, seconds), by window.
        self._rungs: list[tuple[float, float]] = []
        self._spent = 0.0
        self._mispredicted = False
        self._last_given = False
        self._try_only = try_only

    def next_step(self, running: Sequence[Step] = ()) -> Step | None:
        """Return the next step, given the steps still running; None after the last."""
        if self._last_given:
            return None
        power, predicted = self._prediction()
        window = self._window(self._growth(power),
                              [step.window for step in running if not step.at_incumbent])
        if self._try_only or window >= self._incumbent_window:
            self._last_given = True
            return self._try(math.inf)
        if not any(step.at_incumbent for step in running):
            seconds = self._tuning.prediction_slack * predicted
            total = sum(seconds for _, seconds in self._rungs)
            if (not self._mispredicted and predicted <= total
                    and self._spent + seconds <= self._tuning.incumbent_share * total):
                return self._try(seconds)
        threshold = self._bound - window if self._rate else self._bound + window
        return Step(threshold, window, False, math.inf)

    def beyond_reach(self, step: Step) -> bool:
        """Whether a running rung is more than two steps out from the widest that failed."""
        if step.at_incumbent or not self._rungs:
            return False
        power, _ = self._prediction()
        return step.window > self._rungs[-1][0] * self._growth(power) ** 2

    def tried(self, seconds: float, ran_out: bool) -> None:
        """Count a try's time; after a try that ran out of it, only the last is made."""
        self._spent += seconds
        if ran_out:
            self._mispredicted = True

    def failed(self, step: Step, seconds: float) -> None:
        """Record a rung that found nothing, and the seconds it took."""
        self._rungs.append((step.window, seconds))
        self._rungs.sort()

    def ends(self, step: Step) -> bool:
        """Whether a step that found nothing proves the incumbent within the gap allowed."""
        return (step.at_incumbent
                or abs(self._value - step.threshold) <= self._rel_gap * abs(self._value))

    def _window(self, growth: float, running: list[float]) -> float:
        """
        Return the next rung's window, given the windows of the rungs running.

        It is a step out from the widest rung that failed, unless a rung running is there
        already (within the least step): then it is a step out from the widest running.
        """
        if self._rungs:
            window = self._rungs[-1][0] * growth
            least = self._tuning.window_steps[0]
            if not any(window / least <= other <= window * least for other in running):
                return window
        elif not running:
            return self._first_window
        return max(running) * growth

    def _try(self, seconds: float) -> Step:
        return Step(self._at_incumbent, self._incumbent_window, True, seconds)

    def _prediction(self) -> tuple[float, float]:
        """Return the power of the window in the last two rungs' times, and the try's time."""
        if len(self._rungs) < 2:
            return 1.0, math.inf
        (inner, inner_seconds), (outer, outer_seconds) = self._rungs[-2:]
        power = (math.log(max(outer_seconds, 1e-9) / max(inner_seconds, 1e-9))
                 / math.log(outer / inner))
        least, most = self._tuning.window_power
        return power, (outer_seconds * (self._incumbent_window / outer)
                       ** min(max(power, least), most))

    def _growth(self, power: float) -> float:
        """Return the window's factor that should make a run take run_growth times as long."""
        least, most = self._tuning.window_steps
        growth = self._tuning.run_growth
        if power <= math.log(growth) / math.log(most):
            return most
        return max(growth ** (1.0 / power), least)
