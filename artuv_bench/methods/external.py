"""An external command as a method: ``--method cmd --cmd "tool {input} {output}"``.

The mesh goes out as OBJ (``v`` and ``f`` lines; with given seams, the mesh cut
along them: vertices on seams are duplicated, one ``g chart_N`` group per chart)
and must come back as OBJ with ``vt`` lines and ``f v/vt`` faces, the same faces
in the same order.  In the evaluation worker the command runs contained like the worker
(Landlock is inherited): it may write only in its temp folder, and a failure that reports a refused
write becomes ``sandbox_write_refused``.  The reader
is our own, a few lines long: trimesh's OBJ loader re-indexes vertices, and the
exchange must keep face order.
"""
from __future__ import annotations

import shlex
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from .. import sandbox
from ..geometry.mesh import Mesh
from . import BUILTIN, MethodError


def write_obj(path: Path, mesh: Mesh, seams: np.ndarray | None = None) -> None:
    V, F = mesh.V, mesh.F
    if seams is not None:
        from ..geometry import weld
        from ..geometry.charts import cut
        index, welded = weld(mesh.V)
        F, vert_of, labels = cut(index[mesh.F], len(welded), np.asarray(seams).reshape(-1, 2))
        V = welded[vert_of]
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in V]
    F = F + 1
    if seams is None:
        lines += [f"f {a} {b} {c}" for a, b, c in F]
    else:
        current = None
        for lab, (a, b, c) in zip(labels, F):
            if lab != current:
                lines.append(f"g chart_{int(lab)}")
                current = lab
            lines.append(f"f {a} {b} {c}")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def read_obj_uv(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(V, F, UV, FUV)`` from an OBJ with ``f v/vt`` triangles (1-based or negative indices)."""
    V, UV, F, FUV = [], [], [], []
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            V.append([float(x) for x in parts[1:4]])
        elif parts[0] == "vt":
            UV.append([float(x) for x in parts[1:3]])
        elif parts[0] == "f":
            if len(parts) != 4:
                raise MethodError("bad_output", "output faces must be triangles")
            fv, ft = [], []
            for corner in parts[1:]:
                bits = corner.split("/")
                if len(bits) < 2 or not bits[1]:
                    raise MethodError("bad_output", "output faces must carry UVs (f v/vt)")
                v, t = int(bits[0]), int(bits[1])
                fv.append(v - 1 if v > 0 else len(V) + v)
                ft.append(t - 1 if t > 0 else len(UV) + t)
            F.append(fv)
            FUV.append(ft)
    return (np.array(V, float).reshape(-1, 3), np.array(F, np.int64).reshape(-1, 3),
            np.array(UV, float).reshape(-1, 2), np.array(FUV, np.int64).reshape(-1, 3))


class ExternalCommand:
    info = BUILTIN["cmd"]

    def __init__(self, cmd: str = "", timeout: float | None = None):
        if "{input}" not in cmd or "{output}" not in cmd:
            raise ValueError("--cmd must contain {input} and {output}, e.g. \"tool {input} {output}\"")
        self.cmd, self.timeout = cmd, timeout

    def unwrap(self, mesh: Mesh, seams: np.ndarray | None = None) -> Mesh:
        with tempfile.TemporaryDirectory(prefix="artuv-cmd-") as tmp:
            src, dst = Path(tmp) / "input.obj", Path(tmp) / "output.obj"
            write_obj(src, mesh, seams)
            argv = [a.replace("{input}", str(src)).replace("{output}", str(dst)) for a in shlex.split(self.cmd)]
            try:
                proc = subprocess.run(argv, cwd=tmp, capture_output=True, text=True, timeout=self.timeout)
            except FileNotFoundError:
                raise MethodError("cmd_not_found", argv[0]) from None
            except PermissionError:
                raise MethodError("cmd_not_executable", argv[0]) from None
            except subprocess.TimeoutExpired:
                raise MethodError("timeout", f"the command ran over {self.timeout} s") from None
            if proc.returncode != 0:
                if sandbox.refused_in_stderr(proc.returncode, proc.stderr):  # the child is contained like us
                    raise MethodError(sandbox.WRITE_REFUSED, f"the command {sandbox.WRITE_REFUSED_TEXT} or was "
                                      f"refused another operation: exit {proc.returncode}: "
                                      f"{proc.stderr.strip()[-300:]}")
                raise MethodError("cmd_failed", f"exit {proc.returncode}: {proc.stderr.strip()[-300:]}")
            if not dst.is_file():
                raise MethodError("bad_output", "the command wrote no output file")
            V, F, UV, FUV = read_obj_uv(dst)
        if len(F) != len(mesh.F):
            raise MethodError("bad_output", f"{len(F)} faces returned for {len(mesh.F)}")
        if len(V) and F.max(initial=-1) < len(V) and not np.allclose(V[F], mesh.V[mesh.F], atol=1e-5):
            raise MethodError("bad_output", "returned faces differ from the input faces")
        if len(UV) == 0 or FUV.max(initial=-1) >= len(UV) or FUV.min(initial=0) < 0:
            raise MethodError("bad_output", "UV indices out of range")
        return Mesh(mesh.V, mesh.F, UV, FUV, name=mesh.name)
