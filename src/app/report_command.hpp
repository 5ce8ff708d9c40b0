#pragma once
// `kessel report POSTERIOR.h5 | WORKDIR [--out DIR]`: an HTML report of a posterior file or of a
// pipeline work folder — DIR/report.html and its figures in DIR/report/ (DIR: by default the
// posterior file's folder, or WORKDIR). The page references only those PNG files.
//
// The report is drawn by the Python package kessel_report, run as
//   /usr/bin/python3 -s -B -m kessel_report INPUT --out DIR
// with PYTHONPATH set to the package's folder alone: the installed one
// (<prefix>/share/kessel/python, found from the executable's <prefix>/bin), else the source
// tree's python/. It needs Debian's python3-numpy, python3-h5py and python3-matplotlib. Debian's
// interpreter on purpose, not the `python3` on PATH: a user's interpreter need not have them.
// KESSEL_REPORT_PYTHON names another interpreter (tests use it to stand for a missing one).
// The child is spawned without a shell; its stdout and stderr are kessel's.
#include <string>

namespace kessel::app {

enum class ReportStatus {
  kDone,
  kUnavailable,  // no interpreter, no kessel_report package, or a Python package missing
  kBadInput,     // Python refused the input (its message is on stderr)
  kFailed,       // anything else (a Python traceback is on stderr)
};

struct ReportOutcome {
  ReportStatus status = ReportStatus::kFailed;
  std::string message;  // why not done, when kessel rather than Python knows it; else empty
};

// Writes the report of input (a posterior file or a work folder) into out_dir.
ReportOutcome write_report(const std::string& input, const std::string& out_dir);

// argv[1] == "report". Exit codes: 0 done, 2 bad input or the report's requirements missing,
// 1 the report failed.
int report_command(int argc, char** argv);
std::string report_help();

}  // namespace kessel::app
