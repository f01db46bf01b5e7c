import sys
from pathlib import Path

# tests import their shared helpers as a plain module
sys.path.insert(0, str(Path(__file__).resolve().parent))

# No global x64 switch: the tests run JAX in its default float32, as users get it, and a test
# that needs float64 asks for it in a `with helpers.x64():` block (jghks._jax.x64).

import pytest  # noqa: E402


@pytest.fixture(scope="module")
def float64():
    """Run a module's tests (and its module-scoped fixtures, set up after this one) with JAX in
    float64, for the modules whose references are float64 and that say so with
    ``pytestmark = pytest.mark.usefixtures("float64")``; JAX's default everywhere else."""
    from helpers import x64

    with x64():
        yield
