// bench/ingest: ingest throughput against a raw sequential read of the same bytes, and the
// Parquet decoder against peer readers, all measured in this run.
//
// usage: bench_ingest [GB] [--json]   (default 1: the bridge shard and the pusht data file are each
//                             replicated to about GB gigabytes in a temporary directory)
// Peers: hyparquet and parquet-wasm via node, from tests/parquet_fixtures (npm ci there first);
// skipped with a note if node or the packages are missing.
#include <fmt/format.h>

#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <thread>

#include "bench/bench_util.h"
#include "ingest/example.pb.h"
#include "ingest/ingest.h"
#include "ingest/tfrecord_reader.h"
#include "ingest/parquet_reader.h"
#include "store/store.h"

namespace fs = std::filesystem;
using namespace vlaf;

namespace {

const fs::path kSource = VLAF_SOURCE_DIR;

double MiB(uint64_t b) { return static_cast<double>(b) / (1 << 20); }

// Where the human-readable lines go (stderr with --json) and every measured row, for --json.
std::FILE* g_out = stdout;
nlohmann::json g_rows = nlohmann::json::array();

void Row(const std::string& what, uint64_t bytes, double secs, double raw_secs) {
  fmt::print(g_out, "  {:<56} {:9.1f} MiB/s   {:6.2f}x raw read\n", what, MiB(bytes) / secs, raw_secs / secs);
  g_rows.push_back({{"what", what},
                    {"bytes", bytes},
                    {"seconds", secs},
                    {"mib_per_second", MiB(bytes) / secs},
                    {"vs_raw_read", raw_secs / secs}});
}

std::vector<fs::path> Replicate(const fs::path& src, const fs::path& dir, uint64_t target,
                                const std::function<std::string(size_t, size_t)>& name) {
  const uint64_t size = fs::file_size(src);
  const size_t n = static_cast<size_t>((target + size - 1) / size);
  std::vector<fs::path> out;
  for (size_t i = 0; i < n; ++i) {
    out.push_back(dir / name(i, n));
    fs::create_directories(out.back().parent_path());
    fs::copy_file(src, out.back(), fs::copy_options::overwrite_existing);
  }
  return out;
}

void BenchRlds(const fs::path& root, uint64_t target) {
  const fs::path shard = kSource /
                         "data/bridge_sample/bridge_dataset/1.0.0/"
                         "bridge_dataset-train.tfrecord-00000-of-00001";
  const fs::path dir = root / "bridge_dataset/1.0.0";
  auto files = Replicate(shard, dir, target, [](size_t i, size_t n) {
    return fmt::format("bridge_dataset-train.tfrecord-{:05d}-of-{:05d}", i, n);
  });
  fs::copy_file(shard.parent_path() / "features.json", dir / "features.json");
  std::string lengths;
  for (size_t i = 0; i < files.size(); ++i) lengths += (i ? ",\"25\"" : "\"25\"");
  std::ofstream(dir / "dataset_info.json")
      << R"({"name": "bridge_dataset", "version": "1.0.0", "splits": [{"name": "train", )"
      << R"("filepathTemplate": "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}", "shardLengths": [)" << lengths
      << "]}]}";
  uint64_t sum = 0, bytes = 0;
  bench::EvictFromPageCache(files);
  const double cold_raw = bench::Seconds([&] { bytes = bench::RawRead(files, &sum); });
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  struct Cold {
    int threads;
    bool reference;
    double seconds;
  };
  std::vector<Cold> cold_ingest;
  for (bool reference : {false, true}) {
    for (int threads : {1, cores}) {
      bench::EvictFromPageCache(files);
      cold_ingest.push_back({threads, reference, bench::Seconds([&] {
                               ingest::RldsOptions opt;
                               opt.dir = dir;
                               opt.config_dir = kSource / "configs";
                               opt.threads = threads;
                               opt.reference_images = reference;
                               store::StoreWriter w(root / "store");
                               ingest::IngestRlds(opt, &w);
                               w.Commit();
                             })});
      fs::remove_all(root / "store");
    }
  }
  fmt::print(g_out, "RLDS: {} shards, {:.0f} MiB (bridge sample replicated)\n", files.size(), MiB(bytes));
  fmt::print(g_out, " cold page cache (sources evicted before each run):\n");
  fmt::print(g_out, "  {:<56} {:9.1f} MiB/s\n", "raw read(2)", MiB(bytes) / cold_raw);
  for (const Cold& c : cold_ingest) {
    Row(fmt::format("ingest + commit, {} thread{}, CRC on, images {}", c.threads, c.threads > 1 ? "s" : "",
                    c.reference ? "referenced" : "copied"),
        bytes, c.seconds, cold_raw);
  }
  bench::RawRead(files, &sum);  // warm the page cache for both sides
  double raw = bench::BestSeconds(3, [&] { bytes = bench::RawRead(files, &sum); });
  fmt::print(g_out, " warm page cache:\n");
  fmt::print(g_out, "  {:<56} {:9.1f} MiB/s\n", "raw read(2)", MiB(bytes) / raw);
  double parse = bench::BestSeconds(3, [&] {
    size_t features = 0;
    for (const auto& f : files) {
      ingest::TfRecordReader r(f, true);
      std::span<const uint8_t> rec;
      while (r.Next(&rec)) {
        tf::Example ex;
        ex.ParseFromArray(rec.data(), static_cast<int>(rec.size()));
        features += static_cast<size_t>(ex.features().feature_size());
      }
    }
    if (features == 0) std::fputs("nothing parsed\n", stderr);
  });
  Row("TFRecord + CRC + tf.Example parse only (no store)", bytes, parse, raw);
  struct Run {
    int threads;
    bool crc, commit;
  };
  for (Run run : {Run{1, true, false}, Run{1, true, true}, Run{1, false, true}, Run{cores, true, true}}) {
    ingest::RldsOptions opt;
    opt.dir = dir;
    opt.config_dir = kSource / "configs";
    opt.verify_crc = run.crc;
    opt.threads = run.threads;
    double secs = bench::Seconds([&] {
      store::StoreWriter w(root / "store");
      ingest::IngestRlds(opt, &w);
      if (run.commit) w.Commit();
    });
    Row(fmt::format("{}, {} thread{}, CRC {}",
                    run.commit ? "ingest + commit (stats, hashes, fsync)" : "decode + write, no commit", run.threads,
                    run.threads > 1 ? "s" : "", run.crc ? "on" : "off"),
        bytes, secs, raw);
    fs::remove_all(root / "store");
  }
}

