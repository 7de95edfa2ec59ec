// Whole-file reads and atomic writes: the file plumbing under every KITTI
// reader and writer, the CAD template and mesh writers, the apps, synth/, the
// network and the benches, so that all write their outputs the same way
// (readers see the old file or the new one, never a part; a killed writer
// leaves a temporary the next run removes).
//
// Example:
//   keylift::util::WriteFileAtomically(out_dir + "/summary.json", json.dump(2));
//   keylift::util::AtomicFileGroup frame;      // appear together, label last
//   frame.Add(image_path, png);
//   frame.Add(label_path, label_text);
//   frame.Commit();
#pragma once

#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace keylift::util {

// Reads a whole file; throws std::runtime_error("path: cannot open ..." /
// "path: is a directory, not a file").
std::string ReadWholeFile(const std::string& path);

// Writes `contents` to a temporary file beside `path` and renames it over
// `path`, so readers see the old file or the new one, never a part. The
// temporary is "<path>.tmp.<pid>.<n>", n counting the process's writes: unique
// per writer even when threads write the same path.
void WriteFileAtomically(const std::string& path, std::string_view contents);

// Several files that must appear together (a synthetic frame's image, calib,
// keypoints and label). Add() writes each file to its temporary name; Commit()
// renames them in the order added, so put last the file that readers look for
// (label_2: a frame exists when its label does). A group destroyed before
// Commit() (an exception) removes its temporaries. A kill between two renames
// (microseconds) can leave the earlier files without the last one; the next
// writer overwrites them.
class AtomicFileGroup {
 public:
  AtomicFileGroup() = default;
  AtomicFileGroup(const AtomicFileGroup&) = delete;
  AtomicFileGroup& operator=(const AtomicFileGroup&) = delete;
  ~AtomicFileGroup();

  void Add(const std::string& path, std::string_view contents);
  void Commit();

 private:
  std::vector<std::pair<std::string, std::string>> files_;  // (temporary, path)
};

// Removes the temporaries of WriteFileAtomically ("*.tmp.<pid>.<n>") in `dir`
// whose process no longer runs (a writer killed before its rename), leaving
// those of live writers alone. Returns how many it removed; a missing folder
// has none.
int RemoveStaleTemporaries(const std::string& dir);

}  // namespace keylift::util
