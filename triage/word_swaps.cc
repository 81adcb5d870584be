#include "triage/word_swaps.h"

#include <algorithm>
#include <cctype>

#include "util/error.h"

namespace vlaf::triage {
namespace {

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool IsWord(const std::string& s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) { return std::isalpha(static_cast<unsigned char>(c)); });
}

}  // namespace

void AddWordSwap(const std::string& text, WordSwaps* swaps) {
  const size_t eq = text.find('=');
  const std::string from = eq == std::string::npos ? "" : Lower(text.substr(0, eq));
  const std::string to = eq == std::string::npos ? "" : Lower(text.substr(eq + 1));
  if (!IsWord(from) || !IsWord(to)) Fail("triage: swap \"{}\" is not FROM=TO with a word (letters) on each side", text);
  if (from == to) Fail("triage: swap \"{}\" replaces a word by itself", text);
  if (!swaps->emplace(from, to).second) Fail("triage: swap \"{}\": \"{}\" is already swapped", text, from);
}

std::string SwapWords(const std::string& instruction, const WordSwaps& swaps) {
  std::string out;
  size_t i = 0;
  while (i < instruction.size()) {
    if (!std::isalpha(static_cast<unsigned char>(instruction[i]))) {
      out += instruction[i++];
      continue;
    }
    size_t j = i;
    while (j < instruction.size() && std::isalpha(static_cast<unsigned char>(instruction[j]))) ++j;
    const std::string word = instruction.substr(i, j - i);
    const auto it = swaps.find(Lower(word));
    out += it == swaps.end() ? word : it->second;
    i = j;
  }
  return out;
}

}  // namespace vlaf::triage
