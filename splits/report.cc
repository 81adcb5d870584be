#include <fmt/format.h>

#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <map>
#include <set>

#include "splits/splits.h"
#include "util/json_fields.h"
#include "util/base64.h"
#include "util/error.h"
#include "util/json_field.h"
#include "util/file_writer.h"

namespace vlaf::splits {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// A JPEG data URI of frame `frame`'s image from `camera` (< 0: the first camera with one),
// `size` pixels on its longer side; "" without one.
std::string Thumbnail(const store::Store& store, uint64_t frame, int camera, int size) {
  std::span<const uint8_t> bytes;
  if (camera >= 0) {
    if (camera < store.num_cameras()) bytes = store.image(frame, camera);
  } else {
    for (int c = 0; c < store.num_cameras() && bytes.empty(); ++c) bytes = store.image(frame, c);
  }
  if (bytes.empty()) return "";
  cv::Mat img = cv::imdecode(cv::Mat(1, static_cast<int>(bytes.size()), CV_8U, const_cast<uint8_t*>(bytes.data())),
                             cv::IMREAD_COLOR);
  if (img.empty()) Fail("{}: frame {} camera {}: the image cannot be decoded", store.dir().string(), frame, camera);
  const double scale = static_cast<double>(size) / std::max(img.cols, img.rows);
  cv::Mat small;
  cv::resize(img, small, cv::Size(), scale, scale, scale < 1 ? cv::INTER_AREA : cv::INTER_NEAREST);
  std::vector<uint8_t> jpeg;
  cv::imencode(".jpg", small, jpeg, {cv::IMWRITE_JPEG_QUALITY, 80});
  return "data:image/jpeg;base64," + Base64(jpeg);
}

// A 2-D path of the episode for the SVG plots: the first two state dimensions when the
// dataset has them (end-effector or agent position), else the running sum of the first two
// action dimensions. At most 48 points, rounded to 4 significant digits.
json Path2d(const store::Store& store, const store::EpisodeRecord& ep) {
  const store::DatasetInfo& d = store.manifest().datasets[ep.dataset];
  const bool state = d.spec.state_names.size() >= 2;
  const int dim = state ? store.state_dim() : store.action_dim();
  if (dim < 2 || ep.length == 0) return json::array();
  std::vector<float> v(static_cast<size_t>(ep.length) * dim);
  if (state)
    store.CopyStates(ep.first_frame, ep.length, v.data());
  else
    store.CopyActions(ep.first_frame, ep.length, v.data());
  if (!state) {
    for (uint32_t t = 1; t < ep.length; ++t) {
      v[t * dim] += v[(t - 1) * dim];
      v[t * dim + 1] += v[(t - 1) * dim + 1];
    }
  }
  json xs = json::array(), ys = json::array();
  const uint32_t points = std::min<uint32_t>(ep.length, 48);
  auto round4 = [](float x) { return std::stod(fmt::format("{:.4g}", x)); };
  for (uint32_t i = 0; i < points; ++i) {
    const uint32_t t =
        points == 1 ? 0 : static_cast<uint32_t>(static_cast<uint64_t>(i) * (ep.length - 1) / (points - 1));
    xs.push_back(round4(v[t * dim]));
    ys.push_back(round4(v[t * dim + 1]));
  }
  return {xs, ys};
}

}  // namespace

