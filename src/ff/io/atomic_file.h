// Atomic file writes: every file Freeform writes appears complete or not at all.
//
// A writer fills `<path>.tmp.<pid>` next to the destination and renames it over `path` only after
// it finished without error (rename is atomic within one file system). On any exception the
// temporary is removed and the exception propagates, so a failed command never leaves a partial
// output file behind and never creates anything else.
#pragma once

#include <functional>
#include <ostream>
#include <string>

namespace ff {

/// Writes `path` atomically through `write` (binary stream). Throws ff::Error naming the file
/// when it cannot be created, written or renamed; rethrows what `write` throws.
void WriteFileAtomic(const std::string& path, const std::function<void(std::ostream&)>& write);

/// WriteFileAtomic for a whole text.
void WriteTextFileAtomic(const std::string& path, const std::string& text);

/// For libraries that write by file name (libpng, OpenCV): write to temp_path(), then Commit().
/// Destroying it uncommitted removes the temporary (so an exception leaves nothing behind).
class AtomicOutputPath {
 public:
  explicit AtomicOutputPath(std::string final_path);
  ~AtomicOutputPath();
  AtomicOutputPath(const AtomicOutputPath&) = delete;
  AtomicOutputPath& operator=(const AtomicOutputPath&) = delete;

  const std::string& final_path() const { return final_path_; }
  /// `<final_path>.tmp.<pid>`.
  const std::string& temp_path() const { return temp_path_; }
  /// Renames the temporary over the final path. Throws ff::Error when that fails.
  void Commit();

 private:
  std::string final_path_;
  std::string temp_path_;
  bool committed_ = false;
};

/// Creates `dir` and its parents when missing. Throws ff::Error naming `dir` when it cannot be
/// created or exists as something other than a directory.
void EnsureDirectory(const std::string& dir);

/// Reads a whole file. Throws ff::Error naming the file when it is missing or unreadable.
std::string ReadTextFile(const std::string& path);

/// Calls `fn(line_no, line)` (1-based) for every line of a text file that is neither blank nor
/// a `#` comment: the line format of TUM lists and trajectories.
void ForEachDataLine(const std::string& path,
                     const std::function<void(int line_no, const std::string& line)>& fn);

}  // namespace ff
