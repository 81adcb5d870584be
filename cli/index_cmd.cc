// vlaf index embed | build | neighbours | boundary | mismatch | leaks | duplicates
#include <fmt/format.h>

#include <algorithm>
#include <iostream>
#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "index/boundary_set.h"
#include "index/index.h"
#include "index/mismatch_pairs.h"
#include "index/result_json.h"
#include "store/store.h"
#include "util/error.h"

namespace vlaf::cli {

namespace {

struct Args {
  std::string store, factory, channel = "visual";
  std::vector<uint64_t> episodes;
  int visual_dim = 64, instruction_dim = 128, k = 10;
  double recall = 0.95;
  bool json = false;
};

void AddEmbedAndBuild(CLI::App* idx, const std::shared_ptr<Args>& a) {
  CLI::App* embed = idx->add_subcommand("embed", "Embed every episode (writes STORE.index/)");
  embed->add_option("STORE", a->store, "Store directory")->required()->check(CLI::ExistingDirectory);
  embed->add_option("--visual-dim", a->visual_dim, "PCA components kept")->capture_default_str();
  embed->add_option("--instruction-dim", a->instruction_dim, "Dense instruction dimension")->capture_default_str();
  embed->add_flag("--json", a->json, "Machine-readable summary on stdout");
  embed->callback([a] {
    auto s = store::Store::Open(a->store);
    const auto dir = index::IndexDirFor(a->store);
    index::EmbedStore(*s, dir, {a->visual_dim, a->instruction_dim});
    if (a->json) {
      std::cout << nlohmann::json{{"index_dir", dir.string()},
                                  {"episodes", s->num_episodes()},
                                  {"frames", s->num_frames()}}
                       .dump(2)
                << "\n";
    } else {
      fmt::print("{}: embedded {} episodes, {} frames\n", dir.string(), s->num_episodes(), s->num_frames());
    }
  });

  CLI::App* build = idx->add_subcommand("build", "Build (or extend) the nearest-neighbour index per channel");
  build->add_option("STORE", a->store, "Store directory")->required()->check(CLI::ExistingDirectory);
  build->add_option("--factory", a->factory,
                    "FAISS factory string or hnswlib:M, or several separated by | to choose from (default: "
                    "exact search up to 50k episodes; beyond, "
                    "the faster at the recall target of IVF<sqrt n>,Flat (SQ8 beyond 5M) and hnswlib:16 "
                    "(hnswlib:32 for a target of 0.99 or more), "
                    "measured per channel)");
  build
      ->add_option("--recall", a->recall,
                   "recall@10 target the search setting (IVF nprobe, HNSW efSearch) is tuned for, on a "
                   "sample of 1,000 episodes against exact search")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  build->add_flag("--json", a->json, "Machine-readable summary on stdout");
  build->callback([a] {
    index::IndexBuildOptions o;
    o.factory = a->factory;
    o.tune.target = a->recall;
    auto built = index::BuildIndexes(index::IndexDirFor(a->store), o);
    nlohmann::json j = nlohmann::json::array();
    for (const auto& b : built) {
      nlohmann::json t = {{"recall", b.tuning.recall},
                          {"sample", b.tuning.sample},
                          {"queries_per_second", b.tuning.queries_per_second}};
      if (!b.tuning.parameter.empty()) t[b.tuning.parameter] = b.tuning.value;
      nlohmann::json candidates = nlohmann::json::array();
      for (const auto& c : b.candidates) {
        candidates.push_back({{"factory", c.factory},
                              {"build_seconds", c.build_seconds},
                              {"met", c.tuning.met},
                              {"recall", c.tuning.recall},
                              {"queries_per_second", c.tuning.queries_per_second}});
      }
      j.push_back({{"channel", b.channel},
                   {"factory", b.factory},
                   {"rows", b.rows},
                   {"added", b.added},
                   {"tuning", t},
                   {"candidates", candidates}});
    }
    if (a->json) {
      std::cout << j.dump(2) << "\n";
      return;
    }
    for (const auto& b : built) {
      const std::string tuned = b.tuning.parameter.empty()
                                    ? (b.tuning.sample ? fmt::format("recall@10 {:.3f}", b.tuning.recall) : "exact")
                                    : fmt::format("{} {}, recall@10 {:.3f} on {} episodes", b.tuning.parameter,
                                                  b.tuning.value, b.tuning.recall, b.tuning.sample);
      std::string measured;
      for (const auto& c : b.candidates) {
        if (c.tuning.sample == 0) continue;  // exact, chosen from another candidate's measurement
        measured += fmt::format("{}{} {:.0f} q/s{}", measured.empty() ? "; measured: " : ", ", c.factory,
                                c.tuning.queries_per_second, c.tuning.met ? "" : " (target missed)");
      }
      fmt::print("{:<12} {:<12} {} rows ({} added), {}{}\n", b.channel, b.factory, b.rows, b.added, tuned, measured);
    }
  });
}

void AddNeighbours(CLI::App* idx, const std::shared_ptr<Args>& a) {
  CLI::App* nn = idx->add_subcommand("neighbours", "The nearest episodes to some episodes");
  nn->add_option("STORE", a->store, "Store directory")->required()->check(CLI::ExistingDirectory);
  nn->add_option("--episode", a->episodes, "Episode id (repeatable)")->required();
  nn->add_option("--channel", a->channel, "visual | instruction | trajectory")
      ->capture_default_str()
      ->check(CLI::IsMember({"visual", "instruction", "trajectory"}));
  nn->add_option("-k", a->k, "Neighbours per episode")->capture_default_str()->check(CLI::Range(1, 1000));
  nn->add_flag("--json", a->json, "Machine-readable output on stdout");
  nn->callback([a] {
    auto s = store::Store::Open(a->store);
    auto res = index::Neighbours(index::IndexDirFor(a->store), a->channel, a->episodes, a->k);
    nlohmann::json j = nlohmann::json::array();
    for (size_t i = 0; i < res.size(); ++i) {
      nlohmann::json row = nlohmann::json::array();
      for (const auto& n : res[i]) {
        row.push_back({{"episode", n.episode},
                       {"score", n.score},
                       {"instruction", std::string(s->str(s->episode(n.episode).instruction))}});
      }
      j.push_back({{"episode", a->episodes[i]},
                   {"instruction", std::string(s->str(s->episode(a->episodes[i]).instruction))},
                   {"neighbours", row}});
    }
    if (a->json) {
      std::cout << j.dump(2) << "\n";
      return;
    }
    for (const auto& q : j) {
      fmt::print("episode {} \"{}\"\n", q["episode"].get<uint64_t>(), q["instruction"].get<std::string>());
      for (const auto& n : q["neighbours"]) {
        fmt::print("  {:>6}  {:8.4f}  {}\n", n["episode"].get<uint64_t>(), n["score"].get<float>(),
                   n["instruction"].get<std::string>());
      }
    }
  });
}

// boundary, mismatch and leaks: a forget set from a JSON array file; everything else in the
// store is the retain side.
struct SetArgs {
  std::string store, forget;
  int k = 10;
  bool one_to_one = false, json = false;
};

void RunSetQuery(const SetArgs& a, const std::string& what) {
  auto s = store::Store::Open(a.store);
  const std::vector<uint64_t> forget = index::ReadEpisodeIdFile(a.forget, *s);
  std::vector<uint64_t> retain;
  for (uint64_t e = 0; e < s->num_episodes(); ++e) {
    if (!std::binary_search(forget.begin(), forget.end(), e)) retain.push_back(e);
  }
  const auto dir = index::IndexDirFor(a.store);
  nlohmann::json rows = nlohmann::json::array();
  nlohmann::json out;
  if (what == "boundary") {
    index::BoundaryOptions opt;
    opt.k = a.k;
    const index::BoundarySet b = index::BuildBoundarySet(*s, dir, forget, retain, opt);
    for (const auto& m : b.members) rows.push_back(index::ToJson(m));
    out = {{"members", rows}, {"thresholds", index::ThresholdsJson(b)}};
  } else if (what == "mismatch") {
    index::MismatchOptions opt;
    opt.one_to_one = a.one_to_one;
    for (const auto& p : index::BuildMismatchPairs(*s, dir, forget, retain, opt)) {
      nlohmann::json row = index::ToJson(p);
      row["forget_instruction"] = std::string(s->str(s->episode(p.forget).instruction));
      row["retain_instruction"] = std::string(s->str(s->episode(p.retain).instruction));
      rows.push_back(std::move(row));
    }
    out = rows;
  } else {
    for (const auto& d : index::FindLeaks(*s, dir, forget, retain)) rows.push_back(index::ToJson(d));
    out = rows;
  }
  if (a.json) {
    std::cout << out.dump(2) << "\n";
    return;
  }
  fmt::print("{} {} for {} forget episodes\n", rows.size(),
             what == "boundary"   ? "members"
             : what == "mismatch" ? "pairs"
                                  : "copies",
             forget.size());
  for (const auto& r : rows) fmt::print("  {}\n", r.dump());
}

void AddSetQueries(CLI::App* idx) {
  auto sa = std::make_shared<SetArgs>();
  for (const char* name : {"boundary", "mismatch", "leaks"}) {
    const std::string what = name;
    CLI::App* cmd =
        idx->add_subcommand(name, what == "boundary" ? "The boundary set of a forget set (retain-side near neighbours)"
                                  : what == "mismatch" ? "Each forget episode with its nearest retained counterpart"
                                                       : "Copies of forget episodes on the retain side");
    cmd->add_option("STORE", sa->store, "Store directory")->required()->check(CLI::ExistingDirectory);
    cmd->add_option("--forget", sa->forget, "JSON array of forget episode ids")->required()->check(CLI::ExistingFile);
    if (what == "boundary") cmd->add_option("-k", sa->k, "Neighbours per channel")->capture_default_str();
    if (what == "mismatch")
      cmd->add_flag("--one-to-one", sa->one_to_one, "A retain episode partners one forget episode");
    cmd->add_flag("--json", sa->json, "Machine-readable output on stdout");
    cmd->callback([sa, what] { RunSetQuery(*sa, what); });
  }
}

void AddDuplicates(CLI::App* idx, const std::shared_ptr<Args>& a) {
  CLI::App* dup = idx->add_subcommand("duplicates", "Episodes with identical actions and images");
  dup->add_option("STORE", a->store, "Store directory")->required()->check(CLI::ExistingDirectory);
  dup->add_flag("--json", a->json, "Machine-readable output on stdout");
  dup->callback([a] {
    auto s = store::Store::Open(a->store);
    auto groups = index::ExactDuplicates(*s);
    if (a->json) {
      std::cout << nlohmann::json(groups).dump(2) << "\n";
      return;
    }
    fmt::print("{} group(s) of identical episodes\n", groups.size());
    for (const auto& g : groups) fmt::print("  {}\n", nlohmann::json(g).dump());
  });
}

}  // namespace

void AddIndexCommands(CLI::App& app) {
  CLI::App* idx =
      app.add_subcommand("index", "Visual, instruction and trajectory similarity between a store's episodes");
  idx->require_subcommand(1);
  auto a = std::make_shared<Args>();
  AddEmbedAndBuild(idx, a);
  AddNeighbours(idx, a);
  AddSetQueries(idx);
  AddDuplicates(idx, a);
}

}  // namespace vlaf::cli
