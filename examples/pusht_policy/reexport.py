"""Scripts the weights of a trained PushT policy directory again with this folder's policy.py.

A module exported before policy.py gained a method (sample_loss) lacks it; the weights, the
adapter.yaml and the train.json stay as they were, so `act` and `loss` give the same values.
The shipped data/models/pusht_base was re-exported this way (docs/pusht.md):

    python3 examples/pusht_policy/reexport.py data/models/pusht_base
"""
import json
import os
import sys

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "python"))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vlaforget  # noqa: E402
from policy import Policy  # noqa: E402


def main():
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    out = sys.argv[1]
    info = json.load(open(os.path.join(out, "train.json")))
    old = torch.jit.load(os.path.join(out, "module.pt"))
    model = Policy(info["args"].get("seed", 0), info["args"].get("head", "flow"))
    model.load_state_dict(old.state_dict())
    model.eval()
    adapter = open(os.path.join(out, "adapter.yaml")).read()
    vlaforget.save_policy_dir(torch.jit.script(model), adapter, info, out)


if __name__ == "__main__":
    main()
