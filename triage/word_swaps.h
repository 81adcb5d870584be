// Word swaps: the words of a user's hypothesis about a shortcut ("blue" -> "red" for "pick the
// blue cup -> grasps the red cup"), applied to instructions. Text only; triage/swap_divergence.h
// asks the policy what the swap changes.
#pragma once

#include <map>
#include <string>
#include <vector>

namespace vlaf::triage {

// Word -> replacement, both lower case.
using WordSwaps = std::map<std::string, std::string>;

// Parses "FROM=TO" (letters only on both sides, FROM not already in `swaps`) into `swaps`, lower
// case. Throws Error naming the text otherwise.
void AddWordSwap(const std::string& text, WordSwaps* swaps);

// The whole words of `instruction` (runs of ASCII letters), lower case, in order. Thread safety: a
// pure function.
std::vector<std::string> InstructionWords(const std::string& instruction);

// `instruction` with every whole word (a run of ASCII letters, matched case-insensitively) that
// `swaps` names replaced, the rest kept as it was. Returns it unchanged when no word matches.
// Thread safety: a pure function.
std::string SwapWords(const std::string& instruction, const WordSwaps& swaps);

}  // namespace vlaf::triage
