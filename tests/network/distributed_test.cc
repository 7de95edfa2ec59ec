// Data-parallel training (network/distributed.h, network/process_group.h,
// keylift train --nproc): the environment contract, equivalence with one
// process on the same global batch, and a dead rank ending the job.
// The ranks are real `keylift train` processes (KEYLIFT_BINARY), because
// torch's global RNG and thread pool make in-process ranks meaningless.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "cad_models/template_library.h"
#include "network/config.h"
#include "network/distributed.h"
#include "network/model_file.h"

extern char** environ;

namespace keylift::network {
namespace {

namespace fs = std::filesystem;

TEST(DistributedOptionsTest, ReadsTheTorchrunVariables) {
  const DistributedOptions alone = DistributedOptionsFromEnvironment(std::map<std::string, std::string>{});
  EXPECT_FALSE(alone.enabled());
  EXPECT_EQ(alone.world_size, 1);
  const DistributedOptions o = DistributedOptionsFromEnvironment(
      {{"RANK", "3"}, {"WORLD_SIZE", "4"}, {"LOCAL_RANK", "1"}, {"MASTER_ADDR", "node7"}, {"MASTER_PORT", "29500"},
       {"KEYLIFT_DIST_TIMEOUT_S", "30"}});
  EXPECT_TRUE(o.enabled());
  EXPECT_EQ(o.rank, 3);
  EXPECT_EQ(o.world_size, 4);
  EXPECT_EQ(o.local_rank, 1);
  EXPECT_EQ(o.master_addr, "node7");
  EXPECT_EQ(o.master_port, 29500);
  EXPECT_DOUBLE_EQ(o.timeout_s, 30.0);
  const DistributedOptions file =
      DistributedOptionsFromEnvironment({{"RANK", "1"}, {"WORLD_SIZE", "2"}, {"KEYLIFT_DIST_FILE", "/tmp/x"}});
  EXPECT_EQ(file.store_file, "/tmp/x");
  EXPECT_EQ(file.local_rank, 1);  // defaults to RANK
  // srun: SLURM's names when torchrun's are absent; torchrun's win.
  const DistributedOptions slurm = DistributedOptionsFromEnvironment(
      {{"SLURM_NTASKS", "8"}, {"SLURM_PROCID", "5"}, {"SLURM_LOCALID", "1"}, {"MASTER_ADDR", "n1"}, {"MASTER_PORT", "29400"}});
  EXPECT_EQ(slurm.world_size, 8);
  EXPECT_EQ(slurm.rank, 5);
  EXPECT_EQ(slurm.local_rank, 1);
  const DistributedOptions both = DistributedOptionsFromEnvironment(
      {{"SLURM_NTASKS", "8"}, {"SLURM_PROCID", "5"}, {"WORLD_SIZE", "2"}, {"RANK", "1"}, {"KEYLIFT_DIST_FILE", "/tmp/x"}});
  EXPECT_EQ(both.world_size, 2);
  EXPECT_EQ(both.rank, 1);
}

TEST(DistributedOptionsTest, BadVariablesAreNamed) {
  auto message = [](const std::map<std::string, std::string>& env) -> std::string {
    try {
      DistributedOptionsFromEnvironment(env);
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "(no error)";
  };
  EXPECT_NE(message({{"RANK", "abc"}, {"WORLD_SIZE", "2"}}).find("RANK=abc"), std::string::npos);
  EXPECT_NE(message({{"RANK", "2"}, {"WORLD_SIZE", "2"}, {"KEYLIFT_DIST_FILE", "/tmp/x"}}).find("RANK=2"),
            std::string::npos);
  EXPECT_NE(message({{"RANK", "0"}, {"WORLD_SIZE", "2"}}).find("MASTER_ADDR"), std::string::npos);
  EXPECT_NE(message({{"RANK", "0"}, {"WORLD_SIZE", "2"}, {"MASTER_ADDR", "h"}, {"MASTER_PORT", "70000"}})
                .find("MASTER_PORT=70000"),
            std::string::npos);
  EXPECT_NE(message({{"KEYLIFT_DIST_TIMEOUT_S", "-1"}}).find("KEYLIFT_DIST_TIMEOUT_S"), std::string::npos);
  EXPECT_NE(message({{"WORLD_SIZE", "0"}}).find("WORLD_SIZE=0"), std::string::npos);
}

class Scratch {
 public:
  explicit Scratch(const std::string& name)
      : path_(fs::temp_directory_path() / ("keylift_dist_" + std::to_string(::getpid()) + "_" + name)) {
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~Scratch() { fs::remove_all(path_); }
  std::string operator/(const std::string& name) const { return (path_ / name).string(); }

 private:
  fs::path path_;
};

// A tiny network; iterations of one image per micro-batch, all losses on.
std::string WriteConfig(const std::string& path, int micro_batches, int iterations, int log_every,
                        int checkpoint_every = 100000) {
  NetworkConfig c;
  c.input_width = 256;
  c.input_height = 96;
  c.backbone.width = 0.25;
  c.backbone.fpn_channels = 32;
  c.rpn.pre_nms_topk_train = 300;
  c.rpn.post_nms_topk_train = 100;
  c.rpn.batch_size_per_image = 128;
  c.roi.batch_size_per_image = 64;
  c.roi.keypoint_channels = 32;
  c.roi.keypoint_convs = 2;
  c.roi.keypoint_fc = 256;
  c.roi.dims_channels = 32;
  c.roi.dims_fc = 128;
  c.roi.box_fc = 128;
  c.train.images_per_batch = 1;
  c.train.micro_batches = micro_batches;
  c.train.learning_rate = 1e-3;
  c.train.weight_decay = 0.0;
  c.train.log_every = log_every;
  c.train.checkpoint_every = checkpoint_every;
  c.train.stages = {{"all", iterations, {"rpn", "box", "keypoint", "orientation", "dims", "consistency"}}};
  std::ofstream(path) << ConfigToJson(c);
  return path;
}

// Starts KEYLIFT_BINARY with `args`, `env` added to this process's
// environment, stdout discarded and stderr to `stderr_path`.
pid_t Start(const std::vector<std::string>& args, const std::map<std::string, std::string>& env,
            const std::string& stderr_path) {
  std::vector<std::string> argv_text = {KEYLIFT_BINARY};
  argv_text.insert(argv_text.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& a : argv_text) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::vector<std::string> env_text;
  for (char** e = environ; *e != nullptr; ++e) {
    const std::string entry = *e;
    const std::string name = entry.substr(0, entry.find('='));
    if (!env.count(name) && name != "WORLD_SIZE" && name != "RANK") env_text.push_back(entry);
  }
  for (const auto& [name, value] : env) env_text.push_back(name + "=" + value);
  env_text.push_back("OMP_WAIT_POLICY=PASSIVE");
  std::vector<char*> envp;
  for (std::string& e : env_text) envp.push_back(e.data());
  envp.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 2, stderr_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  pid_t pid = -1;
  const int error = posix_spawn(&pid, argv[0], &actions, nullptr, argv.data(), envp.data());
  posix_spawn_file_actions_destroy(&actions);
  EXPECT_EQ(error, 0) << "cannot start " << KEYLIFT_BINARY;
  return pid;
}

// The exit status, or -1 (and the process killed) after `seconds`.
int WaitFor(pid_t pid, double seconds) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(static_cast<int>(seconds * 1000));
  int status = 0;
  while (std::chrono::steady_clock::now() < deadline) {
    if (::waitpid(pid, &status, WNOHANG) == pid) return status;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ::kill(pid, SIGKILL);
  ::waitpid(pid, &status, 0);
  return -1;
}

std::string ReadText(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

bool WaitForText(const std::string& path, const std::string& text, double seconds) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(static_cast<int>(seconds * 1000));
  while (std::chrono::steady_clock::now() < deadline) {
    if (ReadText(path).find(text) != std::string::npos) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return false;
}

// A TCP port that was free a moment ago (the kernel's pick for port 0).
int FreePort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  address.sin_port = 0;
  socklen_t length = sizeof(address);
  EXPECT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)), 0);
  EXPECT_EQ(::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length), 0);
  ::close(fd);
  return ntohs(address.sin_port);
}

