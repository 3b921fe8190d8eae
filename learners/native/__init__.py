"""Replay kernels compiled from C for one approximator shape at a time (``replay.c``).

The numba kernels in ``learners._replay`` take any shape at run time; this path bakes the shape (actions,
grid points per axis) into the machine code, so the dot products over the features unroll and vectorise.
A shape is compiled once with the system C compiler (``cc``, gcc on the lab's machines) and the shared
library is cached like numba caches its kernels: in ``$ERLAB_KERNEL_CACHE`` or ``~/.cache/erlab/kernels``,
named by a hash of the source, the flags, the shape and the machine (CPU model and flags, compiler
version: ``-march=native`` code is for this CPU only), written atomically so concurrent workers may race.

``kernel_for`` returns ``None`` when no compiler is available, the build fails, or ``ERLAB_NATIVE=0``: the
caller then uses the numba kernels, which give the same results to rounding (tests/learners check both).
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import logging
import os
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from learners._replay import PRIORITY_FLOOR
from learners.rbf import theta_stride, vector_padded

if TYPE_CHECKING:
    from learners.replay import PriorityRule, PriorityTrees, ReplayData

log = logging.getLogger(__name__)

SOURCE = Path(__file__).with_name("replay.c")
FLAGS = (
    "-O3",
    "-march=native",
    "-fno-math-errno",
    "-fassociative-math",
    "-fno-signed-zeros",
    "-fno-trapping-math",
    "-shared",
    "-fPIC",
)
MAX_FEATURES = 65_536
"""Larger grids stay on the numba path (the kernel keeps φ on the stack)."""
CACHE_BYTES = 32 << 20
"""A stage caches every stored state's features (erlab_build_cache) when they fit in this much memory:
the pendulum's 60 000 samples take 11.5 MB; the manipulator's dense 625-wide vectors do not qualify."""

_F64 = ctypes.POINTER(ctypes.c_double)
_I64 = ctypes.POINTER(ctypes.c_int64)


_DATA_FIELDS = [
    ("x", _F64),
    ("x_next", _F64),
    ("r", _F64),
    ("u_index", _I64),
    ("u_next_index", _I64),
    ("terminal", ctypes.POINTER(ctypes.c_uint8)),
    ("low", _F64),
    ("spacing", _F64),
    ("kappa", _F64),
    ("alpha", ctypes.c_double),
    ("gamma", ctypes.c_double),
    ("sarsa", ctypes.c_int),
]


def _data_struct(points: tuple[int, ...]) -> type[ctypes.Structure]:
    """replay.c's replay_data for this shape (its table, ND × PMAX × NV·4 doubles, is filled by the kernel)."""
    width = vector_padded(max(points))
    return type(
        "ReplayData",
        (ctypes.Structure,),
        {"_fields_": [*_DATA_FIELDS, ("table", ctypes.c_double * (len(points) * max(points) * width))]},
    )


def _ptr(a: np.ndarray, kind: type) -> object:
    return a.ctypes.data_as(kind)


