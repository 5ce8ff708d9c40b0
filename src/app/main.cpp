// kessel: Bayesian Windkessel calibration engine. Entry point; all work is in kessel_app.
#include "app/cli.hpp"

int main(int argc, char** argv) { return kessel::app::run_cli(argc, argv); }