std::vector<torch::Tensor> Parameters(const std::string& model) {
  return LoadModelFile(model).net->parameters();
}

// The largest |a − b| over all parameters.
double MaxDifference(const std::vector<torch::Tensor>& a, const std::vector<torch::Tensor>& b) {
  EXPECT_EQ(a.size(), b.size());
  double worst = 0.0;
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i) {
    worst = std::max(worst, (a[i] - b[i]).abs().max().item<double>());
  }
  return worst;
}

TEST(DistributedTrainingTest, TwoProcessesTakeTheStepsOfOneProcessWithTheWholeBatch) {
  const Scratch dir("equal");
  const std::vector<std::string> common = {"--threads", "1", "--synth", "16", "--quiet"};
  auto run = [&](const std::vector<std::string>& extra, const std::string& name) {
    std::vector<std::string> args = {"train", "--out", dir / name};
    args.insert(args.end(), common.begin(), common.end());
    args.insert(args.end(), extra.begin(), extra.end());
    const pid_t pid = Start(args, {}, dir / (name + ".err"));
    const int status = WaitFor(pid, 240);
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << name << ": " << ReadText(dir / (name + ".err"));
  };
  const std::string one = WriteConfig(dir / "one.json", 1, 3, 1);
  const std::string two = WriteConfig(dir / "two.json", 2, 3, 1);
  run({"--config", one, "--nproc", "2"}, "ranks");         // 2 processes x 1 micro-batch
  run({"--config", two}, "accumulated");                   // 1 process x 2 micro-batches
  run({"--config", one}, "half");                          // 1 process x 1: half the batch
  const auto ranks = Parameters(dir / "ranks/model.pt");
  const auto accumulated = Parameters(dir / "accumulated/model.pt");
  const auto half = Parameters(dir / "half/model.pt");
  // Equal to float rounding; a step with a different batch moves weights by
  // about the learning rate (Adam), 1e-3 per step.
  const double same = MaxDifference(ranks, accumulated), other = MaxDifference(ranks, half);
  std::cout << "max |parameter difference|: 2 ranks vs 2 micro-batches " << same << ", vs half the batch " << other
            << "\n";
  EXPECT_LT(same, 1e-6);
  EXPECT_GT(other, 1e-4);
  // Only rank 0 wrote the log: one row per iteration, not two.
  const std::string log = ReadText(dir / "ranks/log.csv");
  EXPECT_EQ(std::count(log.begin(), log.end(), '\n'), 4) << log;
  EXPECT_EQ(ReadText(dir / "ranks/log.csv").substr(0, 40), ReadText(dir / "accumulated/log.csv").substr(0, 40));
}

