import sys
from pathlib import Path

# tests import their shared helpers as a plain module
sys.path.insert(0, str(Path(__file__).resolve().parent))

# No global x64 switch: the tests run JAX in its default float32, as users get it, and a test
# that needs float64 asks for it in a `with helpers.x64():` block (jghks._jax.x64).

import os  # noqa: E402
import tempfile  # noqa: E402

import pytest  # noqa: E402


def pytest_configure(config):
    """The `jghks` processes that tests start keep JAX's compiled programs in one folder of this
    run (jghks.cli.compile_cache), not in the user's ~/.cache; a test that needs its own sets
    JGHKS_COMPILE_CACHE itself."""
    if "JGHKS_COMPILE_CACHE" not in os.environ:
        os.environ["JGHKS_COMPILE_CACHE"] = tempfile.mkdtemp(prefix="jghks-test-jax-cache-")


@pytest.fixture(scope="module")
def float64():
    """Run a module's tests (and its module-scoped fixtures, set up after this one) with JAX in
    float64, for the modules whose references are float64 and that say so with
    ``pytestmark = pytest.mark.usefixtures("float64")``; JAX's default everywhere else."""
    from helpers import x64

    with x64():
        yield


@pytest.fixture(autouse=True, scope="module")
def _no_global_x64_left_on(request):
    """JAX's float64 switch must never be left on globally by a test module: importing
    experiments/fmaps.py switched it on at import, and the README example that
    tests/docs/test_snippets.py runs switches it on as users may; every later module then ran
    in float64, so the float32 paths users get went untested. Checked when the module ends (after its own
    ``float64`` context has closed): the module is named, and the switch turned off again so
    that no later module inherits it."""
    yield
    jax = sys.modules.get("jax")
    if jax is not None and jax.config.jax_enable_x64:
        jax.config.update("jax_enable_x64", False)
        pytest.fail(f"{request.module.__name__} left jax_enable_x64 on globally (use "
                    "jghks._jax.x64() for a local switch)")
