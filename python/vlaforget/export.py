"""Writing a TorchScript policy directory vlaforget loads (docs/byo-policy.md): module.pt, the
adapter and a train.json beside them."""
import json
import os


def save_policy_dir(scripted, adapter, info, out):
    """Writes `scripted` (a torch.jit.ScriptModule) as OUT/module.pt, the adapter YAML text
    `adapter` as OUT/adapter.yaml and the dict `info` as OUT/train.json. Each file is written to a
    temporary name and renamed, so a killed run leaves the previous files whole."""
    os.makedirs(out, exist_ok=True)

    def place(name, write):
        tmp = os.path.join(out, f".{name}.tmp-{os.getpid()}")
        write(tmp)
        os.replace(tmp, os.path.join(out, name))

    def write_text(text):
        return lambda path: open(path, "w").write(text)

    place("module.pt", scripted.save)
    place("adapter.yaml", write_text(adapter))
    place("train.json", write_text(json.dumps(info, indent=1) + "\n"))