TEST(DistributedTrainingTest, AKilledRankEndsTheJobWithAMessage) {
  const Scratch dir("kill");
  const std::string config = WriteConfig(dir / "long.json", 1, 100000, 1);
  // torchrun's way (TCPStore at MASTER_ADDR:MASTER_PORT); --nproc, tested
  // above and below, meets through a FileStore.
  const std::string port = std::to_string(FreePort());
  std::vector<pid_t> ranks;
  for (int r = 0; r < 2; ++r) {
    ranks.push_back(Start({"train", "--out", dir / "run", "--threads", "1", "--synth", "16", "--config", config},
                          {{"RANK", std::to_string(r)}, {"WORLD_SIZE", "2"}, {"MASTER_ADDR", "127.0.0.1"},
                           {"MASTER_PORT", port}, {"KEYLIFT_DIST_TIMEOUT_S", "120"}},
                          dir / ("rank" + std::to_string(r) + ".err")));
  }
  ASSERT_TRUE(WaitForText(dir / "rank0.err", "it 2/", 120)) << ReadText(dir / "rank0.err");
  ::kill(ranks[1], SIGKILL);
  WaitFor(ranks[1], 10);
  // Rank 0 notices at its next all-reduce, long before the 120 s timeout.
  const auto killed = std::chrono::steady_clock::now();
  const int status = WaitFor(ranks[0], 60);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - killed).count();
  ASSERT_NE(status, -1) << "rank 0 still running 60 s after rank 1 died: " << ReadText(dir / "rank0.err");
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) != 0);
  EXPECT_LT(seconds, 60.0);
  const std::string err = ReadText(dir / "rank0.err");
  EXPECT_NE(err.find("rank 0 of 2"), std::string::npos) << err;
  EXPECT_NE(err.find("did another rank stop?"), std::string::npos) << err;
}

