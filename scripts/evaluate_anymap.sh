#!/usr/bin/env bash
# Regenerates the figures of docs/REPRODUCTION.md §11 and the README's map-independent table:
# models/sfda7_anymap.pt on maps it never trained on, one of each procedural kind (held-out
# seeds: hall 1004, corridors 1002, rooms 1007, aisles 1009) and the example facility of
# docs/FLEET.md at 0.5 m cells, as the policy node plays it and alone, beside the script that
# sees what it sees (and the better-exploring local_adc_scout: scouts.md); evaluation seeds
# 101-104. Two processes, about 35 minutes on this CPU.
#   scripts/evaluate_anymap.sh [MODEL]            (default models/sfda7_anymap.pt)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
model=${1:-models/sfda7_anymap.pt}
out=models/eval/sfda7_anymap
mkdir -p "$out"
common=(--checkpoint "$model" --players default 'network alone' local_adc_greedy
        --scenario paper_biased --scenario three_quadrants --seeds 101 102 103 104)
"$PY" -m sfda_ros.training.compare "${common[@]}" --map procedural/1004 --map procedural/1002 \
  --json "$out/compare_a.json" --out "$out/compare_a.md" &
"$PY" -m sfda_ros.training.compare "${common[@]}" --map procedural/1007 --map procedural/1009 \
  --json "$out/compare_b.json" --out "$out/compare_b.md"
wait
"$PY" -m sfda_ros.training.compare "${common[@]}" --map config/examples/facility.yaml \
  --cell-size 0.5 --json "$out/compare_c.json" --out "$out/compare_c.md"
cat "$out/compare_a.md" "$out/compare_b.md" "$out/compare_c.md" > "$out/compare.md"
rm "$out/compare_a.md" "$out/compare_b.md" "$out/compare_c.md"
# The better explorer with the same information (core.baselines local_adc_scout), same cases.
scouts=(--checkpoint "$model" --players local_adc_scout --scenario paper_biased
        --scenario three_quadrants --seeds 101 102 103 104)
"$PY" -m sfda_ros.training.compare "${scouts[@]}" --map procedural/1004 --map procedural/1002 \
  --json "$out/scouts_a.json" --out "$out/scouts_a.md" &
"$PY" -m sfda_ros.training.compare "${scouts[@]}" --map procedural/1007 --map procedural/1009 \
  --json "$out/scouts_b.json" --out "$out/scouts_b.md"
wait
"$PY" -m sfda_ros.training.compare "${scouts[@]}" --map config/examples/facility.yaml \
  --cell-size 0.5 --json "$out/scouts_c.json" --out "$out/scouts_c.md"
cat "$out/scouts_a.md" "$out/scouts_b.md" "$out/scouts_c.md" > "$out/scouts.md"
rm "$out/scouts_a.md" "$out/scouts_b.md" "$out/scouts_c.md"
"$PY" benchmarks/bench_anymap.py --checkpoint "$model" | tee "$out/bench_anymap.txt"
