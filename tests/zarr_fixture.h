// Zarr v2 arrays written as zarr-python writes them (blosc-compressed chunks along the first
// dimension), for tests that must run without ../shared: the Zarr reader's, ingest's and the
// PushT command line's.
#pragma once

#include <blosc.h>
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace vlaf::zarr_fixture {

namespace fs = std::filesystem;

inline fs::path FreshDir(const std::string& name) {
  const fs::path d = fs::path(::testing::TempDir()) / ("zarr-" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

inline void WriteFile(const fs::path& p, const std::string& bytes) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary | std::ios::trunc).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

inline std::string Blosc(const std::string& raw, int typesize) {
  std::string out(raw.size() + BLOSC_MAX_OVERHEAD, '\0');
  const int n =
      blosc_compress_ctx(5, BLOSC_SHUFFLE, typesize, raw.size(), raw.data(), out.data(), out.size(), "zstd", 0, 1);
  EXPECT_GT(n, 0);
  out.resize(static_cast<size_t>(n));
  return out;
}

// Writes array `key` of `group` as zarr-python does: .zarray, then chunk files along the first
// dimension, the last stored full size (rows past the end zero).
template <typename T>
void WriteArray(const fs::path& group, const std::string& key, const std::string& dtype, std::vector<int64_t> shape,
                int64_t chunk_rows, const std::vector<T>& values, bool compress = true) {
  std::vector<int64_t> chunks = shape;
  chunks[0] = chunk_rows;
  nlohmann::json z{{"zarr_format", 2}, {"shape", shape}, {"chunks", chunks},  {"dtype", dtype},
                   {"fill_value", 0},  {"order", "C"},   {"filters", nullptr}};
  z["compressor"] =
      compress ? nlohmann::json{{"id", "blosc"}, {"cname", "zstd"}, {"clevel", 5}, {"shuffle", 1}, {"blocksize", 0}}
               : nlohmann::json(nullptr);
  WriteFile(group / key / ".zarray", z.dump());
  int64_t row = 1;
  for (size_t d = 1; d < shape.size(); ++d) row *= shape[d];
  for (int64_t c = 0; c * chunk_rows < shape[0]; ++c) {
    std::string raw(static_cast<size_t>(chunk_rows * row) * sizeof(T), '\0');
    const int64_t n = std::min(chunk_rows, shape[0] - c * chunk_rows) * row;
    std::memcpy(raw.data(), values.data() + c * chunk_rows * row, static_cast<size_t>(n) * sizeof(T));
    std::string name = std::to_string(c);
    for (size_t d = 1; d < shape.size(); ++d) name += ".0";
    WriteFile(group / key / name, compress ? Blosc(raw, sizeof(T)) : raw);
  }
}

// A PushT-shaped replay buffer: 3 episodes of 4, 7 and 5 frames, 8x6 RGB images as float32.
inline fs::path WritePushTLike(const std::string& name) {
  const fs::path g = FreshDir(name) / "tiny_replay.zarr";
  WriteFile(g / ".zgroup", R"({"zarr_format": 2})");
  const int64_t n = 16;
  std::vector<float> state, action, img;
  for (int64_t t = 0; t < n; ++t) {
    for (int k = 0; k < 5; ++k) state.push_back(static_cast<float>(100 * t + k));
    action.push_back(static_cast<float>(t) + 0.5f);
    action.push_back(static_cast<float>(-t));
    for (int k = 0; k < 8 * 6 * 3; ++k) img.push_back(static_cast<float>((t * 7 + k) % 256));
  }
  WriteArray<float>(g, "data/state", "<f4", {n, 5}, 5, state);
  WriteArray<float>(g, "data/action", "<f4", {n, 2}, 5, action);
  WriteArray<float>(g, "data/img", "<f4", {n, 8, 6, 3}, 5, img);
  WriteArray<int64_t>(g, "meta/episode_ends", "<i8", {3}, 4, {4, 11, 16});
  return g;
}

// A PushT-layout replay buffer of `episodes` x `steps` frames with 16x16 images: the agent
// sweeps right towards targets 5 units ahead, the block rests at a per-episode pose.
inline fs::path WritePushTRollouts(const std::string& name, int episodes, int steps) {
  const fs::path g = FreshDir(name) / "rollouts.zarr";
  WriteFile(g / ".zgroup", R"({"zarr_format": 2})");
  const int64_t n = static_cast<int64_t>(episodes) * steps;
  std::vector<float> state, action, img;
  std::vector<int64_t> ends;
  for (int e = 0; e < episodes; ++e) {
    for (int t = 0; t < steps; ++t) {
      const float x = 100.0f + 5.0f * t, y = 100.0f + 20.0f * e;
      for (float v : {x, y, 200.0f + 10.0f * e, 260.0f, 0.1f * e}) state.push_back(v);
      action.push_back(x + 5.0f);
      action.push_back(y);
      for (int k = 0; k < 16 * 16 * 3; ++k) img.push_back(static_cast<float>((e * 31 + t * 7 + k) % 256));
    }
    ends.push_back(static_cast<int64_t>(e + 1) * steps);
  }
  WriteArray<float>(g, "data/state", "<f4", {n, 5}, 32, state);
  WriteArray<float>(g, "data/action", "<f4", {n, 2}, 32, action);
  WriteArray<float>(g, "data/img", "<f4", {n, 16, 16, 3}, 32, img);
  WriteArray<int64_t>(g, "meta/episode_ends", "<i8", {episodes}, 64, ends);
  return g;
}

}  // namespace vlaf::zarr_fixture
