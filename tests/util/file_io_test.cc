// The file plumbing under every keylift writer: atomic writes with temporary
// names unique per writer, stale-temporary cleanup, files written as a group.
#include "util/file_io.h"

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "tests/util/test_files.h"

namespace keylift::util {
namespace {

namespace fs = std::filesystem;
using testing::ExpectErrorContaining;
using testing::TempDir;

std::vector<std::string> Names(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir)) names.push_back(entry.path().filename());
  std::sort(names.begin(), names.end());
  return names;
}

// `keylift label --threads 2` on a split listing one id many times: threads
// wrote the same temporary (one per process) and one rename found it gone.
TEST(FileIoTest, ThreadsWritingTheSamePathNeverCollide) {
  TempDir dir;
  const std::string path = dir.Path("000000.txt");
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < 200; ++i) {
        try {
          WriteFileAtomically(path, std::string(1000 + t, 'a' + t) + "\n");
        } catch (const std::exception&) {
          ++failures;
        }
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(failures, 0);
  EXPECT_EQ(Names(dir.path()), std::vector<std::string>{"000000.txt"});  // no temporaries
  const std::string text = ReadWholeFile(path);
  ASSERT_GE(text.size(), 1001u);
  EXPECT_EQ(text, std::string(text.size() - 1, text[0]) + "\n");  // one writer's whole text
}

TEST(FileIoTest, RemovesTemporariesOfDeadWritersOnly) {
  TempDir dir;
  // A pid that is certainly dead: a child that has exited and been reaped.
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  ASSERT_GT(child, 0);
  ::waitpid(child, nullptr, 0);
  const std::string dead = dir.Write("000001.txt.tmp." + std::to_string(child) + ".7", "x");
  const std::string live =
      dir.Write("000002.txt.tmp." + std::to_string(::getpid()) + ".3", "y");
  dir.Write("000003.txt", "kept");
  dir.Write("notes.tmp.txt", "not ours");
  EXPECT_EQ(RemoveStaleTemporaries(dir.path().string()), 1);
  EXPECT_FALSE(fs::exists(dead));
  EXPECT_TRUE(fs::exists(live));
  EXPECT_EQ(Names(dir.path()),
            (std::vector<std::string>{"000002.txt.tmp." + std::to_string(::getpid()) + ".3",
                                      "000003.txt", "notes.tmp.txt"}));
  EXPECT_EQ(RemoveStaleTemporaries(dir.Path("missing")), 0);
}

TEST(FileIoTest, DirectoriesAreRefusedNamingThePath) {
  TempDir dir;
  fs::create_directories(dir.Path("out.png"));
  ExpectErrorContaining([&] { WriteFileAtomically(dir.Path("out.png"), "x"); },
                        dir.Path("out.png") + ": is a directory, cannot write a file there");
  ExpectErrorContaining([&] { ReadWholeFile(dir.Path("out.png")); },
                        dir.Path("out.png") + ": is a directory, not a file");
  EXPECT_EQ(Names(dir.path()), std::vector<std::string>{"out.png"});
  EXPECT_TRUE(fs::is_empty(dir.Path("out.png")));
}

TEST(FileIoTest, AGroupAppearsWholeOrNotAtAll) {
  TempDir dir;
  {
    AtomicFileGroup group;
    group.Add(dir.Path("a.txt"), "a");
    group.Add(dir.Path("b.txt"), "b");
    EXPECT_FALSE(fs::exists(dir.Path("a.txt")));  // nothing visible before Commit
    // destroyed uncommitted (an exception on the way): temporaries go
  }
  EXPECT_TRUE(fs::is_empty(dir.path()));
  fs::create_directories(dir.Path("c.txt"));
  {
    AtomicFileGroup group;
    group.Add(dir.Path("a.txt"), "a");
    EXPECT_THROW(group.Add(dir.Path("c.txt"), "c"), std::runtime_error);
  }
  EXPECT_EQ(Names(dir.path()), std::vector<std::string>{"c.txt"});
  AtomicFileGroup group;
  group.Add(dir.Path("a.txt"), "a");
  group.Add(dir.Path("b.txt"), "b");
  group.Commit();
  EXPECT_EQ(Names(dir.path()), (std::vector<std::string>{"a.txt", "b.txt", "c.txt"}));
  EXPECT_EQ(ReadWholeFile(dir.Path("b.txt")), "b");
}

}  // namespace
}  // namespace keylift::util
