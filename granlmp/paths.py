"""Where the project's bundled inputs live (the repository's inputs/ folder)."""

from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
INPUTS = REPO / "inputs"
SCENES_DIR = INPUTS / "scenes"
LAMMPS_INPUTS = INPUTS / "lammps"
#: The embedded default scene of ``granlmp validate``.
DEFAULT_SCENE = SCENES_DIR / "demo.toml"
