// Dumps what the C++ readers see of a store and its splits, for tests/python_reader_test.py to
// compare python/vlaforget against: same ids, same arrays.
//
//   store_dump STORE SPLITS OUT
// OUT/actions.f32, states.f32    every frame's row (store width), float32 row-major
// OUT/frames.json                each frame's instruction; each episode's dataset, first frame,
//                                length, instruction and metadata text; the ids per split/role
// OUT/image_FRAME.rgb            decoded RGB bytes (OpenCV) of camera 0 at a few frames
#include <fstream>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <nlohmann/json.hpp>

#include "splits/splits.h"
#include "store/store.h"

int main(int argc, char** argv) {
  if (argc != 4) {
    std::cerr << "usage: store_dump STORE SPLITS OUT\n";
    return 2;
  }
  using namespace vlaf;
  const auto st = store::Store::Open(argv[1]);
  const auto sd = splits::SplitsDir::Open(argv[2]);
  const std::string out = argv[3];
  const uint64_t n = st->num_frames();
  auto dump = [&](const std::string& name, int dim, void (store::Store::*copy)(uint64_t, uint64_t, float*) const) {
    std::vector<float> v(n * static_cast<size_t>(dim));
    if (dim > 0) ((*st).*copy)(0, n, v.data());
    std::ofstream(out + "/" + name, std::ios::binary).write(reinterpret_cast<const char*>(v.data()), v.size() * 4);
  };
  dump("actions.f32", st->action_dim(), &store::Store::CopyActions);
  dump("states.f32", st->state_dim(), &store::Store::CopyStates);
  nlohmann::json j;
  for (uint64_t f = 0; f < n; ++f) j["frame_instruction"].push_back(std::string(st->str(st->frame(f).instruction())));
  for (uint64_t e = 0; e < st->num_episodes(); ++e) {
    const store::EpisodeRecord& ep = st->episode(e);
    j["episodes"].push_back({{"dataset", st->manifest().datasets[ep.dataset].spec.name},
                             {"first_frame", ep.first_frame},
                             {"length", ep.length},
                             {"instruction", std::string(st->str(ep.instruction))},
                             {"metadata", std::string(st->episode_metadata(e))}});
  }
  for (int s = 0; s < 3; ++s) {
    for (int r = 0; r < 4; ++r)
      j["ids"][splits::kSplitNames[s]][splits::kRoleNames[r]] = sd.Ids(splits::Split(s), splits::Role(r));
  }
  std::vector<uint64_t> images;
  for (uint64_t f = 0; f < n && images.size() < 8; f += n / 8 + 1) {
    const auto bytes = st->image(f, 0);
    if (bytes.empty()) continue;
    cv::Mat bgr = cv::imdecode(cv::Mat(1, static_cast<int>(bytes.size()), CV_8U, const_cast<uint8_t*>(bytes.data())),
                               cv::IMREAD_COLOR);
    cv::Mat rgb;
    cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
    std::ofstream(out + "/image_" + std::to_string(f) + ".rgb", std::ios::binary)
        .write(reinterpret_cast<const char*>(rgb.data), static_cast<std::streamsize>(rgb.total() * 3));
    j["images"].push_back({{"frame", f}, {"height", rgb.rows}, {"width", rgb.cols}});
  }
  std::ofstream(out + "/frames.json") << j.dump() << "\n";
  return 0;
}
