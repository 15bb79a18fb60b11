"""``model_of`` shares one model per description: its numeric arrays must not be writable."""

from __future__ import annotations

import numpy as np
import pytest

from vatc.model import model_of, paper_arm


def test_shared_parameter_arrays_are_read_only():
    model = model_of(paper_arm())
    q = np.array([0.3, -0.2])
    before = model.M(q)
    for values in (model.theta, model.theta0):
        with pytest.raises(ValueError, match="read-only"):
            values[0] = 99.0
    assert model_of(paper_arm()) is model  # the same object for every caller ...
    np.testing.assert_array_equal(model.M(q), before)  # ... with M(q) unchanged
    mine = model.theta.copy()  # a copy is the caller's own
    mine[0] = 99.0
    assert model.theta[0] == 10.0
