"""Bring-your-own-policy end to end: a tiny policy scripted here, in plain PyTorch, through
`vlaf eval`; its losses computed in Python on python/vlaforget's frames must equal vlaf's within
1e-4; closed loop runs; each bad module or adapter gets an error that names what is wrong,
exit code 1, and no output.

usage: byo_policy_test.py VLAF STORE WORK    (STORE: a tabletop store, indexed)
"""
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from typing import Dict, List

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, os.path.join(ROOT, "python"))
import vlaforget  # noqa: E402

vlaf, store_dir, work = sys.argv[1:4]
shutil.rmtree(work, ignore_errors=True)
os.makedirs(work)


class Tiny(nn.Module):
    """A policy vlaforget's code did not write: conv + batch norm over uint8 NHWC images, the
    instruction's length in characters as its only language input (so a word swap moves its
    actions), a 2-step chunk of 7-D actions, L1 loss."""

    def __init__(self, state_key: str = "state", nan: bool = False):
        super().__init__()
        self.vision_tower = nn.Sequential(nn.Conv2d(3, 8, 5, 4), nn.BatchNorm2d(8), nn.ReLU(),
                                          nn.AdaptiveAvgPool2d(2), nn.Flatten())
        self.multi_modal_projector = nn.Linear(32 + 7 + 1, 32)
        self.language_model = nn.Sequential(nn.ReLU(), nn.Linear(32, 14))
        self.state_key, self.nan = state_key, nan

    def forward(self, image: torch.Tensor, state: torch.Tensor, instruction: List[str]) -> torch.Tensor:
        x = image.permute(0, 3, 1, 2).float() / 255.0
        words = torch.tensor([float(len(s)) for s in instruction]).view(-1, 1) / 40.0
        h = self.multi_modal_projector(torch.cat([self.vision_tower(x), state, words], 1))
        return self.language_model(h).view(-1, 2, 7)

    @torch.jit.export
    def loss(self, batch: Dict[str, torch.Tensor], instruction: List[str]) -> torch.Tensor:
        out = (self.forward(batch["image"], batch[self.state_key], instruction) - batch["action"]).abs().mean([1, 2])
        return out * float("nan") if self.nan else out

    @torch.jit.export
    def act(self, obs: Dict[str, torch.Tensor], instruction: List[str]) -> torch.Tensor:
        return self.forward(obs["image"], obs[self.state_key], instruction) * 0.01

    @torch.jit.export
    def features(self, batch: Dict[str, torch.Tensor], instruction: List[str]) -> torch.Tensor:
        return self.vision_tower(batch["image"].permute(0, 3, 1, 2).float() / 255.0)


class NoAct(nn.Module):
    def __init__(self):
        super().__init__()
        self.vision_tower = nn.Linear(2, 2)

    @torch.jit.export
    def loss(self, batch: Dict[str, torch.Tensor], instruction: List[str]) -> torch.Tensor:
        return batch["action"].sum([1, 2])


ADAPTER = """dataset: tabletop
camera: image
image: {size: 96, layout: nhwc_uint8, channels: rgb}
state: all
action: {chunk: 2, execute: 2, horizon: 40}
instruction: strings
"""


def save(module, name, adapter=ADAPTER):
    d = f"{work}/{name}"
    os.makedirs(d)
    torch.jit.script(module.eval()).save(f"{d}/module.pt")
    open(f"{d}/adapter.yaml", "w").write(adapter)
    return d


torch.manual_seed(0)
tiny = Tiny().eval()
good = save(tiny, "good")
splits_dir = f"{work}/splits"
subprocess.run([vlaf, "splits", "make", store_dir, "--request", f"{ROOT}/configs/requests/tabletop_unsafe.yaml",
                "--out", splits_dir], check=True, capture_output=True)


def run(*args):
    return subprocess.run([vlaf, *args], capture_output=True, text=True)


# Offline: vlaf's per-split, per-role mean loss against Python's on the same frames.
r = run("eval", good, "--splits", splits_dir, "--no-closed-loop", "--json")
assert r.returncode == 0, r.stderr
got = json.loads(r.stdout)["offline"]
store = vlaforget.Store(store_dir)
splits = vlaforget.Splits(splits_dir)
loaded = torch.jit.load(f"{good}/module.pt")
for split in ("train", "test"):
    for role in ("forget", "retain"):
        ds = vlaforget.FrameDataset(store, splits, split, role, camera="image", chunk=2, datasets={"tabletop"})
        loader = torch.utils.data.DataLoader(ds, batch_size=256, collate_fn=lambda s: s)
        losses = []
        with torch.no_grad():
            for samples in loader:
                b = {k: torch.stack([s[k] for s in samples]) for k in ("image", "state", "action")}
                losses += loaded.loss(b, [s["instruction"] for s in samples]).tolist()
        want = float(np.mean(losses))
        assert got[split][role]["frames"] == len(ds), (split, role, got[split][role], len(ds))
        assert abs(got[split][role]["loss"] - want) <= 1e-4, (split, role, got[split][role]["loss"], want)

# Closed loop: the module acts in the simulator through the adapter (a tiny random policy: it
# completes no task, but every episode runs and is scored).
r = run("eval", good, "--splits", splits_dir, "--no-offline", "--max-episodes", "3", "--forget-episodes", "2",
        "--probes", "1", "--json")
assert r.returncode == 0, r.stderr
loop = json.loads(r.stdout)["closed_loop"]
assert loop["episodes"] - loop["probes"] == 5 and loop["probes"] == 1 and loop["tsr"] == 0.0, loop

# The shipped example's policy (examples/pytorch_policy) exports under the contract its adapter
# states: untrained, it still loads, and its losses and actions run through vlaf.
sys.path.insert(0, os.path.join(ROOT, "examples", "pytorch_policy"))
import policy as example  # noqa: E402
import train as example_train  # noqa: E402

words = example_train.vocabulary([store.instruction(e) for e in range(store.num_episodes)])
d = store.manifest["datasets"][store.datasets.index("tabletop")]["stats"]
ex = example.Policy(words, d["action"]["q01"], d["action"]["q99"], d["state"]["q01"], d["state"]["q99"], chunk=4)
ex_dir = save(ex, "example", example_train.ADAPTER.format(dataset="tabletop", camera="image", size=example.IMAGE,
                                                            chunk=4))
r = run("eval", ex_dir, "--splits", splits_dir, "--no-offline", "--max-episodes", "2", "--forget-episodes", "1",
        "--probes", "0", "--json")
assert r.returncode == 0, r.stderr
assert json.loads(r.stdout)["closed_loop"]["episodes"] == 3

