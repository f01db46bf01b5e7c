"""Reading mesh files: OBJ, OFF, PLY and STL through trimesh, in the file's vertex order.

:func:`read_raw` returns what a file holds (a :class:`RawMesh`, validated for nothing but
readability: :func:`jghks.check_mesh` diagnoses it); :func:`load_mesh` validates it into a
:class:`jghks.Mesh`, repairing first on request.
"""

from __future__ import annotations

import dataclasses
import os
import warnings

import numpy as np

from .container import Mesh
from .repair import RepairWarning, polygon_note, repair_arrays

_FORMATS = {".obj", ".off", ".ply", ".stl"}


@dataclasses.dataclass(frozen=True)
class RawMesh:
    """What a file holds, before any validation: positions, triangles, and how many of the
    file's faces were polygons (fan-triangulated by trimesh)."""

    verts: np.ndarray
    faces: np.ndarray
    name: str
    n_polygons: int = 0  # faces with more than three corners in the file (0 if unknown)
    n_file_faces: int = 0  # faces in the file as written (OBJ/OFF; triangles otherwise)


def _count_polygons(path: str, ext: str) -> tuple[int, int]:
    """(faces with > 3 corners, faces) as written in an OBJ or OFF file; (0, 0) otherwise.

    trimesh triangulates polygons silently; this counts them so that the report can say so.
    """
    sizes = []
    try:
        with open(path, "rb") as fh:
            if ext == ".obj":
                for line in fh:
                    if line.startswith(b"f ") or line.startswith(b"f\t"):
                        sizes.append(len(line.split()) - 1)
            elif ext == ".off":
                tokens = [ln.split(b"#")[0].split() for ln in fh]
                tokens = [t for t in tokens if t]
                head = 1 if tokens and tokens[0][0].upper().endswith(b"OFF") else 0
                if tokens and len(tokens[0]) > 1 and head:  # "OFF v f e" on one line
                    counts = tokens[0][1:]
                    head = 1
                else:
                    counts = tokens[head]
                    head += 1
                nv, nf = int(counts[0]), int(counts[1])
                sizes = [int(t[0]) for t in tokens[head + nv: head + nv + nf]]
    except (OSError, ValueError, IndexError):
        return 0, 0
    return sum(size > 3 for size in sizes), len(sizes)  # Python ints: a count may be any size


def read_raw(path: str | os.PathLike) -> RawMesh:
    """Read a mesh file's arrays through trimesh, validating nothing but readability.

    ``process=False, maintain_order=True``: vertices are neither merged, reordered nor split at
    texture seams. STL stores every triangle with its own corners; for it alone, coincident
    corners are merged (that is the format, not a defect).
    """
    import trimesh

    path = os.fspath(path)
    if isinstance(path, bytes):  # a bytes path: the file system's own encoding
        path = os.fsdecode(path)
    ext = os.path.splitext(path)[1].lower()
    name = os.path.basename(path)
    if ext not in _FORMATS:
        raise ValueError(f"{name}: unsupported format {ext!r}; use one of {sorted(_FORMATS)}.")
    if os.path.isdir(path):
        raise ValueError(f"{path}: is a folder, not a mesh file (`jghks batch` takes folders).")
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such file.")
    with open(path, "rb") as fh:
        head = fh.read(4096)
    damaged = (_binary_stl_size(path, head) if ext == ".stl"
               else _not_text(head) if ext in (".obj", ".off") else None)
    if damaged:
        raise ValueError(f"{name}: could not be read as {ext[1:].upper()}: {damaged}")
    cut = _cut_in_last_line(path, ext, head)
    if cut:
        raise ValueError(f"{name}: {cut}")
    if ext == ".obj":
        _scan_obj(path, name)
    source, kind = path, None
    if head.startswith(_BOM) and ext != ".stl":  # trimesh read the BOM into the first line
        import io

        with open(path, "rb") as fh:
            source, kind = io.BytesIO(fh.read()[len(_BOM):]), ext[1:]
    try:
        loaded = trimesh.load(
            source, file_type=kind, process=False, maintain_order=True, skip_materials=True,
            force="mesh"
        )
        verts = np.asarray(loaded.vertices, dtype=np.float64)
        faces = np.asarray(loaded.faces, dtype=np.int64).reshape(-1, 3)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise ValueError(f"{name}: could not be read as {ext[1:].upper()}: "
                         f"{_reason(exc, path)}") from exc
    if verts.size and (verts.ndim != 2 or verts.shape[1] != 3):
        raise ValueError(f"{name}: vertices must have 3 coordinates (x y z), got "
                         f"{verts.shape[1] if verts.ndim == 2 else verts.shape}.")
    verts = verts.reshape(-1, 3)
    n_poly, n_file = (_ply_polygons(loaded) if ext == ".ply" else _count_polygons(path, ext))
    _check_counts(path, ext, name, len(verts), n_file or len(faces))
    if ext == ".stl" and len(verts):
        verts, inverse = np.unique(verts, axis=0, return_inverse=True)
        faces = inverse.reshape(-1)[faces]
    return RawMesh(verts, faces, name, n_poly, n_file or len(faces))


