"""The OpenBLAS kernels this CPU can run, one name per line, each a different kernel (for CI's
float-sensitive tests: ``OPENBLAS_CORETYPE=<name>``).

numpy's OpenBLAS is built for many CPUs (``DYNAMIC_ARCH``) and picks a kernel at start-up; the
kernel decides the last bits of every float it computes. Forcing a kernel the CPU lacks the
instructions for crashes the process (SkylakeX without AVX-512), and an unknown name falls back
silently, so each candidate whose instruction-set flags the CPU has is started in a subprocess and
kept if the kernel it reports (threadpoolctl) is one not seen yet (OpenBLAS's Zen is its Haswell).

    python scripts/blas_kernels.py            # the kernels, one per line
    python scripts/blas_kernels.py --matrix   # "KERNEL THREADS" per line: each kernel with 1 and 2
                                              # threads, but the kernel and thread count a plain
                                              # run already uses (CI has run every test that way)
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys

#: (OPENBLAS_CORETYPE, the /proc/cpuinfo flags it needs), oldest first
X86_64 = (("Nehalem", {"sse4_2"}), ("Sandybridge", {"avx"}), ("Haswell", {"avx2", "fma"}), ("Zen", {"avx2", "fma"}),
          ("SkylakeX", {"avx512f", "avx512bw", "avx512vl", "avx512dq", "avx512cd"}),
          ("Cooperlake", {"avx512f", "avx512bw", "avx512vl", "avx512dq", "avx512cd", "avx512_bf16"}))
AARCH64 = (("ARMV8", set()), ("NEOVERSEN1", {"asimd", "asimddp"}))

PROBE = ("import numpy, threadpoolctl; "
         "print(*next((i['architecture'], i['num_threads']) for i in threadpoolctl.threadpool_info() "
         "if i['user_api'] == 'blas'))")


def _probe(env: dict[str, str]) -> tuple[str, int] | None:
    """The kernel and thread count OpenBLAS picks in a fresh process with ``env`` (None: it crashed)."""
    got = subprocess.run([sys.executable, "-c", PROBE], capture_output=True,
                         text=True, env=env)
    parts = got.stdout.split()
    return (parts[0], int(parts[1])) if got.returncode == 0 and len(parts) == 2 else None


def cpu_flags() -> set[str]:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.split(":")[0].strip() in ("flags", "Features"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def kernels() -> list[str]:
    machine = platform.machine().lower()
    candidates = X86_64 if machine in ("x86_64", "amd64") else AARCH64 if machine in ("aarch64", "arm64") else ()
    flags = cpu_flags()
    out, seen = [], set()
    for name, needs in candidates:
        if not needs <= flags:
            continue
        got = _probe({**os.environ, "OPENBLAS_CORETYPE": name})
        if got is not None and got[0].lower() == name.lower() and got[0].lower() not in seen:
            seen.add(got[0].lower())
            out.append(name)
    return out


def matrix() -> list[tuple[str, int]]:
    """Each kernel with 1 and 2 threads, but the pair a run with neither variable set uses."""
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS")}
    plain = _probe(env)
    return [(k, t) for k in kernels() for t in (1, 2)
            if plain is None or (k.lower(), t) != (plain[0].lower(), plain[1])]


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--matrix", action="store_true", help='"KERNEL THREADS" lines, the plain run\'s pair left out')
    if parser.parse_args().matrix:
        print("\n".join(f"{k} {t}" for k, t in matrix()))
    else:
        print("\n".join(kernels()))
