// A C interface to sentencepiece, built as its own shared object and loaded with RTLD_DEEPBIND
// (policy/instruction_tokenizer.cc).
//
// Why: Debian's libsentencepiece carries a private copy of protobuf 3.14 and exports its
// symbols, while LibTorch and the tf.Example reader link the system protobuf 3.21. In one
// process the dynamic linker binds sentencepiece's protobuf calls to 3.21 and its version check
// aborts the program. Loaded deep-bound, this object and sentencepiece resolve protobuf to
// sentencepiece's own copy; only plain C types cross the boundary.
#include <sentencepiece_processor.h>
#include <sentencepiece_trainer.h>

#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

namespace {

void SetError(const std::string& what, char* err, size_t err_len) {
  if (err_len == 0) return;
  std::strncpy(err, what.c_str(), err_len - 1);
  err[err_len - 1] = '\0';
}

class ArrayIterator : public sentencepiece::SentenceIterator {
 public:
  ArrayIterator(const char* const* texts, size_t n) {
    for (size_t i = 0; i < n; ++i) lines_.emplace_back(texts[i]);
  }
  bool done() const override { return i_ >= lines_.size(); }
  void Next() override { ++i_; }
  const std::string& value() const override { return lines_[i_]; }
  sentencepiece::util::Status status() const override { return sentencepiece::util::Status(); }

 private:
  std::vector<std::string> lines_;
  size_t i_ = 0;
};

}  // namespace

extern "C" {

// Trains a model on `n` texts with sentencepiece's command-line `args`. On success returns 0 and
// a malloc'ed serialized model in *model (free with vlaf_spm_free_buffer).
int vlaf_spm_train(const char* const* texts, size_t n, const char* args, char** model, size_t* model_len, char* err,
                   size_t err_len) {
  ArrayIterator it(texts, n);
  std::string out;
  const auto status = sentencepiece::SentencePieceTrainer::Train(args, &it, &out);
  if (!status.ok()) {
    SetError(status.ToString(), err, err_len);
    return 1;
  }
  *model = static_cast<char*>(std::malloc(out.size()));
  std::memcpy(*model, out.data(), out.size());
  *model_len = out.size();
  return 0;
}

void vlaf_spm_free_buffer(char* p) { std::free(p); }

// A processor for a serialized model, or null with the reason in `err`.
void* vlaf_spm_load(const char* bytes, size_t len, char* err, size_t err_len) {
  auto* sp = new sentencepiece::SentencePieceProcessor();
  const auto status = sp->LoadFromSerializedProto(std::string(bytes, len));
  if (!status.ok()) {
    SetError(status.ToString(), err, err_len);
    delete sp;
    return nullptr;
  }
  return sp;
}

void vlaf_spm_free(void* sp) { delete static_cast<sentencepiece::SentencePieceProcessor*>(sp); }

// pieces, pad, bos, eos ids (-1 when the model has none).
void vlaf_spm_info(void* handle, int* pieces, int* pad, int* bos, int* eos) {
  auto* sp = static_cast<sentencepiece::SentencePieceProcessor*>(handle);
  *pieces = sp->GetPieceSize();
  *pad = sp->pad_id();
  *bos = sp->bos_id();
  *eos = sp->eos_id();
}

// Encodes `text` into at most `cap` ids; returns how many pieces the text has (may exceed cap),
// or -1 on failure.
int vlaf_spm_encode(void* handle, const char* text, size_t len, int* ids, int cap) {
  std::vector<int> pieces;
  if (!static_cast<sentencepiece::SentencePieceProcessor*>(handle)->Encode(std::string(text, len), &pieces).ok()) {
    return -1;
  }
  for (int i = 0; i < cap && i < static_cast<int>(pieces.size()); ++i) ids[i] = pieces[i];
  return static_cast<int>(pieces.size());
}

}  // extern "C"
