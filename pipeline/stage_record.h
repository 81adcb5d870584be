// What makes `vlaf run` incremental: each finished stage leaves RUN/stages/NAME.json with its
// fingerprint (a hash of its settings, the contents of the files it reads, and the fingerprints
// of the stages it builds on) and the outputs it wrote. A stage is skipped when its record
// exists with the same fingerprint and every output is present; its record is removed before
// it runs and written (atomically) only after all its outputs are, so an interrupted stage is
// never taken as finished and its half-written output never reused.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace vlaf::pipeline {

// Accumulates a fingerprint. Everything added is length-prefixed, so ("ab", "c") and ("a",
// "bc") differ.
class Fingerprint {
 public:
  Fingerprint& Add(const std::string& text);
  Fingerprint& Add(const char* text) { return Add(std::string(text)); }
  Fingerprint& Add(const nlohmann::json& value) { return Add(value.dump()); }
  // A file's bytes (its xxHash64), or a directory's regular files by relative path and bytes.
  // Throws Error naming a path that does not exist.
  Fingerprint& AddPath(const std::filesystem::path& path);
  std::string Hex() const;  // 16 hex digits

 private:
  std::string parts_;
};

struct StageRecord {
  std::string stage, fingerprint;
  std::vector<std::string> outputs;  // relative to the run directory
  double seconds = 0;
  nlohmann::json summary = nlohmann::json::object();
};

// The record of `stage` when it exists, matches `fingerprint` and all its outputs exist.
bool IsFinished(const std::filesystem::path& run, const std::string& stage, const std::string& fingerprint,
                StageRecord* record);
void RemoveRecord(const std::filesystem::path& run, const std::string& stage);
void WriteRecord(const std::filesystem::path& run, const StageRecord& record);
// Every record in RUN/stages, oldest first (the order the stages finished in). Throws Error
// naming a record file that is malformed.
std::vector<StageRecord> ReadRecords(const std::filesystem::path& run);

}  // namespace vlaf::pipeline
