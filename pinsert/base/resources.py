"""Where pinsert finds its shipped trees and configurations.

For now the checkout's own folders (``trees/``, ``configs/``); one place, so that a search path
(the project folder first, then the installed defaults) can replace it.
"""

from __future__ import annotations

from pathlib import Path

SOURCE_ROOT = Path(__file__).resolve().parents[2]
"""The folder that holds ``trees/`` and ``configs/`` (the repository, in a checkout)."""
