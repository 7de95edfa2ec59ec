// keylift merge: the shards of a sharded `keylift detect --shard K/N` run,
// checked and gathered into one result folder (apps/shards.h).
//
//   keylift detect --kitti-root D --out /tmp/s0 --shard 0/2 &  keylift detect ... --out /tmp/s1 --shard 1/2
//   keylift merge --out /tmp/det /tmp/s0 /tmp/s1
//   keylift eval --gt D --results /tmp/det/data
#include <CLI/CLI.hpp>

#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include "apps/cli.h"
#include "apps/commands.h"
#include "apps/shards.h"

namespace keylift {

int RunMerge(int argc, char** argv) {
  CLI::App app{"Checks that the shard folders of `keylift detect --shard K/N` are one complete run\n"
               "(every shard once, the same frame list and model, no frame twice) and copies their\n"
               "data/, json/ and vis/ files into OUT. Shards that all wrote to OUT are only checked.",
               "keylift merge"};
  std::string out_dir;
  std::vector<std::string> shard_dirs;
  app.add_option("--out", out_dir, "merged result folder")->required();
  app.add_option("shards", shard_dirs, "the shards' --out folders")->required();
  if (std::optional<int> code = ParseCommandLine(&app, argc, argv)) return *code;
  const MergeSummary s = MergeShards(shard_dirs, out_dir);
  std::cerr << "keylift merge: " << s.shards << " shards, " << s.frames << " frames (" << s.failed << " failed), "
            << s.files << " files copied into " << out_dir << "\n";
  return s.failed > 0 ? kExitPartial : kExitOk;
}

}  // namespace keylift
