"""Outputs are unchanged by refactors: the golden cases (tests/golden_cases.py) render
bit for bit what tests/data/golden.npz holds.  Bit equality holds only on the adapter
that wrote the file (another driver rounds transcendental functions differently), so
the test skips elsewhere; a change that alters outputs on purpose regenerates the file
(`python tests/golden_cases.py`) in the same commit and says why."""

from __future__ import annotations

import numpy as np
import pytest

from golden_cases import GOLDEN, adapter_key, render_cases


def test_outputs_match_the_golden_arrays_bit_for_bit(renderer):
    stored = np.load(GOLDEN)
    if str(stored["__adapter__"]) != adapter_key():
        pytest.skip(f"golden arrays come from {stored['__adapter__']}, this adapter is {adapter_key()}")
    arrays = render_cases()
    assert set(arrays) == set(stored.files) - {"__adapter__"}
    differ = []
    for key, a in arrays.items():
        b = stored[key]
        if a.shape != b.shape or not np.array_equal(a.view(np.uint32), b.view(np.uint32)):
            d = np.abs(a.astype(np.float64) - b) if a.shape == b.shape else np.inf
            differ.append(f"{key}: max |diff| {np.max(d):.3g}")
    assert not differ, "outputs changed: " + "; ".join(differ)
