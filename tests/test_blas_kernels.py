"""No BLAS on the step path, and golden rollouts keep their digests under other OpenBLAS
kernels and thread counts.

:func:`test_no_blas_on_the_step_path` runs short golden rollouts (reset, scripted
policy, step) under a tracer that records every ``@`` executed in the package's own code,
every ``ndarray.dot`` (a vector's ``np.linalg.norm``), ``np.dot``, ``np.einsum`` and every
``numpy.linalg`` entry point, and fails on any of them: a new ``rot @ v`` on the step path
is caught here in seconds, before the slow sweep below would see its digests move.

OpenBLAS reads ``OPENBLAS_CORETYPE`` and ``OPENBLAS_NUM_THREADS`` once, when numpy loads,
so each setting runs every case of ``tests/test_golden.py`` in a fresh subprocess and
must give the stored ``tests/golden_digests.json`` bit for bit. The kernels tried are
the ones this CPU can run (``/proc/cpuinfo`` flags) other than the one OpenBLAS picks by
itself; each subprocess reports the kernel OpenBLAS really loaded
(``openblas_get_corename``) and the bits of a BLAS product, so the test also checks that
the settings took effect and that BLAS does round differently under them (the equality
is not vacuous). Nothing on the step path calls BLAS or LAPACK
(:mod:`cobot_envs.geometry.linalg`).

Slow (one full golden pass per setting, about a minute each on an idle core).
"""

from __future__ import annotations

import ctypes
import dis
import glob
import json
import os
import platform
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import CodeType, FrameType
from typing import Any

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = Path(__file__).with_name("golden_digests.json")

#: OpenBLAS x86-64 kernels, newest first, and the CPU flags each needs.
KERNELS: tuple[tuple[str, frozenset[str]], ...] = (
    ("SkylakeX", frozenset({"avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl"})),
    ("Haswell", frozenset({"avx2", "fma"})),
    ("Sandybridge", frozenset({"avx"})),
    ("Nehalem", frozenset({"sse4_2"})),
    ("Prescott", frozenset({"pni"})),  # SSE3; OpenBLAS runs its generic kernels for it
)
THREADS = ("1", "2")

RUN = """
import hashlib, json, sys
sys.path.insert(0, {root!r})
import numpy as np
from tests.test_blas_kernels import corename
from tests.test_golden import CASES, digest
rng = np.random.default_rng(0)
w, v = rng.normal(size=(64, 31)), rng.normal(size=(5, 31))
probe = hashlib.sha256((v @ w.T).tobytes() + (w[:3, :3] @ v[0, :3]).tobytes()).hexdigest()
print(json.dumps({{"core": corename(), "probe": probe,
                   "digests": {{name: digest(*CASES[name]) for name in sorted(CASES)}}}}))
"""


#: The short rollouts the tracer watches: each scripted expert and the special configs.
TRACED = ("navigation-scripted", "approach-scripted", "grasp-scripted", "placement-scripted",
          "unload-scripted", "transport-scripted-centralised", "transport-scripted-decentralised",
          "navigation-scripted-noisy-setpoint", "navigation-lag-stuck", "transport-exact",
          "unload-n2-random-noisy", "approach-exact-setpoint")
#: numpy.linalg calls the package may make: input checks whose result is a yes / no
#: (rank and eigenvalue sign of a model being built), and ``norm(..., axis=k)`` (a
#: ``np.add.reduce``, no BLAS; a vector's norm without ``axis`` shows up as ``ndarray.dot``).
ALLOWED = {("cobot_envs/robots/cobot.py", "__post_init__", "matrix_rank"),
           ("cobot_envs/robots/cobot.py", "__post_init__", "svd"),
           ("cobot_envs/robots/cobot.py", "check_inertia", "eigvalsh")}
_MATMUL_OPS = {"BINARY_MATRIX_MULTIPLY", "INPLACE_MATRIX_MULTIPLY"}  # Python 3.10


def _matmul_offsets(code: CodeType, cache: dict[CodeType, frozenset[int]]) -> frozenset[int]:
    """Byte offsets of the ``@`` / ``@=`` instructions of ``code``."""
    if code not in cache:
        cache[code] = frozenset(
            ins.offset for ins in dis.get_instructions(code)
            if ins.opname in _MATMUL_OPS or (ins.opname == "BINARY_OP" and ins.argrepr in ("@", "@=")))
    return cache[code]


@contextmanager
def blas_calls() -> Iterator[list[tuple[str, str, str]]]:
    """Record ``(file, function, call)`` for each BLAS-capable numpy call made from the
    package's code (``cobot_envs``, ``agents``) while the block runs."""
    hits: list[tuple[str, str, str]] = []
    cache: dict[CodeType, frozenset[int]] = {}
    roots = tuple(str(ROOT / pkg) + os.sep for pkg in ("cobot_envs", "agents"))

    def ours(frame: FrameType | None) -> tuple[str, str] | None:
        while frame is not None:
            if frame.f_code.co_filename.startswith(roots):
                return (os.path.relpath(frame.f_code.co_filename, ROOT).replace(os.sep, "/"),
                        frame.f_code.co_name)
            frame = frame.f_back
        return None

    def local(frame: FrameType, event: str, arg: Any) -> Any:
        if event == "opcode" and frame.f_lasti in _matmul_offsets(frame.f_code, cache):
            hits.append((*ours(frame), "@"))  # type: ignore[misc]
        return local

    def tracer(frame: FrameType, event: str, arg: Any) -> Any:
        if frame.f_code.co_filename.startswith(roots):
            frame.f_trace_opcodes = True
            return local
        return None

    def profiler(frame: FrameType, event: str, arg: Any) -> None:
        if event == "c_call" and getattr(arg, "__name__", "") in ("dot", "vdot", "inner", "c_einsum"):
            where = ours(frame)
        elif event == "call" and (frame.f_globals.get("__name__", "").startswith("numpy.linalg")
                                  or frame.f_code.co_name in ("einsum", "tensordot", "dot")
                                  and frame.f_globals.get("__name__", "").startswith("numpy")):
            arg, where = frame.f_code, ours(frame.f_back)
        else:
            return
        name = getattr(arg, "co_name", getattr(arg, "__name__", "?"))
        if where is not None and not name.startswith("_") and name not in ("norm", "isComplexType"):
            hits.append((*where, name))

    real_dot = np.dot

    def dot(*args: Any, **kwargs: Any) -> Any:  # np.dot is not a plain C function in numpy 2
        where = ours(sys._getframe(1))
        if where is not None:
            hits.append((*where, "np.dot"))
        return real_dot(*args, **kwargs)

    np.dot = dot  # type: ignore[assignment]
    sys.settrace(tracer)
    sys.setprofile(profiler)
    try:
        yield hits
    finally:
        sys.settrace(None)
        sys.setprofile(None)
        np.dot = real_dot  # type: ignore[assignment]


