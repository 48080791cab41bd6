#pragma once

/// `ChildProcess`: this executable run again as a child (another `toch` subcommand), owned; and
/// the loopback TCP ports such children serve on.
///
/// The child runs `/proc/self/exe` with the given arguments, in this process's working directory
/// and environment, its standard output and error appended to a log file. The owner waits for it
/// (`Wait`) or stops it (`Stop`); the destructor kills (SIGKILL) and reaps a child still running,
/// so no error path leaves a process behind. Linux only (`/proc/self/exe`).

#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace toch::app {

class ChildProcess {
 public:
  /// Starts `toch ARGS...` (`name` names it in errors, "toch refine"), its output into `log`
  /// (created or truncated). Throws `std::runtime_error` when the log or the process cannot be
  /// created.
  ChildProcess(std::string name, const std::vector<std::string>& args,
               const std::filesystem::path& log);
  ~ChildProcess();
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  /// Waits up to `timeout` for the child to exit. Returns false when it is still running. Throws
  /// `std::runtime_error` naming the child, its exit status (or signal) and the end of its log
  /// when it exited otherwise than with status 0.
  bool Wait(std::chrono::milliseconds timeout);

  /// Whether the child has exited (with status 0; otherwise throws as `Wait`).
  bool Exited() { return Wait(std::chrono::milliseconds(0)); }

  /// Sends SIGTERM and waits up to `timeout` for the exit (checked as `Wait`); throws
  /// `std::runtime_error` when the child is still running then.
  void Stop(std::chrono::milliseconds timeout);

  const std::string& name() const { return name_; }
  /// The child's process id (valid until it has been waited for).
  pid_t pid() const { return pid_; }
  const std::filesystem::path& log() const { return log_; }

 private:
  /// The last lines of the log, for an error message.
  std::string LogTail() const;

  std::string name_;
  std::filesystem::path log_;
  pid_t pid_ = -1;
  std::optional<int> status_;
};

/// Waits until `child` listens on 127.0.0.1:`port` (a `toch refine` binds its output once its
/// models and objects are loaded). Throws when it exits first or is not listening in `timeout`.
void WaitUntilListening(ChildProcess& child, int port, std::chrono::seconds timeout);

/// Whether something accepts TCP connections on 127.0.0.1:`port` now (a child bound it).
bool LoopbackPortAccepts(int port);

/// A TCP port on 127.0.0.1 that was free when asked (the kernel's choice), for a child to bind.
/// Throws `std::runtime_error` when no socket can be bound.
int FreeLoopbackPort();

}  // namespace toch::app
