#!/bin/bash
# Checks that failures.md of sightline_campaign lists commands that fly the failed flights
# again: runs a small campaign, then every listed command (with --no-plots --no-replay), and
# compares the summary's "failure REASON at T s" with the listed reason and time.
#
#   campaign_replay_test.sh SIGHTLINE_CAMPAIGN OUT_DIR MIN_FAILURES [campaign options...]
set -euo pipefail

campaign=$1 out=$2 min_failures=$3
shift 3
rm -rf "$out"
mkdir -p "$out"
cd "$out"  # the listed paths are relative to where the campaign ran
"$campaign" "$@" -q -o campaign > campaign.txt

n=0
# Rows of failures.md: | flight | seed | failure | time [s] | `command` |
while IFS='|' read -r _ flight seed reason time cmd _; do
  flight=$(xargs <<< "$flight") seed=$(xargs <<< "$seed") reason=$(xargs <<< "$reason") time=$(xargs <<< "$time")
  cmd=$(sed 's/^ *`//; s/` *$//' <<< "$cmd")
  [[ "$cmd" == *"--seed $seed"* ]] || { echo "FAILED: flight $flight: '$cmd' does not fly seed $seed"; exit 1; }
  n=$((n + 1))
  rc=0
  eval "$cmd --no-plots --no-replay -o replay_$n" > /dev/null || rc=$?
  [ "$rc" -eq 1 ] || { echo "FAILED: '$cmd' exited $rc, not 1 (a failed flight)"; exit 1; }
  want=$(printf 'failure %s at %.2f s' "$reason" "$time")
  if ! grep -q "seed $seed).*$want" "replay_$n/summary.txt"; then
    echo "FAILED: '$cmd' flew: $(cat "replay_$n/summary.txt")"
    echo "        campaign listed: $want"
    exit 1
  fi
  echo "ok: $cmd -> $want"
done < <(grep '^| [0-9]' campaign/failures.md | grep '`')

if [ "$n" -lt "$min_failures" ]; then
  echo "FAILED: $n failed flight(s) listed in $out/campaign/failures.md, expected at least $min_failures"
  exit 1
fi
echo "all $n listed failures flown again with the same reason and time"
