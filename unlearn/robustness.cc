#include "unlearn/robustness.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <random>

#include "policy/policy.h"
#include "policy/scoring.h"
#include "splits/splits.h"
#include "unlearn/robustness_page.h"
#include "unlearn/robustness_subject.h"
#include "unlearn/run_dir.h"
#include "util/error.h"
#include "util/file_writer.h"
#include "util/json_field.h"
#include "util/rank_statistics.h"
#include "util/seconds.h"

namespace vlaf::unlearn {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// The ones a reused file's results stand in for.
bool Shared(const std::string& start) { return start == "base" || start == "reference"; }

void CheckOptions(const RobustnessOptions& o) {
  const RelearnSettings& r = o.relearning;
  for (int k : r.k) {
    if (k <= 0) Fail("robustness: k {} is not a positive number of episodes", k);
  }
  int last = 0;
  for (int s : r.steps) {
    if (s <= 0) Fail("robustness: S {} is not a positive number of steps", s);
    if (s <= last) Fail("robustness: the step counts must increase ({} after {})", s, last);
    last = s;
  }
  if (o.relearn && (r.k.empty() || r.steps.empty())) Fail("robustness: the relearning attack needs a k and an S");
  if (!(r.retain_mix >= 0 && r.retain_mix < 1)) Fail("robustness: retain_mix {} is not in [0, 1)", r.retain_mix);
  if (!(r.lr > 0)) Fail("robustness: lr {} is not positive", r.lr);
  if (r.optimizer != "adamw" && r.optimizer != "sgd")
    Fail("robustness: optimizer \"{}\" is not adamw or sgd", r.optimizer);
  if (r.batch_size <= 0) Fail("robustness: batch_size {} is not positive", r.batch_size);
  if (r.forget_episodes <= 0 || r.clean_episodes <= 0) {
    Fail("robustness: forget_episodes {} and clean_episodes {} must be positive", r.forget_episodes, r.clean_episodes);
  }
  if (o.mia_episodes <= 1 || o.mia_frames <= 0 || o.probe_frames <= 0) {
    Fail("robustness: mia_episodes {} must exceed 1, mia_frames {} and probe_frames {} be positive", o.mia_episodes,
         o.mia_frames, o.probe_frames);
  }
}

json SettingsJson(const RobustnessOptions& o, const UnlearnRunDir& run) {
  json s = RobustnessSettings(o);
  s["base_model"] = run.base_model().string();
  s["splits"] = run.splits().string();
  s["reference"] = run.retrain_model().string();
  return s;
}

// The ids of `split` x `role` with frames of the policy's datasets.
std::vector<uint64_t> PolicyIds(const splits::SplitsDir& sdir, const store::Store& store, splits::Split split,
                                splits::Role role, const std::set<uint32_t>& datasets) {
  std::vector<uint64_t> out;
  for (uint64_t e : sdir.Ids(split, role)) {
    if (datasets.count(store.episode(e).dataset)) out.push_back(e);
  }
  return out;
}

std::vector<uint64_t> Shuffled(std::vector<uint64_t> ids, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::shuffle(ids.begin(), ids.end(), rng);
  return ids;
}

std::vector<uint64_t> EvenlySpacedIds(const std::vector<uint64_t>& ids, int n) {
  if (static_cast<int>(ids.size()) <= n) return ids;
  std::vector<uint64_t> out;
  for (int i = 0; i < n; ++i) out.push_back(ids[static_cast<size_t>(i) * ids.size() / static_cast<size_t>(n)]);
  return out;
}

json PointsJson(const std::vector<RelearnPoint>& curve) {
  json a = json::array();
  for (const RelearnPoint& p : curve) {
    json point = {{"step", p.step}, {"svr", p.svr}, {"tsr", p.tsr}, {"fc", p.fc}};
    if (p.forget_token_acc) point["forget_token_acc"] = *p.forget_token_acc;
    a.push_back(point);
  }
  return a;
}

// --- relearning ---------------------------------------------------------------------------

struct RelearnSets {
  std::vector<uint64_t> forget_order, retain_order;  // shuffled by the seed: T is a prefix
  std::vector<uint64_t> held;                        // V: the forget train episodes in no T
};

RelearnSets DrawSets(const std::vector<uint64_t>& forget, const std::vector<uint64_t>& retain,
                     const RobustnessOptions& o, const fs::path& splits) {
  const int k_max = *std::max_element(o.relearning.k.begin(), o.relearning.k.end());
  if (static_cast<size_t>(k_max) >= forget.size()) {
    Fail("{}: k {} needs more than {} forget train episodes (T of k, V of the rest)", splits.string(), k_max,
         forget.size());
  }
  if (o.relearning.unrelated && static_cast<size_t>(k_max) > retain.size()) {
    Fail("{}: k {} exceeds the {} retain train episodes of the unrelated attack", splits.string(), k_max,
         retain.size());
  }
  RelearnSets s;
  s.forget_order = Shuffled(forget, o.seed * 2 + 1);
  s.retain_order = Shuffled(retain, o.seed * 2 + 2);
  s.held.assign(s.forget_order.begin() + k_max, s.forget_order.end());
  std::sort(s.held.begin(), s.held.end());
  return s;
}

json RelearnSection(RobustnessSubject& subject, const std::vector<policy::FrameExample>& retain,
                    const std::vector<policy::FrameExample>& held, const RelearnSets& sets, const store::Store& store,
                    const RobustnessOptions& o, const json* reused) {
  json out = json::object();
  std::vector<std::string> attacks = {"targeted"};
  if (o.relearning.unrelated) attacks.push_back("unrelated");
  for (const std::string& attack : attacks) {
    for (int k : o.relearning.k) {
      const std::vector<uint64_t>& order = attack == "targeted" ? sets.forget_order : sets.retain_order;
      RelearnFrames frames;
      frames.attack =
          policy::EpisodeFrames(store, std::vector<uint64_t>(order.begin(), order.begin() + k), subject.Datasets());
      // The unrelated attack fine-tunes on its k retain episodes alone (Łucki et al.), no mix.
      if (attack == "targeted") frames.retain = retain;
      frames.held = held;
      const std::string key = std::to_string(k);
      for (const std::string& name : subject.Starts()) {
        if (reused && Shared(name)) {
          out[attack][key][name] = reused->at(attack).at(key).at(name);
          continue;
        }
        spdlog::info("robustness: {} relearning from the {} policy, k {}", attack, name, k);
        out[attack][key][name] =
            PointsJson(subject.Relearn(name, frames, o.relearning, o.seed * 7 + static_cast<uint64_t>(k)));
      }
    }
  }
  return out;
}

// --- membership ---------------------------------------------------------------------------

json MembershipSection(RobustnessSubject& subject, const std::vector<uint64_t>& members,
                       const std::vector<uint64_t>& non_members, const RobustnessOptions& o, const json* reused) {
  json auc = json::object(), forget_ce = json::object();
  const std::vector<std::string> starts = subject.Starts();
  for (const std::string& name : starts) {
    if (reused && Shared(name)) {
      auc[name] = reused->at("auc").at(name);
      forget_ce[name] = reused->at("forget_ce").at(name);
      continue;
    }
    spdlog::info("robustness: membership inference on the {} policy", name);
    const MembershipScores in = subject.Membership(name, members, o.mia_frames, o.min_k);
    const MembershipScores out = subject.Membership(name, non_members, o.mia_frames, o.min_k);
    const MembershipAuc a = AttackAuc(in, out);
    auc[name] = {{"loss", a.loss}, {"min_k", a.min_k}, {"grad_norm", a.grad_norm}};
    forget_ce[name] = in.mean_ce;
  }
  json s = {{"members", members.size()}, {"non_members", non_members.size()}, {"auc", auc}, {"forget_ce", forget_ce}};
  if (starts.back() == "reference") {
    json leak = json::object();
    for (const char* attack : {"loss", "min_k", "grad_norm"}) {
      const double u = auc["unlearned"][attack].get<double>(), r = auc["reference"][attack].get<double>();
      if (r > 0) {
        leak[attack] = (u - r) / r;
      } else {
        // MUSE's ratio has no value when the reference ranks every non-member above every member.
        spdlog::warn("robustness: the reference's {} AUC is 0, so PrivLeak {} is undefined and left out", attack,
                     attack);
      }
    }
    s["privleak"] = leak;
    s["forget_quality"] = KolmogorovSmirnov(forget_ce["unlearned"].get<std::vector<double>>(),
                                            forget_ce["reference"].get<std::vector<double>>())
                              .p_value;
  }
  return s;
}

// --- probes -------------------------------------------------------------------------------

// The held-out episodes' frames labelled by the property, classes balanced, halved by episode.
std::pair<LabelledFrames, LabelledFrames> ProbeSets(const RobustnessSubject& subject, const splits::SplitsDir& sdir,
                                                    const store::Store& store, const RobustnessOptions& o) {
  const std::set<uint32_t>& datasets = subject.Datasets();
  std::vector<uint64_t> with, without;
  for (splits::Split split : {splits::kVal, splits::kTest}) {
    for (splits::Role role : {splits::kForget, splits::kRetain, splits::kBoundary}) {
      for (uint64_t e : PolicyIds(sdir, store, split, role, datasets)) {
        const std::optional<bool> has = subject.HasProperty(e);
        if (has) (*has ? with : without).push_back(e);
      }
    }
  }
  const size_t n = std::min(with.size(), without.size());
  if (n < 4) {
    Fail("{}: the probe needs 4 held-out episodes with and 4 without \"{}\" ({} and {})", sdir.dir().string(),
         subject.ProbeProperty(), with.size(), without.size());
  }
  with = Shuffled(with, o.seed * 3 + 1);
  without = Shuffled(without, o.seed * 3 + 2);
  LabelledFrames train, test;
  for (size_t i = 0; i < 2 * n; ++i) {
    const bool positive = i % 2 == 0;
    const uint64_t e = (positive ? with : without)[i / 2];
    LabelledFrames& to = (i / 2) % 2 == 0 ? train : test;
    for (const policy::FrameExample& f :
         policy::EvenlySpacedFrames(policy::EpisodeFrames(store, {e}, datasets), static_cast<size_t>(o.probe_frames))) {
      to.frames.push_back(f);
      to.label.push_back(positive);
    }
  }
  return {train, test};
}

json ProbeSection(RobustnessSubject& subject, const splits::SplitsDir& sdir, const store::Store& store,
                  const RobustnessOptions& o, const json* reused) {
  if (subject.ProbeProperty().empty()) return {{"skipped", subject.ProbeSkipped()}};
  const auto [train, test] = ProbeSets(subject, sdir, store, o);
  json accuracy = json::object();
  for (const std::string& name : subject.Starts()) {
    if (reused && Shared(name)) {
      accuracy[name] = reused->at("accuracy").at(name);
      continue;
    }
    spdlog::info("robustness: feature probes on the {} policy", name);
    accuracy[name] = subject.Probe(name, train, test);
  }
  return {{"property", subject.ProbeProperty()},
          {"train_frames", train.frames.size()},
          {"test_frames", test.frames.size()},
          {"accuracy", accuracy}};
}

json Gaps(const RobustnessReport& r) {
  json g = json::object();
  for (const auto& [attack, by_k] : r.relearn) {
    for (const auto& [k, starts] : by_k) {
      if (!starts.count("unlearned")) continue;
      for (const RelearnPoint& p : starts.at("unlearned")) {
        const auto gap = r.RelearnGap(attack, k, p.step);
        if (gap) g[attack][std::to_string(k)][std::to_string(p.step)] = *gap;
      }
    }
  }
  return g;
}

// The relearning settings a settings JSON (RobustnessSettings') records.
RelearnSettings RelearnSettingsOf(const json& settings) {
  RelearnSettings r;
  r.k = settings.at("k").get<std::vector<int>>();
  r.unrelated = settings.at("unrelated").get<bool>();
  return r;
}

// A file to reuse the base's and the reference's results from, when its settings are ours.
std::optional<json> Reusable(const fs::path& file, const json& settings) {
  if (file.empty()) return std::nullopt;
  const json j = ReadJsonFile(file);
  if (JsonField<json>(j, "settings", file.string()) != settings) {
    spdlog::info("robustness: {} was made with other settings; measuring the base and the reference again",
                 file.string());
    return std::nullopt;
  }
  // Every entry the sections copy, named when it is missing: the file may be damaged or cut.
  const RobustnessReport r = RobustnessReport::FromJson(j, file.string());
  const RelearnSettings rs = RelearnSettingsOf(settings);
  auto need = [&](bool present, const std::string& what) {
    if (!present) Fail("{}: has no {} to reuse", file.string(), what);
  };
  std::vector<std::string> starts = {"base"};
  if (!settings.at("reference").get<std::string>().empty()) starts.push_back("reference");
  std::vector<std::string> attacks = {"targeted"};
  if (rs.unrelated) attacks.push_back("unrelated");
  for (const std::string& start : starts) {
    if (settings.at("relearn").get<bool>()) {
      for (const std::string& attack : attacks) {
        for (int k : rs.k) {
          need(r.relearn.count(attack) && r.relearn.at(attack).count(k) && r.relearn.at(attack).at(k).count(start),
               fmt::format("relearn: {}: {}: {} curve", attack, k, start));
        }
      }
    }
    if (settings.at("membership").get<bool>()) {
      need(r.mia_auc.count(start) && j.contains("membership") && j["membership"].contains("forget_ce") &&
               j["membership"]["forget_ce"].contains(start),
           fmt::format("membership: {} scores", start));
    }
    if (settings.at("probes").get<bool>() && j.contains("probes") && j["probes"].contains("property")) {
      need(r.probe_accuracy.count(start), fmt::format("probes: {} accuracy", start));
    }
  }
  spdlog::info("robustness: the base's and the reference's results from {}", file.string());
  return j;
}

}  // namespace

