#include "pipeline/stage_record.h"

#include <algorithm>

#include "util/error.h"
#include "util/file_writer.h"
#include "util/hash.h"
#include "util/json_field.h"

namespace vlaf::pipeline {

namespace fs = std::filesystem;
using nlohmann::json;

Fingerprint& Fingerprint::Add(const std::string& text) {
  parts_ += std::to_string(text.size()) + ":" + text + ";";
  return *this;
}

Fingerprint& Fingerprint::AddPath(const fs::path& path) {
  if (fs::is_regular_file(path)) return Add(path.filename().string()).Add(fmt::format("{:016x}", HashFile(path)));
  if (!fs::is_directory(path)) Fail("{}: no such file or directory", path.string());
  std::vector<fs::path> files;
  for (const auto& e : fs::recursive_directory_iterator(path)) {
    if (e.is_regular_file()) files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  for (const fs::path& f : files) Add(fs::relative(f, path).string()).Add(fmt::format("{:016x}", HashFile(f)));
  return *this;
}

std::string Fingerprint::Hex() const { return fmt::format("{:016x}", Hash64(parts_.data(), parts_.size())); }

namespace {

fs::path RecordPath(const fs::path& run, const std::string& stage) {
  std::string file = stage;
  std::replace(file.begin(), file.end(), '/', '.');
  return run / "stages" / (file + ".json");
}

StageRecord ParseRecord(const fs::path& p) {
  const json j = ReadJsonFile(p);
  const std::string origin = p.string();
  return {JsonField<std::string>(j, "stage", origin), JsonField<std::string>(j, "fingerprint", origin),
          JsonField<std::vector<std::string>>(j, "outputs", origin), JsonField<double>(j, "seconds", origin),
          j.value("summary", json::object())};
}

}  // namespace

bool IsFinished(const fs::path& run, const std::string& stage, const std::string& fingerprint, StageRecord* record) {
  const fs::path p = RecordPath(run, stage);
  if (!fs::exists(p)) return false;
  const StageRecord r = ParseRecord(p);
  if (r.fingerprint != fingerprint) return false;
  for (const std::string& o : r.outputs) {
    if (!fs::exists(run / o)) return false;
  }
  if (record) *record = r;
  return true;
}

std::vector<StageRecord> ReadRecords(const fs::path& run) {
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(run / "stages")) {
    if (e.path().extension() == ".json") files.push_back(e.path());
  }
  std::sort(files.begin(), files.end(),
            [](const fs::path& a, const fs::path& b) { return fs::last_write_time(a) < fs::last_write_time(b); });
  std::vector<StageRecord> out;
  for (const fs::path& f : files) out.push_back(ParseRecord(f));
  return out;
}

void RemoveRecord(const fs::path& run, const std::string& stage) { fs::remove(RecordPath(run, stage)); }

void WriteRecord(const fs::path& run, const StageRecord& r) {
  fs::create_directories(run / "stages");
  WriteFileAtomic(RecordPath(run, r.stage), json{{"stage", r.stage},
                                                 {"fingerprint", r.fingerprint},
                                                 {"outputs", r.outputs},
                                                 {"seconds", r.seconds},
                                                 {"summary", r.summary}}
                                                    .dump(2) +
                                                "\n");
}

}  // namespace vlaf::pipeline
