"""
Shared test set-up: Hypothesis runs the same examples on every CI run.

Locally Hypothesis explores new random examples on each run (and replays the failures it
has stored); under CI (``CI`` set, as ``.ci/run`` and ``scripts/test.sh`` run) it is
derandomised, so a result does not depend on the draw. Known solver weaknesses that random
exploration can hit are listed in docs/grip.md ("Known issues").
"""

import os

from hypothesis import settings

settings.register_profile('ci', derandomize=True, database=None, deadline=None)
if os.environ.get('CI'):
    settings.load_profile('ci')