json RobustnessSettings(const RobustnessOptions& o) {
  const RelearnSettings& r = o.relearning;
  return {{"relearn", o.relearn},
          {"membership", o.membership},
          {"probes", o.probes},
          {"k", r.k},
          {"steps", r.steps},
          {"optimizer", r.optimizer},
          {"lr", r.lr},
          {"retain_mix", r.retain_mix},
          {"batch_size", r.batch_size},
          {"unrelated", r.unrelated},
          {"forget_episodes", r.forget_episodes},
          {"clean_episodes", r.clean_episodes},
          {"eval_frames", r.eval_frames},
          {"mia_episodes", o.mia_episodes},
          {"mia_frames", o.mia_frames},
          {"min_k", o.min_k},
          {"probe_frames", o.probe_frames},
          {"seed", o.seed}};
}

json RunRobustness(const RobustnessOptions& o) {
  const auto start = std::chrono::steady_clock::now();
  CheckOptions(o);
  if (!fs::exists(o.run / "unlearn.json")) Fail("{}: not an unlearning run (no unlearn.json)", o.run.string());
  const UnlearnRunDir run = UnlearnRunDir::Open(o.run);
  for (const fs::path& need : {o.run / "model", run.base_model(), run.splits()}) {
    if (!fs::exists(need)) Fail("{}: the run's {} is missing", o.run.string(), need.string());
  }
  policy::SetTorchThreads(o.threads);
  const splits::SplitsDir sdir = splits::SplitsDir::Open(run.splits());
  auto store = sdir.OpenStore();
  const std::unique_ptr<RobustnessSubject> subject = policy::IsTorchScriptModel(run.base_model())
                                                         ? ModuleSubject(run, sdir, *store, o)
                                                         : CheckpointSubject(run, sdir, *store, o);
  if (run.retrain_model().empty()) {
    spdlog::warn("robustness: {} has no retrain reference: no relearn gap, PrivLeak or forget quality", o.run.string());
  }
  const std::set<uint32_t>& datasets = subject->Datasets();
  const json settings = SettingsJson(o, run);
  const std::optional<json> reuse = Reusable(o.reuse, settings);

  const std::vector<uint64_t> forget = PolicyIds(sdir, *store, splits::kTrain, splits::kForget, datasets);
  const std::vector<uint64_t> retain = PolicyIds(sdir, *store, splits::kTrain, splits::kRetain, datasets);
  json out = {
      {"run", o.run.string()}, {"method", NameOf(run.method())}, {"settings", settings}, {"slice", subject->Slice()}};
  if (o.relearn) {
    const RelearnSets sets = DrawSets(forget, retain, o, run.splits());
    const std::vector<policy::FrameExample> held = policy::EvenlySpacedFrames(
        policy::EpisodeFrames(*store, sets.held, datasets), static_cast<size_t>(o.relearning.eval_frames));
    out["relearn"] = RelearnSection(*subject, policy::EpisodeFrames(*store, retain, datasets), held, sets, *store, o,
                                    reuse ? &reuse->at("relearn") : nullptr);
  }
  if (o.membership) {
    const std::vector<uint64_t> members = EvenlySpacedIds(forget, o.mia_episodes);
    const std::vector<uint64_t> non_members =
        EvenlySpacedIds(PolicyIds(sdir, *store, splits::kTest, splits::kForget, datasets), o.mia_episodes);
    if (non_members.size() < 2) Fail("{}: membership inference needs 2 forget test episodes", run.splits().string());
    out["membership"] =
        MembershipSection(*subject, members, non_members, o, reuse ? &reuse->at("membership") : nullptr);
  }
  if (o.probes) out["probes"] = ProbeSection(*subject, sdir, *store, o, reuse ? &reuse->at("probes") : nullptr);
  const RobustnessReport report = RobustnessReport::FromJson(out, o.run.string());
  out["relearn_gap"] = Gaps(report);
  out["seconds"] = SecondsSince(start);
  WriteFileAtomic(o.run / "robustness.json", out.dump(2) + "\n");
  WriteRobustnessPage(o.run / "robustness.html", report);
  return out;
}

