"""Pure numpy maths of chronos-py: no I/O, no clocks, no zenoh or torch imports.

Conventions: angles in radians wrapped to (-pi, pi]; frequencies in rad/s; time steps ``dt`` in
seconds, passed in (never read from a clock). Batched arrays put the batch first: ``(B, n)``.
When a group has an avatar it is the last oscillator (index ``n - 1``); humans come first.
"""
