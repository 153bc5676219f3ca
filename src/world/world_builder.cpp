#include "dplan/world/world_builder.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <map>
#include <set>
#include <sstream>

#include "dplan/core/error.hpp"
#include "dplan/core/progress.hpp"
#include "world/detail/networks.hpp"
#include "world/detail/rng.hpp"
#include "world/detail/subprocess.hpp"
#include "world/detail/task.hpp"

namespace dplan::world {

namespace fs = std::filesystem;

namespace {

bool wants(const std::vector<std::string>& splits, const std::string& s) {
  return splits.empty() || std::find(splits.begin(), splits.end(), s) != splits.end();
}

// What a worker hands back: "key value" lines.
void write_summary(const fs::path& file, const TaskSummary& s) {
  std::ofstream out(file);
  out << "scenarios " << s.scenarios << "\ntraining_samples " << s.training_samples << "\nvehicles "
      << s.vehicles << "\npersons " << s.persons << "\ndropped_windows " << s.dropped_windows
      << "\nsim_s " << s.sim_s << "\ncut_s " << s.cut_s << "\n";
}

void read_summary(const fs::path& file, TaskSummary& s) {
  std::ifstream in(file);
  std::string key;
  double value = 0.0;
  while (in >> key >> value) {
    if (key == "scenarios") s.scenarios = static_cast<std::size_t>(value);
    if (key == "training_samples") s.training_samples = static_cast<std::size_t>(value);
    if (key == "vehicles") s.vehicles = static_cast<std::size_t>(value);
    if (key == "persons") s.persons = static_cast<std::size_t>(value);
    if (key == "dropped_windows") s.dropped_windows = static_cast<std::size_t>(value);
    if (key == "sim_s") s.sim_s = value;
    if (key == "cut_s") s.cut_s = value;
  }
}

// The temporary directory of a build; removed when the build ends unless kept.
struct TempDir {
  fs::path path;
  bool keep = false;
  TempDir() = default;
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  TempDir(TempDir&&) = delete;
  TempDir& operator=(TempDir&&) = delete;
  ~TempDir() {
    if (!keep && !path.empty()) {
      std::error_code ec;
      fs::remove_all(path, ec);
    }
  }
};

// A build killed with SIGKILL cannot remove its work directory; the next build does, when the
// process that wrote its owner.pid is gone (a reused pid keeps it: the safe mistake).
void remove_orphaned_work_dirs(const fs::path& base, const fs::path& own) {
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(base, ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("dplan-world-", 0) != 0 || e.path() == own || !e.is_directory(ec)) continue;
    std::ifstream in(e.path() / "owner.pid");
    long pid = 0;
    if (!(in >> pid) || pid <= 0) continue;
    if (::kill(static_cast<pid_t>(pid), 0) == 0 || errno != ESRCH) continue;
    fs::remove_all(e.path(), ec);
    if (!ec) std::cerr << "world: removed " << e.path().string() << ", left by a killed build\n";
  }
}

struct Worker {
  pid_t pid = -1;
  std::size_t task = 0;
};

// Children still running when the build fails are stopped.
struct WorkerGuard {
  std::vector<Worker>* running;
  explicit WorkerGuard(std::vector<Worker>* workers) : running(workers) {}
  WorkerGuard(const WorkerGuard&) = delete;
  WorkerGuard& operator=(const WorkerGuard&) = delete;
  WorkerGuard(WorkerGuard&&) = delete;
  WorkerGuard& operator=(WorkerGuard&&) = delete;
  ~WorkerGuard() {
    for (const Worker& w : *running) {
      ::kill(w.pid, SIGKILL);
      int status = 0;
      ::waitpid(w.pid, &status, 0);
    }
  }
};

}  // namespace

void BuildOptions::validate() const {
  if (jobs < 1) throw ConfigError("command line", "--jobs", "must be >= 1");
  for (const auto& s : splits) {
    if (s != "train" && s != "val" && s != "test" && s != "bench14")
      throw ConfigError("command line", "--splits",
                        "unknown split '" + s + "' (train, val, test, bench14)");
  }
}

