"""`jghks view OUT.npz`: the mesh in polyscope with every signature as a selectable quantity
and a slider over the time scales (``pip install 'jghks[view]'``).

Quantities: ``hks`` (scaled) and ``ghks_<inv>`` (normalized, averaged to vertices) on the
vertices, ``ghks_<inv> (faces)`` on the faces, all at the time scale the slider picks; the
quantity panel selects which one is shown. Tested headless with polyscope's mock backend.
"""

from __future__ import annotations

import os
import sys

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
    _check_display(backend)  # before polyscope is imported: its exit handler fails uninitialized
    try:
        import polyscope
    except ImportError:
        raise ImportError("jghks view needs polyscope: pip install 'jghks[view]'") from None
    polyscope.set_use_prefs_file(False)  # no .polyscope.ini / imgui.ini left in the folder
    try:
        polyscope.init(backend) if backend else polyscope.init()
    except RuntimeError as exc:
        raise ValueError(_NO_DISPLAY.format(why=f"no window could open: "
                                            f"{' '.join(str(exc).split())[:160]}")) from None
    viewer = Viewer(result, name)
    polyscope.set_user_callback(viewer.callback)
    if frames is None:
        polyscope.show()
    else:
        for _ in range(frames):
            polyscope.frame_tick()
    return viewer


_NO_DISPLAY = ("jghks view needs a display ({why}); `jghks render RESULT.npz -o figure.png` "
               "writes the signatures to a PNG instead")


def _check_display(backend: str | None) -> None:
    """ValueError when a window backend is asked for on a Linux machine without a display
    (neither DISPLAY nor WAYLAND_DISPLAY is set): the viewer cannot open, and says what can."""
    if backend not in (None, "auto", "openGL3_glfw") or not sys.platform.startswith("linux"):
        return
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ValueError(_NO_DISPLAY.format(why="DISPLAY is not set"))

