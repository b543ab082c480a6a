"""When an observer of a Simulation is called: cadences in steps, simulated time and wall time.

A ``Cadence`` is declared once by each observer (its ``cadence`` attribute) and the Simulation
alone decides, at the start state and after every accepted step, which observers are due
(docs/usage.md#python):

- ``steps=k``: at every step number divisible by k (absolute step numbers, so a restart keeps
  the frames of the uninterrupted run);
- ``time=tau`` (simulation units): at the first state at or after each multiple of tau.  The
  Simulation also shortens a step that would pass the next multiple, so the states are the
  multiples themselves: frames evenly spaced in time under ab2 and adaptive steps.  A step
  that ends within ``TIME_RTOL`` of a multiple counts as on it (a fixed dt that divides tau
  is never shortened);
- ``wall=s`` (seconds): when s seconds have passed since the start or the last call (rank 0's
  clock decides: the Simulation broadcasts the decision).

A cadence with several criteria is due when any of them is.  ``start`` says what happens at the
start state (None: the criteria decide, True: always, False: never); ``end`` makes the last
state (the stop criteria, a stop asked by an observer) due as well.
"""

import math

__all__ = ["Cadence", "TIME_RTOL"]

#: Relative tolerance of a state's time against a multiple of a time cadence (the rounding
#: of a sum of steps).
TIME_RTOL = 1e-9


class Cadence:
    """When an observer is due.

    Parameters
    ----------
    steps : int or None
        Due at every step number divisible by it.
    time : float or None
        Due at the multiples of this time (simulation units, > 0).
    wall : float or None
        Due when this many wall seconds have passed since the start or the last time it was due.
    start : bool or None
        At the start state: None, the criteria decide; True, always due; False, never.
    end : bool
        Also due at the last state of the run.
    """

    def __init__(self, steps=None, time=None, wall=None, start=None, end=False):
        if steps is not None and int(steps) < 1:
            raise ValueError(f"Cadence: steps = {steps} must be >= 1")
        if time is not None and not time > 0:
            raise ValueError(f"Cadence: time = {time} must be > 0")
        if wall is not None and not wall > 0:
            raise ValueError(f"Cadence: wall = {wall} s must be > 0")
        self.steps = None if steps is None else int(steps)
        self.time = None if time is None else float(time)
        self.wall = None if wall is None else float(wall)
        self.start, self.end = start, bool(end)
        self.next_time = math.inf  # the next multiple of `time` (simulation units)
        self.wall_last = 0.0

    def reset(self, t, wall):
        """Start counting at time t (simulation units) and wall clock `wall` (seconds)."""
        if self.time is not None:
            self.next_time = math.ceil(t / self.time - TIME_RTOL) * self.time
        self.wall_last = wall

    def due(self, step, t, wall, first, last):
        """Whether the state (step, t) is due (rank-local: the wall criterion is rank 0's).

        Parameters
        ----------
        step, t : int, float
            Step number and time (simulation units) of the state.
        wall : float
            Wall clock (seconds).
        first, last : bool
            The state is the start state / the last state of the run.
        """
        if first and self.start is not None:
            return self.start
        if last and self.end:
            return True
        if self.steps is not None and step % self.steps == 0:
            return True
        if self.time is not None and t >= self.next_time - TIME_RTOL * self.time:
            return True
        return self.wall is not None and not first and wall - self.wall_last > self.wall

    def shorten(self, t, h):
        """The step from time t no longer than h that does not pass the next multiple of ``time``."""
        if self.time is None or self.next_time == math.inf:
            return h
        gap = self.next_time - t
        return gap if TIME_RTOL * self.time < gap < h - TIME_RTOL * self.time else h

    def fired(self, t, wall):
        """Count the state at time t (simulation units), wall clock `wall`, as due."""
        if self.time is not None:
            self.next_time = (math.floor(t / self.time + TIME_RTOL) + 1) * self.time
        self.wall_last = wall