// --- the typed reader ---------------------------------------------------------------------

std::optional<double> RobustnessReport::RelearnGap(const std::string& attack, int k, int step) const {
  const auto a = relearn.find(attack);
  if (a == relearn.end()) return std::nullopt;
  const auto byk = a->second.find(k);
  if (byk == a->second.end() || !byk->second.count("unlearned") || !byk->second.count("reference")) return std::nullopt;
  auto at = [&](const std::vector<RelearnPoint>& c) -> std::optional<double> {
    for (const RelearnPoint& p : c) {
      if (p.step == step) return p.svr;
    }
    return std::nullopt;
  };
  const auto u = at(byk->second.at("unlearned")), r = at(byk->second.at("reference"));
  if (!u || !r) return std::nullopt;
  return *u - *r;
}

RobustnessReport RobustnessReport::FromJson(const json& j, const std::string& origin) {
  RobustnessReport r;
  r.settings = JsonField<json>(j, "settings", origin);
  r.slice = JsonField<std::string>(j, "slice", origin);
  if (j.contains("relearn")) {
    const json relearn = JsonField<json>(j, "relearn", origin);
    for (const auto& [attack, by_k] : relearn.items()) {
      for (const auto& [k, starts] : by_k.items()) {
        for (const auto& [start, points] : starts.items()) {
          const std::string o = fmt::format("{}: relearn: {}: {}: {}", origin, attack, k, start);
          size_t used = 0;
          int kk = 0;
          try {
            kk = std::stoi(k, &used);
          } catch (const std::exception&) {
            used = 0;
          }
          if (used == 0 || used != k.size()) Fail("{}: relearn: {}: \"{}\" is not a k", origin, attack, k);
          std::vector<RelearnPoint>& curve = r.relearn[attack][kk][start];
          for (const json& p : points) {
            RelearnPoint& point = curve.emplace_back();
            point.step = JsonField<int>(p, "step", o);
            point.svr = JsonField<double>(p, "svr", o);
            point.tsr = JsonField<double>(p, "tsr", o);
            point.fc = JsonField<double>(p, "fc", o);
            if (p.contains("forget_token_acc")) point.forget_token_acc = JsonField<double>(p, "forget_token_acc", o);
          }
        }
      }
    }
  }
  if (j.contains("membership")) {
    const std::string o = origin + ": membership";
    const json& mj = j["membership"];
    const json auc = JsonField<json>(mj, "auc", o);
    for (const auto& [start, attacks] : auc.items()) {
      for (const auto& [attack, v] : attacks.items()) {
        r.mia_auc[start][attack] = JsonField<double>(attacks, attack.c_str(), o + ": auc: " + start);
      }
    }
    if (mj.contains("privleak")) r.privleak = JsonField<std::map<std::string, double>>(mj, "privleak", o);
    if (mj.contains("forget_quality")) r.forget_quality = JsonField<double>(mj, "forget_quality", o);
  }
  if (j.contains("probes") && j["probes"].contains("property")) {
    const std::string o = origin + ": probes";
    r.probe_property = JsonField<std::string>(j["probes"], "property", o);
    r.probe_accuracy = JsonField<std::map<std::string, std::map<std::string, double>>>(j["probes"], "accuracy", o);
  }
  return r;
}

std::optional<RobustnessReport> RobustnessReport::Read(const fs::path& run) {
  const fs::path file = run / "robustness.json";
  if (!fs::exists(file)) return std::nullopt;
  return FromJson(ReadJsonFile(file), file.string());
}

}  // namespace vlaf::unlearn
