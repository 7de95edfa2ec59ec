#include "apps/shards.h"

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "apps/cli.h"
#include "util/file_io.h"
#include "util/json_file.h"

namespace keylift {
namespace {

namespace fs = std::filesystem;

std::string ReadWhole(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot read");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace

ShardSpec ParseShard(const std::string& text) {
  int k = -1, n = -1;
  char slash = 0, extra = 0;
  if (std::sscanf(text.c_str(), "%d%c%d%c", &k, &slash, &n, &extra) != 3 || slash != '/' || n < 1 || n > 100000 ||
      k < 0 || k >= n) {
    throw UsageError("--shard " + text + ": expected K/N with 0 <= K < N (e.g. 0/4 .. 3/4)");
  }
  return {k, n};
}

std::pair<size_t, size_t> ShardRange(size_t frames, const ShardSpec& spec) {
  const size_t n = static_cast<size_t>(spec.count), k = static_cast<size_t>(spec.index);
  return {frames * k / n, frames * (k + 1) / n};
}

std::string FrameListDigest(const std::vector<std::string>& ids) {
  uint64_t h = 1469598103934665603ULL;
  for (size_t i = 0; i < ids.size(); ++i) {
    const std::string piece = (i ? "\n" : "") + ids[i];
    for (unsigned char c : piece) {
      h ^= c;
      h *= 1099511628211ULL;
    }
  }
  char text[17];
  std::snprintf(text, sizeof(text), "%016llx", static_cast<unsigned long long>(h));
  return text;
}

void WriteShardManifest(const std::string& out_dir, const ShardSpec& spec, const std::vector<std::string>& all_ids,
                        const std::vector<std::string>& shard_ids, const std::vector<std::string>& failed_ids,
                        const std::string& model_path) {
  const fs::path dir = fs::path(out_dir) / "shards";
  fs::create_directories(dir);
  const nlohmann::json manifest = {{"shard", spec.index},
                                   {"of", spec.count},
                                   {"total_frames", all_ids.size()},
                                   {"frame_list_fnv1a", FrameListDigest(all_ids)},
                                   {"model", fs::path(model_path).filename().string()},
                                   {"frames", shard_ids},
                                   {"failed", failed_ids}};
  util::WriteFileAtomically(
      (dir / (std::to_string(spec.index) + "-of-" + std::to_string(spec.count) + ".json")).string(),
      manifest.dump(1) + "\n");
}

MergeSummary MergeShards(const std::vector<std::string>& shard_dirs, const std::string& out_dir) {
  if (shard_dirs.empty()) throw std::runtime_error("merge: no shard folders given");
  struct Manifest {
    std::string path, dir;
    int shard = 0, of = 0;
    size_t total = 0;
    std::string digest, model;
    std::vector<std::string> frames, failed;
  };
  std::vector<Manifest> manifests;
  for (const std::string& d : shard_dirs) {
    const fs::path dir = fs::path(d) / "shards";
    if (!fs::is_directory(dir)) throw std::runtime_error("merge: " + dir.string() + ": no shard manifests (keylift detect --shard K/N writes them)");
    for (const auto& entry : fs::directory_iterator(dir)) {
      if (entry.path().extension() != ".json") continue;
      Manifest m;
      m.path = entry.path().string();
      m.dir = d;
      try {
        const nlohmann::json j = util::ParseJsonText(ReadWhole(m.path), m.path);
        m.shard = j.at("shard").get<int>();
        m.of = j.at("of").get<int>();
        m.total = j.at("total_frames").get<size_t>();
        m.digest = j.at("frame_list_fnv1a").get<std::string>();
        m.model = j.at("model").get<std::string>();
        m.frames = j.at("frames").get<std::vector<std::string>>();
        m.failed = j.at("failed").get<std::vector<std::string>>();
      } catch (const nlohmann::json::exception& e) {
        throw std::runtime_error("merge: " + m.path + ": not a shard manifest: " + e.what());
      }
      manifests.push_back(std::move(m));
    }
  }
  if (manifests.empty()) throw std::runtime_error("merge: the shard folders hold no manifest");
  // The same folder given twice would list its manifests twice.
  std::set<std::string> seen_paths;
  for (const Manifest& m : manifests) {
    if (!seen_paths.insert(fs::weakly_canonical(m.path).string()).second) {
      throw std::runtime_error("merge: " + m.path + " given twice");
    }
  }
  const Manifest& first = manifests.front();
  std::map<int, const Manifest*> by_shard;
  for (const Manifest& m : manifests) {
    if (m.of != first.of || m.total != first.total || m.digest != first.digest) {
      throw std::runtime_error("merge: " + m.path + " is shard " + std::to_string(m.shard) + " of " +
                               std::to_string(m.of) + " of another frame list than " + first.path);
    }
    if (m.model != first.model) {
      throw std::runtime_error("merge: " + m.path + " used model " + m.model + ", " + first.path + " used " +
                               first.model);
    }
    if (!by_shard.emplace(m.shard, &m).second) {
      throw std::runtime_error("merge: shard " + std::to_string(m.shard) + " appears twice (" + m.path + ", " +
                               by_shard[m.shard]->path + ")");
    }
  }
  for (int k = 0; k < first.of; ++k) {
    if (!by_shard.count(k)) {
      throw std::runtime_error("merge: shard " + std::to_string(k) + " of " + std::to_string(first.of) +
                               " is missing (have " + std::to_string(by_shard.size()) + ")");
    }
  }
  std::vector<std::string> all;
  for (const auto& [k, m] : by_shard) all.insert(all.end(), m->frames.begin(), m->frames.end());
  if (all.size() != first.total || FrameListDigest(all) != first.digest) {
    throw std::runtime_error("merge: the shards' frames (" + std::to_string(all.size()) +
                             ") are not the frame list they were cut from (" + std::to_string(first.total) + ")");
  }
  MergeSummary summary;
  summary.shards = first.of;
  summary.frames = first.total;
  const fs::path out = fs::path(out_dir);
  for (const auto& [k, m] : by_shard) {
    summary.failed += m->failed.size();
    const bool same = fs::exists(out) && fs::equivalent(fs::path(m->dir), out);
    const std::set<std::string> failed(m->failed.begin(), m->failed.end());
    for (const std::string& id : m->frames) {
      for (const auto& [sub, ext] : std::vector<std::pair<std::string, std::string>>{
               {"data", ".txt"}, {"json", ".json"}, {"vis", ".png"}}) {
        const fs::path from = fs::path(m->dir) / sub / (id + ext);
        if (!fs::exists(from)) {
          if (sub != "vis" && !failed.count(id)) {
            throw std::runtime_error("merge: " + from.string() + " is missing (shard " + std::to_string(k) +
                                     " lists frame " + id + " as done)");
          }
          continue;
        }
        if (same) continue;
        fs::create_directories(out / sub);
        util::WriteFileAtomically((out / sub / (id + ext)).string(), ReadWhole(from.string()));
        ++summary.files;
      }
    }
    if (!same) {
      fs::create_directories(out / "shards");
      util::WriteFileAtomically((out / "shards" / fs::path(m->path).filename()).string(),
                                           ReadWhole(m->path));
    }
  }
  return summary;
}

}  // namespace keylift
