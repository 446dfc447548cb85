import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))  # the independent reference helpers (_reference.py)


@pytest.fixture(autouse=True)
def _raise_on_float_errors():
    """Numerics must not go quietly wrong: overflow, invalid and divide-by-zero raise in every test."""
    old = np.seterr(all="raise", under="ignore")
    yield
    np.seterr(**old)
