#!/bin/bash
# Submits a sharded sightline_campaign to Slurm: a job array of N shards, then the merge job,
# which starts only when every shard succeeded (--dependency=afterok). Prints the two job ids
# ("array JOB" and "merge JOB"); the table ends up in OUT/merged/table.md.
#
#   examples/slurm/submit.sh N OUT [sightline_campaign options...]   e.g.
#   examples/slurm/submit.sh 16 /shared/table1 --table 1 -n 5000
#
# Environment: SIGHTLINE_CAMPAIGN, the sightline_campaign binary (default: the one on PATH);
# SIGHTLINE_SBATCH_OPTIONS, more sbatch options for both jobs (e.g. "--partition=batch -c 4").
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
if [ "$#" -lt 2 ]; then
  echo "submit.sh: usage: submit.sh N OUT [sightline_campaign options...]" >&2
  exit 3
fi
shards=$1 out=$2
shift 2
if ! [[ "$shards" =~ ^[1-9][0-9]*$ ]]; then
  echo "submit.sh: N '$shards': must be a whole number >= 1" >&2
  exit 3
fi
campaign=${SIGHTLINE_CAMPAIGN:-$(command -v sightline_campaign || true)}
if [ -z "$campaign" ] || [ ! -x "$campaign" ]; then
  echo "submit.sh: no sightline_campaign binary (set SIGHTLINE_CAMPAIGN to it; it was '$campaign')" >&2
  exit 3
fi
campaign=$(cd "$(dirname "$campaign")" && pwd)/$(basename "$campaign")  # the jobs may start elsewhere
mkdir -p "$out"
out=$(cd "$out" && pwd)
read -r -a extra <<< "${SIGHTLINE_SBATCH_OPTIONS:-}"

array=$(sbatch --parsable "${extra[@]}" --array="1-$shards" --chdir="$out" "$here/campaign.sbatch" \
  shard "$out" "$shards" "$campaign" "$@")
array=${array%%;*}  # "id;cluster" on a multi-cluster setup
merge=$(sbatch --parsable "${extra[@]}" --dependency="afterok:$array" --kill-on-invalid-dep=yes --chdir="$out" \
  "$here/campaign.sbatch" merge "$out" "$shards" "$campaign" "$@")
merge=${merge%%;*}
echo "array $array"
echo "merge $merge"
