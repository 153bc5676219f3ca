#include "world/detail/subprocess.hpp"

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <fstream>

#include "dplan/core/error.hpp"

namespace dplan::world::detail {

namespace fs = std::filesystem;

std::string tail_of(const fs::path& file, int max_lines) {
  std::ifstream in(file);
  if (!in) return "";
  std::deque<std::string> lines;
  std::string line;
  while (std::getline(in, line)) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    lines.push_back(line);
    if (static_cast<int>(lines.size()) > max_lines) lines.pop_front();
  }
  std::string out;
  for (const auto& l : lines) out += (out.empty() ? "" : "\n") + l;
  return out;
}

namespace {

std::string find_executable(const std::string& name, const std::string& sumo_home) {
  if (name.find('/') != std::string::npos) return name;
  std::vector<std::string> dirs;
  if (const char* path = std::getenv("PATH")) {
    std::string p = path;
    std::size_t start = 0;
    while (start <= p.size()) {
      const std::size_t end = p.find(':', start);
      dirs.push_back(p.substr(start, end == std::string::npos ? std::string::npos : end - start));
      if (end == std::string::npos) break;
      start = end + 1;
    }
  }
  dirs.push_back(sumo_home + "/bin");
  dirs.emplace_back("/usr/bin");
  for (const auto& d : dirs) {
    if (d.empty()) continue;
    std::string candidate = d;
    candidate += "/";
    candidate += name;
    if (::access(candidate.c_str(), X_OK) == 0) return candidate;
  }
  return "";
}

}  // namespace

void run_tool(const std::vector<std::string>& argv, const std::string& sumo_home,
              const fs::path& log) {
  const std::string exe = find_executable(argv.at(0), sumo_home);
  if (exe.empty()) {
    throw DataError(
        argv[0], "",
        "SUMO tool not found in PATH or " + sumo_home + "/bin (install Debian's 'sumo' package)");
  }
  std::vector<char*> args;
  args.reserve(argv.size() + 1);
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  const std::string env_home = "SUMO_HOME=" + sumo_home;

  const pid_t pid = ::fork();
  if (pid < 0) throw DataError(argv[0], "", std::string("fork failed: ") + std::strerror(errno));
  if (pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
      ::dup2(fd, 1);
      ::dup2(fd, 2);
      ::close(fd);
    }
    ::putenv(const_cast<char*>(env_home.c_str()));
    ::execv(exe.c_str(), args.data());
    ::_exit(127);
  }
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) throw DataError(argv[0], "", "waitpid failed");
  }
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0) return;
  std::string why = WIFEXITED(status) ? "exited with code " + std::to_string(WEXITSTATUS(status))
                                      : "was killed by signal " + std::to_string(WTERMSIG(status));
  const std::string tail = tail_of(log);
  throw DataError(argv[0], "", why + (tail.empty() ? "" : ":\n" + tail));
}

}  // namespace dplan::world::detail
