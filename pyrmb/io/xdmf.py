"""XDMF 3 companions of ``trajectory.h5`` for ParaView (the layout is in ``docs/formats.md``).

``write_xdmf(h5path)`` writes, next to the trajectory:

``trajectory.xdmf``
    a ``Temporal`` collection with one ``Polyvertex`` grid of the M body centres per listed
    frame, and the node arrays ``u``, ``omega`` (vectors), ``theta`` (the 4-component
    quaternion w, x, y, z) and ``species``.  Every frame's array is the slab ``[k, 0:M, :]`` of
    its ``/frames`` dataset, written as an HDF5 heavy-data reference with a slab selection
    (``file.h5:/frames/q|k 0 0:1 1 1:1 M 3:T M 3``: start, stride, count, dataset dimensions).
    That is the form ParaView's default ``.xdmf`` reader (``Xdmf3ReaderS``) reads; it does not
    read ``ItemType="HyperSlab"`` data items (0 points), which only the legacy reader did.
``trajectory_shapes.vtm`` (+ folder ``trajectory_shapes/``)
    the surface of each species in its body frame: a VTK multiblock with one PolyData block per
    species, in species order (see :mod:`pyrmb.bodies.surfaces`).  ParaView draws every body as its
    shape, turned by its quaternion, with the "3D Glyphs" representation of the trajectory:
    glyph type "Pipeline Connection" = this file, orientation mode ``Quaternion`` on ``theta``,
    no scaling, glyph table indexed by ``species`` (docs/usage.md#paraview).  It is a VTK file, not
    XDMF, because ParaView's XDMF 3 reader merges the grids of a file into one block, and the
    glyph table needs one top-level block per species.
``trajectory_box.xdmf``
    the edges of the periodic box [0, L]^3 (not written in free space, L = 0).

Only the trajectory file changes during a run; it is replaced atomically at every flush, so
ParaView never reads half of it.  No PETSc, no MPI: rank 0 calls this from the trajectory writer.
"""

from __future__ import annotations

import os
import re
from html import escape
from pathlib import Path

import h5py
import numpy as np

from pyrmb.bodies.surfaces import body_surface, vtp_text
from pyrmb.io.spec import open_read

__all__ = [
    "XDMF_MAX_FRAMES",
    "SHAPES_SUFFIX",
    "BOX_SUFFIX",
    "NODE_ARRAYS",
    "write_xdmf",
    "shapes_path",
    "box_path",
]

#: The XDMF file lists at most this many frames (evenly strided); the HDF5 file has them all.
XDMF_MAX_FRAMES = 5000
#: ``<stem><suffix>.xdmf``: the per-species surfaces and the box outline.
SHAPES_SUFFIX = "_shapes"
BOX_SUFFIX = "_box"
#: Per-frame node arrays of the trajectory grid: (name in /frames, components, AttributeType).
NODE_ARRAYS = (("u", 3, "Vector"), ("omega", 3, "Vector"), ("theta", 4, "Matrix"))
_HEAD = '<?xml version="1.0" encoding="utf-8"?>\n<Xdmf Version="3.0">\n  <Domain>\n'
_TAIL = "  </Domain>\n</Xdmf>\n"


def shapes_path(h5path) -> Path:
    """The per-species surfaces file ``<stem>_shapes.vtm`` beside a trajectory."""
    p = Path(h5path)
    return p.with_name(p.stem + SHAPES_SUFFIX + ".vtm")


def box_path(h5path) -> Path:
    """The box file ``<stem>_box.xdmf`` beside a trajectory."""
    p = Path(h5path)
    return p.with_name(p.stem + BOX_SUFFIX + ".xdmf")


