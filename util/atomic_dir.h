// Atomic creation of an output directory.
//
// A stage writes its whole output under a temporary sibling `<final>.tmp-<pid>` and calls
// Commit(), which renames it to `<final>`. A process killed before Commit() leaves the previous
// directory (or nothing) at the final path; the leftover temporary is removed by the next
// AtomicDir for the same path once its owning process is gone.
#pragma once

#include <filesystem>

namespace vlaf {

class AtomicDir {
 public:
  // Requires: the parent of `final_path` exists or can be created. Creates a fresh, empty
  // temporary directory. Throws Error on failure.
  explicit AtomicDir(const std::filesystem::path& final_path);
  // Removes the temporary directory unless Commit() succeeded.
  ~AtomicDir();
  AtomicDir(const AtomicDir&) = delete;
  AtomicDir& operator=(const AtomicDir&) = delete;

  // Where to write the contents before Commit().
  const std::filesystem::path& path() const { return tmp_; }
  const std::filesystem::path& final_path() const { return final_; }

  // Replaces whatever is at the final path with the temporary directory. Throws Error on
  // failure, leaving the previous final directory in place.
  void Commit();

 private:
  std::filesystem::path final_;
  std::filesystem::path tmp_;
  bool committed_ = false;
};

}  // namespace vlaf
