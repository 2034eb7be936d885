"""Containment of method code: the worker may write only inside its own temp folder.

:func:`contain` is called by :mod:`artuv_bench.evaluation.worker` after its trusted work (loading the mesh,
computing and caching the seams) and before any method module is imported.  On Linux with the
Landlock LSM it is real, kernel-enforced and irrevocable for the process and every child it starts
(external ``--cmd`` tools included):

- filesystem writes (write-open, truncate, create, remove, rename, link, mknod, symlink) are refused
  everywhere except beneath the allowed folders (the worker's temp folder and ``/dev/shm``) and the
  file ``/dev/null``; reading and executing stay allowed everywhere; GPU device nodes
  (``/dev/nvidia*``, ``/dev/dri/*``, ``/dev/kfd``) may be opened for writing (CUDA opens them read-write),
  nothing can be created there;
- TCP ``bind`` and ``connect`` are refused (Landlock ABI >= 4) unless ``ARTUV_BENCH_SANDBOX_NETWORK=1``;
  UDP, raw and already-open sockets are not covered;
- signals to processes outside the sandbox and abstract unix sockets are refused (ABI >= 6), so a
  method cannot kill the evaluation that runs it.

Without Landlock (another OS, an old kernel, a container that blocks the syscalls) the fallback is a
Python audit hook that refuses Python-level writes outside the allowed folders.  That is **not**
containment: native code, ``ctypes`` and child processes bypass it.  :func:`describe` says which one
a process gets, and every run record and sandbox failure row says so too.

``ARTUV_BENCH_SANDBOX=landlock|audit|off`` forces a mode (default: Landlock when the kernel has it).
"""
from __future__ import annotations

import ctypes
import errno
import os
import platform
import sys
from pathlib import Path

#: the reason code of a method whose write outside its temp folder was refused
WRITE_REFUSED = "sandbox_write_refused"
WRITE_REFUSED_TEXT = "wrote outside its temp folder (refused by the sandbox)"

_SYSCALLS = {"x86_64": (444, 445, 446), "aarch64": (444, 445, 446), "arm64": (444, 445, 446)}
_PR_SET_NO_NEW_PRIVS = 38
_CREATE_RULESET_VERSION = 1 << 0
_RULE_PATH_BENEATH = 1

# filesystem access rights (uapi/linux/landlock.h) that change the filesystem; READ_FILE, READ_DIR
# and EXECUTE are not handled, so they stay allowed everywhere
_FS_WRITE_FILE = 1 << 1
_FS_WRITE_ABI1 = (_FS_WRITE_FILE | 1 << 4 | 1 << 5 | 1 << 6 | 1 << 7 | 1 << 8 | 1 << 9 | 1 << 10 | 1 << 11
                  | 1 << 12)  # WRITE_FILE, REMOVE_DIR/FILE, MAKE_CHAR/DIR/REG/SOCK/FIFO/BLOCK/SYM
_FS_REFER = 1 << 13       # ABI 2: rename/link across folders
_FS_TRUNCATE = 1 << 14    # ABI 3
_NET_BIND_TCP, _NET_CONNECT_TCP = 1 << 0, 1 << 1     # ABI 4
_SCOPE_ABSTRACT_UNIX_SOCKET, _SCOPE_SIGNAL = 1 << 0, 1 << 1  # ABI 6

#: what this process got from :func:`contain` (None: not contained)
_state: dict | None = None


class _RulesetAttr(ctypes.Structure):
    _fields_ = [("handled_access_fs", ctypes.c_uint64), ("handled_access_net", ctypes.c_uint64),
                ("scoped", ctypes.c_uint64)]


class _PathBeneathAttr(ctypes.Structure):
    _pack_ = 1
    _fields_ = [("allowed_access", ctypes.c_uint64), ("parent_fd", ctypes.c_int32)]


def _libc():
    libc = ctypes.CDLL(None, use_errno=True)
    libc.syscall.restype = ctypes.c_long
    return libc


def landlock_abi() -> int:
    """The kernel's Landlock ABI version; 0 where there is none (or not Linux)."""
    nums = _SYSCALLS.get(platform.machine())
    if sys.platform != "linux" or nums is None:
        return 0
    try:
        abi = _libc().syscall(nums[0], None, ctypes.c_size_t(0), ctypes.c_uint32(_CREATE_RULESET_VERSION))
    except (OSError, AttributeError):
        return 0
    return max(0, int(abi))


def mode() -> str:
    """The containment a worker started now will get: ``landlock``, ``audit`` or ``off``."""
    want = os.environ.get("ARTUV_BENCH_SANDBOX", "").strip().lower()
    if want in ("off", "audit"):
        return want
    return "landlock" if landlock_abi() > 0 else "audit"


