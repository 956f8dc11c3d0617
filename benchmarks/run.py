"""`make bench`: every benchmark, timings measured in one run and printed (never asserted)."""

import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_attitude  # noqa: E402
import bench_closed_loop  # noqa: E402
import bench_codegen  # noqa: E402
import bench_horizon  # noqa: E402
import bench_imm  # noqa: E402
import bench_nmpc  # noqa: E402
import bench_sweep  # noqa: E402

if __name__ == "__main__":
    bench_imm.main()
    print()
    # the IPOPT JIT row and the gradient rows compile their functions once into ./jit_cache before timing
    bench_nmpc.main(jit=shutil.which("gcc") is not None or shutil.which("cc") is not None)
    print()
    bench_horizon.main()
    compiler = shutil.which("make") and (shutil.which("gcc") or shutil.which("cc"))
    if compiler:
        print()
        bench_codegen.main()  # builds the generated planners once into ./codegen_cache
    print()
    bench_attitude.main()
    print()
    # the stage table of docs/closed-loop.md (about 10 min); the generated planner needs a compiler
    bench_closed_loop.main(solvers=bench_closed_loop.SOLVERS if compiler else ("ipopt",))
    print()
    bench_sweep.main()
