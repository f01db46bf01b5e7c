"""`jghks view OUT.npz`: the mesh in polyscope with every signature as a selectable quantity
and a slider over the time scales (``pip install 'jghks[view]'``).

Quantities: ``hks`` (scaled) and ``ghks_<inv>`` (normalized, averaged to vertices) on the
vertices, ``ghks_<inv> (faces)`` on the faces, all at the time scale the slider picks; the
quantity panel selects which one is shown. Tested headless with polyscope's mock backend.
"""

from __future__ import annotations

import numpy as np

from ..options import GHKS_INVARIANTS
from ..files.contents import complete, derivable


class Viewer:
    """The scene of one result: ``set_time(i)`` shows time scale i (the slider calls it)."""

    def __init__(self, result: dict, name: str = "mesh"):
        import polyscope

        self.ps = polyscope
        # every invariant the file holds or implies, per vertex and per face (a file written
        # with --keys ..._vertex has the vertex ones only)
        keys = ["hks_scaled"] + [f"ghks_{inv}_{kind}" for inv in GHKS_INVARIANTS
                                 for kind in ("vertex", "normalized")
                                 if derivable(f"ghks_{inv}_{kind}", result)]
        self.data = {k: np.asarray(v) for k, v in complete(result, keys).items() if k in keys}
        self.hks_ts = np.asarray(result.get("hks_ts", result.get("ts")))
        self.ts = np.asarray(result.get("ts", self.hks_ts))
        self.index = len(self.ts) // 2
        self.mesh = polyscope.register_surface_mesh(name, np.asarray(result["verts"]),
                                                    np.asarray(result["faces"]))
        self.set_time(self.index)

    def current(self) -> dict[str, tuple[str, np.ndarray]]:
        """quantity name -> (where, values) at the current time scale."""
        out = {"hks": ("vertices", self.data["hks_scaled"][self.index])}
        for inv in GHKS_INVARIANTS:
            if f"ghks_{inv}_vertex" in self.data:
                out[f"ghks_{inv}"] = ("vertices", self.data[f"ghks_{inv}_vertex"][self.index])
            if f"ghks_{inv}_normalized" in self.data:
                out[f"ghks_{inv} (faces)"] = ("faces",
                                              self.data[f"ghks_{inv}_normalized"][self.index])
        return out

    def set_time(self, index: int) -> None:
        self.index = int(np.clip(index, 0, len(self.ts) - 1))
        shown = "ghks_trace" if "ghks_trace_vertex" in self.data else "hks"
        for name, (where, values) in self.current().items():
            self.mesh.add_scalar_quantity(name, values, defined_on=where, cmap="coolwarm",
                                          enabled=name == shown)

    def callback(self) -> None:
        """The slider over t (polyscope's ImGui)."""
        import polyscope.imgui as gui

        changed, index = gui.SliderInt("time scale", self.index, 0, len(self.ts) - 1)
        gui.Text(f"GHKS t = {self.ts[self.index]:.4g}   HKS t = {self.hks_ts[self.index]:.4g}")
        if changed:
            self.set_time(index)


def view(result: dict, name: str = "mesh", backend: str | None = None,
         frames: int | None = None) -> Viewer:
    """Open the viewer (``frames``: draw that many frames and return, for scripts and tests;
    default: the interactive window until it is closed)."""
    try:
        import polyscope
    except ImportError:
        raise ImportError("jghks view needs polyscope: pip install 'jghks[view]'") from None
    polyscope.init(backend) if backend else polyscope.init()
    viewer = Viewer(result, name)
    polyscope.set_user_callback(viewer.callback)
    if frames is None:
        polyscope.show()
    else:
        for _ in range(frames):
            polyscope.frame_tick()
    return viewer
