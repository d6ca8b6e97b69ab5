#!/usr/bin/env bash
# One sitting of issue 19's side-by-side: dembc and LAMMPS alternated on the reference
# packings of shared/anchors/speed (sphere-steps/s, one line per run).
#
#   benchmarks/speed_sitting.sh            # 10k x 3 and 100k x 2 on 1 thread / rank, then 2
#   REPS10=2 REPS100=1 THREADS="1" DAMPINGS="0" benchmarks/speed_sitting.sh
#
# dembc runs once per damping in DAMPINGS (default "0 0.08"): 0 is LAMMPS' case exactly
# (undamped), 0.08 YADE's (Cundall damping).
# OLD=/path/to/another/checkout adds a dembc line of that code after each of this one's (an
# A/B of two versions in the same sitting; the other checkout needs no install).
# GAP=S idles S seconds before every timed run, LAMMPS' and dembc's alike (default 20; GAP=0 for none): on the
# 2-vCPU guests of 2026-12-24 a multi-threaded run is slower for seconds to tens of seconds
# after the vCPUs were busy (docs/engine.md, "Tenth session").
# PAIRS=1 adds, after each size's one-thread runs, a "pair" line per code: two one-thread
# runs of the same case started together, one rate per process.  They share no data, so
# their sum over a solo run's rate is the most two cores of this host give this work, the
# ceiling of the two-thread (two-rank) scaling (docs/engine.md, "Seventeenth session").
# Needs LAMMPS (apt-get install lammps) for its lines; the dembc lines run without it.
# Report ratios of neighbouring lines only: the machine is shared and absolute figures drift.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
ANCHORS=${ANCHORS:-$ROOT/../shared/anchors/speed}
PY=${PY:-$ROOT/.venv/bin/python}
REPS10=${REPS10:-3}
REPS100=${REPS100:-2}
THREADS=${THREADS:-"1 2"}
DAMPINGS=${DAMPINGS:-"0 0.08"}
GAP=${GAP:-20}
PAIRS=${PAIRS:-0}
export WORK=${WORK:-/tmp/dem_speed_bench}
have_lmp=0; command -v lmp >/dev/null && have_lmp=1
echo "# $(date -u +%FT%TZ) $(git -C "$ROOT" rev-parse --short HEAD) $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2)"
for t in $THREADS; do
  for n in 10000 100000; do
    reps=$REPS10; steps=4000
    [ "$n" = 100000 ] && reps=$REPS100 && steps=400
    for ((k = 0; k < reps; k++)); do
      if [ $have_lmp = 1 ]; then
        sleep "$GAP"
        echo "lammps $n $t $(cd "$ANCHORS" && ./run_bench.sh lammps "$n" "$t" 2>&1 | tail -1 | awk '{print $6}')"
      fi
      for dmp in $DAMPINGS; do
        sleep "$GAP"
        echo "dembc  $n $t $("$PY" "$ROOT/benchmarks/dem_throughput.py" --packing "$ANCHORS/packing_$n.txt" \
              --steps $steps --threads "$t" --damping "$dmp" 2>&1 | tail -1 | cut -d= -f2) damping=$dmp"
        if [ -n "${OLD:-}" ]; then
          sleep "$GAP"
          echo "old    $n $t $(PYTHONPATH="$OLD/src" "$PY" "$ROOT/benchmarks/dem_throughput.py" \
                --packing "$ANCHORS/packing_$n.txt" --steps $steps --threads "$t" --damping "$dmp" \
                2>&1 | tail -1 | cut -d= -f2) damping=$dmp $(git -C "$OLD" rev-parse --short HEAD)"
        fi
      done
    done
    if [ "$PAIRS" = 1 ] && [ "$t" = 1 ]; then
      tmp=$(mktemp -d)
      if [ $have_lmp = 1 ]; then
        sleep "$GAP"
        for s in a b; do
          (cd "$ANCHORS" && WORK=$WORK/pair_$s ./run_bench.sh lammps "$n" 1 2>&1 | tail -1 \
            | awk '{print $6}') > "$tmp/l$s" &
        done
        wait
        echo "lammps-pair $n 1 $(cat "$tmp/la") $(cat "$tmp/lb")"
      fi
      sleep "$GAP"
      for s in a b; do
        "$PY" "$ROOT/benchmarks/dem_throughput.py" --packing "$ANCHORS/packing_$n.txt" \
          --steps $steps --threads 1 --damping 0 2>&1 | tail -1 | cut -d= -f2 > "$tmp/d$s" &
      done
      wait
      echo "dembc-pair  $n 1 $(cat "$tmp/da") $(cat "$tmp/db") damping=0"
      rm -rf "$tmp"
    fi
  done
done
