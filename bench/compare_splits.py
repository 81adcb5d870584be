#!/usr/bin/env python3
"""Lists how two splits directories of the same store and request differ: the episode ids of each
split and role, the boundary set, the mismatch pairs and the leaks. Used to check that a change of
nearest-neighbour index (bench/scale_pipeline.sh with another factory) changes nothing silently.

usage: bench/compare_splits.py OLD_SPLITS NEW_SPLITS [--json]
Exit 0 either way; the differences are the output.
"""
import json
import sys


def load(d):
    s = json.load(open(f"{d}/splits.json"))
    b = json.load(open(f"{d}/boundary.json"))
    m = json.load(open(f"{d}/mismatch.json"))
    return s, b, m


def jaccard(a, b):
    return len(a & b) / max(1, len(a | b))


def main():
    args = [a for a in sys.argv[1:] if a != "--json"]
    if len(args) != 2:
        sys.exit(__doc__)
    (s0, b0, m0), (s1, b1, m1) = load(args[0]), load(args[1])
    out = {"counts_equal": s0["counts"] == s1["counts"], "counts_old": s0["counts"], "counts_new": s1["counts"]}
    # Forget ids do not depend on the index; retain and boundary trade members.
    out["ids_equal"] = {f"{split}/{role}": json.load(open(f"{args[0]}/ids/{split}/{role}.json")) ==
                        json.load(open(f"{args[1]}/ids/{split}/{role}.json"))
                        for split in ("train", "val", "test") for role in ("forget", "retain", "boundary", "dropped")}
    members0 = {x["episode"]: x for x in b0["members"]}
    members1 = {x["episode"]: x for x in b1["members"]}
    e0, e1 = set(members0), set(members1)
    out["boundary"] = {"old": len(e0), "new": len(e1), "both": len(e0 & e1), "jaccard": jaccard(e0, e1),
                       "thresholds_old": b0["thresholds"], "thresholds_new": b1["thresholds"],
                       "same_partner_of_shared": sum(members0[e]["partner"] == members1[e]["partner"] for e in e0 & e1)}
    # The margin of the members only one side has: near the cut, or far inside it?
    pairs0 = {(x["split"], x["forget"]): x for x in m0}
    pairs1 = {(x["split"], x["forget"]): x for x in m1}
    shared = set(pairs0) & set(pairs1)
    same = sum(pairs0[k]["retain"] == pairs1[k]["retain"] for k in shared)
    diff = [k for k in shared if pairs0[k]["retain"] != pairs1[k]["retain"]]
    better = sum(pairs1[k]["combined"] > pairs0[k]["combined"] + 1e-6 for k in diff)
    worse = sum(pairs1[k]["combined"] < pairs0[k]["combined"] - 1e-6 for k in diff)
    out["mismatch"] = {"old": len(m0), "new": len(m1), "same_partner": same, "other_partner": len(diff),
                       "other_partner_scores_higher": better, "other_partner_scores_lower": worse,
                       "mean_combined_old": sum(x["combined"] for x in m0) / max(1, len(m0)),
                       "mean_combined_new": sum(x["combined"] for x in m1) / max(1, len(m1))}
    l0 = {(x["forget"], x["copy"]) for x in s0["leaks"]}
    l1 = {(x["forget"], x["copy"]) for x in s1["leaks"]}
    out["leaks"] = {"old": len(l0), "new": len(l1), "both": len(l0 & l1)}
    if "--json" in sys.argv:
        print(json.dumps(out, indent=1))
        return
    print(f"split and role counts equal: {out['counts_equal']}")
    print("ids equal: " + ", ".join(f"{k} {v}" for k, v in out["ids_equal"].items()))
    b = out["boundary"]
    print(f"boundary set: {b['old']} old, {b['new']} new, {b['both']} in both (Jaccard {b['jaccard']:.3f}); "
          f"shared members with the same partner: {b['same_partner_of_shared']}")
    m = out["mismatch"]
    print(f"mismatch pairs: {m['old']} old, {m['new']} new; same partner {m['same_partner']}, other partner "
          f"{m['other_partner']} (scoring higher {m['other_partner_scores_higher']}, lower "
          f"{m['other_partner_scores_lower']}); mean combined score {m['mean_combined_old']:.4f} -> "
          f"{m['mean_combined_new']:.4f}")
    print(f"leaks: {out['leaks']['old']} old, {out['leaks']['new']} new, {out['leaks']['both']} in both")


if __name__ == "__main__":
    main()
