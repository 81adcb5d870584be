#!/usr/bin/env bash
# vlaf run end to end on a small pipeline (a 100-episode tabletop benchmark, the bundled bridge
# shard, the tiny policy, a short VLA-Forget and GA): the first run runs every stage and writes
# the report; a re-run skips every stage; a new request seed re-runs splits and what follows
# but not ingest or index; a run killed during training resumes to the same models and audit
# numbers as the uninterrupted run; the report renders in headless Chromium with one audit row
# per method, a robustness row per method and the closed-loop strips loaded, and so does the refined splits' report, with
# what triage added and flagged; a triage seeded by the base's recorded rollouts adds a rollouts stage.
set -euo pipefail
vlaf=$1 src=$2 out=$3
rm -rf "$out"
mkdir -p "$out"
py=/usr/bin/python3

cat >"$out/quick.yaml" <<YAML
inherit: $src/configs/unlearn/vla_forget.yaml
steps_vision: 4
steps_projector: 4
steps_backbone: 4
eval_every: 4
eval_frames: 32
selection_batches: 1
batch_size: 16
lr: 5.0e-3
YAML
sed 's/^seed: 0$/seed: 1/' "$src/configs/requests/tabletop_blue.yaml" >"$out/blue_seed1.yaml"
grep -q '^seed: 1$' "$out/blue_seed1.yaml"
pipeline() {  # $1: request file, $2: pipeline file
  cat >"$2" <<YAML
name: test
sources:
  - synth: tabletop
    episodes: 200
    seed: 3
  - rlds: data/bridge_sample/bridge_dataset/1.0.0
request: $1
model:
  config: configs/models/tiny.yaml
  epochs: 1
triage:
  method: embedding
unlearn:
  methods: [$out/quick.yaml, ga]
audit:
  max_episodes: 3
  probes: 1
  bits: [4]
  traces: 1
  robustness: {k: [1], steps: [2], unrelated: false, forget_episodes: 2, clean_episodes: 2, mia_episodes: 4}
threads: 2
YAML
}
pipeline "$src/configs/requests/tabletop_blue.yaml" "$out/p.yaml"
pipeline "$out/blue_seed1.yaml" "$out/p_seed1.yaml"
# GA must not take 210 steps in a test: a copy of the configs with short budgets.
mkdir -p "$out/configs/unlearn"
cp -r "$src/configs/." "$out/configs/"
printf 'inherit: vla_forget.yaml\nname: ga\nmethod: ga\nsteps_vision: 4\nsteps_projector: 4\nsteps_backbone: 4\neval_every: 4\neval_frames: 32\nselection_batches: 1\nbatch_size: 16\n' >"$out/configs/unlearn/ga.yaml"
export VLAF_CONFIG_DIR="$out/configs"
ln -s "$src/data" "$out/data"

status() {  # prints "stage=status ..." from a --json summary
  $py -c 'import json,sys; print(" ".join(s["stage"]+"="+s["status"] for s in json.load(open(sys.argv[1]))["stages"]))' "$1"
}
"$vlaf" run "$out/p.yaml" --out "$out/run" --json >"$out/first.json" 2>"$out/first.log"
first=$(status "$out/first.json")
echo "first:  $first"
case "$first" in *skipped*) echo "FAIL: the first run skipped a stage" >&2; exit 1;; esac
# The pipeline ingests with the dataset configs (configs/datasets/*.yaml), as `vlaf ingest` does:
# none is inferred from features.json.
if grep -q 'no config for' "$out/first.log"; then echo "FAIL: the pipeline ingest missed a dataset config" >&2; exit 1; fi
# ... so the tabletop episodes carry their task names, which the splits stratify by (the
# config's action names: IngestSources.* in ingest_test).
$py - "$out/run" <<'PY' || { echo "FAIL: the pipeline store lost the tabletop dataset config" >&2; exit 1; }
import json, sys
run = sys.argv[1]
keys = {s["key"] for s in json.load(open(run + "/splits/splits.json"))["strata"] if s["key"].startswith("tabletop/")}
assert keys and keys <= {"tabletop/" + v + " " + k for v in ("pick", "hand over") for k in ("ball", "block", "cup")}, keys
PY
for f in report.html store splits/splits.json model/model.safetensors triage/triage.json base_eval/eval.json \
         unlearn/quick/audit.json unlearn/ga/audit.json unlearn/quick/adapters.safetensors stages/report.json \
         unlearn/quick/robustness.json unlearn/ga/robustness.html; do
  test -e "$out/run/$f" || { echo "FAIL: $f missing" >&2; exit 1; }
done

"$vlaf" run "$out/p.yaml" --out "$out/run" --json >"$out/second.json" 2>/dev/null
second=$(status "$out/second.json")
echo "second: $second"
case "$second" in *=ran*) echo "FAIL: an unchanged re-run ran a stage" >&2; exit 1;; esac

