"""C shared objects built on this machine with the system compiler: the FMU builder's binaries and the
plant's compiled servo loop share one compile step.

    compile_shared(sources, out_so, include_dirs, libraries, defines, cflags, cc) -> the compiler's warnings
    BuildError                                                         no compiler, a missing source, a failed compile
"""
from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path
from typing import Sequence


class BuildError(RuntimeError):
    """A shared object could not be built (bad variable set, compiler error, missing file); the message says which."""


def compile_shared(sources: Sequence[Path], out_so: Path, include_dirs: Sequence[Path] = (),
                   libraries: Sequence[Path] = (), defines: dict[str, str] | None = None,
                   cflags: Sequence[str] = (), cc: str | None = None) -> str:
    """gcc -shared -fPIC -O2 with rpath $ORIGIN; `libraries` are linked by their file (their SONAME is recorded).
    Returns the compiler's warnings (stderr)."""
    cc = cc or os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        raise BuildError(f"C compiler {cc!r} not found (set CC or install gcc)")
    for s in sources:
        if not Path(s).is_file():
            raise BuildError(f"source {str(s)!r} does not exist")
    cmd = [cc, "-shared", "-fPIC", "-O2", "-std=c11", "-Wall", "-Wextra", "-Wno-unused-parameter",
           "-fvisibility=hidden", "-o", str(out_so)]
    cmd += [f"-I{d}" for d in include_dirs]
    cmd += [f"-D{k}={val}" for k, val in (defines or {}).items()]
    cmd += list(cflags)
    cmd += [str(s) for s in sources]
    cmd += [str(Path(lib).resolve()) for lib in libraries]
    cmd += ["-Wl,-rpath,$ORIGIN", "-Wl,--no-undefined", "-Wl,-z,origin", "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"{cc} failed (exit {proc.returncode}):\n{proc.stderr.strip()[-4000:]}")
    return proc.stderr
