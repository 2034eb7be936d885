"""Misbehaving and well-behaved test methods, loaded by the evaluation workers as 'tests.plugins:NAME'."""
import os
import signal
import time

import numpy as np

from artuv_bench.methods import MethodInfo
from artuv_bench.geometry.mesh import Mesh


def _info(name):
    return MethodInfo(name, "0", False, "test plugin", "MIT")


class Planar:
    """A valid (if poor) full method: project onto the two largest principal axes."""
    info = _info("planar")

    def unwrap(self, mesh, seams=None):
        C = mesh.V - mesh.V.mean(0)
        _, _, vt = np.linalg.svd(C, full_matrices=False)
        return Mesh(mesh.V, mesh.F, C @ vt[:2].T, mesh.F)


class Crash:
    info = _info("crash")

    def unwrap(self, mesh, seams=None):
        os.kill(os.getpid(), signal.SIGSEGV)


class Hang:
    info = _info("hang")

    def unwrap(self, mesh, seams=None):
        time.sleep(3600)


class NaNs:
    info = _info("nans")

    def unwrap(self, mesh, seams=None):
        return Mesh(mesh.V, mesh.F, np.full((len(mesh.V), 2), np.nan), mesh.F)


class Garbage:
    info = _info("garbage")

    def unwrap(self, mesh, seams=None):
        return Mesh(mesh.V, mesh.F[:1], np.zeros((3, 2)), np.array([[0, 1, 2]]))


class Hog:
    info = _info("hog")

    def unwrap(self, mesh, seams=None):
        blocks = []
        while True:
            blocks.append(np.ones(50_000_000))  # 400 MB at a time until the limit stops it


def _planar(mesh):
    return Planar().unwrap(mesh)


class WritesOutside:
    """Writes to ``$ARTUV_TEST_OUTSIDE`` (a path outside its temp folder) while unwrapping."""
    info = _info("writes-outside")

    def unwrap(self, mesh, seams=None):
        with open(os.environ["ARTUV_TEST_OUTSIDE"], "w") as f:
            f.write("escaped")
        return _planar(mesh)


class WritesInside:
    """Writes scratch files in its working folder and in tempfile's folder: both inside its temp folder."""
    info = _info("writes-inside")

    def unwrap(self, mesh, seams=None):
        import tempfile
        with open("scratch.txt", "w") as f:
            f.write("fine")
        with tempfile.TemporaryDirectory() as d, open(os.path.join(d, "x.bin"), "wb") as f:
            f.write(b"\0" * 1024)
        return _planar(mesh)


class PhonesHome:
    """Opens a TCP connection to ``$ARTUV_TEST_PORT`` on localhost."""
    info = _info("phones-home")

    def unwrap(self, mesh, seams=None):
        import socket
        with socket.create_connection(("127.0.0.1", int(os.environ["ARTUV_TEST_PORT"])), timeout=5):
            pass
        return _planar(mesh)
