// libFuzzer target: one tf.train.Example record decoded into an episode with the bridge
// config, everything after the TFRecord framing.
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <unistd.h>

#include "ingest/ingest.h"
#include "store/store.h"
#include "util/error.h"

namespace fs = std::filesystem;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const fs::path dir = [] {
    fs::path d = fs::temp_directory_path() / ("vlaf-fuzz-example-" + std::to_string(::getpid()));
    fs::create_directories(d);
    const fs::path src = fs::path(VLAF_SOURCE_DIR) / "data/bridge_sample/bridge_dataset/1.0.0";
    fs::copy_file(src / "features.json", d / "features.json", fs::copy_options::overwrite_existing);
    std::ofstream(d / "dataset_info.json")
        << R"({"name": "bridge_dataset", "version": "1.0.0", "fileFormat": "tfrecord",
              "splits": [{"name": "train", "shardLengths": ["1"],
                          "filepathTemplate": "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}"}]})";
    return d;
  }();
  // Frame the input as one record with the CRC check off, so the decoder sees every input.
  std::ofstream shard(dir / "bridge_dataset-train.tfrecord-00000-of-00001", std::ios::binary | std::ios::trunc);
  uint64_t len = size;
  uint32_t zero = 0;
  shard.write(reinterpret_cast<const char*>(&len), 8);
  shard.write(reinterpret_cast<const char*>(&zero), 4);
  shard.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  shard.write(reinterpret_cast<const char*>(&zero), 4);
  shard.close();
  vlaf::ingest::RldsOptions opt;
  opt.dir = dir;
  opt.config_dir = fs::path(VLAF_SOURCE_DIR) / "configs";
  opt.verify_crc = false;
  try {
    vlaf::store::StoreWriter writer(dir / "out");
    vlaf::ingest::IngestRlds(opt, &writer);
  } catch (const vlaf::Error&) {
  }
  return 0;
}
