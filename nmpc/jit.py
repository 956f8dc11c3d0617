"""Optional ahead-of-time compilation of an NLP solver's functions, cached on disk.

CasADi generates the C code of every function an NLP solver evaluates (``nlp_f``, ``nlp_g``,
``nlp_grad_f``, ``nlp_jac_g``, ``nlp_hess_l``) with ``generate_dependencies``; the file is compiled
into a shared library named by the SHA-256 of its source and the compiler flags, and the solver is
rebuilt on the library (``nlpsol(name, plugin, "lib.so")``). A library already in the cache is
reused, so the compiler runs once per problem configuration and machine — at construction, never in
a solve. Compilation times and the gain per flag: docs/nmpc.md. :func:`compile_function` does the same
for one Function (the gradient solvers' costate gradient), and :class:`BufferedFunction` evaluates a
Function without the Python call overhead.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np


def _compiled(generate, stem: str, cache_dir, flags: str) -> Path:
    """The cached library of the C file ``generate(name)`` writes in the current directory (called
    in a temporary one), named ``{stem}_{hash}.so``; compiled only if the cache does not hold it."""
    compiler = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")
    if compiler is None:
        raise RuntimeError("jit needs a C compiler (gcc or cc on PATH, or $CC)")
    cache = Path(cache_dir)
    cache.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            generate("source.c")
        finally:
            os.chdir(cwd)
        c_file = Path(tmp, "source.c")
        key = hashlib.sha256(c_file.read_bytes() + flags.encode() + ca.__version__.encode()).hexdigest()[:16]
        lib = cache / f"{stem}_{key}.so"
        if not lib.exists():
            out = Path(tmp, "source.so")
            cmd = [compiler, "-fPIC", "-shared", *flags.split(), str(c_file), "-o", str(out), "-lm"]
            subprocess.run(cmd, check=True, capture_output=True)
            # copy beside the target, then rename: a process loading the cache never sees half a file
            part = lib.with_name(f".{lib.name}.{os.getpid()}.part")
            shutil.copyfile(out, part)
            os.replace(part, lib)
    return lib.resolve()


def compile_nlp(plugin: str, nlp: dict, opts: dict, cache_dir, flags: str = "-O1") -> Path:
    """Path of the cached shared library holding the functions ``plugin`` evaluates for ``nlp``.

    ``opts`` are the solver's options (``expand`` matters: it is applied before code generation).
    The library is compiled only if the cache does not hold it yet. Raises ``RuntimeError`` when no
    C compiler is available.
    """
    solver = ca.nlpsol("jit_source", plugin, nlp, opts)
    return _compiled(solver.generate_dependencies, f"nlp_{plugin}", cache_dir, flags)


def compiled_nlpsol(name: str, plugin: str, lib, opts: dict):
    """``casadi.nlpsol`` on a library made by :func:`compile_nlp` (``expand`` dropped)."""
    rest = {k: v for k, v in opts.items() if k != "expand"}
    return ca.nlpsol(name, plugin, str(lib), rest)


def compile_function(fn: ca.Function, cache_dir, flags: str = "-O1") -> ca.Function:
    """``fn`` compiled to C (cached like :func:`compile_nlp`) and loaded as a ``casadi.external``."""
    lib = _compiled(fn.generate, f"fn_{fn.name()}", cache_dir, flags)
    return ca.external(fn.name(), str(lib))


class BufferedFunction:
    """Evaluate a dense-vector ``casadi.Function`` through its zero-copy buffer (``Function.buffer``):
    the per-call overhead of a Python call (~0.1 ms) is what dominates small functions evaluated
    thousands of times per solve. ``f(*args)`` returns the outputs as numpy arrays (copies)."""

    def __init__(self, fn: ca.Function):
        self.fn = fn
        self._args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self._res = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        self._buf, self._eval = fn.buffer()
        for i, a in enumerate(self._args):
            self._buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self._res):
            self._buf.set_res(i, memoryview(r))

    def __call__(self, *args):
        for dst, src in zip(self._args, args, strict=True):
            np.copyto(dst, np.ravel(src))
        self._eval()
        return tuple(r.copy() for r in self._res)
