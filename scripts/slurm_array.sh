#!/usr/bin/env bash
# One task of a Slurm job array over a `compare --plan` (or any file of `excavator-rl train`
# lines): task N runs line N. Submit from the directory the plan's paths are relative to:
#
#   excavator-rl compare --config td3_independent --seeds 5 --out sweep --plan > plan.txt
#   sbatch --array=1-$(wc -l < plan.txt) scripts/slurm_array.sh plan.txt
#   excavator-rl compare --out sweep --from sweep/*-s*          (when all have finished)
#
# A task stopped part-way (scancel, a time limit, a node lost and the task requeued) left a
# checkpoint in its run directory: run again, it resumes it with `train --resume` and ends
# with the same model, bit for bit, as an uninterrupted run on the same CPU. A finished run
# is left as it is. Adapt the #SBATCH lines to the cluster (partition, time, memory).
#SBATCH --job-name=excavator-rl
#SBATCH --cpus-per-task=1
#SBATCH --mem=4G
#SBATCH --requeue
#SBATCH --signal=TERM@60
#SBATCH --output=slurm-%A_%a.log
set -euo pipefail
plan=${1:?usage: sbatch --array=1-N scripts/slurm_array.sh PLAN}
bin=${EXCAVATOR_RL:-excavator-rl}
task=${SLURM_ARRAY_TASK_ID:?not a Slurm array task (sbatch --array=...)}
line=$(sed -n "${task}p" "$plan")
[ -n "$line" ] || { echo "$plan: no line $task" >&2; exit 2; }
read -r -a args <<< "$line"
[ "${args[0]}" = excavator-rl ] && [ "${args[1]}" = train ] || { echo "$plan:$task: not a train command" >&2; exit 2; }
out=""
for ((i = 2; i < ${#args[@]} - 1; i++)); do
  [ "${args[i]}" = --out ] && out=${args[i + 1]}
done
[ -n "$out" ] || { echo "$plan:$task: no --out" >&2; exit 2; }
if [ -f "$out/final.safetensors" ]; then
  echo "$out: finished already"
  exit 0
fi
# exec: Slurm's SIGTERM reaches train, which checkpoints and exits 130
if [ -f "$out/checkpoint.safetensors" ]; then
  echo "$out: resumed from its checkpoint"
  exec "$bin" train --resume "$out" --quiet --threads "${SLURM_CPUS_PER_TASK:-1}"
fi
exec "$bin" "${args[@]:1}"