double BuildReport::train_samples_per_cpu_minute() const {
  auto it = training_samples_by_split.find("train");
  if (it == training_samples_by_split.end() || worker_cpu_s <= 0.0) return 0.0;
  double cpu = 0.0;
  for (const auto& t : tasks) {
    if (t.split == "train") cpu += t.cpu_s;
  }
  return cpu > 0.0 ? static_cast<double>(it->second) / (cpu / 60.0) : 0.0;
}

std::string resolve_sumo_home(const std::string& configured) {
  return configured.empty() ? std::string("/usr/share/sumo") : configured;
}

namespace {

// One task per (network, run) of the wanted splits; networks whose files are missing are skipped
// (and reported).
std::vector<detail::TaskSpec> plan_tasks(const WorldPreset& preset, const BuildOptions& options,
                                         const std::string& sumo_home, BuildReport& report) {
  const bool want_test = wants(options.splits, "test") || wants(options.splits, "bench14");
  std::vector<detail::TaskSpec> tasks;
  for (std::size_t i = 0; i < preset.networks.size(); ++i) {
    const NetworkSpec& n = preset.networks[i];
    const bool needed = n.split == "test" ? want_test : wants(options.splits, n.split);
    if (!needed) continue;
    if (!n.generated()) {
      std::string why;
      if (!detail::example_network_path(n, sumo_home, &why)) {
        report.skipped_networks.push_back(n.name + ": " + why);
        if (!options.quiet)
          std::cerr << "dplan world: skipping network " << n.name << ": " << why << "\n";
        continue;
      }
    }
    for (int r = 0; r < preset.runs[i]; ++r) {
      detail::TaskSpec t;
      t.index = static_cast<int>(tasks.size());
      t.network = n;
      t.run = r;
      t.seed = detail::mix_seed(detail::mix_seed(options.seed, detail::hash_name(n.name)),
                                static_cast<std::uint64_t>(r));
      const auto& levels = preset.demand.density_per_lane_km;
      t.density_per_lane_km = levels[static_cast<std::size_t>(r) % levels.size()];
      t.demand = preset.demand;
      t.sim = preset.sim;
      t.cut = preset.cut;
      t.sumo_home = sumo_home;
      tasks.push_back(std::move(t));
    }
  }
  return tasks;
}

// The build's work directory (with the owner's pid, so a later build can tell it orphaned), and
// every task's directory and store in it.
void create_work_dir(TempDir& temp, const BuildOptions& options,
                     std::vector<detail::TaskSpec>& tasks) {
  const fs::path base = options.temp_dir.empty() ? fs::temp_directory_path() : options.temp_dir;
  std::string pattern = (base / "dplan-world-XXXXXX").string();
  std::vector<char> buf(pattern.begin(), pattern.end());
  buf.push_back('\0');
  if (::mkdtemp(buf.data()) == nullptr)
    throw DataError(base.string(), "",
                    std::string("cannot create a work directory: ") + std::strerror(errno));
  temp.path = buf.data();
  std::ofstream(temp.path / "owner.pid") << ::getpid() << '\n';
  remove_orphaned_work_dirs(base, temp.path);
  for (auto& t : tasks) {
    const fs::path dir =
        temp.path / fmt::format("task{:03d}-{}-r{}", t.index, t.network.name, t.run);
    t.dir = dir;
    t.store = dir / "scenarios.db";
  }
}

// Forks the worker process of one task (libsumo runs one simulation per process); it writes its
// summary or its error into the task directory. Returns the child's pid.
pid_t fork_worker(const detail::TaskSpec& t) {
  fs::create_directories(t.dir);
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) throw Error(std::string("world: fork failed: ") + std::strerror(errno));
  if (pid != 0) return pid;
  // A build killed with SIGKILL cannot stop its workers: they die with it instead of
  // simulating on into a temporary directory nobody reads (getppid: it may already be gone).
  ::prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (::getppid() != parent) ::_exit(4);
  // The worker: SUMO's chatter goes to its log; the result or the error to files.
  const int fd = ::open((t.dir / "worker.log").c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd >= 0) {
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    ::close(fd);
  }
  int code = 0;
  try {
    const TaskSummary s = detail::run_task(t);
    write_summary(t.dir / "summary.txt", s);
  } catch (const std::exception& e) {
    std::ofstream(t.dir / "error.txt") << e.what();
    code = 3;
  } catch (...) {
    std::ofstream(t.dir / "error.txt") << "unknown error";
    code = 3;
  }
  std::fflush(nullptr);
  ::_exit(code);
}

