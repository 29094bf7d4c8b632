"""Where the project's files are: the checkout's root and its conf/ folder (or the wheel's copy of it)."""
from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# A checkout has conf/ at its top; an installed wheel carries the same files as pipeline/conf (setup.py).
CONF_DIR = ROOT / "conf" if (ROOT / "conf" / "config.yaml").is_file() else Path(__file__).resolve().parent / "conf"