void WriteReport(const SplitsDir& splits, const store::Store& store, const fs::path& out, const ReportOptions& opt) {
  if (opt.frames < 1 || opt.thumb < 8 || opt.page_size < 1) Fail("report: frames >= 1, thumb >= 8, page size >= 1");
  const json boundary = ReadJsonFile(splits.dir() / "boundary.json");
  const json mismatch = ReadJsonFile(splits.dir() / "mismatch.json");
  std::set<uint64_t> shown;  // episodes the page shows in detail
  json pairs = json::array();
  for (const json& p : mismatch) {
    shown.insert(p["forget"].get<uint64_t>());
    shown.insert(p["retain"].get<uint64_t>());
    pairs.push_back({p["split"], p["forget"], p["retain"], p["instruction"], p["visual"], p["trajectory"],
                     p["combined"], p["reason"]});
  }
  json members = json::array();
  for (const json& m : boundary["members"]) {
    shown.insert(m["episode"].get<uint64_t>());
    shown.insert(m["partner"].get<uint64_t>());
    members.push_back(
        {m["episode"], m["partner"], m["channel"], m["visual"], m["instruction"], m["trajectory"], m["split"]});
  }
  for (int s = 0; s < 3; ++s) {
    for (uint64_t e : splits.Ids(Split(s), kForget)) shown.insert(e);
  }
  json refinement;
  std::map<uint64_t, std::string> refined_as;  // episode -> "added" | "flagged"
  if (splits.info().contains("refinement")) {
    const Refinement r = Refinement::Read(splits.dir() / splits.info()["refinement"].get<std::string>());
    for (const auto& [what, episodes] : {std::pair{"added", &r.added}, std::pair{"flagged", &r.flagged}}) {
      for (const RefinedEpisode& a : *episodes) {
        if (a.episode >= store.num_episodes())
          Fail("{}/refinement.json: episode {} is not in the store", splits.dir().string(), a.episode);
        shown.insert(a.episode);
        refined_as[a.episode] = what;
      }
    }
    refinement = ToJson(r);
  }
  std::vector<std::string> role_of(store.num_episodes()), split_of(store.num_episodes());
  for (int s = 0; s < 3; ++s) {
    for (int r = 0; r < 4; ++r) {
      for (uint64_t e : splits.Ids(Split(s), Role(r))) {
        if (e >= store.num_episodes()) Fail("{}: episode {} is not in the store", splits.dir().string(), e);
        role_of[e] = kRoleNames[r];
        split_of[e] = kSplitNames[s];
      }
    }
  }
  json thumbs = json::array();
  json episodes = json::object();
  for (uint64_t e : shown) {
    const store::EpisodeRecord& ep = store.episode(e);
    json frames = json::array();
    for (int i = 0; i < opt.frames && ep.length > 0; ++i) {
      const uint64_t t = opt.frames == 1 ? 0 : static_cast<uint64_t>(i) * (ep.length - 1) / (opt.frames - 1);
      std::string uri = Thumbnail(store, ep.first_frame + t, opt.camera, opt.thumb);
      if (uri.empty()) continue;
      frames.push_back(thumbs.size());
      thumbs.push_back(std::move(uri));
    }
    episodes[std::to_string(e)] = {{"instruction", std::string(store.str(ep.instruction))},
                                   {"task", std::string(store.str(ep.task))},
                                   {"dataset", store.manifest().datasets[ep.dataset].spec.name},
                                   {"split", split_of[e]},
                                   {"role", role_of[e]},
                                   {"length", ep.length},
                                   {"frames", frames},
                                   {"path", Path2d(store, ep)}};
    if (auto it = refined_as.find(e); it != refined_as.end()) episodes[std::to_string(e)]["refined"] = it->second;
  }
  const json& top = splits.info();
  const json data = {
      {"request", top["request"]},
      {"store", top["store"]},
      {"counts", top["counts"]},
      {"strata", top["strata"]},
      {"leaks", top["leaks"]},
      {"dedup", top["dedup"]},
      {"warnings", top["warnings"]},
      {"boundary_thresholds", boundary["thresholds"]},
      {"camera",
       opt.camera >= 0 && opt.camera < store.num_cameras() ? store.manifest().schema.cameras[opt.camera].name : ""},
      {"page_size", opt.page_size},
      {"pairs", pairs},
      {"boundary", members},
      {"refinement", refinement},
      {"episodes", episodes},
      {"thumbs", thumbs}};
  // "</" would end the <script> element the data sits in; "<\/" is the same JSON string.
  std::string text = data.dump();
  for (size_t pos = 0; (pos = text.find("</", pos)) != std::string::npos; pos += 3) text.replace(pos, 2, "<\\/");
  std::string page = kReportPage;
  const std::string marker = "/*VLAF_DATA*/";
  const size_t at = page.find(marker);
  if (at == std::string::npos) Fail("report: the page template has no data marker");
  page.replace(at, marker.size(), text);
  WriteFileAtomic(out, page);
}

}  // namespace vlaf::splits
