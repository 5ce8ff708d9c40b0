#!/bin/bash
# kessel pipeline on several nodes (MPI ranks × OpenMP threads), as a SLURM job that survives
# its time limit.
#
#   sbatch --nodes=4 examples/slurm/kessel_pipeline_ranks.sbatch CONFIG.json WORKDIR
#
# One rank per node, one OpenMP thread per allocated core of it: rank 0 runs the sampler and
# writes every file, every rank evaluates likelihood batches. The result does not depend on the
# number of nodes or threads, and a requeued job may get another number of nodes.
#
# SLURM sends SIGUSR1 to this script 10 minutes before the limit (--signal=B:USR1@600); the
# script passes it to the launcher, which passes it to every rank; kessel finishes its current
# tempering stage, writes the checkpoint, and every rank exits with 75; the job then requeues
# itself and the next run resumes. SIGTERM (scancel) is passed on as SIGUSR1 too (kessel treats
# both as a stop; mpirun itself would end the ranks at once on SIGTERM) but does not requeue.
# Exit 75 while the pipeline waits for high-fidelity results (external mode) does not requeue.
#
# KESSEL_LAUNCH picks the launcher: "srun" (default; kessel built against the cluster's MPI) or
# "mpirun" (one rank per node, all of its cores for the rank's threads).
#
#SBATCH --job-name=kessel
#SBATCH --nodes=4
#SBATCH --ntasks-per-node=1
#SBATCH --cpus-per-task=24
#SBATCH --time=02:00:00
#SBATCH --signal=B:USR1@600
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=kessel-%j.log

set -u
config=${1:?usage: sbatch kessel_pipeline_ranks.sbatch CONFIG.json WORKDIR}
workdir=${2:?usage: sbatch kessel_pipeline_ranks.sbatch CONFIG.json WORKDIR}
kessel=${KESSEL:-kessel}
launch=${KESSEL_LAUNCH:-srun}

threads=${SLURM_CPUS_PER_TASK:-$(nproc)}
ranks=${SLURM_NTASKS:-${SLURM_NNODES:-1}}
export OMP_NUM_THREADS=$threads

case "$launch" in
  srun) launcher=(srun --ntasks="$ranks" --cpus-per-task="$threads" --kill-on-bad-exit=1) ;;
  mpirun) launcher=(mpirun -n "$ranks" --map-by "ppr:1:node:PE=$threads" --bind-to core) ;;
  *) echo "KESSEL_LAUNCH must be srun or mpirun, got '$launch'" >&2; exit 2 ;;
esac

time_limit=0
pid=
trap 'time_limit=1; [ -n "$pid" ] && kill -USR1 "$pid" 2>/dev/null' USR1
trap '[ -n "$pid" ] && kill -USR1 "$pid" 2>/dev/null' TERM

echo "kessel: $ranks rank(s) × $threads thread(s) with $launch"
"${launcher[@]}" "$kessel" pipeline "$config" --workdir "$workdir" --threads "$threads" &
pid=$!
status=0
while :; do
  wait "$pid"
  status=$?
  kill -0 "$pid" 2>/dev/null || break
done

# Every rank exits with 75 after a stop, and srun may report the first one's code or that of a
# rank it ended: a time-limit stop is told by the signal, a finished pipeline by its last stage.
if [ "$status" -ne 0 ] && [ ! -e "$workdir/4-smc-optimized/stage.json" ]; then
  if [ -e "$workdir/2-high-fidelity/WAITING" ]; then
    echo "kessel is waiting for high-fidelity results: $(cat "$workdir/2-high-fidelity/WAITING")"
    exit 0
  fi
  if [ "$time_limit" -eq 1 ] && [ "$status" -ne 1 ] && [ "$status" -ne 2 ]; then
    echo "kessel stopped at a stage boundary with a checkpoint; requeueing job ${SLURM_JOB_ID:-?}"
    scontrol requeue "${SLURM_JOB_ID}" || exit 75
    exit 0
  fi
  [ "$status" -eq 75 ] && echo "kessel stopped with a checkpoint (not at the time limit): resubmit to resume"
fi
exit "$status"