# A triage for inspection (not unlearned) feeds only the report: changing it reruns the two.
sed 's/^  method: embedding$/  method: embedding\n  min_auc: 0.6/' "$out/p.yaml" >"$out/p_triage.yaml"
grep -q 'min_auc: 0.6' "$out/p_triage.yaml"
"$vlaf" run "$out/p_triage.yaml" --out "$out/run" --json >"$out/triage.json" 2>/dev/null
retriaged=$(status "$out/triage.json")
echo "triage: $retriaged"
for want in splits=skipped train=skipped triage=ran base_eval=skipped unlearn/quick=skipped unlearn/ga=skipped report=ran; do
  case " $retriaged " in *" $want "*) ;; *) echo "FAIL: after a triage setting change, want $want" >&2; exit 1;; esac
done

# Triage seeded by the base's recorded rollouts: a rollouts stage records them first; the stages
# between triage and the report do not rerun.
sed 's/^  method: embedding$/  method: embedding\n  rollouts: {outcome: failure}/' "$out/p_triage.yaml" >"$out/p_rollouts.yaml"
grep -q 'rollouts: {outcome: failure}' "$out/p_rollouts.yaml"
"$vlaf" run "$out/p_rollouts.yaml" --out "$out/run" --json >"$out/rollouts.json" 2>/dev/null
rolled=$(status "$out/rollouts.json")
echo "rollouts: $rolled"
for want in train=skipped rollouts=ran triage=ran base_eval=skipped unlearn/quick=skipped report=ran; do
  case " $rolled " in *" $want "*) ;; *) echo "FAIL: with rollout seeds, want $want" >&2; exit 1;; esac
done
$py - "$out/run" <<'PY'
import json, sys
t = json.load(open(sys.argv[1] + "/triage/triage.json"))
r = t["rollouts"]
assert r["recorded"] > 0 and t["seeds"] == len(r["seeds"]) > 0, r
assert r["selection"] == "outcome failure", r
PY

# A method dropped from the pipeline leaves the report's stage table, though its run stays on disk.
sed 's|^  methods: \[.*\]$|  methods: [ga]|' "$out/p_triage.yaml" >"$out/p_ga.yaml"
grep -q '^  methods: \[ga\]$' "$out/p_ga.yaml"
"$vlaf" run "$out/p_ga.yaml" --out "$out/run" >/dev/null 2>&1
grep -q '<th>unlearn/ga</th>' "$out/run/report.html" || { echo "FAIL: the report lost the kept method" >&2; exit 1; }
if grep -q '<th>unlearn/quick</th>' "$out/run/report.html"; then
  echo "FAIL: the report lists a method the pipeline no longer runs" >&2; exit 1
fi

"$vlaf" run "$out/p_seed1.yaml" --out "$out/run" --json >"$out/third.json" 2>/dev/null
third=$(status "$out/third.json")
echo "seed:   $third"
for want in ingest=skipped index=skipped splits=ran train=ran triage=ran base_eval=ran unlearn/quick=ran unlearn/ga=ran report=ran; do
  case " $third " in *" $want "*) ;; *) echo "FAIL: after a request seed change, want $want" >&2; exit 1;; esac
done

# Killed while training (once the splits are recorded), then resumed.
"$vlaf" run "$out/p.yaml" --out "$out/killed" >/dev/null 2>"$out/killed.log" &
pid=$!
for _ in $(seq 1 600); do
  test -e "$out/killed/stages/splits.json" && break
  sleep 0.1
done
test -e "$out/killed/stages/splits.json" || { echo "FAIL: the run never recorded its splits" >&2; kill $pid; exit 1; }
sleep 0.5
kill -9 $pid
wait $pid 2>/dev/null || true
test ! -e "$out/killed/stages/report.json" || { echo "FAIL: the run finished before it was killed" >&2; exit 1; }
"$vlaf" run "$out/p.yaml" --out "$out/killed" --json >"$out/resumed.json" 2>/dev/null
resumed=$(status "$out/resumed.json")
echo "resume: $resumed"
case " $resumed " in *" ingest=skipped "*) ;; *) echo "FAIL: the resumed run redid ingest" >&2; exit 1;; esac
# The first run's directory now holds the seed-1 results; compare the resumed run with a fresh one.
"$vlaf" run "$out/p.yaml" --out "$out/clean" >/dev/null 2>&1
for f in model/model.safetensors unlearn/quick/model/model.safetensors unlearn/ga/model/model.safetensors \
         unlearn/quick/adapters.safetensors; do
  cmp "$out/clean/$f" "$out/killed/$f" || { echo "FAIL: $f differs between the resumed and the clean run" >&2; exit 1; }
done
$py - "$out/clean" "$out/killed" <<'PY'
import json, sys
a, b = (json.load(open(f"{d}/unlearn/quick/audit.json"))["metrics"] for d in sys.argv[1:3])
assert a == b, (a, b)
PY

