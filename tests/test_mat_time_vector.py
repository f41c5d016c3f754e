"""A MATLAB file whose time vector is not numbers names that vector (issue 27 item 6).

The reader took the time through ``to_si(None)`` when it was text (NaN, no error); the type
checker found the unchecked ``None``.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.io

from throttlelab.logs import LogError, read_log


@pytest.mark.parametrize("time", ["not a time", np.ones((3, 4))])
def test_a_time_vector_of_text_or_a_matrix_is_refused_by_name(tmp_path, time):
    path = tmp_path / "rec.mat"
    scipy.io.savemat(path, {"t": time, "pos": np.linspace(0.0, 1.0, 12), "u": np.ones(12)})
    with pytest.raises(LogError, match=r"rec\.mat: time vector t: not a 1-D numeric array"):
        read_log(path)
