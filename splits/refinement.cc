#include "splits/refinement.h"

#include "util/json_field.h"
#include "util/json_fields.h"

namespace vlaf::splits {

Refinement Refinement::Read(const std::filesystem::path& file) {
  Refinement r;
  FromJson(ReadJsonFile(file), file.string(), &r);
  return r;
}

}  // namespace vlaf::splits