_BOM = b"\xef\xbb\xbf"  # a UTF-8 byte order mark, which some Windows tools write first


def _scan_obj(path: str, name: str) -> None:
    """Refuse OBJ files whose faces cannot be what was meant, before trimesh reads them (it
    drops or misreads such faces, or fails in numpy's words): indices of 0 (OBJ counts from
    1), indices beyond the vertices (counted as the file defines them), relative (negative)
    indices with vertices defined after faces (they resolve against the vertices read so far,
    which the reader does not do), and face lines of fewer than 3 corners (dropped silently)."""
    n_verts, seen_face, late_vertex, relative, zero = 0, False, False, False, False
    short, beyond = [], []  # line numbers
    with open(path, "rb") as fh:
        for number, line in enumerate(fh, 1):
            line = line.removeprefix(_BOM) if number == 1 else line
            if line.startswith((b"f ", b"f\t")):
                seen_face = True
                refs = [t.split(b"/")[0] for t in line.split(b"#")[0].split()[1:]]
                if len(refs) < 3:
                    short.append(number)
                zero |= any(r == b"0" for r in refs)
                relative |= any(r.startswith(b"-") for r in refs)
                try:
                    if any(abs(int(r)) > n_verts for r in refs):
                        beyond.append(number)
                except ValueError:
                    pass  # trimesh's reader says what is wrong with a non-number
            elif line.startswith((b"v ", b"v\t")):
                n_verts += 1
                late_vertex |= seen_face
    if zero:
        raise ValueError(f"{name}: face indices of 0: OBJ counts vertices from 1 (this file "
                         "looks 0-based); add 1 to every face index.")
    if relative and late_vertex:
        raise ValueError(f"{name}: relative (negative) face indices with vertices defined "
                         "after faces; write absolute indices (e.g. re-export the file).")
    if short:
        raise ValueError(f"{name}: {len(short)} face lines with fewer than 3 corners (first at "
                         f"line {short[0]}): a face needs 3 vertices or more; fix or remove "
                         "those lines.")
    if beyond and not late_vertex:
        raise ValueError(f"{name}: could not be read as OBJ: face index beyond the {n_verts} "
                         f"vertices of the file in "
                         f"{len(beyond)} face lines (first at line {beyond[0]}): the face list "
                         "does not match the vertex list.")


