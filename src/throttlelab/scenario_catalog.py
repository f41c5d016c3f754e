"""The names and one-line descriptions of the built-in scenarios, without building any.

``throttlelab scenarios`` prints this table; it imports nothing but the standard library
(no numpy). :data:`throttlelab.scenarios.SCENARIOS` pairs each name with its builder and
takes its description from here, so the table is the one place they are written.
"""

from __future__ import annotations

from types import MappingProxyType

__all__ = ["SCENARIO_DESCRIPTIONS"]

#: Scenario name -> one-line description, in the order of the listing (read-only).
SCENARIO_DESCRIPTIONS: MappingProxyType[str, str] = MappingProxyType({
    "step": "step 0.2 -> 1.3 rad at 1 s (the thesis's test), 2 s",
    "small-step": "small step 0.6 -> 0.65 rad at 1 s, 2 s",
    "pulse": "1 s pulse 0.2 -> 1.3 -> 0.2 rad, 3 s",
    "ramp": "slow ramps 0.2 <-> 1.3 rad at 0.1 rad/s (friction)",
    "drive-cycle": "seeded 1200 s drive-cycle demand",
    "flow-cycle": "600 s demand derived from a seeded mass-flow trace (air path)",
    "spring-failure": "step, then the return spring breaks at 1.5 s, 3 s",
    "disturbance": "hold 0.8 rad, 0.2 N m disturbance torque step at 1 s",
    "noise": "step with 5 mV sensor noise",
    "wire-break": "hold 0.8 rad, sensor wire breaks at 1 s",
})  # fmt: skip
