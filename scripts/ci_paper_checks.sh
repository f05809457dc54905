#!/usr/bin/env bash
# The paper's result as a CI gate: simulate both laws on the `rough` rig, report, and check the
# reports with the shipped rules (vslog/data/rules/paper.toml); a re-run of the same seed must be
# identical. Then the k-point claims (vslog/data/rules/points.toml) on kinematic runs of the `pair`
# and `square` targets and a short robosuite run of `square`. Then the field's reference runs (ViSP's
# 191 and 91 iterations, MVTB's example; vslog/data/rules/references.toml, docs/experiments.md) on
# the kinematic backend. Run from the repository with the project environment active (`uv run bash
# scripts/ci_paper_checks.sh`, as .ci/run does).
#
#   VSLOG_CI_OUT       where runs, reports and JUnit files go (default: a new temporary directory)
#   VSLOG_CI_BACKENDS  which backends to run (default: "kinematic robosuite")
#   VSLOG              the vslog command (default: vslog)
#
# Exit status: 0 all checks passed, 1 a check failed, 2 bad input or a run that could not be made.
set -uo pipefail

OUT=${VSLOG_CI_OUT:-$(mktemp -d -t vslog-ci.XXXXXX)}
BACKENDS=${VSLOG_CI_BACKENDS:-kinematic robosuite}
VSLOG=${VSLOG:-vslog}
export RERUN_ANALYTICS=off MUJOCO_GL=${MUJOCO_GL:-egl} PYOPENGL_PLATFORM=${PYOPENGL_PLATFORM:-egl} COLUMNS=${COLUMNS:-160}
mkdir -p "$OUT"
status=0

# Keep the worst exit status (2 over 1 over 0), and go on: one backend's failure should not
# hide the other's result.
note() {
  local rc=$1 what=$2
  if [ "$rc" -ne 0 ]; then
    echo "FAILED: $what (exit $rc)"
    [ "$rc" -gt "$status" ] && status=$rc
  fi
  return 0
}

step() { echo; echo "== $*"; }

for backend in $BACKENDS; do
  case $backend in
    # The full default experiment: 900 iterations take well under a second of simulation.
    kinematic) lengths=() ;;
    # A short run, enough for every claim: 300 positioning iterations (10 time constants) and
    # 60 of the secondary task; images are not logged (the vision still renders every frame).
    robosuite) lengths=(--positioning-steps 300 --secondary-steps 60 --images none) ;;
    *) echo "unknown backend $backend in VSLOG_CI_BACKENDS"; exit 2 ;;
  esac
  dir=$OUT/$backend
  step "$backend: vslog run (both laws, rough)"
  SECONDS=0
  if ! $VSLOG run --backend "$backend" --law both --calibration rough --seed 0 "${lengths[@]}" \
        --out "$dir/runs" --force --no-progress; then
    note 2 "$backend run"
    continue
  fi
  echo "($SECONDS s)"
  step "$backend: vslog report --json"
  $VSLOG report "$dir"/runs/stacked_mono.mcap "$dir"/runs/real_stereo.mcap --json > "$dir/report.json"
  note $? "$backend report"
  step "$backend: vslog check (shipped paper rules)"
  $VSLOG check "$dir/report.json" --junit "$OUT/junit-$backend.xml"
  note $? "$backend check"
  if [ "$backend" = kinematic ]; then
    # Determinism: the same seed gives the same numbers, bit for bit.
    step "$backend: re-run of the same seed, vslog compare --exact"
    if $VSLOG run --backend kinematic --law both --calibration rough --seed 0 --out "$dir/rerun" --force \
         --no-progress > /dev/null; then
      for law in stacked_mono real_stereo; do
        $VSLOG compare "$dir/runs/$law.mcap" "$dir/rerun/$law.mcap" --exact
        note $? "$backend compare $law"
      done
    else
      note 2 "$backend re-run"
    fi
  fi
done

# k points (docs/targets.md): kinematic runs of the pair and the square and a short robosuite run
# of the square, on the rough rig, checked with the shipped k-point rules (vslog/data/rules/points.toml).
points_runs=()
case " $BACKENDS " in *" kinematic "*) points_runs+=("kinematic pair" "kinematic square") ;; esac
case " $BACKENDS " in *" robosuite "*) points_runs+=("robosuite square") ;; esac
for spec in "${points_runs[@]}"; do
  read -r backend target <<< "$spec"
  lengths=()
  [ "$backend" = robosuite ] && lengths=(--positioning-steps 300 --secondary-steps 60 --images none)
  dir=$OUT/$backend-$target
  step "$backend: vslog run --target $target (both laws, rough)"
  if ! $VSLOG run --backend "$backend" --target "$target" --law both --calibration rough --seed 0 "${lengths[@]}" \
        --out "$dir/runs" --force --no-progress > /dev/null; then
    note 2 "$backend $target run"
    continue
  fi
  $VSLOG report "$dir"/runs/stacked_mono.mcap "$dir"/runs/real_stereo.mcap --json > "$dir/report.json"
  note $? "$backend $target report"
  step "$backend $target: vslog check --rules points"
  $VSLOG check "$dir/report.json" --rules points --junit "$OUT/junit-$backend-$target.xml"
  note $? "$backend $target check"
done

# The reference runs (docs/experiments.md): one camera, the kinematic backend (a free-flying rig, as
# ViSP's simulator), checked with the shipped reference rules.
case " $BACKENDS " in
  *" kinematic "*)
    refs=()
    for experiment in visp-4pts visp-4pts-adaptive mvtb-ibvs; do
      step "kinematic: vslog run --experiment $experiment"
      if $VSLOG run --experiment "$experiment" --backend kinematic --out "$OUT/references/$experiment" --force \
           --no-progress > /dev/null; then
        refs+=("$OUT/references/$experiment/ibvs.mcap")
      else
        note 2 "$experiment run"
      fi
    done
    if [ "${#refs[@]}" -gt 0 ]; then
      step "references: vslog check --rules references"
      $VSLOG check "${refs[@]}" --rules references --junit "$OUT/junit-references.xml"
      note $? "references check"
    fi
    ;;
esac

echo
echo "runs, reports and JUnit files in $OUT"
exit $status