// Why a worker failed: its error.txt, else how it ended and the tail of its log.
std::string worker_failure(const detail::TaskSpec& t, int status) {
  std::string why;
  if (std::ifstream in(t.dir / "error.txt"); in) {
    std::ostringstream s;
    s << in.rdbuf();
    why = s.str();
  }
  if (why.empty()) {
    why = WIFSIGNALED(status) ? fmt::format("the worker was killed by signal {} ({})",
                                            WTERMSIG(status), strsignal(WTERMSIG(status)))
                              : fmt::format("the worker exited with code {}", WEXITSTATUS(status));
    const std::string tail = detail::tail_of(t.dir / "worker.log");
    if (!tail.empty()) why += ":\n" + tail;
  }
  return why;
}

// Runs every task in up to options.jobs worker processes; the first failure stops the build.
void run_workers(const std::vector<detail::TaskSpec>& tasks, const BuildOptions& options,
                 const std::string& preset_name, BuildReport& report) {
  report.tasks.resize(tasks.size());
  ProgressLine progress("world " + preset_name, tasks.size());
  progress.set_quiet(options.quiet);
  std::vector<Worker> running;
  WorkerGuard guard{&running};
  std::size_t next = 0;
  std::cout.flush();
  std::cerr.flush();
  std::fflush(nullptr);
  while (next < tasks.size() || !running.empty()) {
    while (next < tasks.size() && static_cast<int>(running.size()) < options.jobs) {
      running.push_back({fork_worker(tasks[next]), next});
      ++next;
    }
    int status = 0;
    struct rusage usage {};
    const pid_t done = ::wait4(-1, &status, 0, &usage);
    if (done < 0) {
      if (errno == EINTR) continue;
      throw Error(std::string("world: wait failed: ") + std::strerror(errno));
    }
    auto it = std::find_if(running.begin(), running.end(),
                           [&](const Worker& w) { return w.pid == done; });
    if (it == running.end()) continue;
    const std::size_t ti = it->task;
    running.erase(it);
    const detail::TaskSpec& t = tasks[ti];
    if (!(WIFEXITED(status) && WEXITSTATUS(status) == 0)) {
      const std::string why = worker_failure(t, status);
      progress.finish();
      throw DataError(t.network.name, "",
                      fmt::format("world task {} (run {}) failed: {}", t.index, t.run, why));
    }
    TaskSummary& s = report.tasks[ti];
    s.network = t.network.name;
    s.split = t.network.split;
    s.run = t.run;
    s.seed = t.seed;
    read_summary(t.dir / "summary.txt", s);
    s.cpu_s = static_cast<double>(usage.ru_utime.tv_sec + usage.ru_stime.tv_sec) +
              1e-6 * static_cast<double>(usage.ru_utime.tv_usec + usage.ru_stime.tv_usec);
    report.worker_cpu_s += s.cpu_s;
    progress.advance(1, fmt::format("{} r{}", t.network.name, t.run));
  }
  progress.finish();
}

std::size_t simulation_samples(const scenario::Scenario& sc) {
  return sc.last_simulation_step() - static_cast<std::size_t>(sc.current_step) + 1;
}

// A test scenario, a candidate for bench14.
struct TestEntry {
  std::size_t task;
  std::string id;
  std::vector<std::string> tags;
};

// Every task's scenarios of the wanted splits into `tx`, in task order and by id within a task;
// returns the test scenarios (bench14's candidates).
std::vector<TestEntry> merge_tasks(const std::vector<detail::TaskSpec>& tasks,
                                   const BuildOptions& options,
                                   scenario::ScenarioStore::Transaction& tx, BuildReport& report) {
  std::vector<TestEntry> test_entries;
  for (std::size_t i = 0; i < tasks.size(); ++i) {
    const auto& t = tasks[i];
    const auto src =
        scenario::ScenarioStore::open(t.store, scenario::ScenarioStore::Mode::kReadOnly);
    auto entries = src.list();
    std::sort(
        entries.begin(), entries.end(),
        [](const scenario::StoreEntry& a, const scenario::StoreEntry& b) { return a.id < b.id; });
    const std::string& split = t.network.split;
    for (const auto& e : entries) {
      const scenario::Scenario sc = src.load(e.id);
      if (split == "test") {
        test_entries.push_back({i, e.id, e.tags});
        for (const auto& tag : e.tags) report.test_by_type[tag] += 1;
      }
      if (!wants(options.splits, split)) continue;
      tx.put(sc, options.replace);
      report.scenarios_by_split[split] += 1;
      report.training_samples_by_split[split] += simulation_samples(sc);
    }
  }
  return test_entries;
}

