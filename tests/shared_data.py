"""Where the real mission files written by other tools live (``shared/testdata/missions``).

CI lays a copy of ``shared/`` beside the clone; developers have it at /work/shared.
"""

from pathlib import Path

_CANDIDATES = [Path(__file__).resolve().parents[2] / "shared", Path("/work/shared")]
MISSIONS_DIR = next((p / "testdata" / "missions" for p in _CANDIDATES
                     if (p / "testdata" / "missions").is_dir()), _CANDIDATES[0] / "testdata")
