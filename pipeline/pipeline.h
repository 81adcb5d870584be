// pipeline: one command for the whole job. RunPipeline() chains the stages of a pipeline file
// (pipeline_config.h), each writing into the run directory:
//   ingest     tabletop/ (generated), store/          the sources in one store
//   index      store.index/                           embeddings and FAISS indexes
//   splits     splits/, splits_report.html            the request's forget / retain / boundary sets
//   train      model/, model_epochs/                  the base policy θ0 (and, with snapshots, each epoch's)
//   triage     triage/                                optional: the refined forget slice
//   retrain    retrain/                               optional: the retrain-from-scratch reference
//   base_eval  base_eval/                             θ0's audit evaluation, shared by the methods
//   unlearn/M  unlearn/M/                             each method's run and audit (unlearn.h)
//   report     report.html                            everything above on one page
// and its record in stages/ (stage_record.h): a re-run skips every stage whose settings and
// inputs are unchanged, and resumes an interrupted run at its first unfinished stage.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace vlaf::pipeline {

struct RunOptions {
  std::filesystem::path pipeline;   // configs/pipelines/NAME.yaml
  std::filesystem::path out;        // empty: out/NAME under the current directory
  std::vector<std::string> force;   // stages to redo even when unchanged (and what follows them)
};

// Runs or skips every stage in order. Returns {"run", "report", "stages": [{"stage", "status"
// ("ran" or "skipped"), "seconds"}], "methods": {M: audit metrics}, "base": θ0's metrics}.
// Throws Error naming the pipeline file, stage and input on failure; finished stages stay
// recorded, so the next run resumes.
nlohmann::json RunPipeline(const RunOptions& options);

}  // namespace vlaf::pipeline
