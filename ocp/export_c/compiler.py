"""The C compiler driver: ``$CC`` (default ``gcc``) as an argument list, run with its output
captured; a missing or failing compiler raises :class:`CompilerError`, which names the compiler
and shows its message."""
from __future__ import annotations

import os
import shlex
import subprocess
import time
from pathlib import Path


class CompilerError(RuntimeError):
    """The C compiler is missing or failed; the message names it and shows its output."""

    def __init__(self, msg: str, compiler: str, output: str = "", returncode: int | None = None):
        super().__init__(msg)
        self.compiler = compiler
        self.output = output
        self.returncode = returncode


def compiler_command() -> list[str]:
    """The C compiler as an argument list: ``$CC`` split like a shell would, default ``gcc``."""
    cc = os.environ.get("CC", "").strip() or "gcc"
    return shlex.split(cc)


def _tail(text: str, lines: int = 25, chars: int = 3000) -> str:
    out = "\n".join(text.strip().splitlines()[-lines:])
    return out[-chars:]


def run_compiler(args: list[str], what: str, cwd: str | Path | None = None) -> float:
    """Run ``$CC args...``; return the wall time [s] or raise :class:`CompilerError`."""
    cmd = compiler_command()
    cc = " ".join(cmd)
    src = "$CC" if os.environ.get("CC", "").strip() else "default; set CC to choose another"
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd + list(args), cwd=cwd, capture_output=True, text=True)
    except FileNotFoundError:
        raise CompilerError(f"C compiler {cc!r} ({src}) not found: cannot compile {what}", cc) from None
    except OSError as exc:
        raise CompilerError(f"C compiler {cc!r} ({src}) could not be run to compile {what}: {exc}", cc) from None
    if proc.returncode != 0:
        msg = _tail(proc.stderr + ("\n" + proc.stdout if proc.stdout.strip() else "")) or "(no output)"
        raise CompilerError(
            f"C compiler {cc!r} ({src}) failed with exit status {proc.returncode} compiling {what}:\n{msg}",
            cc, msg, proc.returncode)
    return time.perf_counter() - t0


def install_shared(source: str, c_name: str, lib: Path, flags: tuple[str, ...] = ("-O2",)) -> None:
    """Compile the C text ``source`` (written as ``c_name``) into the shared library ``lib``
    through a temporary folder beside it, renamed into place: parallel processes never load a
    half-written library."""
    import os
    import tempfile

    lib.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="winglap-build-", dir=lib.parent) as tmp:
        c_file = Path(tmp, c_name)
        c_file.write_text(source)
        out = Path(tmp, lib.name)
        compile_shared([c_file], out, flags=flags)
        os.replace(out, lib)


def compile_shared(sources: list[str | Path], lib: str | Path, flags: tuple[str, ...] = ("-O2",)) -> float:
    """``$CC -O2 -shared -fPIC -o lib sources -lm``; returns the compile wall time [s]."""
    args = [*flags, "-shared", "-fPIC", "-o", str(lib), *map(str, sources), "-lm"]
    return run_compiler(args, ", ".join(Path(s).name for s in sources))
