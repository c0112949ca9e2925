#!/usr/bin/env bash
# Re-record the committed bags of bags/ with `make demo` (fgddf experiment: the scenario's generated launch)
# (make build first). Each run: hardware scenario, 20 s (200 steps), seed 1.
set -eo pipefail
cd "$(dirname "$0")/.."
source catkin_ws/devel/setup.bash >/dev/null 2>&1
for rule in hs_cf hs_ci; do
  for p in 1.0 0.5; do
    .venv/bin/python -m fgddf_ros.programs.demo --rule "$rule" --success-prob "$p" --seed 1 --duration 20 \
      --bag "bags/hardware_${rule}_p${p}.bag" --out "out/bags_${rule}_p${p}"
  done
done
ls -la bags/*.bag