def _replace(path: Path, text: str) -> None:
    """Write text to PATH.tmp, then rename it to PATH."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _slab(fname: str, name: str, k: int, t: int, m: int, ncomp: int) -> str:
    """Frame k of ``/frames/<name>`` (T, M, ncomp) as an M x ncomp heavy-data reference."""
    return (
        f'          <DataItem Dimensions="{m} {ncomp}" NumberType="Float" Precision="8" Format="HDF">'
        f"{fname}:/frames/{name}|{k} 0 0:1 1 1:1 {m} {ncomp}:{t} {m} {ncomp}</DataItem>\n"
    )


def _inline(values, number_type="Float", precision=8) -> str:
    """An array as an inline XML DataItem."""
    a = np.asarray(values)
    dims = " ".join(str(n) for n in a.shape)
    fmt = "{:.10g}" if number_type == "Float" else "{:d}"
    rows = "\n".join(" ".join(fmt.format(x) for x in row) for row in a.reshape(a.shape[0], -1).tolist())
    return (
        f'          <DataItem Dimensions="{dims}" NumberType="{number_type}" Precision="{precision}" '
        f'Format="XML">\n{rows}\n          </DataItem>\n'
    )


def _trajectory_text(fname: str, m: int, times: np.ndarray, max_frames: int) -> str:
    """The XDMF text of the temporal collection of frames (every k-th frame, at most max_frames)."""
    t = times.size
    stride = max(1, -(-t // max_frames))
    # every frame lists its cells (one vertex per body): without connectivity the reader makes
    # no cells, and a connectivity shared by XPointer is read for the first frame only
    cells = (
        f'        <Topology TopologyType="Polyvertex" NumberOfElements="{m}" NodesPerElement="1">'
        f'<DataItem Dimensions="{m}" NumberType="Int" Precision="4" Format="XML">'
        + " ".join(map(str, range(m)))
        + "</DataItem></Topology>\n"
    )
    parts = [_HEAD, '    <Grid Name="trajectory" GridType="Collection" CollectionType="Temporal">\n']
    for k in range(0, t, stride):
        parts.append(
            f'      <Grid Name="frame{k}" GridType="Uniform">\n'
            f'        <Time Value="{float(times[k])!r}"/>\n'
            + cells
            + '        <Geometry GeometryType="XYZ">\n'
        )
        parts.append(_slab(fname, "q", k, t, m, 3))
        parts.append("        </Geometry>\n")
        for name, ncomp, kind in NODE_ARRAYS:
            parts.append(f'        <Attribute Name="{name}" AttributeType="{kind}" Center="Node">\n')
            parts.append(_slab(fname, name, k, t, m, ncomp))
            parts.append("        </Attribute>\n")
        parts.append(
            f'        <Attribute Name="species" AttributeType="Scalar" Center="Node">\n'
            f'          <DataItem Dimensions="{m}" NumberType="Int" Precision="4" '
            f'Format="HDF">{fname}:/species</DataItem>\n'
            f"        </Attribute>\n"
            f"      </Grid>\n"
        )
    parts.append("    </Grid>\n" + _TAIL)
    return "".join(parts)


def _write_shapes(vtm: Path, shapes) -> None:
    """Write ``<stem>_shapes.vtm``: a multiblock of one surface per species, in species order.

    Each block is a ``.vtp`` file in the folder ``<stem>_shapes/``; the shapes carry name, r_ref
    and volume.
    """
    folder = vtm.with_suffix("")
    folder.mkdir(exist_ok=True)
    blocks = []
    for i, (name, r_ref, volume) in enumerate(shapes):
        label = re.sub(r"[^A-Za-z0-9.+-]+", "_", Path(name).name)
        vtp = folder / f"{i}_{label}.vtp"
        _replace(vtp, vtp_text(body_surface(r_ref, volume)))
        blocks.append(
            f'    <DataSet index="{i}" name="{escape(name, quote=True)}" file="{folder.name}/{vtp.name}"/>\n'
        )
    _replace(
        vtm,
        '<?xml version="1.0"?>\n<VTKFile type="vtkMultiBlockDataSet" version="1.0">\n'
        "  <vtkMultiBlockDataSet>\n" + "".join(blocks) + "  </vtkMultiBlockDataSet>\n</VTKFile>\n",
    )


def _box_text(L: float) -> str:
    """The XDMF text of the edges of the box [0, L]^3."""
    corners = L * np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    edges = np.array([(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1])
    return "".join(
        [
            _HEAD,
            '    <Grid Name="periodic box" GridType="Uniform">\n',
            f'      <Topology TopologyType="Polyline" NodesPerElement="2" NumberOfElements="{len(edges)}">\n',
            _inline(edges, "Int", 4),
            '      </Topology>\n      <Geometry GeometryType="XYZ">\n',
            _inline(corners),
            "      </Geometry>\n    </Grid>\n",
            _TAIL,
        ]
    )


def write_xdmf(h5path, _file: h5py.File | None = None, max_frames: int = XDMF_MAX_FRAMES) -> Path:
    """Write ``trajectory.xdmf`` for a trajectory (and, when missing, the shapes and box files).

    Parameters
    ----------
    h5path : str or os.PathLike
        The HDF5 trajectory.
    _file : h5py.File, optional
        The writer's open file (else `h5path` is opened read-only).
    max_frames : int
        At most this many frames are listed (every k-th, k = ceil(T / max_frames)).

    Returns
    -------
    pathlib.Path
        The trajectory's XDMF file.
    """
    h5path = Path(h5path)
    if _file is None:
        f = open_read(h5path)
    else:
        f = _file
    try:
        m = int(f.attrs["n_bodies"])
        times = f["frames/time"][:] if f["frames/time"].shape[0] else np.zeros(0)
        L = float(f.attrs["L"])
        sp, bp = shapes_path(h5path), box_path(h5path)
        shapes = None
        if not sp.exists():
            names = [x.decode() if isinstance(x, bytes) else str(x) for x in f.attrs["species_names"]]
            shapes = [(n, f["shapes"][n]["r_ref"][:], float(f["shapes"][n].attrs["volume"])) for n in names]
    finally:
        if _file is None:
            f.close()
    out = h5path.with_suffix(".xdmf")
    _replace(out, _trajectory_text(h5path.name, m, times, max_frames))
    if shapes is not None:
        _write_shapes(sp, shapes)
    if L > 0 and not bp.exists():
        _replace(bp, _box_text(L))
    return out
