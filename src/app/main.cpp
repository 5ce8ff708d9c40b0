// kessel: Bayesian Windkessel calibration engine. Entry point; all work is in kessel_app. Under an
// MPI launcher rank 0 runs the command and the other ranks evaluate its likelihood batches
// (dist/distributed.hpp) until rank 0 ends the job with its exit code.
#include "app/cli.hpp"
#include "dist/distributed.hpp"

int main(int argc, char** argv) {
  const kessel::dist::Job job(argc, argv);
  if (kessel::dist::rank() > 0) return kessel::app::serve_rank();
  const int code = kessel::app::run_cli(argc, argv);
  kessel::dist::end_job(code);
  return code;
}
