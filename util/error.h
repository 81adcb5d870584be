// The one error type of vlaforget.
//
// Every stage reports a failure by throwing vlaf::Error with a message that names the file, the
// record or row, and what was wrong. The CLI turns it into exit code 1; nothing catches it to
// carry on silently.
#pragma once

#include <fmt/format.h>

#include <stdexcept>
#include <string>

namespace vlaf {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

// Throws Error with a fmt-formatted message.
template <typename... Args>
[[noreturn]] void Fail(fmt::format_string<Args...> format, Args&&... args) {
  throw Error(fmt::format(format, std::forward<Args>(args)...));
}

}  // namespace vlaf