def test_the_tracer_sees_blas_calls() -> None:
    from cobot_envs.robots import cobot

    with blas_calls() as hits:
        m = np.eye(3)
        _ = m @ np.ones(3)  # from a test: not the package's code, not recorded
        cobot.check_inertia("probe", m)  # eigvalsh, allowed
        cobot.CobotModel().rotor_power_proxy(np.ones(6))
    assert ("cobot_envs/robots/cobot.py", "check_inertia", "eigvalsh") in hits
    assert all(h in ALLOWED for h in hits), hits
    code = compile("def f(a, b):\n    return np.linalg.norm(a) + float(a @ b) + np.dot(a, b)\n",
                   str(ROOT / "cobot_envs" / "probe.py"), "exec")
    space: dict[str, Any] = {"np": np}
    exec(code, space)  # noqa: S102 - a function that looks like the package's own code
    with blas_calls() as hits:
        space["f"](np.ones(3), np.ones(3))
    assert {h[2] for h in hits} == {"dot", "@", "np.dot"}, hits


@pytest.mark.slow
def test_no_blas_on_the_step_path() -> None:
    from tests.test_golden import CASES, digest

    with blas_calls() as hits:
        for name in TRACED:
            task, driver, config, _ = CASES[name]
            digest(task, driver, config, 15)
    found = sorted(set(hits) - ALLOWED)
    assert not found, f"BLAS / LAPACK calls on the step path (file, function, call): {found}"


def corename() -> str | None:
    """The kernel set numpy's OpenBLAS runs (``openblas_get_corename``), None if unknown."""
    libs = glob.glob(os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs",
                                  "*openblas*"))
    for path in libs:
        lib = ctypes.CDLL(path)
        for sym in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename",
                    "openblas_get_corename64_", "openblas_get_corename"):
            fn = getattr(lib, sym, None)
            if fn is not None:
                fn.restype = ctypes.c_char_p
                return str(fn().decode())
    return None


def cpu_flags() -> set[str]:
    """The CPU's feature flags (``/proc/cpuinfo``; empty where there is none)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return set()
    for line in text.splitlines():
        if line.startswith("flags"):
            return set(line.split(":", 1)[1].split())
    return set()


def run(**env: str) -> dict:
    """The golden digests, kernel name and BLAS probe of one fresh process under ``env``."""
    base = {k: v for k, v in os.environ.items() if not k.startswith("OPENBLAS_")}
    out = subprocess.run([sys.executable, "-c", RUN.format(root=str(ROOT))],
                         env={**base, **env}, check=True, capture_output=True, text=True,
                         cwd=ROOT, timeout=1200)
    return json.loads(out.stdout.strip().splitlines()[-1])


def settings(default_core: str) -> list[dict[str, str]]:
    """Every kernel this CPU runs other than ``default_core`` (thread counts alternating),
    plus the default kernel with the thread count the plain golden test does not use."""
    flags = cpu_flags()
    cores = [name for name, need in KERNELS if need <= flags and name != default_core]
    out = [{"OPENBLAS_NUM_THREADS": "2"}]
    for i, core in enumerate(cores):
        out.append({"OPENBLAS_CORETYPE": core, "OPENBLAS_NUM_THREADS": THREADS[i % 2]})
    return out


@pytest.mark.slow
@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64") or not cpu_flags(),
                    reason="OPENBLAS_CORETYPE names x86-64 kernels; needs /proc/cpuinfo")
def test_golden_digests_hold_under_other_blas_kernels_and_thread_counts() -> None:
    stored = json.loads(GOLDEN.read_text())
    default = run(OPENBLAS_NUM_THREADS="1")
    if default["core"] is None:
        pytest.skip("numpy's BLAS is not an OpenBLAS that reports its kernel")
    assert default["digests"] == stored
    configs = settings(default["core"])
    assert len(configs) >= 3, f"fewer than two other kernels on this CPU: {configs}"
    probes = set()
    for env in configs:
        got = run(**env)
        if "OPENBLAS_CORETYPE" in env:
            assert got["core"] != default["core"], f"OpenBLAS ignored {env}: {got['core']}"
        probes.add(got["probe"])
        changed = sorted(k for k in stored if got["digests"].get(k) != stored[k])
        assert not changed, f"under {env} (kernel {got['core']}) these rollouts changed: {changed}"
    assert len(probes | {default["probe"]}) > 1, "no setting changed BLAS's own rounding"
