"""One seed for a whole run: every random source draws from its own stream derived from it.

``stream_seed(seed, "force_sensor")`` is a 31-bit integer that depends on the scenario's ``seed``
and on the source's name only, through numpy's ``SeedSequence``: the same scenario gives the same
numbers, another seed other numbers for every source at once, and the sources' streams are
independent of one another (adding a source does not change the others' draws).
"""

import zlib

import numpy as np

# The named streams of a contact-transition run.
STREAMS = ("image_noise", "force_sensor", "position_sensor", "faults")


def stream_seed(seed: int, name: str) -> int:
    """The seed of the stream ``name`` of a run with scenario seed ``seed``."""
    key = zlib.crc32(name.encode())
    return int(np.random.SeedSequence([int(seed), key]).generate_state(1)[0] & 0x7FFFFFFF)
