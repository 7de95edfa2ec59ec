// keylift detect --shard K/N and keylift merge (docs/SCALE.md): a frame list
// split into N contiguous, deterministic shards, each run writing a manifest
// OUT/shards/K-of-N.json, and the merge step that checks the shards are one
// complete, non-overlapping run and gathers their files into one folder.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace keylift {

struct ShardSpec {
  int index = 0;  // K, 0 <= K < N
  int count = 1;  // N
};

// "K/N" with 0 <= K < N <= 100000; throws UsageError naming the text.
ShardSpec ParseShard(const std::string& text);

// Frames [first, last) of shard `spec` of `frames` frames: contiguous blocks
// whose sizes differ by at most one.
std::pair<size_t, size_t> ShardRange(size_t frames, const ShardSpec& spec);

// FNV-1a (64 bit) of the ids joined by '\n', in hex: the identity of a frame list.
std::string FrameListDigest(const std::vector<std::string>& ids);

// Writes OUT/shards/K-of-N.json atomically.
void WriteShardManifest(const std::string& out_dir, const ShardSpec& spec, const std::vector<std::string>& all_ids,
                        const std::vector<std::string>& shard_ids, const std::vector<std::string>& failed_ids,
                        const std::string& model_path);

struct MergeSummary {
  int shards = 0;
  size_t frames = 0;   // of the whole list
  size_t failed = 0;   // frames that failed in their shard
  size_t files = 0;    // files copied into the merged folder
};

// Checks the manifests of `shard_dirs` (every one of K = 0..N-1 exactly once,
// the same frame list and model, disjoint frames covering it) and copies
// their data/, json/ and vis/ files into out_dir (atomically, file by file;
// a shard folder equal to out_dir is checked, not copied). Throws
// std::runtime_error naming the shard and frame at fault.
MergeSummary MergeShards(const std::vector<std::string>& shard_dirs, const std::string& out_dir);

}  // namespace keylift
