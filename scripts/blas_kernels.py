"""The OpenBLAS kernels this CPU can run, one name per line, each a different kernel (for CI's
float-sensitive tests: ``OPENBLAS_CORETYPE=<name>``).

numpy's OpenBLAS is built for many CPUs (``DYNAMIC_ARCH``) and picks a kernel at start-up; the
kernel decides the last bits of every float it computes. Forcing a kernel the CPU lacks the
instructions for crashes the process (SkylakeX without AVX-512), and an unknown name falls back
silently, so each candidate whose instruction-set flags the CPU has is started in a subprocess and
kept if the kernel it reports (threadpoolctl) is one not seen yet (OpenBLAS's Zen is its Haswell).
"""

from __future__ import annotations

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
         "print(next(i['architecture'] for i in threadpoolctl.threadpool_info() if i['user_api'] == 'blas'))")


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
        got = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                             env={**os.environ, "OPENBLAS_CORETYPE": name})
        arch = got.stdout.strip()
        if got.returncode == 0 and arch and arch.lower() == name.lower() and arch.lower() not in seen:
            seen.add(arch.lower())
            out.append(name)
    return out


if __name__ == "__main__":
    print("\n".join(kernels()))
