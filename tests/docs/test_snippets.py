"""JAX kernels: closed forms, conformance, invariance, scaling, jit/vmap/grad, dtypes."""

import jax
import numpy as np
import pytest
import jghks
import jghks.mesh.shapes as shapes


# float64 references: every test here runs JAX in float64 (tests/conftest.py); the float32
# path is checked against them in test_conformance_signatures and tests/test_padded.py
pytestmark = pytest.mark.usefixtures("float64")


def test_readme_jax_example_runs():
    """The README's JAX example, executed as written on a small mesh."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    block = next(b for b in blocks if "jghks.ghks(" in b)
    mesh = shapes.icosphere(2)
    ns = {"jghks": jghks, "mesh": mesh, "spec0": jghks.spectrum0(mesh, 20),
          "spec1": jghks.spectrum1(mesh, 20)}
    import jax

    try:
        exec(block, ns)
    finally:  # the example switches float64 on globally, as a user may; the suite must not
        jax.config.update("jax_enable_x64", False)
    assert ns["g"].shape == (20,) and np.all(np.isfinite(ns["g"]))
    assert ns["inv"].trace.shape == (100, mesh.n_faces)