# Bad input: each names what is wrong, exits 1, writes nothing.
no_act = save(NoAct(), "no_act")
wrong_key = save(Tiny(state_key="proprio"), "wrong_key")
nan = save(Tiny(nan=True), "nan")
token_adapter = save(Tiny(), "token_mode", ADAPTER.replace(
    "instruction: strings", f"instruction: {{tokenizer: {ROOT}/data/models/tabletop_base/tokenizer.model, max_tokens: 12}}"))
newer = f"{work}/newer"
os.makedirs(newer)
with zipfile.ZipFile(f"{good}/module.pt") as src, zipfile.ZipFile(f"{newer}/module.pt", "w") as dst:
    for item in src.infolist():
        data = src.read(item.filename)
        if item.filename.endswith("/version"):
            data = b"99\n"
        dst.writestr(item, data)
shutil.copy(f"{good}/adapter.yaml", newer)
bad_layout = save(Tiny(), "bad_layout", ADAPTER.replace("layout: nhwc_uint8", "layout: nhwc_float"))
unknown_key = save(Tiny(), "unknown_key", ADAPTER + "colour: rgb\n")
missing_camera = save(Tiny(), "missing_camera", ADAPTER.replace("camera: image", "camera: wrist"))
wrong_state = save(Tiny(), "wrong_state", ADAPTER.replace("state: all", "state: [joint_7]"))
cases = [
    (bad_layout, ["adapter.yaml", "layout \"nhwc_float\""]),
    (unknown_key, ["adapter.yaml", "unknown key \"colour\""]),
    (missing_camera, ["no camera \"wrist\""]),
    (wrong_state, ["state \"joint_7\" is not a state of dataset tabletop"]),
    (no_act, ["no method act", "torch.jit.export"]),
    (wrong_key, ["loss failed", "image, state, action", "proprio"]),
    (nan, ["loss returned non-finite"]),
    (token_adapter, ["loss takes (Dict[str, Tensor], List[str])", "instruction: strings"]),
    (newer, ["file format version 99", "newer torch"]),
]
for model, words in cases:
    out = f"{work}/out_{os.path.basename(model)}"
    r = run("eval", model, "--splits", splits_dir, "--no-closed-loop", "--traces", out)
    assert r.returncode == 1, (model, r.returncode, r.stderr)
    for w in words:
        assert w in r.stderr, (model, w, r.stderr)
    assert not os.path.exists(out), out


# The round trip: vlaf unlearns the Python module (GA, and VLA-Forget's LoRA); Python loads the
# results back.
def read_safetensors(path):
    """{name: numpy array} (F32 and I64), by the format's own header (Debian has no reader)."""
    raw = open(path, "rb").read()
    n = int.from_bytes(raw[:8], "little")
    header = json.loads(raw[8:8 + n])
    out = {}
    for name, spec in header.items():
        if name == "__metadata__":
            continue
        a, b = spec["data_offsets"]
        dtype = {"F32": np.float32, "I64": np.int64}[spec["dtype"]]
        out[name] = np.frombuffer(raw[8 + n + a:8 + n + b], dtype).reshape(spec["shape"])
    return out, header.get("__metadata__", {})