double DecodeAll(const std::vector<fs::path>& files) {
  return bench::Seconds([&] {
    size_t values = 0;
    for (const auto& f : files) {
      ingest::parquet::ParquetFile p(f);
      for (const auto& leaf : p.leaves()) values += p.Read(leaf).valid.size();
    }
    if (values == 0) std::fputs("no values decoded\n", stderr);
  });
}

void BenchParquet(const fs::path& root, uint64_t target) {
  const fs::path src = kSource / "data/pusht_sample/data/chunk-000/file-000.parquet";
  auto files =
      Replicate(src, root / "parquet", target, [](size_t i, size_t) { return fmt::format("file-{:05d}.parquet", i); });
  uint64_t sum = 0, bytes = 0;
  bench::RawRead(files, &sum);
  double raw = bench::BestSeconds(3, [&] { bytes = bench::RawRead(files, &sum); });
  fmt::print(g_out, "Parquet: {} copies of the pusht data file, {:.0f} MiB (warm page cache)\n", files.size(),
             MiB(bytes));
  fmt::print(g_out, "  {:<56} {:9.1f} MiB/s\n", "raw read(2)", MiB(bytes) / raw);
  Row("vlaforget: decode every column", bytes, DecodeAll(files), raw);

  // Peers on one file, decoded `repeat` times in one process, against ours on the same.
  const int repeat = 20;
  const fs::path peer = kSource / "tests/parquet_fixtures/peer_read.mjs";
  std::string cmd = fmt::format("node {} {} {} 2>/dev/null", peer.string(), src.string(), repeat);
  FILE* p = ::popen(cmd.c_str(), "r");
  std::string out;
  char buf[512];
  while (p && std::fgets(buf, sizeof buf, p)) out += buf;
  int rc = p ? ::pclose(p) : -1;
  std::vector<fs::path> same(repeat, src);
  double ours = bench::BestSeconds(3, [&] { DecodeAll(same); });
  if (rc != 0 || out.empty()) {
    fmt::print(g_out, "  peers: not run (needs node and `npm ci` in tests/parquet_fixtures)\n");
    return;
  }
  auto j = nlohmann::json::parse(out);
  const double file_mib = MiB(fs::file_size(src)) * repeat;
  fmt::print(g_out,
             "  same file x{}: vlaforget {:.1f} MiB/s, hyparquet {:.1f} MiB/s, parquet-wasm "
             "{:.1f} MiB/s\n",
             repeat, file_mib / ours, file_mib / j["hyparquet"].get<double>(),
             file_mib / j["parquet_wasm"].get<double>());
  fmt::print(g_out, "  vlaforget vs hyparquet: {:.2f}x   vs parquet-wasm (arrow-rs): {:.2f}x\n",
             j["hyparquet"].get<double>() / ours, j["parquet_wasm"].get<double>() / ours);
  g_rows.push_back({{"what", fmt::format("same file x{}, against peers", repeat)},
                    {"vlaforget_seconds", ours},
                    {"hyparquet_seconds", j["hyparquet"].get<double>()},
                    {"parquet_wasm_seconds", j["parquet_wasm"].get<double>()}});
}

}  // namespace

int main(int argc, char** argv) {
  const bench::Args args(argc, argv, "bench_ingest [GB] [--json]", 1);
  const double gb = args.Number(0, 1.0);
  if (!(gb > 0)) args.Usage();
  g_out = args.out();
  const uint64_t target = static_cast<uint64_t>(gb * (1ull << 30));
  const fs::path root = fs::temp_directory_path() / "vlaf-bench-ingest";
  fs::remove_all(root);
  BenchRlds(root / "rlds", target);
  fs::remove_all(root / "rlds");
  BenchParquet(root, target);
  fs::remove_all(root);
  args.Emit({{"bench", "ingest"}, {"gb", gb}, {"rows", g_rows}});
  return 0;
}