def _cut_in_last_line(path: str, ext: str, head: bytes) -> str | None:
    """Why a text file (OBJ, OFF, ASCII PLY) looks cut inside its last line: it ends without a
    newline, in the middle of a number. A cut there leaves every count right and turns the last
    index 1216 into 121 (or drops a corner), which no later check sees; a whole file ends its
    last line (every exporter here does), or ends it with a word. None when it is not so."""
    if ext == ".stl" or (ext == ".ply" and b"format ascii" not in head.split(b"end_header")[0]):
        return None
    with open(path, "rb") as fh:
        fh.seek(max(os.path.getsize(path) - 64, 0))
        tail = fh.read()
    if not tail or tail.endswith((b"\n", b"\r")):
        return None
    last = tail.splitlines()[-1]
    if b"#" in last or not last[-1:] or last[-1:] not in b"0123456789.":
        return None
    shown = last[-24:].decode(errors="replace")
    return (f"the file ends inside a number, without a final newline (last line ...{shown!r}): "
            "it looks cut short (truncated), and the number may be cut too; re-export or "
            "re-download it (if it is whole, end it with a newline).")


def _check_counts(path: str, ext: str, name: str, n_verts: int, n_faces: int) -> None:
    """Refuse files whose declared structure disagrees with what was read (a file that is
    not whole is never computed on as if it were): OBJ indices of 0 (OBJ counts from 1) or relative
    (negative) indices with vertices defined after faces (they resolve against the vertices
    read so far, which the reader does not do); OFF and PLY files shorter than their header's
    vertex and face counts."""
    if ext == ".obj":
        return  # checked before reading (_scan_obj)
    declared = _declared_counts(path, ext)  # n_faces: as the file stores them (polygons once)
    if declared is not None and (n_verts < declared[0] or n_faces < declared[1]):
        raise ValueError(
            f"{name}: the header declares {declared[0]} vertices and {declared[1]} faces but "
            f"the file holds {n_verts} and {n_faces}: it is truncated; re-export or "
            "re-download it.")