TEST(DistributedTrainingTest, TheLauncherStopsTheOthersWhenAWorkerDies) {
  const Scratch dir("launcher");
  const std::string config = WriteConfig(dir / "long.json", 1, 100000, 1);
  const pid_t launcher = Start({"train", "--nproc", "2", "--out", dir / "run", "--threads", "1", "--synth", "16",
                                "--config", config},
                               {}, dir / "launcher.err");
  ASSERT_TRUE(WaitForText(dir / "launcher.err", "it 2/", 120)) << ReadText(dir / "launcher.err");
  // The workers are the launcher's children, in rank order.
  std::vector<pid_t> workers;
  std::ifstream children("/proc/" + std::to_string(launcher) + "/task/" + std::to_string(launcher) + "/children");
  for (pid_t pid; children >> pid;) workers.push_back(pid);
  ASSERT_EQ(workers.size(), 2u);
  ::kill(workers[1], SIGKILL);
  const int status = WaitFor(launcher, 60);
  ASSERT_NE(status, -1) << "the launcher still running 60 s after a worker died";
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 1);
  const std::string err = ReadText(dir / "launcher.err");
  EXPECT_NE(err.find("worker 1 (pid " + std::to_string(workers[1]) + ") was killed by signal 9"), std::string::npos)
      << err;
  EXPECT_EQ(::kill(workers[0], 0), -1) << "worker 0 outlived the launcher";
}

// train.stages[i].learning_rate replaces train.learning_rate in its stage:
// a run whose two stages both say 1e-3 under a global 5e-2 takes the steps
// of a run at 1e-3 throughout, and one whose stages defer to the global
// rate does not.
TEST(TrainingScheduleTest, AStageLearningRateReplacesTheGlobalOne) {
  const Scratch dir("schedule");
  auto write = [&](const std::string& name, double global, double first, double second) {
    NetworkConfig c = ParseConfigJson(ReadText(WriteConfig(dir / (name + ".json"), 1, 2, 1)), name);
    c.train.learning_rate = global;
    const std::vector<std::string> all = {"rpn", "box", "keypoint", "orientation", "dims", "consistency"};
    c.train.stages = {{"a", 1, all, first}, {"b", 1, all, second}};
    std::ofstream(dir / (name + ".json")) << ConfigToJson(c);
    return dir / (name + ".json");
  };
  auto train = [&](const std::string& config, const std::string& name) {
    const int status = WaitFor(Start({"train", "--out", dir / name, "--threads", "1", "--synth", "4", "--quiet",
                                      "--config", config},
                                     {}, dir / (name + ".err")),
                               240);
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << ReadText(dir / (name + ".err"));
    return Parameters(dir / (name + "/model.pt"));
  };
  const auto plain = train(write("plain", 1e-3, 0.0, 0.0), "plain");
  const auto staged = train(write("staged", 5e-2, 1e-3, 1e-3), "staged");
  const auto global = train(write("global", 5e-2, 0.0, 0.0), "global");
  EXPECT_EQ(MaxDifference(plain, staged), 0.0);
  EXPECT_GT(MaxDifference(plain, global), 1e-2);
}

