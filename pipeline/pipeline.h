// pipeline: one command for the whole job. RunPipeline() chains the stages of a pipeline file
// (pipeline_config.h), each writing into the run directory:
//   ingest     tabletop/ (generated), store/          the sources in one store
//   index      store.index/                           embeddings and FAISS indexes
//   splits     splits/, splits_report.html            the request's forget / retain / boundary sets
//   train      model/, model_epochs/                  the base policy θ0 (and, with snapshots, each epoch's)
//   rollouts   rollouts/                              optional: the base's recorded test rollouts (triage seeds)
//   triage     triage/                                optional: the refined forget slice
//   retrain    retrain/                               optional: the retrain-from-scratch reference
//   base_eval  base_eval/                             θ0's audit evaluation, shared by the methods
//   unlearn/M  unlearn/M/                             each method's run and audit (unlearn.h)
//   report     report.html                            everything above on one page
// and its record in stages/ (stage_record.h): a re-run skips every stage whose settings and
// inputs are unchanged, and resumes an interrupted run at its first unfinished stage.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "unlearn/run_dir.h"

namespace vlaf::pipeline {

struct RunOptions {
  std::filesystem::path pipeline;  // configs/pipelines/NAME.yaml
  std::filesystem::path out;       // empty: out/NAME under the current directory
  std::vector<std::string> force;  // stages to redo even when unchanged (and what follows them)
};

struct StageRun {
  std::string stage;
  std::string status;  // "ran" or "skipped"
  double seconds = 0;  // this time, or when it last ran
};

struct RunSummary {
  std::filesystem::path run, report;
  std::vector<StageRun> stages;                      // in order
  unlearn::AuditRow base;                            // θ0's own metrics (no drops)
  std::map<std::string, unlearn::AuditRow> methods;  // by method name
  // {"run", "report", "stages": [{"stage", "status", "seconds"}], "methods": {M: metrics},
  //  "base": metrics}: `vlaf run --json`.
  nlohmann::json ToJson() const;
};

// Runs or skips every stage in order. Throws Error naming the pipeline file, stage and input on
// failure; finished stages stay recorded, so the next run resumes.
RunSummary RunPipeline(const RunOptions& options);

}  // namespace vlaf::pipeline
