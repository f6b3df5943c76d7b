#!/usr/bin/env bash
# The link cells published in README.md ("Over an impaired link"): lockstep flights of the
# paper's mission, seed 1, through `quadlift fly` with the simulator's link impairments.
# Usage: bash scripts/link_grid.sh [OUT] ; prints one markdown row per flight.
set -uo pipefail
out=${1:-runs/link-grid}
mkdir -p "$out"
echo "| mass error | one-way delay (ms) | jitter (ms) | loss | status | before (m) | after (m) | slack s |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- |"
for e in 0.5 -0.5; do
  for cell in "0 0 0" "5 0 0" "10 2 0" "25 5 0" "25 5 0.1"; do
    read -r d j l <<<"$cell"
    dir="$out/e${e}-d${d}-j${j}-l${l}"
    quadlift fly --lockstep --quiet --mass-error "$e" --seed 1 --link-delay "$d" --link-jitter "$j" \
      --link-loss "$l" --port-offset 700 --out "$dir" >"$dir.log" 2>&1
    python - "$dir/summary.json" "$e" "$d" "$j" "$l" <<'PY'
import json, sys
s = json.load(open(sys.argv[1])); w = {x["name"]: x["rms_m"]["norm"] for x in s["windows"]}
f = lambda v: "n/a" if v is None else f"{v:.3f}"
st = s["status"] + (f" ({s['reason']})" if s.get("reason") else "")
print(f"| {float(sys.argv[2]):+.0%} | {sys.argv[3]} | {sys.argv[4]} | {float(sys.argv[5]):.0%} | {st} | "
      f"{f(w.get('before'))} | {f(w.get('after'))} | {s.get('sim', {}).get('slack_s', 0):.1f} |")
PY
  done
done
