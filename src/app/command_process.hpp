#pragma once
// Runs the pipeline's high-fidelity command as `/bin/sh -c COMMAND` so that it cannot outlive
// kessel or be half-trusted:
//   kessel ── keeper ── /bin/sh -c COMMAND ── the command's own children
//             (a fork of kessel; parent-death signal SIGTERM; child subreaper)
// The shell runs in a process group of its own (its pgid is its pid), with /dev/null as stdin,
// stdout and stderr appended to the log file, no other file descriptor, every signal at its
// default action and an empty signal mask. The keeper waits for the shell and adopts the
// group's orphans. It sends the group SIGTERM, then SIGKILL after the grace period if any of
// it is still there, when
//   - kessel forwards a stop request (SIGTERM, SIGUSR1, SIGINT: app/signals.hpp),
//   - the keeper itself gets SIGTERM, SIGINT, SIGHUP or SIGUSR1, or kessel dies, by any signal
//     including SIGKILL (the parent-death signal, and a check of getppid()),
//   - the shell has ended and other members of its group are still running.
// The keeper ends when the group is gone (at the latest 2 s after the SIGKILL). Processes that
// leave the group (setsid, setpgid: daemons) are not followed. If the keeper itself is killed,
// the shell gets SIGTERM (its own parent-death signal) and its children are not followed.
// The keeper's notes (which signal went to the group, and why) are appended to the log file.
#include <sys/types.h>

#include <string>

namespace kessel::app {

struct CommandOutcome {
  enum class End {
    kExited,   // value: the shell's exit status (128 + N if signal N ended it)
    kStopped,  // a stop request ended it; value: the signal that asked for the stop
    kFailed,   // it could not be started or waited for: see problem
  };
  End end = End::kFailed;
  int value = 0;
  pid_t group = 0;      // the command's process group (0 if it never started)
  std::string problem;  // kFailed: what went wrong
};

// Runs the command and waits for it (and for the whole of its group). kill_grace_seconds: the
// time between SIGTERM and SIGKILL. Call it from the main thread: the keeper's parent-death
// signal fires when the thread that forked it ends.
CommandOutcome run_command(const std::string& command, const std::string& log_file, double kill_grace_seconds);

}  // namespace kessel::app
