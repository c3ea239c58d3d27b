"""Slow, obviously correct reference implementations, one module per stage.

The tests compare every kernel with these (stumpy's ``tests/naive.py`` practice); they are
split by stage so each stays readable:

- ``tests/naive_raycast.py``    rays intersected analytically with every blocking square
- ``tests/naive_features.py``   each feature with plain numpy, moments by fan triangles
- ``tests/naive_boosting.py``   stumps by brute force over every threshold and interval
- ``tests/naive_relaxation.py`` one relaxation step with explicit loops over neighbours
- ``tests/naive_regions.py``    region connections by a brute-force pair loop
- ``tests/naive_hmm.py``        the HMM filter as a sum over every label path, KL by loops
- ``tests/naive_doors.py``      door lines by walking every run and perpendicular per cell
- ``tests/naive_graph.py``      node points and path lengths by brute force over cells
"""

from tests.naive_boosting import *  # noqa: F401,F403
from tests.naive_doors import *  # noqa: F401,F403
from tests.naive_features import *  # noqa: F401,F403
from tests.naive_graph import *  # noqa: F401,F403
from tests.naive_hmm import *  # noqa: F401,F403
from tests.naive_raycast import *  # noqa: F401,F403
from tests.naive_regions import *  # noqa: F401,F403
from tests.naive_relaxation import *  # noqa: F401,F403
