#include "dplan/train/launch.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "dplan/core/error.hpp"

namespace dplan::train {

namespace {

// A port of the loopback nobody listens on now (the kernel's pick for port 0).
int free_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) throw Error(std::string("launch: socket(): ") + std::strerror(errno));
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  socklen_t len = sizeof(addr);
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0 ||
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
    const std::string why = std::strerror(errno);
    ::close(fd);
    throw Error("launch: no free port on the loopback: " + why);
  }
  ::close(fd);
  return ntohs(addr.sin_port);
}

std::vector<pid_t> g_children;  // for the signal handler
std::atomic<int> g_signal{0};

void forward_signal(int sig) {
  g_signal = sig;
  for (pid_t p : g_children)
    if (p > 0) ::kill(p, sig);
}

int exit_code(int status) {
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return 1;
}

}  // namespace

bool in_distributed_environment() {
  const char* w = std::getenv("WORLD_SIZE");
  return w != nullptr && std::atoi(w) > 1;
}

std::vector<std::string> without_option(const std::vector<std::string>& args,
                                        const std::string& name) {
  std::vector<std::string> out;
  for (std::size_t i = 0; i < args.size(); ++i) {
    if (args[i] == name) {
      ++i;  // and its value
      continue;
    }
    if (args[i].rfind(name + "=", 0) == 0) continue;
    out.push_back(args[i]);
  }
  return out;
}

int launch_local_ranks(const LaunchSpec& spec) {
  if (spec.nproc < 1) throw ConfigError("launch", "nproc", "must be >= 1");
  if (in_distributed_environment())
    throw Error(
        "launch: already a rank of a data-parallel group (WORLD_SIZE is set); "
        "start the ranks either with --nproc or with a launcher, not both");
  const int port = spec.master_port > 0 ? spec.master_port : free_port();
  std::vector<std::string> argv_store;
  argv_store.push_back(spec.executable);
  argv_store.insert(argv_store.end(), spec.args.begin(), spec.args.end());
  std::vector<char*> argv;
  argv.reserve(argv_store.size() + 1);
  for (auto& a : argv_store) argv.push_back(a.data());
  argv.push_back(nullptr);

  g_children.assign(static_cast<std::size_t>(spec.nproc), -1);
  g_signal = 0;
  struct sigaction sa {};
  sa.sa_handler = &forward_signal;
  sigemptyset(&sa.sa_mask);
  struct sigaction old_int {
  }, old_term{};
  ::sigaction(SIGINT, &sa, &old_int);
  ::sigaction(SIGTERM, &sa, &old_term);
  auto restore = [&] {
    ::sigaction(SIGINT, &old_int, nullptr);
    ::sigaction(SIGTERM, &old_term, nullptr);
  };

  for (int r = 0; r < spec.nproc; ++r) {
    const pid_t pid = ::fork();
    if (pid < 0) {
      const std::string why = std::strerror(errno);
      forward_signal(SIGTERM);
      for (pid_t p : g_children)
        if (p > 0) ::waitpid(p, nullptr, 0);
      restore();
      throw Error("launch: fork() for rank " + std::to_string(r) + " failed: " + why);
    }
    if (pid == 0) {
      ::setenv("RANK", std::to_string(r).c_str(), 1);
      ::setenv("LOCAL_RANK", std::to_string(r).c_str(), 1);
      ::setenv("WORLD_SIZE", std::to_string(spec.nproc).c_str(), 1);
      ::setenv("LOCAL_WORLD_SIZE", std::to_string(spec.nproc).c_str(), 1);
      ::setenv("MASTER_ADDR", "127.0.0.1", 1);
      ::setenv("MASTER_PORT", std::to_string(port).c_str(), 1);
      if (r > 0 && !spec.all_stdout) {
        const int devnull = ::open("/dev/null", O_WRONLY);
        if (devnull >= 0) ::dup2(devnull, STDOUT_FILENO);
      }
      ::execv(spec.executable.c_str(), argv.data());
      const std::string msg = "dplan: error: launch: exec " + spec.executable + " for rank " +
                              std::to_string(r) + ": " + std::strerror(errno) + "\n";
      (void)!::write(STDERR_FILENO, msg.data(), msg.size());
      ::_exit(127);
    }
    g_children[static_cast<std::size_t>(r)] = pid;
  }

  int first_failure = 0;
  for (int left = spec.nproc; left > 0;) {
    int status = 0;
    const pid_t pid = ::waitpid(-1, &status, 0);
    if (pid < 0) {
      if (errno == EINTR) continue;
      break;
    }
    bool ours = false;
    for (pid_t& p : g_children) {
      if (p == pid) {
        p = -1;
        ours = true;
      }
    }
    if (!ours) continue;
    --left;
    const int rc = exit_code(status);
    if (rc != 0 && first_failure == 0) {
      first_failure = rc;
      for (pid_t p : g_children)
        if (p > 0) ::kill(p, SIGTERM);
    }
  }
  restore();
  if (g_signal != 0 && first_failure == 0) first_failure = 128 + g_signal;
  return first_failure;
}

}  // namespace dplan::train
