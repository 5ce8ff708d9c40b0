#pragma once
// What the environment says about the launcher that started this process, read by both
// transports (transport.hpp): mpirun and mpiexec (OMPI_COMM_WORLD_*, PMI_*), a PMIx launcher
// (PMIX_RANK), and SLURM's srun (SLURM_STEP_NUM_TASKS, SLURM_PROCID), which starts its tasks
// whether or not MPI will join them into one job.
namespace kessel::dist {

struct Launch {
  bool mpi = false;    // an MPI launcher's variables are present
  long processes = 1;  // processes the launcher started (1 if none, or unknown)
  long index = 0;      // this one's among them
};

Launch launched_as();

}  // namespace kessel::dist
