#!/bin/bash
# The cost of a gain search on the local process pool against a localhost Dask cluster of 2
# one-thread workers (docs/experiments.md Part F): the same small pi2_np study (seed 0, the first
# 8 episodes, 4 samples, 1 iteration; the paper's linear map copied in so that no training is
# timed) run once per argument, back to back, on a quiet machine. Prints the wall time of each.
#
#   experiments/dask_cost.sh RUN PAPER_MODEL_DIR OUT local dask local dask_noprofile dask_noprofile local
#
# RUN: a scaling study's directory (runs/scaling); PAPER_MODEL_DIR: a finished study's
# linear/paper (e.g. runs/np6_quick_linear_s0/linear/paper); OUT: where the studies go.
# local: --workers 2; dask: distributed's defaults; dask_noprofile: the workers' profiler off.
set -u
run=$1; paper=$2; out=$3; shift 3
args="--run $run --episodes 8 --iterations 1 --samples 4 --force-integral --static-map --archs linear --seed 0"
port=8798
mkdir -p "$out"
for i in $(seq 1 $#); do
    which=${!i}; dir=$out/$i-$which
    rm -rf "$dir"; mkdir -p "$dir/linear"; cp -r "$paper" "$dir/linear/"
    extra=""
    if [ "$which" != local ]; then
        [ "$which" = dask_noprofile ] && export DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False
        dask scheduler --host 127.0.0.1 --port $port --no-dashboard --no-show > "$dir.dask.log" 2>&1 &
        sleep 5
        dask worker tcp://127.0.0.1:$port --nworkers 2 --nthreads 1 --no-dashboard >> "$dir.dask.log" 2>&1 &
        sleep 20; extra="--scheduler tcp://127.0.0.1:$port"
    fi
    t0=$(date +%s.%N)
    drake-polish gain-search $args --out "$dir" --workers 2 $extra > "$dir.log" 2>&1
    rc=$?; t1=$(date +%s.%N)
    if [ "$which" != local ]; then
        pkill -f "dask worker tcp://127.0.0.1:$port"; pkill -f "dask scheduler --host 127.0.0.1 --port $port"; sleep 3
        unset DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED
    fi
    echo "$which exit $rc wall $(echo "$t1 - $t0" | bc) s"
done
