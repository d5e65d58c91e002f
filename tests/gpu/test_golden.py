"""Outputs are unchanged by refactors: the golden cases (tests/golden_cases.py) render
bit for bit what tests/data/golden.npz holds on the adapter that wrote the file; on
any other adapter (another driver rounds transcendental functions differently) within
golden_cases.hardware_difference's bound.  A change that alters outputs on purpose
regenerates the file (`python tests/golden_cases.py`) in the same commit and says why."""

from __future__ import annotations

import numpy as np

from golden_cases import GOLDEN, adapter_key, hardware_difference, render_cases


def test_outputs_match_the_golden_arrays(renderer):
    stored = np.load(GOLDEN)
    exact = str(stored["__adapter__"]) == adapter_key()
    arrays = render_cases()
    assert set(arrays) == set(stored.files) - {"__adapter__"}
    differ = []
    for key, a in arrays.items():
        b = stored[key]
        if exact and (a.shape != b.shape or not np.array_equal(a.view(np.uint32), b.view(np.uint32))):
            d = np.abs(a.astype(np.float64) - b) if a.shape == b.shape else np.inf
            differ.append(f"{key}: max |diff| {np.max(d):.3g}")
        elif not exact and (why := hardware_difference(a, b)):
            differ.append(f"{key}: {why}")
    assert not differ, ("outputs changed: " if exact else f"beyond the hardware bound on {adapter_key()}: ") + (
        "; ".join(differ)
    )
