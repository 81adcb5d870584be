// UTF-8 validation for the text the sources carry (instructions, task names).
#pragma once

#include <string_view>

namespace vlaf {

// True when `s` is well-formed UTF-8: no stray continuation bytes, overlong forms, surrogates
// or code points above U+10FFFF.
bool IsUtf8(std::string_view s);

}  // namespace vlaf
