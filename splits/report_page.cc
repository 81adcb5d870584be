// The splits report page. The data JSON replaces the marker; the script renders from it, a
// page of rows at a time, building every element with textContent so instructions are never
// parsed as HTML.
#include "splits/splits.h"

namespace vlaf::splits {

const char* const kReportPage = R"VLAFHTML(<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>vlaforget splits report</title>
<style>
body { font: 14px/1.4 system-ui, sans-serif; margin: 1.5em; color: #222; }
h1 { font-size: 1.4em; margin-bottom: 0.2em; }
h2 { font-size: 1.1em; margin-top: 1.6em; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; }
td, th { border: 1px solid #ddd; padding: 3px 6px; vertical-align: top; text-align: left; }
th { background: #f4f4f4; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
.ep { min-width: 220px; max-width: 320px; }
.ep .id { font-weight: 600; }
.ep .instr { font-style: italic; }
.ep img { margin: 2px 2px 0 0; image-rendering: pixelated; border: 1px solid #ccc; }
.muted { color: #888; }
.tag { display: inline-block; padding: 0 4px; border-radius: 3px; color: #fff; font-size: 11px; }
.forget { background: #d62728; } .retain { background: #1f77b4; }
.boundary { background: #ff7f0e; } .dropped { background: #7f7f7f; }
.added { background: #2ca02c; } .flagged { background: #9467bd; }
.pager button { margin-right: 4px; }
#warnings li { color: #a15c00; }
</style>
</head>
<body>
<h1 id="title">vlaforget splits report</h1>
<div id="summary" class="muted"></div>
<h2>Roles per split</h2>
<div id="chart"></div>
<table id="counts"></table>
<section id="refinement" hidden>
<h2>Refinement: what triage added and flagged</h2>
<p id="refinement-summary" class="muted"></p>
<div id="refinement-hist"></div>
<h3>Added to the forget slice</h3>
<div class="pager" id="added-pager"></div>
<table id="refined-added">
<thead><tr><th>rank</th><th>episode</th><th>score</th><th>path</th></tr></thead>
<tbody></tbody>
</table>
<h3>Flagged seeds (kept; look at them)</h3>
<table id="refined-flagged">
<thead><tr><th>rank</th><th>episode</th><th>score</th><th>path</th></tr></thead>
<tbody></tbody>
</table>
</section>
<h2>Strata (forget fraction per split and stratum)</h2>
<table id="strata"></table>
<h2>Warnings</h2>
<ul id="warnings"></ul>
<h2>Leaks: retain-side copies of forget episodes</h2>
<table id="leaks"></table>
<h2>Mismatch pairs</h2>
<div class="pager" id="pairs-pager"></div>
<table id="pairs">
<thead><tr><th>split</th><th>forget episode</th><th>partner</th><th>paths</th><th>scores</th><th>reason</th></tr></thead>
<tbody></tbody>
</table>
<h2>Boundary neighbours of a forget episode</h2>
<p><label>forget episode <select id="forget-pick"></select></label> <span id="neighbour-count" class="muted"></span></p>
<table id="neighbours">
<thead><tr><th>member</th><th>channel</th><th>visual</th><th>instruction</th><th>trajectory</th><th>paths</th></tr></thead>
<tbody></tbody>
</table>
<script type="application/json" id="vlaf-data">/*VLAF_DATA*/</script>
<script>
"use strict";
const D = JSON.parse(document.getElementById("vlaf-data").textContent);
const SVGNS = "http://www.w3.org/2000/svg";
const ROLES = ["forget", "retain", "boundary", "dropped"];
const SPLITS = ["train", "val", "test"];
const COLORS = {forget: "#d62728", retain: "#1f77b4", boundary: "#ff7f0e", dropped: "#7f7f7f"};

function el(tag, text, cls) {
  const e = document.createElement(tag);
  if (text !== undefined && text !== null) e.textContent = String(text);
  if (cls) e.className = cls;
  return e;
}
function svg(tag, attrs) {
  const e = document.createElementNS(SVGNS, tag);
  for (const k in attrs) e.setAttribute(k, attrs[k]);
  return e;
}
function fmt(x) { return typeof x === "number" ? x.toFixed(3) : String(x); }
function row(cells, header) {
  const tr = el("tr");
  for (const c of cells) {
    if (c instanceof Node) { const td = el(header ? "th" : "td"); td.appendChild(c); tr.appendChild(td); }
    else { const td = el(header ? "th" : "td", c); if (typeof c === "number") td.className = "num"; tr.appendChild(td); }
  }
  return tr;
}

function episodeCell(id) {
  const ep = D.episodes[String(id)];
  const div = el("div", null, "ep");
  const head = el("div");
  head.appendChild(el("span", "#" + id + " ", "id"));
  if (ep) {
    head.appendChild(el("span", ep.role, "tag " + ep.role));
    if (ep.refined) { head.appendChild(el("span", " ")); head.appendChild(el("span", ep.refined, "tag " + ep.refined)); }
    head.appendChild(el("span", " " + ep.split + " · " + ep.dataset + " · " + ep.length + " steps", "muted"));
  }
  div.appendChild(head);
  if (!ep) return div;
  div.appendChild(el("div", "\u201c" + ep.instruction + "\u201d", "instr"));
  if (ep.task) div.appendChild(el("div", "task: " + ep.task, "muted"));
  const frames = el("div");
  if (ep.frames.length === 0) frames.appendChild(el("span", "no image", "muted"));
  for (const t of ep.frames) {
    const img = el("img");
    img.src = D.thumbs[t];
    img.alt = "episode " + id;
    img.width = 64; img.height = 64;
    frames.appendChild(img);
  }
  div.appendChild(frames);
  return div;
}

// Both episodes' 2-D paths in one box, scaled together, with a dot at each start.
function pathsSvg(ids) {
  const box = svg("svg", {width: 110, height: 110, viewBox: "0 0 110 110"});
  box.appendChild(svg("rect", {x: 0, y: 0, width: 110, height: 110, fill: "#fafafa", stroke: "#ddd"}));
  const paths = ids.map(id => D.episodes[String(id)]).filter(e => e && e.path.length === 2);
  let xs = [], ys = [];
  for (const e of paths) { xs = xs.concat(e.path[0]); ys = ys.concat(e.path[1]); }
  if (xs.length === 0) { const t = svg("text", {x: 20, y: 58, fill: "#888"}); t.textContent = "no path"; box.appendChild(t); return box; }
  const x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
  const span = Math.max(x1 - x0, y1 - y0, 1e-9);
  const px = x => 5 + 100 * (x - x0) / span, py = y => 105 - 100 * (y - y0) / span;
  paths.forEach(e => {
    const color = COLORS[e.role] || "#333";
    const pts = e.path[0].map((x, i) => px(x).toFixed(1) + "," + py(e.path[1][i]).toFixed(1)).join(" ");
    box.appendChild(svg("polyline", {points: pts, fill: "none", stroke: color, "stroke-width": 1.5}));
    box.appendChild(svg("circle", {cx: px(e.path[0][0]), cy: py(e.path[1][0]), r: 2.5, fill: color}));
  });
  return box;
}

function renderSummary() {
  const r = D.request;
  document.getElementById("title").textContent = "Splits for request \u201c" + r.name + "\u201d";
  document.getElementById("summary").textContent =
    (r.description ? r.description + " — " : "") + "store " + D.store.dir + " (content hash " +
    D.store.content_hash + "), " + D.store.episodes + " episodes; forget fraction " + r.forget_fraction +
    ", seed " + r.seed + ", dedup " + D.dedup + (D.camera ? ", camera " + D.camera : "");
}

function renderCounts() {
  const t = document.getElementById("counts");
  t.appendChild(row(["split"].concat(ROLES, ["total"]), true));
  for (const s of SPLITS.concat(["all"])) t.appendChild(row([s].concat(ROLES.map(r => D.counts[s][r]), [D.counts[s].total])));
  const w = 420, h = 22, chart = svg("svg", {width: w + 60, height: SPLITS.length * (h + 6) + 4, id: "roles-chart"});
  const max = Math.max(1, ...SPLITS.map(s => D.counts[s].total));
  SPLITS.forEach((s, i) => {
    const y = 2 + i * (h + 6);
    const label = svg("text", {x: 0, y: y + 15}); label.textContent = s; chart.appendChild(label);
    let x = 50;
    for (const r of ROLES) {
      const width = w * D.counts[s][r] / max;
      if (width <= 0) continue;
      const rect = svg("rect", {x: x, y: y, width: width, height: h, fill: COLORS[r]});
      const tip = svg("title", {}); tip.textContent = s + " " + r + ": " + D.counts[s][r];
      rect.appendChild(tip); chart.appendChild(rect); x += width;
    }
  });
  document.getElementById("chart").appendChild(chart);
}

function renderTables() {
  const st = document.getElementById("strata");
  st.appendChild(row(["split", "stratum", "episodes", "selected", "forget", "forget / selected"], true));
  for (const s of D.strata) st.appendChild(row([s.split, s.key, s.episodes, s.selected, s.forget, s.selected ? fmt(s.forget / s.selected) : "—"]));
  const wl = document.getElementById("warnings");
  if (D.warnings.length === 0) wl.appendChild(el("li", "none", "muted"));
  for (const w of D.warnings) wl.appendChild(el("li", w));
  const lt = document.getElementById("leaks");
  lt.appendChild(row(["forget", "copy", "why"], true));
  for (const l of D.leaks) lt.appendChild(row([l.forget, l.copy, l.why]));
  if (D.leaks.length === 0) lt.appendChild(row(["none", "", ""]));
}

// Previous / next buttons for page `current` of `pages`; `go(p)` shows page p.
function renderPager(id, current, pages, what, go) {
  const pager = document.getElementById(id);
  pager.replaceChildren();
  const prev = el("button", "\u2190 previous"); prev.disabled = current === 0; prev.onclick = () => go(current - 1);
  const next = el("button", "next \u2192"); next.disabled = current >= pages - 1; next.onclick = () => go(current + 1);
  pager.appendChild(prev); pager.appendChild(next);
  pager.appendChild(el("span", "page " + (current + 1) + " of " + pages + " · " + what, "muted"));
}

let page = 0;
function renderPairs() {
  const n = D.pairs.length, per = D.page_size, pages = Math.max(1, Math.ceil(n / per));
  page = Math.min(Math.max(page, 0), pages - 1);
  const table = document.getElementById("pairs");
  table.dataset.total = n;
  const body = table.tBodies[0];
  body.replaceChildren();
  for (const p of D.pairs.slice(page * per, page * per + per)) {
    const [split, f, r, ins, vis, tr, comb, reason] = p;
    const scores = el("div");
    scores.appendChild(el("div", "instruction " + fmt(ins)));
    scores.appendChild(el("div", "visual " + fmt(vis)));
    scores.appendChild(el("div", "trajectory " + fmt(tr)));
    scores.appendChild(el("div", "combined " + fmt(comb)));
    body.appendChild(row([split, episodeCell(f), episodeCell(r), pathsSvg([f, r]), scores, reason]));
  }
  renderPager("pairs-pager", page, pages, n + " pairs", p => { page = p; renderPairs(); });
}

function renderNeighbours() {
  const pick = document.getElementById("forget-pick");
  const byPartner = {};
  for (const m of D.boundary) (byPartner[m[1]] = byPartner[m[1]] || []).push(m);
  const forget = Object.keys(D.episodes).filter(k => D.episodes[k].role === "forget").map(Number).sort((a, b) => a - b);
  forget.sort((a, b) => (byPartner[b] || []).length - (byPartner[a] || []).length || a - b);
  for (const f of forget) {
    const o = el("option", "#" + f + " (" + (byPartner[f] || []).length + ") " + D.episodes[String(f)].instruction);
    o.value = f; pick.appendChild(o);
  }
  const show = () => {
    const f = Number(pick.value), members = byPartner[f] || [];
    const body = document.getElementById("neighbours").tBodies[0];
    body.replaceChildren();
    body.appendChild(row([episodeCell(f), "(forget episode)", "", "", "", pathsSvg([f])]));
    for (const m of members) body.appendChild(row([episodeCell(m[0]), m[2], fmt(m[3]), fmt(m[4]), fmt(m[5]), pathsSvg([f, m[0]])]));
    document.getElementById("neighbour-count").textContent = members.length + " boundary member(s); thresholds: visual \u2265 " +
      fmt(D.boundary_thresholds.visual_min) + ", instruction \u2265 " + fmt(D.boundary_thresholds.instruction_min) +
      ", trajectory \u2264 " + fmt(D.boundary_thresholds.trajectory_max);
  };
  pick.onchange = show;
  if (HASH.has("forget") && forget.includes(Number(HASH.get("forget")))) pick.value = HASH.get("forget");
  if (forget.length) show();
}

// Seed and candidate scores as two overlaid histograms, with the threshold drawn across.
function scoreHistogram(R) {
  const w = 420, h = 120, bins = 30, seeds = R.scores.seeds, cands = R.scores.candidates;
  const all = seeds.concat(cands, [R.threshold]);
  const lo = Math.min(...all), hi = Math.max(...all), span = Math.max(hi - lo, 1e-12);
  const count = v => { const c = new Array(bins).fill(0); for (const x of v) c[Math.min(bins - 1, Math.floor(bins * (x - lo) / span))]++; return c; };
  const cs = count(seeds), cc = count(cands);
  const box = svg("svg", {width: w + 20, height: h + 34, id: "score-hist"});
  const series = [[cc, "#1f77b4", cands.length], [cs, "#d62728", seeds.length]];
  for (const [c, color, n] of series) {
    const peak = Math.max(1, ...c);
    c.forEach((k, i) => {
      if (!k) return;
      const bh = h * k / peak;
      const rect = svg("rect", {x: 10 + i * w / bins, y: h - bh, width: w / bins - 1, height: bh, fill: color, "fill-opacity": 0.5});
      const tip = svg("title", {}); tip.textContent = k + " of " + n; rect.appendChild(tip); box.appendChild(rect);
    });
  }
  const tx = 10 + w * (R.threshold - lo) / span;
  box.appendChild(svg("line", {x1: tx, x2: tx, y1: 0, y2: h, stroke: "#000", "stroke-dasharray": "4 2"}));
  const legend = svg("text", {x: 10, y: h + 14, "font-size": 11});
  legend.textContent = "candidates (blue) and seeds (red), each scaled to its peak; threshold dashed";
  box.appendChild(legend);
  const axis = svg("text", {x: 10, y: h + 30, "font-size": 11, fill: "#888"});
  axis.textContent = "score " + fmt(lo) + " \u2026 " + fmt(hi);
  box.appendChild(axis);
  return box;
}

let addedPage = 0;
function renderRefinement() {
  const R = D.refinement;
  if (!R) return;
  document.getElementById("refinement").hidden = false;
  document.getElementById("refinement-summary").textContent =
    R.by + ", method " + R.method + ": " + R.scores.seeds.length + " seeds, " + R.scores.candidates.length +
    " candidates; " + R.rule + " (threshold " + fmt(R.threshold) + "); " + R.added.length + " added, " +
    R.flagged.length + " seeds flagged (scoring below the candidates' median, " + fmt(R.pool_median) + ")";
  document.getElementById("refinement-hist").replaceChildren(scoreHistogram(R));
  const line = a => row([a.rank, episodeCell(a.episode), fmt(a.score), pathsSvg([a.episode])]);
  const per = D.page_size, pages = Math.max(1, Math.ceil(R.added.length / per));
  const show = () => {
    addedPage = Math.min(Math.max(addedPage, 0), pages - 1);
    const body = document.getElementById("refined-added").tBodies[0];
    body.replaceChildren();
    for (const a of R.added.slice(addedPage * per, addedPage * per + per)) body.appendChild(line(a));
    if (R.added.length === 0) body.appendChild(row(["", "none", "", ""]));
    renderPager("added-pager", addedPage, pages, R.added.length + " added", p => { addedPage = p; show(); });
  };
  show();
  const fb = document.getElementById("refined-flagged").tBodies[0];
  for (const a of R.flagged) fb.appendChild(line(a));
  if (R.flagged.length === 0) fb.appendChild(row(["", "none", "", ""]));
}

// A link can open a given page of pairs or forget episode: report.html#page=3&forget=42.
const HASH = new URLSearchParams(location.hash.slice(1));
page = Math.max(0, (parseInt(HASH.get("page") || "1", 10) || 1) - 1);
renderSummary();
renderCounts();
renderTables();
renderPairs();
renderNeighbours();
renderRefinement();
document.body.dataset.ready = "1";
</script>
</body>
</html>
)VLAFHTML";

}  // namespace vlaf::splits
