#!/usr/bin/env bash
# The float-sensitive tests (marker `numerics`) under each OpenBLAS kernel this CPU can run with
# 1 and 2 BLAS threads (scripts/blas_kernels.py --matrix), two passes at a time: a pass is mostly
# one thread on small matrices, so two share a two-core machine, and the tests compare floats at
# their methods' precision, never against a clock. Each pass's output is printed whole, in order,
# once all have ended; exit 1 if any pass failed. Run from the repository with the project
# environment active (`uv run bash scripts/ci_numerics.sh`, as .ci/run does).
set -uo pipefail

NUMERICS_LOGS=$(mktemp -d -t vslog-numerics.XXXXXX)
export NUMERICS_LOGS
python scripts/blas_kernels.py --matrix > "$NUMERICS_LOGS/matrix" || exit 2
# each line "KERNEL THREADS" is one pass: $1 and $2 of the inner shell
# shellcheck disable=SC2016
xargs -P 2 -L 1 sh -c 'OPENBLAS_CORETYPE="$1" OPENBLAS_NUM_THREADS="$2" pytest -q -p no:cacheprovider \
  -m "numerics and not slow" </dev/null >"$NUMERICS_LOGS/$1-$2.txt" 2>&1; echo $? >"$NUMERICS_LOGS/$1-$2.rc"' \
  pass < "$NUMERICS_LOGS/matrix"
status=0
while read -r kernel threads; do
  echo "== numerics: OPENBLAS_CORETYPE=$kernel OPENBLAS_NUM_THREADS=$threads"
  cat "$NUMERICS_LOGS/$kernel-$threads.txt"
  [ "$(cat "$NUMERICS_LOGS/$kernel-$threads.rc")" = 0 ] || status=1
done < "$NUMERICS_LOGS/matrix"
exit $status
