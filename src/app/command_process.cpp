#include "app/command_process.hpp"

#include <fcntl.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <pthread.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstring>
#include <ctime>
#include <initializer_list>
#include <string>
#include <string_view>
#include <vector>

#include "app/signals.hpp"

extern char** environ;

namespace kessel::app {

namespace {

// From here to keeper_main, the code runs in forked copies of a multi-threaded process (the
// keeper and the shell before its exec): async-signal-safe calls only (no allocation, no stdio,
// no locks).

constexpr const char* kNoteStop = "kessel: stop request: SIGTERM sent to the command's process group\n";
constexpr const char* kNoteOutlived =
    "kessel: the command's shell ended, other processes of its group did not: SIGTERM sent to them\n";
constexpr const char* kNoteKill = "kessel: grace period over: SIGKILL sent to the command's process group\n";

// What the two forked processes need, prepared before the fork.
struct Spawn {
  int null_fd = -1, log_fd = -1, report_fd = -1;
  char* const* argv = nullptr;
  char* const* envp = nullptr;  // kessel's environment without its MPI launcher's variables
  pid_t kessel = 0;
  double grace = 0.0;
};

void send(int fd, const void* data, std::size_t size) {
  if (write(fd, data, size) < 0) return;  // a full disk loses a note; a closed pipe: kessel is gone
}

void note(int fd, const char* text) { send(fd, text, std::strlen(text)); }

double now_seconds() {
  timespec t{};
  clock_gettime(CLOCK_MONOTONIC, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

void pause_briefly() {
  const timespec t{0, 10'000'000};  // 10 ms
  nanosleep(&t, nullptr);
}

void reset_signal_dispositions() {
  struct sigaction dfl {};
  dfl.sa_handler = SIG_DFL;
  sigemptyset(&dfl.sa_mask);
  for (int s = 1; s < NSIG; ++s)
    if (s != SIGKILL && s != SIGSTOP) sigaction(s, &dfl, nullptr);  // refused for the C library's own two
}

void close_other_descriptors() {
  if (close_range(3, ~0U, 0) == 0) return;
  for (int fd = 3; fd < 4096; ++fd) close(fd);  // a kernel without close_range
}

// Makes `to` a copy of `from` that stays open across exec (from == to when kessel's own standard
// descriptor was closed and open() reused the number: dup2 would keep the close-on-exec flag).
bool install(int from, int to) {
  if (from == to) return fcntl(to, F_SETFD, 0) == 0;
  return dup2(from, to) == to;
}

// The shell, after the keeper's fork: its own group, the standard descriptors, default signals.
[[noreturn]] void exec_shell(const Spawn& s, pid_t keeper) {
  setpgid(0, 0);
  prctl(PR_SET_PDEATHSIG, SIGTERM);
  if (getppid() != keeper) _exit(127);  // the keeper died before the parent-death signal was set
  if (!install(s.null_fd, 0) || !install(s.log_fd, 1) || !install(s.log_fd, 2)) _exit(127);
  close_other_descriptors();
  reset_signal_dispositions();
  sigset_t none;
  sigemptyset(&none);
  sigprocmask(SIG_SETMASK, &none, nullptr);
  execve("/bin/sh", s.argv, s.envp);
  _exit(127);
}

// The keeper's view of the command.
struct Watch {
  pid_t shell = 0;
  int status = -1;  // the shell's status as an exit code once it has ended (128 + N: signal N)
  double ended_at = -1, term_at = -1, kill_at = -1;
};

// Reaps every ended child: the shell, and the orphans of its group (adopted as subreaper).
void reap(Watch& w) {
  int st = 0;
  for (pid_t r; (r = waitpid(-1, &st, WNOHANG)) > 0;)
    if (r == w.shell) {
      w.status = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
      w.ended_at = now_seconds();
    }
}

bool group_gone(pid_t group) { return kill(-group, 0) != 0 && errno == ESRCH; }

// A stop request to the keeper (signals wait blocked), or kessel gone.
bool stop_asked(pid_t kessel) {
  sigset_t pending;
  sigemptyset(&pending);
  sigpending(&pending);
  for (int s : {SIGTERM, SIGINT, SIGHUP, SIGUSR1})
    if (sigismember(&pending, s) == 1) return true;
  return getppid() != kessel;
}

[[noreturn]] void keep(const Spawn& s, Watch& w) {
  for (;; pause_briefly()) {
    reap(w);
    if (w.status >= 0 && group_gone(w.shell)) _exit(w.status);
    const double t = now_seconds();
    const bool outlived = w.status >= 0 && t - w.ended_at > 0.1;  // not just orphans on their way out
    if (w.term_at < 0 && (outlived || stop_asked(s.kessel))) {
      note(s.log_fd, outlived ? kNoteOutlived : kNoteStop);
      kill(-w.shell, SIGTERM);
      w.term_at = t;
    }
    if (w.term_at >= 0 && w.kill_at < 0 && t - w.term_at >= s.grace) {
      note(s.log_fd, kNoteKill);
      kill(-w.shell, SIGKILL);
      w.kill_at = t;
    }
    if (w.kill_at >= 0 && t - w.kill_at > 2.0) _exit(w.status >= 0 ? w.status : 128 + SIGKILL);
  }
}

// The keeper, after kessel's fork. Its signal mask stays full: signals wait in sigpending.
[[noreturn]] void keeper_main(const Spawn& s) {
  reset_signal_dispositions();  // kessel's handlers are not the keeper's; blocked signals wait
  prctl(PR_SET_PDEATHSIG, SIGTERM);
  if (getppid() != s.kessel) _exit(127);  // kessel died before the parent-death signal was set
  prctl(PR_SET_CHILD_SUBREAPER, 1);
  const pid_t keeper = getpid();
  Watch w;
  w.shell = fork();
  if (w.shell == 0) exec_shell(s, keeper);
  if (w.shell < 0) _exit(127);
  setpgid(w.shell, w.shell);  // also here: the group exists before kessel learns its id
  send(s.report_fd, &w.shell, sizeof w.shell);
  close(s.report_fd);
  keep(s, w);
}

// ---- kessel's side ----

CommandOutcome failed(const std::string& problem, pid_t group = 0) {
  return {CommandOutcome::End::kFailed, 0, group, problem};
}

pid_t read_group(int fd) {
  pid_t group = 0;
  ssize_t n;
  do n = read(fd, &group, sizeof group);
  while (n < 0 && errno == EINTR);
  return n == static_cast<ssize_t>(sizeof group) ? group : 0;
}

// Waits for the keeper; forwards a stop request to it, and kills group and keeper if the keeper
// has not ended them 5 s after the grace period.
CommandOutcome supervise(pid_t keeper, pid_t group, double grace) {
  int stop = 0;
  double forwarded_at = -1;
  for (;;) {
    int st = 0;
    const pid_t r = waitpid(keeper, &st, WNOHANG);
    if (r == keeper) {
      if (stop != 0) return {CommandOutcome::End::kStopped, stop, group, {}};
      if (WIFEXITED(st)) return {CommandOutcome::End::kExited, WEXITSTATUS(st), group, {}};
      return failed("its keeper process ended by signal " + std::to_string(WTERMSIG(st)), group);
    }
    if (r < 0 && errno != EINTR) return failed(std::string("cannot wait for it: ") + std::strerror(errno), group);
    const double t = now_seconds();
    if (forwarded_at < 0 && (stop = stop_requested()) != 0) {
      kill(keeper, SIGTERM);
      forwarded_at = t;
    }
    if (forwarded_at >= 0 && t - forwarded_at > grace + 5.0) {
      if (group > 0) kill(-group, SIGKILL);
      kill(keeper, SIGKILL);
    }
    usleep(20000);
  }
}

// Forks the keeper with every signal blocked, so that no kessel handler runs in the copy.
pid_t fork_keeper(const Spawn& s, int& error) {
  sigset_t all, old;
  sigfillset(&all);
  pthread_sigmask(SIG_SETMASK, &all, &old);
  const pid_t keeper = fork();
  if (keeper == 0) keeper_main(s);
  error = errno;
  pthread_sigmask(SIG_SETMASK, &old, nullptr);
  return keeper;
}

// Opens what the forked processes need; returns "" or what failed.
std::string open_descriptors(Spawn& s, const std::string& log_file, int (&report)[2]) {
  s.null_fd = open("/dev/null", O_RDONLY | O_CLOEXEC);
  if (s.null_fd < 0) return std::string("cannot open /dev/null: ") + std::strerror(errno);
  s.log_fd = open(log_file.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (s.log_fd < 0) return "cannot open " + log_file + ": " + std::strerror(errno);
  if (pipe2(report, O_CLOEXEC) != 0) return std::string("cannot create a pipe: ") + std::strerror(errno);
  s.report_fd = report[1];
  return "";
}

void close_all(std::initializer_list<int> fds) {
  for (int fd : fds)
    if (fd >= 0) close(fd);
}

// The environment without the variables an MPI launcher gave kessel's ranks (OMPI_*, PMIX_*,
// PMI_*): a command that starts its own MPI job (a 3D solver under mpirun) must not join kessel's.
std::vector<char*> command_environment() {
  std::vector<char*> env;
  for (char** e = environ; *e != nullptr; ++e) {
    const std::string_view v(*e);
    if (v.rfind("OMPI_", 0) != 0 && v.rfind("PMIX_", 0) != 0 && v.rfind("PMI_", 0) != 0) env.push_back(*e);
  }
  env.push_back(nullptr);
  return env;
}

}  // namespace

CommandOutcome run_command(const std::string& command, const std::string& log_file, double kill_grace_seconds) {
  std::string shell = "sh", dash_c = "-c", text = command;
  char* const argv[] = {shell.data(), dash_c.data(), text.data(), nullptr};
  const std::vector<char*> env = command_environment();
  Spawn s;
  s.argv = argv;
  s.envp = env.data();
  s.kessel = getpid();
  s.grace = kill_grace_seconds;
  int report[2] = {-1, -1};
  const std::string problem = open_descriptors(s, log_file, report);
  int error = 0;
  const pid_t keeper = problem.empty() ? fork_keeper(s, error) : -1;
  close_all({s.null_fd, s.log_fd, report[1]});
  const pid_t group = keeper > 0 ? read_group(report[0]) : 0;
  close_all({report[0]});
  if (!problem.empty()) return failed("it could not be started: " + problem);
  if (keeper < 0) return failed(std::string("it could not be started: fork: ") + std::strerror(error));
  return supervise(keeper, group, kill_grace_seconds);
}

}  // namespace kessel::app
