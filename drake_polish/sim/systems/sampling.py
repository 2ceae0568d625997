"""The skill loop's sampling convention: read, compute and write in one tick.

A controller on the rig reads the F/T sensor, computes the force error and the coupling
term and steps the DMP in one 50 Hz cycle. In a Drake diagram, every discrete update due at
t_k reads its inputs from the state BEFORE any of them is applied, so a chain of sampled
systems (sensor -> force error -> coupling -> DMP), each holding its result in its own
discrete state, would add one sample of delay per stage. The 50 Hz systems here instead
follow one convention:

- sample k is due at t_k = k * period (k = 0, 1, ...); the system's state records the index
  of the next sample it will take;
- an output evaluated at t_k while sample k is due (that is, by the discrete updates and
  publish events of t_k, which all see the state before the update) is computed from the
  current inputs, exactly as the update will compute it; anywhere else it is the stored
  result of the last sample.

So each output is the result of the latest sample instant at or before the context's time,
and the whole chain is evaluated in the tick of its sample: the DMP's step at t_k uses the
coupling of the force sampled at t_k. A real latency is then a separate, explicit delay.
"""

from __future__ import annotations

import math


def sample_index(t: float, period: float) -> int:
    """The index of the latest sample instant k * period at or before time t (a tolerance of
    1e-9 period absorbs the rounding of event times)."""
    return int(math.floor(t / period + 1e-9))


def sample_due(t: float, period: float, next_index: float) -> bool:
    """True when the sample at or before t has not been taken yet: a state whose next sample
    index is `next_index` is evaluated at that sample's own instant, before its update."""
    return next_index <= sample_index(t, period)
