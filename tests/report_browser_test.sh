#!/usr/bin/env bash
# Renders the splits report in Debian's headless Chromium: the page must load without console
# messages (the page logs nothing, so any is an error), show the right number of mismatch rows on
# the first and the last page, embed thumbnails, list every forget episode for the boundary view,
# and leave a screenshot (OUT/report.png) for people to look at.
set -euo pipefail
vlaf=$1 store=$2 requests=$3 out=$4
command -v chromium >/dev/null || { echo "chromium is not installed (scripts/install-deps.sh installs it)" >&2; exit 1; }
rm -rf "$out"
mkdir -p "$out"
"$vlaf" splits make "$store" --request "$requests/tabletop_blue.yaml" --out "$out/splits" >/dev/null
"$vlaf" splits report "$out/splits" --out "$out/report.html" --page-size 20 >/dev/null
pairs=$(/usr/bin/python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['mismatch']['pairs'])" "$out/splits/splits.json")
forget=$(/usr/bin/python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['counts']['all']['forget'])" "$out/splits/splits.json")
last=$(( (pairs + 19) / 20 ))
flags=(--headless --no-sandbox --disable-gpu --disable-quic --no-first-run --disable-background-networking
       --disable-component-update --disable-sync --user-data-dir="$out/profile")
chrome() { timeout 120 chromium "${flags[@]}" "$@"; }
chrome --enable-logging=stderr --v=0 --dump-dom "file://$out/report.html" >"$out/first.html" 2>"$out/first.log"
chrome --enable-logging=stderr --v=0 --dump-dom "file://$out/report.html#page=$last" >"$out/last.html" 2>"$out/last.log"
chrome --window-size=1280,2400 --screenshot="$out/report.png" "file://$out/report.html" 2>/dev/null
test -s "$out/report.png" || { echo "no screenshot written" >&2; exit 1; }
/usr/bin/python3 - "$out" "$pairs" "$forget" "$last" <<'PY'
import sys
from html.parser import HTMLParser
out, pairs, forget, last = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])

class Page(HTMLParser):
    """Counts rows and images of the pairs table's body and the options of the forget picker."""
    def __init__(self):
        super().__init__()
        self.stack, self.rows, self.images, self.options, self.ready, self.total = [], 0, 0, 0, False, None
    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "body" and a.get("data-ready") == "1":
            self.ready = True
        if tag == "table" and a.get("id") == "pairs":
            self.total = int(a.get("data-total", -1))
        if tag in ("table", "tbody", "select"):
            self.stack.append((tag, a.get("id")))
        ids = [i for _, i in self.stack]
        if "pairs" in ids and any(t == "tbody" for t, _ in self.stack):
            if tag == "tr":
                self.rows += 1
            if tag == "img" and a.get("src", "").startswith("data:image/jpeg;base64,"):
                self.images += 1
        if tag == "option" and "forget-pick" in ids:
            self.options += 1
    def handle_endtag(self, tag):
        if tag in ("table", "tbody", "select") and self.stack:
            self.stack.pop()

def check(name, want_rows):
    p = Page()
    p.feed(open(f"{out}/{name}.html").read())
    log = [l for l in open(f"{out}/{name}.log") if "CONSOLE" in l]
    problems = []
    if log: problems.append("console messages: " + "".join(log))
    if not p.ready: problems.append("the script did not finish (body[data-ready] unset)")
    if p.total != pairs: problems.append(f"data-total {p.total}, want {pairs}")
    if p.rows != want_rows: problems.append(f"{p.rows} rows, want {want_rows}")
    if p.images < 2 * want_rows: problems.append(f"{p.images} thumbnails for {want_rows} rows")
    if p.options != forget: problems.append(f"{p.options} forget episodes to pick, want {forget}")
    if problems:
        sys.exit(f"{name}: " + "; ".join(problems))
    print(f"{name}: {p.rows} rows, {p.images} thumbnails, {p.options} forget episodes, no console messages")

check("first", min(20, pairs))
check("last", pairs - 20 * (last - 1))
PY
