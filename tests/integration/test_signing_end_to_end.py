"""Signing end to end: two keyed SITL vehicles, companion and GCS processes, one key store.

Legit arm/mode/take-off through the GCS REST API work through the chain; a foreign
pymavlink process's unsigned, wrongly signed and replayed frames (replays captured on the
wire between GCS and companion) are rejected at the SITL, the companion and the GCS, each
hop's counter grows, and neither vehicle nor the GCS view changes
(ecoswarm.reliability.signing_scenario).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from ecoswarm.reliability.signing_scenario import run_scenario

pytestmark = pytest.mark.integration


def test_foreign_frames_are_rejected_at_every_hop(tmp_path: Path) -> None:
    result = run_scenario(tmp_path, speedup=5.0)
    assert all(result.legit.values()), (result.legit, result.notes)
    assert result.baseline_rejected == {"sitl": 0, "companion": 0, "gcs": 0}  # legit passes
    hops = {a.hop for a in result.attacks}
    assert hops == {"sitl", "companion", "gcs"}
    for a in result.attacks:
        assert not a.effect, f"{a.hop}: {a.attack} had an effect"
        assert a.rejected >= a.sent, f"{a.hop}: {a.attack}: {a.rejected} of {a.sent} rejected"
    assert result.safe