def _declared_counts(path: str, ext: str) -> tuple[int, int] | None:
    """(vertices, faces) an OFF or PLY header declares; None when unknown."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(1 << 16)
    except OSError:
        return None
    if ext == ".off":
        lines = [ln.split(b"#")[0].split() for ln in head.splitlines()]
        tokens = [t for ln in lines for t in ln]
        if tokens and tokens[0].upper().endswith(b"OFF"):
            tokens = tokens[1:]
        try:
            return int(tokens[0]), int(tokens[1])
        except (IndexError, ValueError):
            return None
    if ext == ".ply" and head.startswith(b"ply"):
        counts = {}
        for line in head.split(b"end_header")[0].splitlines():
            parts = line.split()
            if len(parts) == 3 and parts[0] == b"element" and parts[1] in (b"vertex", b"face"):
                counts[parts[1]] = int(parts[2])
        if b"vertex" in counts:
            return counts[b"vertex"], counts.get(b"face", 0)
    return None


def _reason(exc: Exception, path: str) -> str:
    """What went wrong, in the user's terms: a binary or compressed file given as text says so
    (trimesh's own error there is about a missing text-encoding module)."""
    short = _shorter_than_header(path, exc)
    if short:
        return short
    if isinstance(exc, (ImportError, UnicodeDecodeError)):
        try:
            with open(path, "rb") as fh:
                head = fh.read(4096)
        except OSError:
            head = b""
        why = _not_text(head) or (_NOT_TEXT if isinstance(exc, UnicodeDecodeError) else None)
        if why:
            return why
    return " ".join(str(exc).split()) or type(exc).__name__


def _not_text(head: bytes) -> str | None:
    """Why the start of an OBJ or OFF file is not text (these formats are text only); decided
    here, not from trimesh's error, which depends on the text-decoding modules installed (with
    charset_normalizer, a gzip file decodes to garbage that parses as an empty mesh)."""
    if head.startswith(b"\x1f\x8b"):
        return "it is gzip-compressed; decompress it first (gunzip)."
    if b"\0" in head:
        return _NOT_TEXT
    return None


_NOT_TEXT = "it is not a text file (binary data where text was expected)."


def _binary_stl_size(path: str, head: bytes) -> str | None:
    """What is wrong with a binary STL file whose size disagrees with its triangle count (84
    bytes of header and count, then 50 bytes per triangle); None where it is not one."""
    if len(head) < 84 or head[:5].lower() == b"solid":
        return None
    count = int(np.frombuffer(head[80:84], dtype="<u4")[0])
    size = os.path.getsize(path)
    if size == 84 + 50 * count:
        return None
    return (f"it is a binary STL file of {size} bytes, but its header announces {count} "
            f"triangles ({84 + 50 * count} bytes): it is truncated or damaged; export it again.")


def _shorter_than_header(path: str, exc: Exception) -> str | None:
    """Why an OFF or PLY file trimesh could not read is shorter than its header says (trimesh's
    own words are "cannot reshape array" and "PLY is unexpected length"); None otherwise."""
    ext = os.path.splitext(path)[1].lower()
    declared = _declared_counts(path, ext) if ext in (".off", ".ply") else None
    if declared is None:
        return None
    says = (f"its header declares {declared[0]} vertices and {declared[1]} faces but the file is "
            "shorter: it is truncated or damaged; re-export or re-download it.")
    if ext == ".ply":
        return says if "unexpected length" in str(exc) else None
    try:
        with open(path, "rb") as fh:
            rows = sum(1 for line in fh if line.split(b"#")[0].strip())
    except OSError:
        return None
    return says if rows < 1 + declared[0] + declared[1] else None


def _ply_polygons(loaded) -> tuple[int, int]:
    """(faces with > 3 corners, faces) of a PLY file, from the face lists trimesh keeps
    (``metadata["_ply_raw"]``); (0, 0) where it kept none."""
    try:
        data = loaded.metadata["_ply_raw"]["face"]["data"]
        lists = data.get("vertex_indices", data.get("vertex_index"))
        sizes = ([len(f) for f in lists] if lists.dtype == object
                 else [lists.shape[1]] * len(lists))
    except (KeyError, AttributeError, TypeError, IndexError):
        return 0, 0
    sizes = np.asarray(sizes, dtype=np.int64)
    return int(np.sum(sizes > 3)), int(len(sizes))


def load_mesh(path: str | os.PathLike, repair: bool = False,
              report=None) -> Mesh:
    """Load an OBJ, OFF, PLY or STL file through trimesh, keeping the file's vertex order.

    Vertices are not merged, reordered or split at texture seams (``process=False``,
    ``maintain_order=True``, materials skipped), so indices refer to the file's vertices.
    STL stores every triangle with its own corners; for it alone, coincident corners are merged.
    Polygons are fan-triangulated by trimesh; that is reported (``report`` or a
    :class:`jghks.RepairWarning`) and kept in ``mesh.repairs``. The result is validated
    like :meth:`Mesh.from_arrays`.

    ``repair=True`` first runs :func:`jghks.repair_arrays` (merge duplicate vertices,
    drop degenerate / duplicate faces and unreferenced vertices, cut non-manifold edges, split
    pinched vertices, make the orientation consistent); every change is reported through
    ``report`` (a callable taking one line; default: a :class:`jghks.RepairWarning`) and
    kept in ``mesh.repairs``, and ``mesh.vertex_map`` maps the result back to the file.
    """
    if not isinstance(repair, (bool, np.bool_)):
        raise ValueError(f"repair must be True or False, got {repair!r}")
    raw = read_raw(path)
    if len(raw.faces) == 0:
        raise ValueError(f"{raw.name}: the file contains no triangles"
                         + (f" (only {len(raw.verts)} vertices)." if len(raw.verts) else "."))
    if repair:
        return repair_arrays(raw.verts, raw.faces, raw.name, report=report,
                             n_polygons=raw.n_polygons)
    notes = ()
    if raw.n_polygons:
        # trimesh has already triangulated them; say so rather than change them silently
        notes = (polygon_note(raw.n_polygons),)
        (report or _polygon_warning)(f"{raw.name}: {notes[0]}")
    return Mesh.from_arrays(raw.verts, raw.faces, name=raw.name, repairs=notes)


def _polygon_warning(msg: str) -> None:
    warnings.warn(msg, RepairWarning, stacklevel=3)
