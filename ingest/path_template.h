// Python-style path templates as LeRobot's info.json writes them:
// "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet".
#pragma once

#include <cstdint>
#include <map>
#include <string>

namespace vlaf::ingest {

// Replaces each {name} or {name:0Nd} with the integer (zero-padded to N) or string value
// given for it. Throws Error naming the template when a name has no value or a format spec
// is not of that form.
std::string FormatPathTemplate(const std::string& tmpl, const std::map<std::string, std::string>& strings,
                               const std::map<std::string, int64_t>& ints);

}  // namespace vlaf::ingest