# The report in headless Chromium.
command -v chromium >/dev/null || { echo "chromium is not installed (scripts/install-deps.sh installs it)" >&2; exit 1; }
flags=(--headless --no-sandbox --disable-gpu --disable-quic --no-first-run --disable-background-networking
       --disable-component-update --disable-sync --allow-file-access-from-files --user-data-dir="$out/profile")
timeout 120 chromium "${flags[@]}" --enable-logging=stderr --v=0 --dump-dom "file://$out/clean/report.html" \
  >"$out/report_dom.html" 2>"$out/report.log"
timeout 120 chromium "${flags[@]}" --enable-logging=stderr --v=0 --dump-dom "file://$out/clean/triage/splits_report.html" \
  >"$out/refined_dom.html" 2>"$out/refined.log"
timeout 120 chromium "${flags[@]}" --window-size=1280,2400 --screenshot="$out/report.png" "file://$out/clean/report.html" 2>/dev/null
test -s "$out/report.png" || { echo "FAIL: no screenshot" >&2; exit 1; }
$py - "$out" <<'PY'
import os, sys
from html.parser import HTMLParser
out = sys.argv[1]
class Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.table, self.methods, self.strips, self.svgs, self.frames, self.guard = None, 0, [], 0, 0, False
        self.reseed, self.robust = False, 0
    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table": self.table = a.get("id")
        if tag == "tr" and self.table == "audit" and a.get("class") == "method": self.methods += 1
        if tag == "tr" and self.table == "robustness" and a.get("class") == "robustness": self.robust += 1
        if tag == "img" and a.get("class") == "strip": self.strips.append(a["src"])
        if tag == "svg": self.svgs += 1
        if tag == "iframe": self.frames += 1
        if tag == "p" and a.get("id") == "guard": self.guard = True
        if tag == "p" and a.get("id") == "reseed": self.reseed = True
p = Page()
p.feed(open(f"{out}/report_dom.html").read())
problems = []
if p.methods != 2: problems.append(f"{p.methods} method rows in the audit table, want 2")
if p.robust != 2: problems.append(f"{p.robust} method rows in the robustness table, want 2")
if p.svgs < 2: problems.append(f"{p.svgs} plots, want the forget and retain curves")
if not p.guard: problems.append("no over-expansion guard verdict in the triage section")
if not p.reseed: problems.append("no re-seeding line in the triage section")
if p.frames != 2: problems.append(f"{p.frames} framed reports, want the splits' and the refined splits'")
if len(p.strips) < 3: problems.append(f"{len(p.strips)} episode strips, want base + 2 methods")
for s in p.strips:
    if not os.path.getsize(f"{out}/clean/{s}"): problems.append(f"strip {s} is empty")
errors = [l for l in open(f"{out}/report.log") if "CONSOLE" in l]
if errors: problems.append("console messages: " + "".join(errors))

# The refined splits' report shows what triage did: one row per added episode (one page of
# up to 50) or a "none" row, one per flagged seed, and the score histogram.
class Refined(HTMLParser):
    def __init__(self):
        super().__init__()
        self.section_hidden, self.table, self.rows, self.hist, self.ready = None, None, {}, False, False
    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "body" and a.get("data-ready") == "1": self.ready = True
        if tag == "section" and a.get("id") == "refinement": self.section_hidden = "hidden" in a
        if tag == "table": self.table = a.get("id")
        if tag == "tr" and self.table in ("refined-added", "refined-flagged"): self.rows[self.table] = self.rows.get(self.table, 0) + 1
        if tag == "svg" and a.get("id") == "score-hist": self.hist = True
import json
r = Refined()
r.feed(open(f"{out}/refined_dom.html").read())
ref = json.load(open(f"{out}/clean/triage/splits/refinement.json"))
added_rows = max(1, min(50, len(ref["added"])))
flagged_rows = max(1, len(ref["flagged"]))
if r.section_hidden is not False: problems.append("the refined splits' report hides its refinement section")
if not r.ready: problems.append("the refined splits' report did not finish rendering")
if not r.hist: problems.append("no score histogram in the refined splits' report")
# Each table also has its header row.
if r.rows.get("refined-added") != added_rows + 1: problems.append(f"added rows {r.rows.get('refined-added')}, want {added_rows} + header")
if r.rows.get("refined-flagged") != flagged_rows + 1: problems.append(f"flagged rows {r.rows.get('refined-flagged')}, want {flagged_rows} + header")
errors = [l for l in open(f"{out}/refined.log") if "CONSOLE" in l]
if errors: problems.append("refined report console messages: " + "".join(errors))
if problems:
    print("FAIL: " + "; ".join(problems), file=sys.stderr)
    sys.exit(1)
print(f"report: {p.methods} methods, {len(p.strips)} strips, {p.svgs} plots; refined report: {len(ref['added'])} added, {len(ref['flagged'])} flagged")
PY
echo "pipeline test passed"
