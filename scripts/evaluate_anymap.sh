#!/usr/bin/env bash
# Regenerates the figures of docs/REPRODUCTION.md §11 and the README's map-independent table:
# models/sfda7_anymap.pt on maps it never trained on, one of each procedural kind (held-out
# seeds: hall 1004, corridors 1002, rooms 1007, aisles 1009) and the example facility of
# docs/FLEET.md at 0.5 m cells, as the policy node plays it and alone, beside the script that
# sees what it sees (and the better-exploring local_adc_scout: scouts.md, and the scout in a
# team, local_adc_team_scout: team_scouts.md); paper_biased,
# three_quadrants and uninstructed (nobody instructed); evaluation seeds 101-104. Two
# processes, about 50 minutes on this CPU.
#   scripts/evaluate_anymap.sh [MODEL]            (default models/sfda7_anymap.pt)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
model=${1:-models/sfda7_anymap.pt}
out=models/eval/sfda7_anymap
mkdir -p "$out"
# on_every_map NAME PLAYER ...: the players on the five maps, two processes, into
# $out/NAME.md (and NAME_{a,b,c}.json).
on_every_map() {
  local name=$1
  shift
  local common=(--checkpoint "$model" --players "$@" --scenario paper_biased
                --scenario three_quadrants --scenario uninstructed --seeds 101 102 103 104)
  "$PY" -m sfda_ros.training.compare "${common[@]}" --map procedural/1004 \
    --map procedural/1002 --json "$out/${name}_a.json" --out "$out/${name}_a.md" &
  "$PY" -m sfda_ros.training.compare "${common[@]}" --map procedural/1007 \
    --map procedural/1009 --json "$out/${name}_b.json" --out "$out/${name}_b.md"
  wait
  "$PY" -m sfda_ros.training.compare "${common[@]}" --map config/examples/facility.yaml \
    --cell-size 0.5 --json "$out/${name}_c.json" --out "$out/${name}_c.md"
  cat "$out/${name}_a.md" "$out/${name}_b.md" "$out/${name}_c.md" > "$out/${name}.md"
  rm "$out/${name}_a.md" "$out/${name}_b.md" "$out/${name}_c.md"
}
on_every_map compare default 'network alone' local_adc_greedy
# The better explorer with the same information (core.baselines local_adc_scout), same cases.
on_every_map scouts local_adc_scout
# The scout in a team (local_adc_team_scout: it reads its teammates' positions too).
on_every_map team_scouts local_adc_team_scout
"$PY" benchmarks/bench_anymap.py --checkpoint "$model" | tee "$out/bench_anymap.txt"
