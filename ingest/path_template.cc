#include "ingest/path_template.h"

#include <fmt/format.h>

#include "util/error.h"

namespace vlaf::ingest {

std::string FormatPathTemplate(const std::string& tmpl, const std::map<std::string, std::string>& strings,
                               const std::map<std::string, int64_t>& ints) {
  std::string out;
  size_t pos = 0;
  while (pos < tmpl.size()) {
    size_t open = tmpl.find('{', pos);
    if (open == std::string::npos) {
      out += tmpl.substr(pos);
      break;
    }
    size_t close = tmpl.find('}', open);
    if (close == std::string::npos) Fail("path template \"{}\": unclosed '{{'", tmpl);
    out += tmpl.substr(pos, open - pos);
    std::string field = tmpl.substr(open + 1, close - open - 1);
    std::string name = field, spec;
    if (size_t colon = field.find(':'); colon != std::string::npos) {
      name = field.substr(0, colon);
      spec = field.substr(colon + 1);
    }
    if (auto it = ints.find(name); it != ints.end()) {
      int width = 0;
      if (!spec.empty()) {
        if (spec.size() < 3 || spec.front() != '0' || spec.back() != 'd' ||
            spec.substr(1, spec.size() - 2).find_first_not_of("0123456789") != std::string::npos) {
          Fail("path template \"{}\": format \"{}\" is not 0Nd", tmpl, spec);
        }
        width = std::stoi(spec.substr(1, spec.size() - 2));
      }
      out += fmt::format("{:0{}d}", it->second, width);
    } else if (auto st = strings.find(name); st != strings.end() && spec.empty()) {
      out += st->second;
    } else {
      Fail("path template \"{}\": no value for {{{}}}", tmpl, field);
    }
    pos = close + 1;
  }
  return out;
}

}  // namespace vlaf::ingest
