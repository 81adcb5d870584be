#include "policy/instruction_tokenizer.h"

#include <dlfcn.h>
#include <fcntl.h>
#include <unistd.h>
#include <fmt/format.h>

#include <cstdio>
#include <fstream>
#include <mutex>
#include <sstream>

#include "util/error.h"

namespace vlaf::policy {

namespace {

// sentencepiece, reached through policy/sentencepiece_shim.cc loaded deep-bound (see there for
// why it cannot be linked into the process directly).
struct SentencePieceLibrary {
  int (*train)(const char* const*, size_t, const char*, char**, size_t*, char*, size_t);
  void (*free_buffer)(char*);
  void* (*load)(const char*, size_t, char*, size_t);
  void (*free)(void*);
  void (*info)(void*, int*, int*, int*, int*);
  int (*encode)(void*, const char*, size_t, int*, int);

  static const SentencePieceLibrary& Get() {
    static std::once_flag once;
    static SentencePieceLibrary lib;
    std::call_once(once, [] {
      const char* env = std::getenv("VLAF_SENTENCEPIECE_SHIM");
      const std::string path = env ? env : VLAF_SENTENCEPIECE_SHIM;
      void* h = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL | RTLD_DEEPBIND);
      if (!h) Fail("cannot load the sentencepiece shim {}: {}", path, dlerror());
      auto sym = [&](const char* name) {
        void* p = dlsym(h, name);
        if (!p) Fail("{}: no symbol {}", path, name);
        return p;
      };
      lib.train = reinterpret_cast<decltype(lib.train)>(sym("vlaf_spm_train"));
      lib.free_buffer = reinterpret_cast<decltype(lib.free_buffer)>(sym("vlaf_spm_free_buffer"));
      lib.load = reinterpret_cast<decltype(lib.load)>(sym("vlaf_spm_load"));
      lib.free = reinterpret_cast<decltype(lib.free)>(sym("vlaf_spm_free"));
      lib.info = reinterpret_cast<decltype(lib.info)>(sym("vlaf_spm_info"));
      lib.encode = reinterpret_cast<decltype(lib.encode)>(sym("vlaf_spm_encode"));
    });
    return lib;
  }
};

}  // namespace

struct InstructionTokenizer::Handle {
  void* sp = nullptr;
  ~Handle() {
    if (sp) SentencePieceLibrary::Get().free(sp);
  }
};

InstructionTokenizer::InstructionTokenizer() = default;
InstructionTokenizer::InstructionTokenizer(InstructionTokenizer&&) noexcept = default;
InstructionTokenizer& InstructionTokenizer::operator=(InstructionTokenizer&&) noexcept = default;
InstructionTokenizer::~InstructionTokenizer() = default;

InstructionTokenizer InstructionTokenizer::Train(const std::vector<std::string>& texts, int vocab_size) {
  std::vector<const char*> lines;
  for (const auto& t : texts) {
    if (!t.empty()) lines.push_back(t.c_str());
  }
  if (lines.empty()) Fail("instruction tokenizer: no instructions to train on");
  // hard_vocab_limit=false: a small corpus may not support `vocab_size` pieces. One thread and
  // no sampling keep the model the same from run to run.
  const std::string args = fmt::format(
      "--vocab_size={} --model_type=bpe --character_coverage=1.0 --hard_vocab_limit=false "
      "--pad_id=3 --num_threads=1 --input_sentence_size=0 --shuffle_input_sentence=false "
      "--minloglevel=2",
      vocab_size);
  const auto& lib = SentencePieceLibrary::Get();
  char* model = nullptr;
  size_t len = 0;
  char err[512] = {0};
  // sentencepiece logs its command line to stderr before it reads --minloglevel, and has no other
  // switch: stderr is parked on /dev/null while it trains (a failure comes back in `err`).
  std::fflush(stderr);
  const int saved = ::dup(2), null = ::open("/dev/null", O_WRONLY);
  if (saved >= 0 && null >= 0) ::dup2(null, 2);
  const int rc = lib.train(lines.data(), lines.size(), args.c_str(), &model, &len, err, sizeof err);
  if (saved >= 0 && null >= 0) ::dup2(saved, 2);
  if (saved >= 0) ::close(saved);
  if (null >= 0) ::close(null);
  if (rc != 0) Fail("instruction tokenizer: sentencepiece training failed: {}", err);
  std::string bytes(model, len);
  lib.free_buffer(model);
  return FromSerialized(bytes, "trained model");
}

InstructionTokenizer InstructionTokenizer::FromSerialized(const std::string& bytes, const std::string& origin) {
  const auto& lib = SentencePieceLibrary::Get();
  InstructionTokenizer t;
  char err[512] = {0};
  t.handle_ = std::make_unique<Handle>();
  t.handle_->sp = lib.load(bytes.data(), bytes.size(), err, sizeof err);
  if (!t.handle_->sp) Fail("{}: not a sentencepiece model: {}", origin, err);
  int pad;
  lib.info(t.handle_->sp, &t.pieces_, &pad, &t.bos_, &t.eos_);
  if (t.bos_ < 0 || t.eos_ < 0) Fail("{}: the model has no bos or eos piece", origin);
  t.pad_ = pad >= 0 ? pad : 0;  // without a pad piece, unk (0) pads: padding is masked anyway
  t.serialized_ = bytes;
  return t;
}

InstructionTokenizer InstructionTokenizer::Load(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) Fail("{}: cannot open", file.string());
  std::stringstream ss;
  ss << in.rdbuf();
  return FromSerialized(ss.str(), file.string());
}

std::vector<int64_t> InstructionTokenizer::Encode(const std::string& text, int length) const {
  const int room = std::max(0, length - 2);
  std::vector<int> pieces(static_cast<size_t>(room));
  const int n = SentencePieceLibrary::Get().encode(handle_->sp, text.data(), text.size(), pieces.data(), room);
  if (n < 0) Fail("instruction tokenizer: cannot encode \"{}\"", text);
  const int keep = std::min(n, room);
  std::vector<int64_t> out(static_cast<size_t>(length), pad_);
  size_t at = static_cast<size_t>(length - keep - 2);
  out[at++] = bos_;
  for (int i = 0; i < keep; ++i) out[at++] = pieces[static_cast<size_t>(i)];
  out[at] = eos_;
  return out;
}

}  // namespace vlaf::policy
