#include "util/atomic_dir.h"

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <string>

#include "util/error.h"

namespace fs = std::filesystem;

namespace vlaf {
namespace {

// Leftovers are named "<final><tag><pid>"; returns the pid, or -1 if `name` is not one.
pid_t OwnerPid(const std::string& name, const std::string& stem, const char* tag) {
  std::string prefix = stem + tag;
  if (name.rfind(prefix, 0) != 0) return -1;
  std::string digits = name.substr(prefix.size());
  if (digits.empty() || digits.size() > 9 || digits.find_first_not_of("0123456789") != std::string::npos) {
    return -1;
  }
  return static_cast<pid_t>(std::stol(digits));
}

bool ProcessAlive(pid_t pid) { return ::kill(pid, 0) == 0 || errno == EPERM; }

void RemoveStaleSiblings(const fs::path& final_path) {
  fs::path parent = final_path.parent_path().empty() ? fs::path(".") : final_path.parent_path();
  std::string stem = final_path.filename().string();
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(parent, ec)) {
    std::string name = entry.path().filename().string();
    pid_t tmp_pid = OwnerPid(name, stem, ".tmp-");
    if (tmp_pid > 0 && tmp_pid != ::getpid() && !ProcessAlive(tmp_pid)) {
      fs::remove_all(entry.path(), ec);
    }
    // A writer killed between its two renames in Commit() left the previous output aside:
    // put it back rather than lose it.
    pid_t old_pid = OwnerPid(name, stem, ".old-");
    if (old_pid > 0 && old_pid != ::getpid() && !ProcessAlive(old_pid)) {
      if (fs::exists(final_path)) {
        fs::remove_all(entry.path(), ec);
      } else {
        fs::rename(entry.path(), final_path, ec);
      }
    }
  }
}

void SyncDirectory(const fs::path& dir) {
  int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

}  // namespace

AtomicDir::AtomicDir(const fs::path& final_path) : final_(final_path) {
  if (final_.filename().empty()) final_ = final_.parent_path();
  std::error_code ec;
  if (!final_.parent_path().empty()) fs::create_directories(final_.parent_path(), ec);
  if (ec) Fail("{}: cannot create parent directory: {}", final_.string(), ec.message());
  RemoveStaleSiblings(final_);
  tmp_ = final_;
  tmp_ += ".tmp-" + std::to_string(::getpid());
  fs::remove_all(tmp_, ec);
  if (!fs::create_directory(tmp_, ec) || ec) {
    Fail("{}: cannot create temporary directory: {}", tmp_.string(), ec.message());
  }
}

AtomicDir::~AtomicDir() {
  if (committed_) return;
  std::error_code ec;
  fs::remove_all(tmp_, ec);
}

void AtomicDir::Commit() {
  if (committed_) Fail("{}: already committed", final_.string());
  for (const auto& entry : fs::directory_iterator(tmp_)) {
    if (entry.is_regular_file()) {
      int fd = ::open(entry.path().c_str(), O_RDONLY | O_CLOEXEC);
      if (fd >= 0) {
        ::fsync(fd);
        ::close(fd);
      }
    }
  }
  SyncDirectory(tmp_);
  // rename(2) cannot replace a non-empty directory, so the previous output steps aside first;
  // between the two renames the final path is briefly absent, never half-written.
  std::error_code ec;
  fs::path old = final_;
  old += ".old-" + std::to_string(::getpid());
  bool had_previous = fs::exists(final_, ec);
  if (had_previous) {
    fs::rename(final_, old, ec);
    if (ec) Fail("{}: cannot move previous output aside: {}", final_.string(), ec.message());
  }
  fs::rename(tmp_, final_, ec);
  if (ec) {
    std::error_code restore_ec;
    if (had_previous) fs::rename(old, final_, restore_ec);
    Fail("{}: cannot rename {} into place: {}", final_.string(), tmp_.string(), ec.message());
  }
  committed_ = true;
  SyncDirectory(final_.parent_path().empty() ? fs::path(".") : final_.parent_path());
  if (had_previous) fs::remove_all(old, ec);
}

}  // namespace vlaf
