"""Suite-wide settings.

Hypothesis runs derandomized (the same examples every run: a seeded random source) and without
its per-example deadline: how long an example takes depends on how busy the machine is, and a
test's outcome must not (speed is measured by ``quadpilot bench``)."""

from hypothesis import settings

settings.register_profile("quadpilot", deadline=None, derandomize=True)
settings.load_profile("quadpilot")