class NativeReplay:
    """The replay stages for one shape (a ``learners.replay.ReplayKernel``), on θ in
    ``learners.replay.to_layout``."""

    def __init__(self, lib: ctypes.CDLL, points: tuple[int, ...], n_actions: int) -> None:
        self.points = points
        self.theta_shape = (n_actions, int(np.prod(points)) // points[-1], theta_stride(points))
        self._struct = _data_struct(points)
        data = ctypes.POINTER(self._struct)
        self._samples = lib.erlab_replay_samples
        self._samples.restype = ctypes.c_double
        self._samples.argtypes = [_F64, _I64, ctypes.c_int64, data, ctypes.c_void_p, ctypes.c_void_p]
        self._trajectories = lib.erlab_replay_trajectories
        self._trajectories.restype = ctypes.c_double
        self._trajectories.argtypes = [
            _F64,
            _I64,
            ctypes.c_int64,
            _I64,
            _I64,
            data,
            ctypes.c_void_p,
            ctypes.c_void_p,
            ctypes.c_int,
        ]
        self._prioritized = lib.erlab_replay_prioritized
        self._prioritized.restype = ctypes.c_double
        self._prioritized.argtypes = [
            _F64,
            _F64,
            ctypes.c_int64,
            _F64,
            _F64,
            ctypes.c_int64,
            ctypes.c_int64,
            data,
            ctypes.c_void_p,
            ctypes.c_void_p,
            ctypes.c_double,
            ctypes.c_double,
            ctypes.c_double,
            ctypes.c_int,
        ]
        self._priorities = lib.erlab_priorities
        self._priorities.restype = None
        self._priorities.argtypes = [
            _F64,
            ctypes.c_int64,
            data,
            ctypes.c_void_p,
            ctypes.c_void_p,
            ctypes.c_double,
            ctypes.c_double,
            _F64,
        ]
        self._build_cache = lib.erlab_build_cache
        self._build_cache.restype = None
        self._build_cache.argtypes = [ctypes.c_int64, data, ctypes.c_void_p, ctypes.c_void_p]
        lib.erlab_fvec_doubles.restype = ctypes.c_int64
        self.fvec_doubles = int(lib.erlab_fvec_doubles())

    def _check_theta(self, theta: np.ndarray) -> None:
        if theta.dtype != np.float64 or theta.shape != self.theta_shape or not theta.flags.c_contiguous:
            raise ValueError(f"θ must be a C-contiguous float64 array of shape {self.theta_shape}")

    def _pack(self, data: ReplayData) -> tuple[ctypes.Structure, tuple[np.ndarray, ...]]:
        if tuple(int(c) for c in data.counts) != self.points:
            raise ValueError(
                f"grid counts {list(data.counts)} do not match this kernel's {list(self.points)}"
            )
        keep: tuple[np.ndarray, ...] = (
            np.ascontiguousarray(data.x, np.float64),
            np.ascontiguousarray(data.x_next, np.float64),
            np.ascontiguousarray(data.r, np.float64),
            np.ascontiguousarray(data.u_index, np.int64),
            np.ascontiguousarray(data.u_next_index, np.int64),
            np.ascontiguousarray(data.terminal).view(np.uint8),
            np.ascontiguousarray(data.low, np.float64),
            np.ascontiguousarray(data.spacing, np.float64),
            np.ascontiguousarray(data.kappa, np.float64),
        )
        kinds = (_F64, _F64, _F64, _I64, _I64, ctypes.POINTER(ctypes.c_uint8), _F64, _F64, _F64)
        ptrs = [_ptr(a, k) for a, k in zip(keep, kinds, strict=True)]
        return self._struct(*ptrs, float(data.alpha), float(data.gamma), int(bool(data.sarsa))), keep

    def _cache(self, packed: ctypes.Structure, n: int) -> tuple[object, object, tuple[np.ndarray, ...]]:
        """Every stored state's features and successor for this stage, or (None, None) when too large."""
        if n == 0 or n * self.fvec_doubles * 8 > CACHE_BYTES:
            return None, None, ()
        # the feature vectors hold 32-byte vectors: align the buffer to 64 bytes
        raw = np.empty(n * self.fvec_doubles + 8)
        offset = (-raw.ctypes.data % 64) // 8
        cache = raw[offset : offset + n * self.fvec_doubles]
        successor = np.empty(n, np.int64)
        self._build_cache(n, ctypes.byref(packed), cache.ctypes.data, successor.ctypes.data)
        return cache.ctypes.data, successor.ctypes.data, (raw, successor)

    def replay_samples(self, th: np.ndarray, order: np.ndarray, data: ReplayData) -> float:
        self._check_theta(th)
        order = np.ascontiguousarray(order, np.int64)
        packed, _keep = self._pack(data)
        cache, successor, _keep_cache = self._cache(packed, _keep[0].shape[0])
        total = self._samples(
            _ptr(th, _F64), _ptr(order, _I64), order.shape[0], ctypes.byref(packed), cache, successor
        )
        return float(total) / max(order.shape[0], 1)

    def replay_trajectories(
        self, th: np.ndarray, traj_order: np.ndarray, data: ReplayData, *, backward: bool = False
    ) -> float:
        self._check_theta(th)
        traj_order = np.ascontiguousarray(traj_order, np.int64)
        start = np.ascontiguousarray(data.traj_start, np.int64)
        length = np.ascontiguousarray(data.traj_len, np.int64)
        packed, _keep = self._pack(data)
        cache, successor, _keep_cache = self._cache(packed, _keep[0].shape[0])
        total = self._trajectories(
            _ptr(th, _F64),
            _ptr(traj_order, _I64),
            traj_order.shape[0],
            _ptr(start, _I64),
            _ptr(length, _I64),
            ctypes.byref(packed),
            cache,
            successor,
            int(backward),
        )
        updates = int(length[traj_order].sum())
        return float(total) / max(updates, 1)

    def priorities(self, th: np.ndarray, data: ReplayData, exponent: float) -> np.ndarray:
        self._check_theta(th)
        packed, _keep = self._pack(data)
        n = _keep[0].shape[0]
        cache, successor, _keep_cache = self._cache(packed, n)
        out = np.empty(n)
        self._priorities(
            _ptr(th, _F64),
            n,
            ctypes.byref(packed),
            cache,
            successor,
            exponent,
            PRIORITY_FLOOR,
            _ptr(out, _F64),
        )
        return out

    def replay_prioritized(
        self, th: np.ndarray, draws: np.ndarray, trees: PriorityTrees, data: ReplayData, rule: PriorityRule
    ) -> float:
        self._check_theta(th)
        draws = np.ascontiguousarray(draws, np.float64)
        packed, _keep = self._pack(data)
        n = _keep[0].shape[0]
        cache, successor, _keep_cache = self._cache(packed, n)
        total = self._prioritized(
            _ptr(th, _F64),
            _ptr(draws, _F64),
            draws.shape[0],
            _ptr(trees.sums, _F64),
            _ptr(trees.mins, _F64),
            trees.sums.shape[0] // 2,
            n,
            ctypes.byref(packed),
            cache,
            successor,
            rule.exponent,
            rule.correction,
            PRIORITY_FLOOR,
            int(rule.sweep),
        )
        return float(total) / max(draws.shape[0], 1)


def cache_dir() -> Path:
    configured = os.environ.get("ERLAB_KERNEL_CACHE")
    if configured:
        return Path(configured)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "erlab" / "kernels"


@functools.cache
def machine_key(compiler: str) -> str:
    """What ``-march=native`` compiles for: the CPU's model and feature flags, and the compiler's version.
    A cache shared between machines (a home on NFS, a cluster's image) must not hand one CPU's kernel to
    another, which could lack an instruction it uses and crash."""
    model, flags = "", ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            name, _, value = line.partition(":")
            name = name.strip()
            if name == "model name" and not model:
                model = value.strip()
            elif name in ("flags", "Features") and not flags:
                flags = " ".join(sorted(value.split()))
            if model and flags:
                break
    except OSError:
        model = platform.processor()
    try:
        version = subprocess.run(
            [compiler, "--version"], capture_output=True, text=True, timeout=30
        ).stdout.splitlines()[0]
    except (OSError, IndexError, subprocess.TimeoutExpired):
        version = "unknown"
    return "\n".join((platform.machine(), model, flags, version))


def _defines(points: tuple[int, ...], n_actions: int) -> list[str]:
    return [
        f"-DSTRIDE={theta_stride(points)}",
        f"-DNA={n_actions}",
        f"-DND={len(points)}",
        f"-DPOINTS={','.join(str(p) for p in points)}",
        f"-DNF={int(np.prod(points))}",
        f"-DPMAX={max(points)}",
        f"-DPLAST={points[-1]}",
    ]


def _build(points: tuple[int, ...], n_actions: int) -> Path:
    compiler = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise OSError("no C compiler (cc) on PATH")
    defines = _defines(points, n_actions)
    key = hashlib.sha256(
        b"\0".join(
            [
                SOURCE.read_bytes(),
                " ".join((compiler, *FLAGS, *defines)).encode(),
                machine_key(compiler).encode(),
            ]
        )
    ).hexdigest()[:20]
    target = cache_dir() / f"replay-{key}.so"
    if target.is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, suffix=".so.tmp")
    os.close(fd)
    try:
        subprocess.run(
            [compiler, *FLAGS, *defines, "-o", tmp, str(SOURCE), "-lm"],
            check=True,
            capture_output=True,
            text=True,
            timeout=120,
        )
        os.replace(tmp, target)
    except subprocess.CalledProcessError as exc:
        raise OSError(f"{compiler} failed: {exc.stderr.strip()[:500]}") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return target


@functools.cache
def kernel_for(points: tuple[int, ...], n_actions: int) -> NativeReplay | None:
    """The compiled kernels for this shape, or None (numba fallback) — see the module docstring."""
    if os.environ.get("ERLAB_NATIVE", "1") == "0" or int(np.prod(points)) > MAX_FEATURES:
        return None
    try:
        return NativeReplay(ctypes.CDLL(str(_build(points, n_actions))), points, n_actions)
    except (OSError, subprocess.TimeoutExpired) as exc:
        log.warning("native replay kernel unavailable, using numba: %s", exc)
        return None
