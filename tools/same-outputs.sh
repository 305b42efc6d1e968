#!/usr/bin/env bash
# Run every shipped scenario with two shoal binaries and compare what they write.
#
#   tools/same-outputs.sh OLD_SHOAL NEW_SHOAL [SCRATCH]
#
# trajectory.csv, tracker.csv, camera frames (PNG, labels) and scenario.toml must be byte-identical; summary.json must be
# identical once the wall-clock fields (wall_time_s, real_time_factor, qp.p50_us, qp.p99_us) and
# the provenance block are removed. Exit status 0 when everything matches.
set -euo pipefail
old=$(readlink -f "$1"); new=$(readlink -f "$2")
scratch=${3:-$(mktemp -d)}
cd "$(dirname "$0")/.."
mkdir -p "$scratch"
strip='del(.. | .wall_time_s?, .real_time_factor?, .p50_us?, .p99_us?, .provenance?)'
status=0
# The swarm family (scenarios/scale/) takes minutes per file: `shoal check scenarios/scale` covers it.
for f in $(find scenarios -name '*.toml' -not -path 'scenarios/scale/*' | sort); do
    name=$(echo "${f%.toml}" | tr '/' '_')
    for side in old new; do
        bin=$old; [ "$side" = new ] && bin=$new
        rm -rf "$scratch/$side/$name"
        "$bin" run "$f" --out "$scratch/$side/$name" --no-plots -q >/dev/null 2>&1 || true
    done
    bad=""
    while IFS= read -r rel; do
        a="$scratch/old/$name/$rel"; b="$scratch/new/$name/$rel"
        if [ ! -f "$b" ]; then bad+=" $rel(missing)"; continue; fi
        case "$rel" in
            *summary.json) cmp -s <(jq -S "$strip" "$a") <(jq -S "$strip" "$b") || bad+=" $rel" ;;
            *) cmp -s "$a" "$b" || bad+=" $rel" ;;
        esac
    done < <(cd "$scratch/old/$name" && find . -name '*.csv' -o -name '*.json' -o -name '*.png' -o -name 'scenario.toml' | sort)
    if [ -z "$bad" ]; then echo "same      $f"; else echo "DIFFERENT $f:$bad"; status=1; fi
done
exit $status
