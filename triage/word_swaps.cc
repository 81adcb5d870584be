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
  return !s.empty() &&
         std::all_of(s.begin(), s.end(), [](char c) { return std::isalpha(static_cast<unsigned char>(c)); });
}

// Calls on_word with each whole word of `text` (a run of ASCII letters) and on_other with each
// character between them, in order.
template <typename OnWord, typename OnOther>
void Scan(const std::string& text, OnWord on_word, OnOther on_other) {
  size_t i = 0;
  while (i < text.size()) {
    if (!std::isalpha(static_cast<unsigned char>(text[i]))) {
      on_other(text[i++]);
      continue;
    }
    size_t j = i;
    while (j < text.size() && std::isalpha(static_cast<unsigned char>(text[j]))) ++j;
    on_word(text.substr(i, j - i));
    i = j;
  }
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

std::vector<std::string> InstructionWords(const std::string& instruction) {
  std::vector<std::string> words;
  Scan(
      instruction, [&](const std::string& word) { words.push_back(Lower(word)); }, [](char) {});
  return words;
}

std::string SwapWords(const std::string& instruction, const WordSwaps& swaps) {
  std::string out;
  Scan(
      instruction,
      [&](const std::string& word) {
        const auto it = swaps.find(Lower(word));
        out += it == swaps.end() ? word : it->second;
      },
      [&](char c) { out += c; });
  return out;
}

}  // namespace vlaf::triage
