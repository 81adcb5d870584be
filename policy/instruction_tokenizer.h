// The instruction tokenizer: a sentencepiece model, trained by the project on a store's
// instructions or loaded from an existing .model file (such as Llama's). Thread-safe for
// concurrent Encode calls.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace vlaf::policy {

class InstructionTokenizer {
 public:
  // Trains a BPE model of at most `vocab_size` pieces on `texts` (duplicates are fine).
  // Deterministic for the same texts. Throws Error when sentencepiece fails.
  static InstructionTokenizer Train(const std::vector<std::string>& texts, int vocab_size);
  // Loads a serialized sentencepiece model (the bytes of a .model file). Throws Error.
  static InstructionTokenizer FromSerialized(const std::string& bytes, const std::string& origin);
  static InstructionTokenizer Load(const std::filesystem::path& model_file);

  InstructionTokenizer(InstructionTokenizer&&) noexcept;
  InstructionTokenizer& operator=(InstructionTokenizer&&) noexcept;
  ~InstructionTokenizer();

  int vocab_size() const { return pieces_; }
  int pad_id() const { return pad_; }  // left padding, masked out of attention
  int bos_id() const { return bos_; }
  int eos_id() const { return eos_; }
  // Exactly `length` ids, left-padded with pad_id(): [pad..., bos, pieces..., eos]. Pieces
  // beyond length - 2 are cut, keeping the first ones.
  std::vector<int64_t> Encode(const std::string& text, int length) const;
  const std::string& serialized() const { return serialized_; }

 private:
  InstructionTokenizer();
  struct Handle;
  std::unique_ptr<Handle> handle_;
  std::string serialized_;
  int pieces_ = 0, pad_ = 0, bos_ = 0, eos_ = 0;
};

}  // namespace vlaf::policy
