import sys
from pathlib import Path

import jax

# tests import their shared helpers as a plain module
sys.path.insert(0, str(Path(__file__).resolve().parent))

# The tests compare against float64 references; the library itself never touches this flag
# (tests/test_signatures.py checks that in a fresh interpreter).
jax.config.update("jax_enable_x64", True)