// The balanced benchmark: per type, equi-sample (nuPlan's num_scenarios_per_type without
// shuffling) over the test scenarios sorted by id; each copy carries that one type.
void add_bench14(std::vector<TestEntry> test_entries, const std::vector<detail::TaskSpec>& tasks,
                 int per_type, bool replace, scenario::ScenarioStore::Transaction& tx,
                 BuildReport& report) {
  std::sort(test_entries.begin(), test_entries.end(),
            [](const TestEntry& a, const TestEntry& b) { return a.id < b.id; });
  std::map<std::size_t, std::vector<std::pair<std::string, std::string>>>
      by_task;  // task -> (id, type)
  for (const char* type : kScenarioTypes) {
    std::vector<const TestEntry*> list;
    for (const auto& e : test_entries) {
      if (std::find(e.tags.begin(), e.tags.end(), type) != e.tags.end()) list.push_back(&e);
    }
    std::vector<const TestEntry*> pick = list;
    if (static_cast<int>(list.size()) > per_type) {
      pick.clear();
      const std::size_t step = list.size() / static_cast<std::size_t>(per_type);
      for (std::size_t k = 0; k < list.size() && static_cast<int>(pick.size()) < per_type;
           k += step)
        pick.push_back(list[k]);
    }
    for (const auto* e : pick) by_task[e->task].push_back({e->id, type});
    if (!pick.empty()) report.bench_by_type[type] = pick.size();
  }
  std::vector<std::pair<std::string, scenario::Scenario>> bench;
  for (const auto& [task, items] : by_task) {
    const auto src =
        scenario::ScenarioStore::open(tasks[task].store, scenario::ScenarioStore::Mode::kReadOnly);
    for (const auto& [id, type] : items) {
      scenario::Scenario sc = src.load(id);
      sc.id = fmt::format("{}-{}", id, type);
      sc.split = "bench14";
      sc.tags = {type};
      bench.emplace_back(sc.id, std::move(sc));
    }
  }
  std::sort(bench.begin(), bench.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  for (const auto& [id, sc] : bench) {
    tx.put(sc, replace);
    report.scenarios_by_split["bench14"] += 1;
    report.training_samples_by_split["bench14"] += simulation_samples(sc);
  }
}

}  // namespace

BuildReport build_world(const WorldPreset& preset, const BuildOptions& options,
                        scenario::ScenarioStore& store) {
  preset.validate();
  options.validate();
  const auto t0 = std::chrono::steady_clock::now();
  BuildReport report;
  report.preset = preset.name;
  report.seed = options.seed;
  report.jobs = options.jobs;
  const std::string sumo_home = resolve_sumo_home(options.sumo_home);

  std::vector<detail::TaskSpec> tasks = plan_tasks(preset, options, sumo_home, report);
  TempDir temp;
  temp.keep = options.keep_temp;
  create_work_dir(temp, options, tasks);
  run_workers(tasks, options, preset.name, report);

  // Merge, in task order, in one transaction.
  const auto m0 = std::chrono::steady_clock::now();
  auto tx = store.begin();
  std::vector<TestEntry> test_entries = merge_tasks(tasks, options, tx, report);
  if (wants(options.splits, "bench14")) {
    add_bench14(std::move(test_entries), tasks, preset.cut.bench_per_type, options.replace, tx,
                report);
  }
  std::string splits;
  for (const auto& s : options.splits) splits += (splits.empty() ? "" : ",") + s;
  std::string counts;
  for (const auto& [s, n] : report.scenarios_by_split) counts += fmt::format(" {} {}", s, n);
  tx.log("world build", fmt::format("preset {}, seed {}, splits {}:{}", preset.name, options.seed,
                                    splits.empty() ? "all" : splits, counts));
  tx.commit();
  report.merge_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - m0).count();
  report.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return report;
}

}  // namespace dplan::world
