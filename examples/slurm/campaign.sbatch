#!/bin/bash
# One Slurm batch script for a sharded sightline_campaign (docs/experiments.md, "On a Slurm
# cluster"): as an array task it flies shard K of N, as the merge job it merges every shard's
# flights.csv into one table. examples/slurm/submit.sh submits both, the merge after the array.
#
#   sbatch --array=1-N campaign.sbatch shard OUT N CAMPAIGN [sightline_campaign options...]
#   sbatch --dependency=afterok:ARRAY_JOB campaign.sbatch merge OUT N CAMPAIGN [same options...]
#
# OUT: shared folder (shard_K/ per task, merged/ at the end); CAMPAIGN: the sightline_campaign
# binary. Each task flies on the CPUs Slurm gives it (--cpus-per-task, -j): do not pass -j.
#SBATCH --job-name=sightline_campaign
#SBATCH --cpus-per-task=1
#SBATCH --output=slurm-%x-%A_%a.out
set -euo pipefail

if [ "$#" -lt 4 ]; then
  echo "campaign.sbatch: usage: campaign.sbatch shard|merge OUT N CAMPAIGN [options...]" >&2
  exit 3
fi
stage=$1 out=$2 shards=$3 campaign=$4
shift 4

case "$stage" in
  shard)
    k=${SLURM_ARRAY_TASK_ID:?campaign.sbatch shard: not an array task (submit with --array=1-$shards)}
    exec "$campaign" "$@" --shard "$k/$shards" -j "${SLURM_CPUS_PER_TASK:-1}" -q -o "$out/shard_$k"
    ;;
  merge)
    files=()
    for k in $(seq 1 "$shards"); do
      if [ ! -f "$out/shard_$k/flights.csv" ]; then
        echo "campaign.sbatch merge: $out/shard_$k/flights.csv is missing (did shard $k/$shards fail?)" >&2
        exit 3
      fi
      files+=("$out/shard_$k/flights.csv")
    done
    exec "$campaign" "$@" --merge "${files[@]}" -q -o "$out/merged"
    ;;
  *)
    echo "campaign.sbatch: stage '$stage': must be shard or merge" >&2
    exit 3
    ;;
esac
