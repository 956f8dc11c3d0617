"""Optional ahead-of-time compilation of an NLP solver's functions, cached on disk.

CasADi generates the C code of every function an NLP solver evaluates (``nlp_f``, ``nlp_g``,
``nlp_grad_f``, ``nlp_jac_g``, ``nlp_hess_l``) with ``generate_dependencies``; the file is compiled
into a shared library named by the SHA-256 of its source and the compiler flags, and the solver is
rebuilt on the library (``nlpsol(name, plugin, "lib.so")``). A library already in the cache is
reused, so the compiler runs once per problem configuration and machine — at construction, never in
a solve. Compilation times and the gain per flag: docs/nmpc.md.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca


def compile_nlp(plugin: str, nlp: dict, opts: dict, cache_dir, flags: str = "-O1") -> Path:
    """Path of the cached shared library holding the functions ``plugin`` evaluates for ``nlp``.

    ``opts`` are the solver's options (``expand`` matters: it is applied before code generation).
    The library is compiled only if the cache does not hold it yet. Raises ``RuntimeError`` when no
    C compiler is available.
    """
    compiler = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")
    if compiler is None:
        raise RuntimeError("jit needs a C compiler (gcc or cc on PATH, or $CC)")
    solver = ca.nlpsol("jit_source", plugin, nlp, opts)
    cache = Path(cache_dir)
    cache.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            solver.generate_dependencies("nlp.c")
        finally:
            os.chdir(cwd)
        c_file = Path(tmp, "nlp.c")
        key = hashlib.sha256(c_file.read_bytes() + flags.encode() + ca.__version__.encode()).hexdigest()[:16]
        lib = cache / f"nlp_{plugin}_{key}.so"
        if not lib.exists():
            out = Path(tmp, "nlp.so")
            cmd = [compiler, "-fPIC", "-shared", *flags.split(), str(c_file), "-o", str(out), "-lm"]
            subprocess.run(cmd, check=True, capture_output=True)
            # copy beside the target, then rename: a process loading the cache never sees half a file
            part = lib.with_name(f".{lib.name}.{os.getpid()}.part")
            shutil.copyfile(out, part)
            os.replace(part, lib)
    return lib.resolve()


def compiled_nlpsol(name: str, plugin: str, lib, opts: dict):
    """``casadi.nlpsol`` on a library made by :func:`compile_nlp` (``expand`` dropped)."""
    rest = {k: v for k, v in opts.items() if k != "expand"}
    return ca.nlpsol(name, plugin, str(lib), rest)