// A checkpoint trained with one template table, resumed with another
// (--templates): refused with a message naming the flag, unless
// --adopt-templates, after which the saved model carries the new table in its
// templates and in the buffers the lift and the consistency loss read.
TEST(TrainingResumeTest, AnotherTemplateTableIsRefusedUnlessAdopted) {
  const Scratch dir("templates");
  const std::string defaults = cad::DefaultTemplatesPath();
  nlohmann::json table = nlohmann::json::parse(ReadText(defaults));
  const fs::path folder = fs::path(defaults).parent_path();
  for (nlohmann::json& t : table["templates"]) {
    t["mesh"] = (folder / t["mesh"].get<std::string>()).string();
  }
  const double old_y = table["templates"][0]["keypoints"][4]["xyz"][1].get<double>();
  table["templates"][0]["keypoints"][4]["xyz"][1] = old_y + 0.05;  // windshield top, 5 % lower
  const std::string moved = dir / "moved.json";
  std::ofstream(moved) << table.dump(2);

  const std::string one = WriteConfig(dir / "one.json", 1, 1, 1, 1);
  const std::string two = WriteConfig(dir / "two.json", 1, 2, 1, 1);
  auto train = [&](const std::string& config, std::vector<std::string> extra, const std::string& err) {
    std::vector<std::string> args = {"train", "--out", dir / "run", "--threads", "1", "--synth", "4",
                                     "--quiet", "--config", config, "--resume"};
    args.insert(args.end(), extra.begin(), extra.end());
    return WaitFor(Start(args, {}, dir / err), 240);
  };
  int status = train(one, {}, "first.err");
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << ReadText(dir / "first.err");

  status = train(two, {"--templates", moved}, "refused.err");
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) != 0);
  const std::string refused = ReadText(dir / "refused.err");
  EXPECT_NE(refused.find("--adopt-templates"), std::string::npos) << refused;
  EXPECT_NE(refused.find(moved), std::string::npos) << refused;
  EXPECT_EQ(LoadModelFile(dir / "run/model.pt").iteration, 1);  // nothing trained

  status = train(two, {"--templates", moved, "--adopt-templates"}, "adopted.err");
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << ReadText(dir / "adopted.err");
  const LoadedModel adopted = LoadModelFile(dir / "run/model.pt");
  EXPECT_EQ(adopted.iteration, 2);
  EXPECT_NEAR(adopted.templates[0].keypoints[4].y(), old_y + 0.05, 1e-12);
  const LoadedModel original = LoadModelFile(dir / "run/checkpoints/last.pt");
  for (const auto& buffer : adopted.net->named_buffers()) {
    if (buffer.key() != "template_keypoints") continue;
    EXPECT_NEAR(buffer.value()[0][4][1].item<double>(), old_y + 0.05, 1e-6);
    EXPECT_NEAR(buffer.value()[1][4][1].item<double>(),
                original.templates[1].keypoints[4].y(), 1e-6);
  }
}

// Crash safety (issue 12): a run killed with SIGKILL at an arbitrary moment
// (here: right after iteration 3 was logged, while checkpoints are written
// every iteration) resumes from its last checkpoint and ends with the
// weights of a run that was never interrupted, and its log has every
// iteration once.
TEST(TrainingCrashTest, KilledWithSigkillAndResumedEqualsUninterrupted) {
  const Scratch dir("crash");
  const std::string config = WriteConfig(dir / "six.json", 1, 6, 1, 1);
  auto args = [&](const std::string& out) {
    return std::vector<std::string>{"train", "--out", dir / out, "--threads", "1", "--synth", "16", "--config", config,
                                    "--resume"};
  };
  const int whole = WaitFor(Start(args("whole"), {}, dir / "whole.err"), 240);
  ASSERT_TRUE(WIFEXITED(whole) && WEXITSTATUS(whole) == 0) << ReadText(dir / "whole.err");

  const pid_t victim = Start(args("killed"), {}, dir / "killed.err");
  ASSERT_TRUE(WaitForText(dir / "killed.err", "it 3/", 120)) << ReadText(dir / "killed.err");
  ::kill(victim, SIGKILL);
  const int killed = WaitFor(victim, 10);
  ASSERT_TRUE(WIFSIGNALED(killed)) << "the run ended before the kill: " << ReadText(dir / "killed.err");
  ASSERT_FALSE(fs::exists(dir / "killed/model.pt"));
  const int resumed = WaitFor(Start(args("killed"), {}, dir / "resumed.err"), 240);
  ASSERT_TRUE(WIFEXITED(resumed) && WEXITSTATUS(resumed) == 0) << ReadText(dir / "resumed.err");
  const std::string err = ReadText(dir / "resumed.err");
  EXPECT_EQ(err.find("iterations 0 ->"), std::string::npos) << "it started again from 0: " << err;

  const double difference = MaxDifference(Parameters(dir / "whole/model.pt"), Parameters(dir / "killed/model.pt"));
  std::cout << "max |parameter difference| killed+resumed vs uninterrupted: " << difference << "\n";
  EXPECT_LT(difference, 1e-6);
  const std::string log = ReadText(dir / "killed/log.csv");
  EXPECT_EQ(std::count(log.begin(), log.end(), '\n'), 7) << log;  // header + 6 iterations
  for (int i = 1; i <= 6; ++i) {
    EXPECT_NE(log.find("\n" + std::to_string(i) + ",all,"), std::string::npos) << "iteration " << i << ": " << log;
  }
}

}  // namespace
}  // namespace keylift::network