def describe() -> dict:
    """What a worker's containment is (for run records): mechanism, whether the kernel enforces it, and what."""
    m = mode()
    abi = landlock_abi() if m == "landlock" else 0
    net = abi >= 4 and os.environ.get("ARTUV_BENCH_SANDBOX_NETWORK", "") != "1"
    what = {"landlock": "kernel (Landlock): writes only in the worker's temp folder, /dev/shm and /dev/null"
                        + ("; TCP bind/connect refused" if net else "; network not restricted")
                        + ("; no signals out of the sandbox" if abi >= 6 else ""),
            "audit": "not contained: a Python audit hook refuses Python-level writes outside the temp folder; "
                     "native code, ctypes and child processes are not covered (no Landlock in this kernel)",
            "off": "not contained (ARTUV_BENCH_SANDBOX=off)"}[m]
    return {"mechanism": m, "enforced": m == "landlock", "landlock_abi": abi, "network_restricted": net,
            "description": what}


def state() -> dict | None:
    """The containment applied to this process by :func:`contain` (None when it was not called)."""
    return _state


def _inside(path: str | os.PathLike, roots: list[Path]) -> bool:
    try:
        p = Path(os.path.abspath(os.fsdecode(path)))
    except (TypeError, ValueError):
        return False
    return any(p == r or r in p.parents for r in roots)


def _dac_writable(path: str) -> bool:
    """Whether ordinary file permissions allow writing ``path`` (or creating it in its nearest existing
    folder); Landlock does not answer ``access(2)``, so this tells a refused write from a plain
    permission error such as reading a file the user may not read."""
    p = Path(os.path.abspath(path))
    while not os.path.lexists(p) and p != p.parent:
        p = p.parent
    return os.access(p, os.W_OK)


def restrict_self(attr, size: int, rules, file_mask: int | None = None) -> None:
    """Install a Landlock ruleset on this process (irrevocably): ``attr`` (a ``_RulesetAttr`` of
    ``size`` bytes) names the handled rights, ``rules`` are ``(path, rights)`` pairs allowed beneath
    each path (a path missing on this machine is skipped); with ``file_mask``, a path that is not a
    folder gets only ``rights & file_mask`` (Landlock refuses folder rights on a file).  Raises
    :class:`OSError` when the kernel refuses a step."""
    libc = _libc()
    create, add_rule, restrict = _SYSCALLS[platform.machine()]
    if libc.prctl(_PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_NO_NEW_PRIVS) failed")
    rfd = libc.syscall(create, ctypes.byref(attr), ctypes.c_size_t(size), ctypes.c_uint32(0))
    if rfd < 0:
        raise OSError(ctypes.get_errno(), "landlock_create_ruleset failed")
    try:
        for path, rights in rules:
            try:
                fd = os.open(path, os.O_PATH | os.O_CLOEXEC)
            except OSError:
                continue  # a folder that does not exist on this machine (e.g. no /dev/shm)
            try:
                if file_mask is not None and not Path(path).is_dir():
                    rights &= file_mask
                rule = _PathBeneathAttr(rights, fd)
                if libc.syscall(add_rule, ctypes.c_int(rfd), ctypes.c_int(_RULE_PATH_BENEATH), ctypes.byref(rule),
                                ctypes.c_uint32(0)) != 0:
                    raise OSError(ctypes.get_errno(), f"landlock_add_rule failed for {path}")
            finally:
                os.close(fd)
        if libc.syscall(restrict, ctypes.c_int(rfd), ctypes.c_uint32(0)) != 0:
            raise OSError(ctypes.get_errno(), "landlock_restrict_self failed")
    finally:
        os.close(rfd)


def _landlock(writable: list[Path], files: list[Path], network: bool) -> int:
    """``writable``: folders where every write is allowed; ``files``: files (or folders of files) that
    may be opened for writing and truncated, but not created, removed or renamed."""
    abi = landlock_abi()
    fs = _FS_WRITE_ABI1 | (_FS_REFER if abi >= 2 else 0) | (_FS_TRUNCATE if abi >= 3 else 0)
    attr = _RulesetAttr(fs, 0, 0)
    size = 8
    if abi >= 4:
        size = 16
        if not network:
            attr.handled_access_net = _NET_BIND_TCP | _NET_CONNECT_TCP
    if abi >= 6:
        size = 24
        attr.scoped = _SCOPE_SIGNAL | _SCOPE_ABSTRACT_UNIX_SOCKET
    file_rights = _FS_WRITE_FILE | (_FS_TRUNCATE if abi >= 3 else 0)
    restrict_self(attr, size, [(p, fs) for p in writable] + [(p, file_rights) for p in files])
    return abi


_WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_APPEND
_PATH_EVENTS = {"os.remove": (0,), "os.rmdir": (0,), "os.mkdir": (0,), "os.rename": (0, 1), "os.link": (0, 1),
                "os.symlink": (1,), "os.truncate": (0,), "os.chmod": (0,), "os.chown": (0,), "os.utime": (0,),
                "shutil.rmtree": (0,), "shutil.copyfile": (1,), "shutil.move": (0, 1)}


def _audit_guard(roots: list[Path]) -> None:
    """Refuse Python-level writes outside ``roots`` (the fallback; native code is not covered)."""
    def hook(event, args):
        paths = ()
        if event == "open" and len(args) >= 3 and isinstance(args[2], int) and args[2] & _WRITE_FLAGS:
            paths = (args[0],)
        elif event in _PATH_EVENTS:
            paths = tuple(args[i] for i in _PATH_EVENTS[event] if i < len(args))
        for p in paths:
            if isinstance(p, (str, bytes, os.PathLike)) and not _inside(p, roots):
                raise PermissionError(errno.EACCES, f"{WRITE_REFUSED_TEXT} (audit hook)", os.fsdecode(p))
    sys.addaudithook(hook)


def contain(folder: str | os.PathLike) -> dict:
    """Restrict this process (and its future children) to writing beneath ``folder``; irrevocable.

    Also points TMPDIR (and Python's :mod:`tempfile`) into ``folder``.  Returns :func:`describe`'s dict
    for what was actually applied (a Landlock failure falls back to the audit hook and says why).
    """
    global _state
    import tempfile

    folder = Path(folder).resolve()
    tmp = folder / "tmp"
    tmp.mkdir(exist_ok=True)
    for var in ("TMPDIR", "TMP", "TEMP"):
        os.environ[var] = str(tmp)
    tempfile.tempdir = str(tmp)
    writable = [folder, Path("/dev/shm")]
    devices = [Path("/dev/null"), Path("/dev/dri"), Path("/dev/kfd"), *sorted(Path("/dev").glob("nvidia*"))]
    info = describe()
    if info["mechanism"] == "landlock":
        try:
            _landlock(writable, devices, network=not info["network_restricted"])
        except OSError as exc:
            info = {**info, "mechanism": "audit", "enforced": False, "landlock_abi": 0, "network_restricted": False,
                    "description": f"not contained: Landlock failed ({exc}); a Python audit hook refuses "
                                   "Python-level writes only"}
    if info["mechanism"] == "audit":
        _audit_guard([p.resolve() for p in writable + devices if p.exists()])
    _state = {**info, "folder": str(folder)}
    os.environ["ARTUV_BENCH_CONTAINED"] = info["mechanism"]
    return _state


def refused(exc: BaseException) -> tuple[str, str] | None:
    """``(reason, detail)`` when this contained process's exception (or one it was raised from) is the
    sandbox refusing something; otherwise None.

    ``sandbox_write_refused``: a write to a named path outside the allowed folders;
    ``sandbox_refused``: an EACCES/EPERM without a path (a TCP connect or bind, a signal out of the sandbox).
    """
    if not _state or _state["mechanism"] == "off":
        return None
    roots = [Path(_state["folder"]), Path("/dev/shm")]
    seen, other = set(), None
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, OSError) and exc.errno in (errno.EACCES, errno.EPERM, errno.EXDEV):
            names = [os.fsdecode(n) for n in (exc.filename, exc.filename2) if isinstance(n, (str, bytes, os.PathLike))]
            # outside the allowed folders, and the OS alone would have let it be written: the sandbox refused
            outside = [n for n in names if not _inside(n, roots) and _dac_writable(n)]
            if outside:
                return WRITE_REFUSED, f"{WRITE_REFUSED_TEXT}: {outside[0]} [{_state['mechanism']}]"
            if not names and other is None and _state["mechanism"] == "landlock":
                other = ("sandbox_refused", f"not permitted in the sandbox ({_state['mechanism']}: network, signals "
                                            f"out of the sandbox and writes outside the temp folder are refused): "
                                            f"{type(exc).__name__}: {exc}"[:400])
        exc = exc.__cause__ or exc.__context__
    return other


def refused_in_stderr(returncode: int, stderr: str) -> bool:
    """Whether a child process of this contained process most likely failed on a refused write."""
    if not _state or _state["mechanism"] != "landlock" or returncode == 0:
        return False
    s = stderr.lower()
    return any(k in s for k in ("permission denied", "operation not permitted", "eacces", "read-only file system"))