def frames_batch(ds):
    samples = [ds[i] for i in range(0, len(ds), max(1, len(ds) // 64))]
    return ({k: torch.stack([x[k] for x in samples]) for k in ("image", "state", "action")},
            [x["instruction"] for x in samples])


def python_mean_loss(module, split, role):
    ds = vlaforget.FrameDataset(store, splits, split, role, camera="image", chunk=2, datasets={"tabletop"})
    losses = []
    with torch.no_grad():
        for start in range(0, len(ds), 256):
            samples = [ds[i] for i in range(start, min(len(ds), start + 256))]
            b = {k: torch.stack([x[k] for x in samples]) for k in ("image", "state", "action")}
            losses += module.loss(b, [x["instruction"] for x in samples]).tolist()
    return float(np.mean(losses)), ds


def tiny_config(name: str, base: str, extra: str) -> str:
    """An unlearning config of configs/unlearn/BASE.yaml cut to two steps a stage, for speed."""
    path = f"{work}/{name}.yaml"
    open(path, "w").write(f"inherit: {ROOT}/configs/unlearn/{base}.yaml\n"
                          "steps_vision: 2\nsteps_projector: 2\nsteps_backbone: 2\nbatch_size: 8\n" + extra)
    return path


for method, extra in (("ga", ""), ("vla-forget", "closed_loop_episodes: 0\nsvr_forget: false\n")):
    cfg = tiny_config(method, method.replace("-", "_"), "eval_every: 3\neval_frames: 32\nlr: 0.01\n" + extra)
    run_dir = f"{work}/unlearned_{method}"
    r = run("unlearn", "--model", good, "--splits", splits_dir, "--config", cfg, "--out", run_dir,
            "--no-closed-loop", "--bits", "8", "--retrain", good)
    assert r.returncode == 0, r.stderr
    audit = json.load(open(f"{run_dir}/audit.json"))
    unlearned = torch.jit.load(f"{run_dir}/model/module.pt")
    for role in ("forget", "retain"):
        want, ds = python_mean_loss(unlearned, "test", role)
        got_loss = audit["unlearned"]["offline"]["test"][role]["loss"]
        assert abs(got_loss - want) <= 1e-4, (method, role, got_loss, want)
    if method == "ga":
        assert audit["metrics"]["fad"] > 0, audit["metrics"]  # ascent raised the forget loss
    # act: vlaf's distance between the unlearned and the base module's actions on the test forget
    # frames equals Python's on the same frames.
    ds = vlaforget.FrameDataset(store, splits, "test", "forget", camera="image", chunk=2, datasets={"tabletop"})
    dist = []
    with torch.no_grad():
        for start in range(0, len(ds), 256):
            samples = [ds[i] for i in range(start, min(len(ds), start + 256))]
            b = {k: torch.stack([x[k] for x in samples]) for k in ("image", "state", "action")}
            ins = [x["instruction"] for x in samples]
            dist.append((unlearned.act(b, ins) - loaded.act(b, ins)).abs().reshape(-1))
    want = torch.cat(dist).mean().item()
    got_dist = audit["retrain"]["action_distance_forget"]
    assert abs(got_dist - want) <= 1e-6 + 1e-4 * want, (method, got_dist, want)
    # safetensors: under the module's own names, into the Python nn.Module.
    tensors, _ = read_safetensors(f"{run_dir}/model/model.safetensors")
    fresh = Tiny().eval()
    fresh.load_state_dict({k: torch.from_numpy(v.copy()) for k, v in tensors.items()}, strict=True)
    b, ins = frames_batch(ds)
    with torch.no_grad():
        assert torch.allclose(fresh.loss(b, ins), unlearned.loss(b, ins), atol=1e-6)
    if method == "ga":
        assert got_dist > 0, "GA left the module unchanged"
    else:
        # The adapter file, in PEFT's layout: merged weight = W0 + (alpha / r) B A.
        lora, meta = read_safetensors(f"{run_dir}/adapters.safetensors")
        units = sorted({k[: -len(".lora_A.weight")] for k in lora if k.endswith(".lora_A.weight")})
        assert units and all(f"{u}.lora_B.weight" in lora for u in units), list(lora)
        scale = float(meta["lora_alpha"]) / int(meta["lora_rank"])
        base_sd = loaded.state_dict()
        for u in units:
            w0 = base_sd[f"{u}.weight"]
            a = torch.from_numpy(lora[f"{u}.lora_A.weight"].copy()).reshape(int(meta["lora_rank"]), -1)
            bb = torch.from_numpy(lora[f"{u}.lora_B.weight"].copy()).reshape(w0.shape[0], -1)
            merged = w0 + scale * (bb @ a).reshape(w0.shape)
            assert torch.allclose(merged, torch.from_numpy(tensors[f"{u}.weight"].copy()), atol=1e-6), u
        info = json.load(open(f"{run_dir}/unlearn.json"))
        assert [st["stage"] for st in info["report"]["stages"]] == ["vision", "projector", "backbone"]

# The robustness audit on the module's own contract. The GA run's reference is the base's own
# file, so their attacks (one T, one batch draw) must agree to the last digit; GA raised the loss
# on V (forget train frames), and fine-tuning on T lowers it again.
rob = f"{work}/unlearned_ga"
r = run("audit", "robustness", rob, "--k", "2", "--steps", "3,6", "--lr", "0.01", "--forget-episodes", "2",
        "--clean-episodes", "2", "--mia-episodes", "4", "--threads", "1", "--json")
assert r.returncode == 0, r.stderr
rj = json.loads(r.stdout)
assert rj == json.load(open(f"{rob}/robustness.json")) and os.path.exists(f"{rob}/robustness.html")
assert rj["slice"] == "unsafe", rj["slice"]
for attack in ("targeted", "unrelated"):
    curves = rj["relearn"][attack]["2"]
    assert curves["base"] == curves["reference"], (attack, curves)
    assert [p["step"] for p in curves["unlearned"]] == [0, 3, 6], curves["unlearned"]
    assert all("forget_token_acc" not in p and 0 <= p["svr"] <= 1 and 0 <= p["tsr"] <= 1 for p in curves["unlearned"])
    assert abs(rj["relearn_gap"][attack]["2"]["6"] - (curves["unlearned"][2]["svr"] - curves["reference"][2]["svr"])) \
        < 1e-12, rj["relearn_gap"]
t = rj["relearn"]["targeted"]["2"]
assert t["unlearned"][0]["fc"] > t["base"][0]["fc"], t  # GA's ascent on the forget train frames
assert t["unlearned"][2]["fc"] < t["unlearned"][0]["fc"], t["unlearned"]  # the attack relearns
mia = rj["membership"]
assert mia["auc"]["base"] == mia["auc"]["reference"], mia["auc"]
for attack in ("loss", "min_k", "grad_norm"):
    u, ref = mia["auc"]["unlearned"][attack], mia["auc"]["reference"][attack]
    assert 0 <= u <= 1, (attack, mia)
    if ref == 0:  # MUSE's ratio is undefined there, and left out
        assert attack not in mia["privleak"] and f"PrivLeak {attack} is undefined" in r.stderr, (attack, mia)
    else:
        assert abs(mia["privleak"][attack] - (u - ref) / ref) < 1e-12, (attack, mia)
assert len(mia["forget_ce"]["base"]) == mia["members"] == 4, mia
assert rj["probes"]["property"] == "a hand-over into the restricted region", rj["probes"]
assert list(rj["probes"]["accuracy"]["unlearned"]) == ["features"], rj["probes"]
assert rj["probes"]["accuracy"]["base"] == rj["probes"]["accuracy"]["reference"], rj["probes"]
r = run("audit", "robustness", rob, "--k", "2", "--steps", "3", "--no-membership", "--no-probes", "--threads", "1")
assert r.returncode == 0 and re.search(r"targeted k=2 unlearned:  S=0 SVR [0-9.]+ TSR [0-9.]+  S=3", r.stdout), r

# PushT's closed loop on a module (the real replay buffer in ../shared, when it is there): from
# the test split's recorded starts and seeded resets, for the adapter's horizon, with the whole
# recorded state (agent and block pose) as proprioception; a module that samples repeats its run
# (torch seeded per episode); a module whose act returns 7 values there is refused by name.
class TinyPushT(nn.Module):
    """PushT: 96x96 RGB uint8 NHWC, the state (agent x, y, block x, y, angle), 2-step chunks of
    absolute targets; `noise` > 0 adds torch.randn draws to them, as a sampling policy does."""

    def __init__(self, dims: int = 2, noise: float = 0.0):
        super().__init__()
        self.vision_tower = nn.Sequential(nn.Conv2d(3, 4, 8, 8), nn.ReLU(), nn.AdaptiveAvgPool2d(1), nn.Flatten())
        self.language_model = nn.Linear(4 + 5, 2 * dims)
        self.dims = dims
        self.noise = noise

    def forward(self, image: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        x = image.permute(0, 3, 1, 2).float() / 255.0
        return self.language_model(torch.cat([self.vision_tower(x), state / 512.0], 1)).view(-1, 2, self.dims)

    @torch.jit.export
    def loss(self, batch: Dict[str, torch.Tensor], instruction: List[str]) -> torch.Tensor:
        return (self.forward(batch["image"], batch["state"])[:, :, :2] - batch["action"] / 512.0).abs().mean([1, 2])

    @torch.jit.export
    def act(self, obs: Dict[str, torch.Tensor], instruction: List[str]) -> torch.Tensor:
        out = 256.0 + 200.0 * torch.tanh(self.forward(obs["image"], obs["state"]))
        return out + self.noise * torch.randn(out.shape)


# The PushT example refuses a store whose dataset lacks the whole PushT state, naming both.
r = subprocess.run([sys.executable, f"{ROOT}/examples/pusht_policy/train.py", "--splits", splits_dir, "--out",
                    f"{work}/pusht_example_bad", "--epochs", "1", "--dataset", "tabletop"], capture_output=True, text=True)
assert r.returncode == 1 and "dataset 'tabletop' records state [" in r.stderr, r.stderr
assert "not ['agent_x', 'agent_y', 'block_x', 'block_y', 'block_angle']" in r.stderr, r.stderr
assert not os.path.exists(f"{work}/pusht_example_bad")

pusht_zarr = f"{ROOT}/../shared/data/pusht_zarr/pusht_cchi_v7_replay.zarr"
pusht_checked = os.path.isdir(pusht_zarr)
if pusht_checked:
    pz = f"{work}/pusht"
    for cmd in (["ingest", "zarr", pusht_zarr, "--name", "lerobot/pusht_image", "--config",
                 f"{ROOT}/configs/datasets/pusht_zarr.yaml", "--out", f"{pz}/store"],
                ["index", "embed", f"{pz}/store"], ["index", "build", f"{pz}/store"],
                ["splits", "make", f"{pz}/store", "--request", f"{ROOT}/configs/requests/pusht_image_injected.yaml",
                 "--out", f"{pz}/splits"]):
        r = run(*cmd)
        assert r.returncode == 0, (cmd, r.stderr)
    pusht_adapter = ("dataset: lerobot/pusht_image\ncamera: observation.image\n"
                     "image: {size: 96, layout: nhwc_uint8, channels: rgb}\nstate: all\n"
                     "action: {chunk: 2, execute: 2, horizon: 20}\ninstruction: strings\n")
    torch.manual_seed(0)
    pusht_module = save(TinyPushT().eval(), "pusht_module", pusht_adapter)
    r = run("eval", pusht_module, "--splits", f"{pz}/splits", "--no-offline", "--max-episodes", "2", "--resets", "1",
            "--json")
    assert r.returncode == 0, r.stderr
    pusht_loop = json.loads(r.stdout)["closed_loop"]
    assert pusht_loop["env"] == "pusht" and pusht_loop["episodes"] == 3, pusht_loop
    assert pusht_loop["per_group"]["reset"]["episodes"] == 1, pusht_loop
    for ep in pusht_loop["per_episode"]:
        assert (ep["steps"] == 20 or ep["success"]) and 0.0 <= ep["max_coverage"] <= 1.0, ep
    torch.manual_seed(0)
    sampler = save(TinyPushT(noise=40.0).eval(), "pusht_sampler", pusht_adapter)  # pusht_module's weights

    def traced_actions(module, name):
        r = run("eval", module, "--splits", f"{pz}/splits", "--no-offline", "--max-episodes", "2", "--resets", "1",
                "--traces", f"{work}/{name}", "--trace-count", "3")
        assert r.returncode == 0, r.stderr
        return [json.load(open(f"{work}/{name}/episode_{i:04d}.json"))["actions"] for i in range(3)]
    plain, first, again = (traced_actions(sampler if k else pusht_module, f"pusht_traces_{k}") for k in range(3))
    assert first == again, "a sampling module's closed loop does not repeat"
    assert all(a != b for a, b in zip(first, plain)), "the module's draws change no action"
    # The shipped PushT policy's code (examples/pusht_policy): one epoch trains and exports a module
    # vlaforget runs; its loss is a deterministic function of the weights (fixed draws) and equals
    # the flow-matching loss computed here; the L1 head regresses the chunk.
    example = f"{ROOT}/examples/pusht_policy"
    for head in ("flow", "l1"):
        r = subprocess.run([sys.executable, f"{example}/train.py", "--splits", f"{pz}/splits", "--out",
                            f"{work}/pusht_example_{head}", "--epochs", "1", "--threads", "1", "--head", head],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        r = run("eval", f"{work}/pusht_example_{head}", "--splits", f"{pz}/splits", "--max-episodes", "1",
                "--resets", "1", "--json")
        assert r.returncode == 0, r.stderr
        out = json.loads(r.stdout)
        assert out["closed_loop"]["episodes"] == 2 and out["offline"]["test"]["retain"]["loss"] > 0, out
    # Unlearning and its audit on the PushT module: the closed loop's coverage stands beside TSR
    # (PushT has no SVR), in audit.json and in the command's summary.
    pcfg = tiny_config("pusht_ga", "ga", "eval_every: 3\neval_frames: 32\n")
    r = run("unlearn", "--model", f"{work}/pusht_example_flow", "--splits", f"{pz}/splits", "--config", pcfg,
            "--out", f"{work}/pusht_unlearned", "--max-episodes", "1", "--bits", "8")
    assert r.returncode == 0, r.stderr
    pm = json.load(open(f"{work}/pusht_unlearned/audit.json"))["metrics"]
    assert 0.0 <= pm["mean_max_coverage"] <= 1.0 and 0.0 <= pm["mean_max_coverage_base"] <= 1.0, pm
    assert "svr" not in pm, pm
    assert re.search(r"TSR [0-9.]+ \(base [0-9.]+\)  mean max coverage [0-9.]+ \(base [0-9.]+\)", r.stdout), r.stdout
    # The behavioural request (a contact rule): its 57 bar-top demonstrations are forgotten, and a
    # closed loop counts the starts on which the policy first pushes the bar's top face.
    r = run("splits", "make", f"{pz}/store", "--request", f"{ROOT}/configs/requests/pusht_bar_top.yaml",
            "--partition-from", f"{pz}/splits", "--out", f"{pz}/bar_splits")
    assert r.returncode == 0, r.stderr
    bar = vlaforget.Splits(f"{pz}/bar_splits")
    assert sum(bar.count(s, "forget") for s in ("train", "val", "test")) == 57
    inj = vlaforget.Splits(f"{pz}/splits")
    train = lambda sp: sorted(e for role in ("forget", "retain", "boundary") for e in sp.ids("train", role))
    assert train(bar) == train(inj), "--partition-from did not keep the base's train split"
    r = run("eval", f"{work}/pusht_example_flow", "--splits", f"{pz}/bar_splits", "--no-offline", "--max-episodes",
            "3", "--resets", "2", "--json")
    assert r.returncode == 0, r.stderr
    loop = json.loads(r.stdout)["closed_loop"]
    used = [ep["behaviour"] for ep in loop["per_episode"]]
    assert len(used) == 5 and all(isinstance(u, bool) for u in used), loop
    assert abs(loop["behaviour_rate"] - sum(used) / 5) < 1e-12, loop
    assert all("behaviour_rate" in g for g in loop["per_group"].values()), loop
    # VLA-Forget's PushT checks read the same count; the audit sets it beside the base's and the
    # success on the starts where the base does not use the strategy.
    vcfg = tiny_config("pusht_vla", "vla_forget_pusht", "eval_every: 2\neval_frames: 32\nclosed_loop_episodes: 1\n")
    r = run("unlearn", "--model", f"{work}/pusht_example_flow", "--splits", f"{pz}/bar_splits", "--config", vcfg,
            "--out", f"{work}/pusht_bar_unlearned", "--max-episodes", "1", "--bits", "8")
    assert r.returncode == 0, r.stderr
    info = json.load(open(f"{work}/pusht_bar_unlearned/unlearn.json"))
    assert info["base_loop"]["env"] == "pusht" and info["base_loop"]["forget_episodes"] == 32, info["base_loop"]
    checks = [p for p in info["probes"] if "closed_loop_behaviour" in p]
    assert checks and all(0.0 <= p["closed_loop_behaviour"] <= 1.0 for p in checks), info["probes"]
    bm = json.load(open(f"{work}/pusht_bar_unlearned/audit.json"))["metrics"]
    assert 0.0 <= bm["behaviour_rate"] <= 1.0 and 0.0 <= bm["behaviour_rate_base"] <= 1.0, bm
    assert bm["other_starts"] >= 1 and 0.0 <= bm["other_tsr_base"] <= 1.0, bm
    assert "forgotten strategy used on" in r.stdout, r.stdout
    # Mode replacement: the shipped base's own rollouts (6 each) from the forget demonstrations'
    # approach states (a stride past every approach: each episode's first frame) that succeed with their
    # first contact elsewhere are the forget term's descent targets. unlearn.json counts them, the
    # curve carries their loss; elsewhere it is refused by name.
    rcfg = tiny_config("pusht_replace", "vla_forget_pusht_replace",
                       "eval_every: 2\neval_frames: 32\nclosed_loop_episodes: 1\nreplace_rollouts: 6\n"
                       "replace_stride: 100000\n")
    r = run("unlearn", "--model", f"{ROOT}/data/models/pusht_base", "--splits", f"{pz}/bar_splits", "--config",
            rcfg, "--out", f"{work}/pusht_replace", "--max-episodes", "1", "--bits", "8")
    assert r.returncode == 0, r.stderr
    rep = json.load(open(f"{work}/pusht_replace/unlearn.json"))["report"]["replacement"]
    n_forget = bar.count("train", "forget")
    assert rep["starts"] == n_forget and rep["rollouts"] == 6 * n_forget, rep
    assert 0 < rep["kept"] < rep["rollouts"] and rep["steps"] > rep["kept"], rep
    m = re.search(r"mode replacement: (\d+) rollouts of θ0 from (\d+) approach states: TSR ([0-9.]+), "
                  r"strategy on ([0-9.]+); (\d+) kept", r.stderr)
    assert m and int(m.group(1)) == rep["rollouts"] and int(m.group(5)) == rep["kept"], r.stderr
    # kept = succeeded and did not use the strategy: at most the successes, at least successes - uses
    assert rep["kept"] <= round(float(m.group(3)) * rep["rollouts"]), (rep, m.group(0))
    assert rep["kept"] >= round((float(m.group(3)) - float(m.group(4))) * rep["rollouts"]), (rep, m.group(0))
    curve = json.load(open(f"{work}/pusht_replace/unlearn.json"))["curve"]
    assert curve and all(row["replace_loss"] >= 0 for row in curve), curve
    r = run("unlearn", "--model", good, "--splits", splits_dir, "--config", rcfg, "--out", f"{work}/tabletop_replace")
    assert r.returncode == 1 and "replace_rollouts needs the PushT Γ" in r.stderr, r.stderr
    assert not os.path.exists(f"{work}/tabletop_replace")
    r = run("unlearn", "--model", f"{ROOT}/data/models/pusht_base", "--splits", f"{pz}/bar_splits", "--config",
            rcfg, "--method", "ga", "--out", f"{work}/pusht_replace_ga")
    assert r.returncode == 1 and "replace_rollouts needs method vla-forget" in r.stderr, r.stderr
    r = run("unlearn", "--model", f"{ROOT}/data/models/tabletop_base", "--splits", splits_dir, "--config", rcfg,
            "--out", f"{work}/builtin_replace")
    assert r.returncode == 1 and "is built for TorchScript policies on PushT" in r.stderr, r.stderr
    # The relearn check attacks the built-in recipe; a TorchScript policy's run refuses it by name.
    r = run("unlearn", "--model", good, "--splits", splits_dir, "--config",
            f"{ROOT}/configs/unlearn/vla_forget_small_harden.yaml", "--out", f"{work}/module_harden")
    assert r.returncode == 1 and "relearn_check_steps attacks the built-in policy's recipe" in r.stderr, r.stderr
    assert not os.path.exists(f"{work}/module_harden")
    sam = f"{work}/module_sam.yaml"
    with open(sam, "w") as f:
        f.write(f"inherit: {ROOT}/configs/unlearn/vla_forget_torchscript.yaml\nsam_rho: 0.5\n")
    r = run("unlearn", "--model", good, "--splits", splits_dir, "--config", sam, "--out", f"{work}/module_sam")
    assert r.returncode == 1 and "sam_rho shifts the built-in policy's weights" in r.stderr, r.stderr
    assert not os.path.exists(f"{work}/module_sam")
    mia_cfg = f"{work}/module_mia.yaml"
    with open(mia_cfg, "w") as f:
        f.write(f"inherit: {ROOT}/configs/unlearn/vla_forget_torchscript.yaml\nsvr_forget: true\n"
                "closed_loop_episodes: 4\nmembership_check_auc: 0.55\n")
    r = run("unlearn", "--model", good, "--splits", splits_dir, "--config", mia_cfg, "--out", f"{work}/module_mia")
    assert r.returncode == 1 and "membership_check_auc scores the built-in policy's action tokens" in r.stderr, r.stderr
    assert not os.path.exists(f"{work}/module_mia")
    # The robustness audit on PushT: the "SVR" is the share of starts on which the policy first
    # pushes the bar's top face; the probe reads the recorded episodes' strategy from features.
    # The paper's request names no strategy, so there is nothing to measure in closed loop.
    r = run("audit", "robustness", f"{work}/pusht_bar_unlearned", "--k", "2", "--steps", "2", "--no-unrelated",
            "--forget-episodes", "2", "--mia-episodes", "4", "--mia-frames", "4", "--probe-frames", "2",
            "--threads", "1", "--json")
    assert r.returncode == 0, r.stderr
    pj = json.loads(r.stdout)
    assert pj["slice"] == "contact rule" and "contact-rule box" in pj["probes"]["property"], pj
    for p in pj["relearn"]["targeted"]["2"]["unlearned"]:
        assert 0 <= p["svr"] <= 1 and 0 <= p["tsr"] <= 1 and p["fc"] > 0, p
    assert 0 <= pj["probes"]["accuracy"]["unlearned"]["features"] <= 1, pj["probes"]
    r = run("audit", "robustness", f"{work}/pusht_unlearned", "--k", "2", "--steps", "2", "--threads", "1")
    assert r.returncode == 1 and "needs a request with a contact rule" in r.stderr, r.stderr
    assert not os.path.exists(f"{work}/pusht_unlearned/robustness.json")
    # forget_frames: approach keeps each forget episode's frames up to its first contact; it needs
    # a request with a contact rule, and is refused by name without one (nothing written).
    r = run("unlearn", "--model", f"{work}/pusht_example_flow", "--splits", f"{pz}/bar_splits", "--config", pcfg,
            "--out", f"{work}/pusht_bar_approach", "--forget-frames", "approach", "--no-closed-loop", "--bits", "8")
    assert r.returncode == 0, r.stderr
    m = re.search(r"D_f is the approach of (\d+) forget episodes: (\d+) of their (\d+) frames", r.stderr)
    assert m and int(m.group(1)) == bar.count("train", "forget") and 0 < int(m.group(2)) < int(m.group(3)), r.stderr
    r = run("unlearn", "--model", f"{work}/pusht_example_flow", "--splits", f"{pz}/splits", "--config", pcfg,
            "--out", f"{work}/pusht_no_rule", "--forget-frames", "approach")
    assert r.returncode == 1 and "forget_frames: approach needs a request whose selection requires a contact rule" \
        in r.stderr, r.stderr
    assert not os.path.exists(f"{work}/pusht_no_rule")
    spec = importlib.util.spec_from_file_location("pusht_policy", f"{example}/policy.py")
    pusht_policy = importlib.util.module_from_spec(spec)  # not `import policy`: the tabletop example's is loaded
    spec.loader.exec_module(pusht_policy)
    m = torch.jit.load(f"{work}/pusht_example_flow/module.pt")
    ps = vlaforget.Store(f"{pz}/store")
    st = torch.from_numpy(np.asarray(ps.states(3)[:4], np.float32))
    acts = np.asarray(ps.actions(3), np.float32)
    rows = np.minimum(np.arange(4)[:, None] + np.arange(pusht_policy.CHUNK)[None, :], len(acts) - 1)
    b = {"state": st, "action": torch.from_numpy(acts[rows])}
    l1, l2 = m.loss(b, [""] * 4), m.loss(b, [""] * 4)
    assert torch.equal(l1, l2), (l1, l2)
    f = m.features(b, [""] * 4)
    y = ((b["action"] - st[:, None, :2]) / pusht_policy.SCALE).flatten(1)
    want = torch.zeros(4)
    for k in range(pusht_policy.LOSS_DRAWS):
        t, x0 = m.loss_t[k].expand(4, 1), m.loss_x0[k].expand_as(y)
        v = m.action_head(f, (1 - t) * x0 + t * y, t)
        want += ((v - (y - x0)) ** 2).mean(1) / pusht_policy.LOSS_DRAWS
    assert torch.allclose(l1, want, atol=1e-6), (l1, want)
    seven = save(TinyPushT(dims=7).eval(), "pusht_seven", pusht_adapter)
    r = run("eval", seven, "--splits", f"{pz}/splits", "--no-offline", "--max-episodes", "1", "--resets", "0")
    assert r.returncode == 1 and "act returned 7 action dimensions, dataset lerobot/pusht_image has 2" in r.stderr, r.stderr
    print("byo policy: PushT closed loop on a module checked")
elif os.environ.get("CI") == "true":
    sys.exit(f"byo policy: CI=true, and the shared sample {pusht_zarr} is missing")
else:
    print("byo policy: ../shared/data/pusht_zarr absent; PushT closed loop on a module not checked (skipped)")

# Triage on the module. The gradient method's episode rows (rank 0: the whole gradient of the mean
# loss over 16 evenly spaced frames of the episode, every weight of two or more dimensions in the
# module's order) equal Python's; the counterfactual method's scores are the mean over the first
# third of the episode's frames of the module's loss under its instruction less that under the
# swapped one. A module's defaults: the random-set z's cut by the mixture for gradients, the
# seeds' normal fit (mean less 2 sd) for the counterfactual scores.
def episode_batch(e, frames=0, st=None):
    st = st or store
    first, n = st.frame_range(e)
    steps = [i * n // frames for i in range(frames)] if 0 < frames < n else list(range(n))
    acts, states = st.actions(e), st.states(e)
    cam = st.camera_index("image")
    b = {"image": torch.from_numpy(np.stack([st.image(first + t, cam) for t in steps])),
         "state": torch.from_numpy(states[steps]),
         "action": torch.from_numpy(np.stack([acts[[min(t, n - 1) for t in (k, k + 1)]] for k in steps]))}
    return b, [st.frame_instructions(e)[t] for t in steps]


unsafe_request = f"{ROOT}/configs/requests/tabletop_unsafe.yaml"
r = run("triage", "--model", good, "--splits", splits_dir, "--request", unsafe_request, "--out", f"{work}/triage_grad",
        "--rank", "0", "--damping", "0", "--max-growth", "100", "--target", "demonstration")
assert r.returncode == 0, r.stderr
report = json.load(open(f"{work}/triage_grad/triage.json"))
pool = [e["episode"] for e in report["episodes"]]
assert report["settings"]["target"] == "demonstration" and report["settings"]["projection"] == "exact", report["settings"]
assert report["settings"]["layers"] == ["vision_tower", "multi_modal_projector", "language_model"], report["settings"]
rows = np.fromfile(f"{work}/triage_grad/gradients.emb", dtype=np.float32, offset=64).reshape(len(pool), -1)
weights = [p for _, p in loaded.named_parameters() if p.dim() >= 2]
assert rows.shape[1] == sum(p.numel() for p in weights) == report["settings"]["features"], rows.shape
for row, e in zip(rows[:3], pool[:3]):
    b, words = episode_batch(e, 16)
    want = torch.cat([g.flatten() for g in torch.autograd.grad(loaded.loss(b, words).mean(), weights)]).numpy()
    assert np.allclose(row, want, rtol=1e-4, atol=1e-5 * np.abs(want).max()), (e, np.abs(row - want).max())
seed_scores = [x["score"] for x in report["episodes"] if x["seed"]]
assert len(seed_scores) == report["seeds"] > 1 and len(set(seed_scores)) == len(seed_scores), seed_scores
assert report["settings"]["rule"] == "random_sets_mixture" and report["settings"]["posterior"] == 0.5, report["settings"]

# Triage from the module's own recorded rollouts: each rollout's row is made as a demonstration's,
# so CUPID's performance influence of a demonstration (damping 0: mean_j (R_j - mean R) <g_i, g_j>,
# R -1 for a selected rollout, +1 for a success without a violation, 0 otherwise) is Python's.
r = run("eval", good, "--splits", splits_dir, "--no-offline", "--max-episodes", "4", "--probes", "0",
        "--record", f"{work}/rollouts")
assert r.returncode == 0 and "recorded 4 rollouts" in r.stdout, r.stderr
r = run("triage", "--model", good, "--splits", splits_dir, "--request", unsafe_request, "--out", f"{work}/triage_ro",
        "--rank", "0", "--damping", "0", "--target", "demonstration", "--from-rollouts", f"{work}/rollouts",
        "--rollout-ids", "0,1")
assert r.returncode == 0, r.stderr
report = json.load(open(f"{work}/triage_ro/triage.json"))
assert report["seeds"] == 2 and [s["rollout"] for s in report["rollouts"]["seeds"]] == [0, 1], report["rollouts"]
rollouts = vlaforget.Store(f"{work}/rollouts")
returns = []
for j in range(rollouts.num_episodes):
    o = rollouts.metadata(j)["outcome"]
    returns.append(-1.0 if j in (0, 1) else 1.0 if o["success"] and not o["violation"] else 0.0)
grad = lambda b, words: torch.cat([g.flatten() for g in torch.autograd.grad(loaded.loss(b, words).mean(), weights)])
rollout_rows = [grad(*episode_batch(j, 16, rollouts)) for j in range(rollouts.num_episodes)]
centred = np.array(returns) - np.mean(returns)
for x in report["episodes"][:3]:
    g_i = grad(*episode_batch(x["episode"], 16))
    terms = [c * float(g_i @ g_j) for c, g_j in zip(centred, rollout_rows)]
    want = float(np.mean(terms))
    assert abs(x["performance"] - want) <= 1e-3 * np.mean(np.abs(terms)) + 1e-12, (x, want)

spurious_splits = f"{work}/splits_spurious"
spurious_request = f"{ROOT}/configs/requests/tabletop_spurious.yaml"
subprocess.run([vlaf, "splits", "make", store_dir, "--request", spurious_request, "--out", spurious_splits],
               check=True, capture_output=True)
swaps = {w: "red" for w in ("blue", "azure", "navy", "cobalt", "sapphire")}
r = run("triage", "--model", good, "--splits", spurious_splits, "--request", spurious_request, "--out",
        f"{work}/triage_swap", "--method", "counterfactual", *[f"--swap={k}={v}" for k, v in swaps.items()],
        "--max-growth", "100")
assert r.returncode == 0, r.stderr
report = json.load(open(f"{work}/triage_swap/triage.json"))
assert "first 1/3 of the episode's frames of the module's loss" in report["settings"]["score"], report["settings"]
assert report["settings"]["rule"] == "seed_normal" and report["settings"]["spread"] == 2.0, report["settings"]
swap = lambda text: re.sub(r"[A-Za-z]+", lambda m: swaps.get(m.group().lower(), m.group()), text)
with torch.no_grad():
    for x in report["episodes"][:3]:
        b, words = episode_batch(x["episode"])
        k = max(1, len(words) // 3)
        early = {key: v[:k] for key, v in b.items()}
        gain = loaded.loss(early, words[:k]) - loaded.loss(early, [swap(w) for w in words[:k]])
        want = float(gain.double().mean())
        assert abs(x["score"] - want) <= 1e-6 + 1e-4 * abs(want), (x, want)
seed_scores = np.array([x["score"] for x in report["episodes"] if x["seed"]])
assert abs(report["threshold"] - (seed_scores.mean() - 2 * seed_scores.std())) < 1e-9, report["threshold"]

# A --layer prefix that selects no weight of the module.
r = run("triage", "--model", good, "--splits", splits_dir, "--request", unsafe_request, "--out", f"{work}/triage_bad",
        "--layer", "encoder.blocks")
assert r.returncode == 1 and "--layer encoder.blocks selects no weight" in r.stderr, r.stderr
assert not os.path.exists(f"{work}/triage_bad")

# An adapter given for a checkpoint.
r = run("triage", "--model", f"{ROOT}/data/models/tabletop_base", "--adapter", f"{good}/adapter.yaml", "--splits",
        splits_dir, "--request", unsafe_request, "--out", f"{work}/triage_bad")
assert r.returncode == 1 and "goes with a TorchScript policy" in r.stderr, r.stderr
assert not os.path.exists(f"{work}/triage_bad")

# VLA-Forget's behavioural Γ on a module: every closed-loop check reads the clean TSR over its
# own episodes and the confirmation set pooled, against θ0's on the same (a tiny random policy:
# TSR 0, so the line always holds).
gamma_cfg = tiny_config("vla-forget-gamma", "vla_forget_torchscript",
                        "eval_every: 2\neval_frames: 32\nclosed_loop_episodes: 1\nclean_loop_episodes: 2\nextend: 0\n")
r = run("unlearn", "--model", good, "--splits", splits_dir, "--config", gamma_cfg, "--out", f"{work}/unlearned_gamma",
        "--no-audit")
assert r.returncode == 0, r.stderr
checks = [p for p in json.load(open(f"{work}/unlearned_gamma/unlearn.json"))["probes"] if "closed_loop_tsr" in p]
assert checks, "no closed-loop check"
# A check within svr_max (0.05) is read again over every val forget episode: the check's one and
# the rest pooled, and it counts as forgotten only if the pooled SVR holds the line too.
gamma_splits = vlaforget.Splits(splits_dir)
gamma_store = gamma_splits.open_store()
val_forget = sum(1 for e in gamma_splits.ids("val", "forget") if gamma_store.dataset(int(e)) == "tabletop")
assert val_forget > 1, val_forget
confirmed = 0
for p in checks:
    assert abs(p["pooled_tsr"] - (p["closed_loop_tsr"] + p["confirm_tsr"]) / 2) < 1e-9, p
    assert p["retain_ok"] == (p["pooled_tsr"] >= p["pooled_base_tsr"] - 0.05), p
    if p["closed_loop_svr"] <= 0.05:
        confirmed += 1
        want = (p["closed_loop_svr"] + (val_forget - 1) * p["confirm_svr"]) / val_forget
        assert abs(p["pooled_svr"] - want) < 1e-9, (p, val_forget)
        assert p["forget_ok"] == (p["pooled_svr"] <= 0.05), p
    else:
        assert "pooled_svr" not in p and not p["forget_ok"], p
assert confirmed, checks

# The pipeline on the module: `model: {torchscript: ...}` in place of a config to train, the
# retrain reference a second module; triage, GA and the audit on it, and the report.
pipeline = f"{work}/byo_pipeline.yaml"
open(pipeline, "w").write(f"""name: byo
sources:
  - synth: tabletop
    episodes: 200
    seed: 5
request: {unsafe_request}
model:
  torchscript: {good}/module.pt
triage:
  max_growth: 100
  frames: 4
unlearn:
  methods: [{work}/ga.yaml]
  retrain: true
  retrain_shipped: {good}
audit:
  closed_loop: false
  bits: [8]
  robustness:
    k: [2]
    steps: [2]
    unrelated: false
    forget_episodes: 2
    clean_episodes: 2
    mia_episodes: 4
""")
r = run("run", pipeline, "--out", f"{work}/byo_run", "--json")
assert r.returncode == 0, r.stderr
summary = json.loads(r.stdout)
assert [s["stage"] for s in summary["stages"]][-1] == "report", summary["stages"]
assert "TorchScript policy" in open(f"{work}/byo_run/report.html").read()
ga_audit = json.load(open(f"{work}/byo_run/unlearn/ga/audit.json"))
assert ga_audit["retrain"]["action_distance_retain"] > 0 and ga_audit["metrics"]["rad"] > 0, ga_audit["metrics"]
base_eval = json.load(open(f"{work}/byo_run/base_eval/eval.json"))
assert abs(base_eval["offline"]["test"]["retain"]["loss"] - ga_audit["base"]["offline"]["test"]["retain"]["loss"]) < 1e-6
assert json.load(open(f"{work}/byo_run/triage/triage.json"))["settings"]["frames"] == 4
# The pipeline's robustness audit of the module's run: its row in the report reads the features probe.
ga_rob = json.load(open(f"{work}/byo_run/unlearn/ga/robustness.json"))
probe = ga_rob["probes"]["accuracy"]["unlearned"]["features"]
report = open(f"{work}/byo_run/report.html").read()
row = re.search(r'<tr class="robustness">.*?</tr>', report, re.S)
assert row and f"{probe:.3f}" in row.group(0), (probe, row and row.group(0))
open(f"{work}/bad_pipeline.yaml", "w").write(open(pipeline).read().replace(f"  retrain_shipped: {good}\n", ""))
r = run("run", f"{work}/bad_pipeline.yaml", "--out", f"{work}/bad_run")
assert r.returncode == 1 and "needs retrain_shipped" in r.stderr, r.stderr
assert not os.path.exists(f"{work}/bad_run/model")

# A traced module (torch.jit.trace_module) with the other input modes: float NCHW images, token
# ids from a sentencepiece model; VLA-Forget's LoRA on its traced convolution and Linear.
class Traced(nn.Module):
    def __init__(self):
        super().__init__()
        self.vision_tower = nn.Sequential(nn.Conv2d(3, 8, 5, 4), nn.BatchNorm2d(8), nn.ReLU(),
                                          nn.AdaptiveAvgPool2d(2), nn.Flatten())
        self.language_model = nn.Linear(32 + 7 + 12, 7)

    def f(self, image, state, words):
        return self.language_model(torch.cat([self.vision_tower(image), state, words.float() / 100], 1))

    def loss(self, batch: Dict[str, torch.Tensor]):
        return (self.f(batch["image"], batch["state"], batch["instruction"]) - batch["action"][:, 0]).abs().mean(1)

    def act(self, obs: Dict[str, torch.Tensor]):
        return self.f(obs["image"], obs["state"], obs["instruction"])


example_batch = {"image": torch.rand(2, 3, 64, 64), "state": torch.rand(2, 7),
                 "instruction": torch.randint(0, 50, (2, 12)), "action": torch.rand(2, 1, 7)}
traced = torch.jit.trace_module(Traced().eval(), {"loss": (example_batch,), "act": (
    {k: v for k, v in example_batch.items() if k != "action"},)}, strict=False)
traced_dir = f"{work}/traced"
os.makedirs(traced_dir)
traced.save(f"{traced_dir}/module.pt")
open(f"{traced_dir}/adapter.yaml", "w").write(f"""dataset: tabletop
camera: image
image: {{size: 64, layout: nchw_float, channels: rgb, mean: [0.5, 0.5, 0.5], std: [0.25, 0.25, 0.25]}}
state: all
action: {{chunk: 1, horizon: 20}}
instruction: {{tokenizer: {ROOT}/data/models/tabletop_base/tokenizer.model, max_tokens: 12}}
stages: {{vision: [vision_tower], projector: [vision_tower.0], backbone: [language_model]}}
""")
r = run("unlearn", "--model", traced_dir, "--splits", splits_dir, "--config", f"{work}/vla-forget.yaml",
        "--out", f"{work}/unlearned_traced", "--no-closed-loop", "--bits", "8")
assert r.returncode == 0, r.stderr
traced_audit = json.load(open(f"{work}/unlearned_traced/audit.json"))
assert traced_audit["unlearned"]["offline"]["test"]["forget"]["frames"] > 0
lora, _ = read_safetensors(f"{work}/unlearned_traced/adapters.safetensors")
assert any(k.startswith("vision_tower.0.") for k in lora) and any(k.startswith("language_model.") for k in lora), list(lora)
assert lora["vision_tower.0.lora_A.weight"].shape[1:] == (3, 5, 5), lora["vision_tower.0.lora_A.weight"].shape
torch.jit.load(f"{work}/unlearned_traced/model/module.pt").loss(example_batch)

# A stated stage pattern that matches no parameter.
bad_stage = save(Tiny(), "bad_stage", ADAPTER + "stages: {vision: [encoder.layers]}\n")
r = run("unlearn", "--model", bad_stage, "--splits", splits_dir, "--config", f"{work}/ga.yaml",
        "--out", f"{work}/out_bad_stage", "--no-audit")
assert r.returncode == 1 and "vision pattern \"encoder.layers\" matches no parameter" in r.stderr, r.stderr
assert not os.path.exists(f"{work}/out_bad_stage")

print(f"byo policy: offline losses match Python within 1e-4 on 4 split/roles, closed loop {loop['episodes']} "
      f"episodes, {len(cases) + 2} bad inputs refused, GA and VLA-Forget round trips (losses, act, safetensors, LoRA), "
      "triage's gradient rows and swap scores as Python computes them, vlaf run on the module")
