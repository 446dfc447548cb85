#!/usr/bin/env bash
# scripts/runq.sh QUEUEFILE [RUNS_DIR]: the DEM queue of one core: run "TIER SCENE" lines one after another (re-read each time, so the queue can be edited).
# Finished -> QUEUE.done; failed -> QUEUE.failed (skipped; remove the line to retry: runs resume from restart files).
q=$(realpath "$1"); base=${q%.txt}; log=$base.log
touch "$base.done" "$base.failed"
export OMP_WAIT_POLICY=PASSIVE
cd "$(dirname "$0")/.."
runs=${2:-/work/runs}
while true; do
  line=$(grep -v '^#' "$q" | grep -v '^$' | grep -v -x -F -f <(cat "$base.done" "$base.failed") | head -1)
  [ -z "$line" ] && { echo "$(date -Is) queue empty" >> "$log"; break; }
  set -- $line
  echo "$(date -Is) start $line" >> "$log"
  if ${BIDISEG:-bidiseg} regenerate "$2" --tier "$1" --root "$runs" --quiet >> "$log" 2>&1; then
    echo "$(date -Is) done $line" >> "$log"; echo "$line" >> "$base.done"
  else
    echo "$(date -Is) FAILED $line" >> "$log"; echo "$line" >> "$base.failed"
  fi
done
