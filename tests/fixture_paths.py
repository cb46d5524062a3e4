"""Where the tests find the repository and its committed fixtures (``tests/fixtures``); every test
module imports these (the tests folder is on ``sys.path`` through its conftest)."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "tests" / "fixtures"
TINY_CHECKPOINT = FIXTURES / "tiny_checkpoint_2026_12"  # a committed tiny checkpoint (test_checkpoint_compat)
