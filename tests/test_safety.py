"""Agent files from strangers: no code runs on load, every bad file gets one clear error, and
saves are atomic."""

import ast
import base64
import io
import json
import os
import pickle
import re
import signal
import subprocess
import sys
import textwrap
import time
import traceback
import zipfile
from pathlib import Path

import cloudpickle
import numpy as np
import pytest
import torch
from gymnasium import spaces

from hdt_agent import AgentFileError, HDTAgent, TrajectoryDataset
from hdt_agent.save_format import FORMAT_VERSION, write_agent_file

ROOT = Path(__file__).resolve().parents[1]
TINY = dict(batch_size=8, context_length=4, embed_dim=16, n_layers=1, dropout=0.0,
            warmup_steps=5, ema_decay=0.0, past_actions="keep")


def tiny_dataset(seed=0):
    rng = np.random.default_rng(seed)
    return TrajectoryDataset.from_arrays(
        rng.normal(size=(60, 3)), rng.uniform(-1, 1, (60, 2)), rng.normal(size=60),
        terminations=np.arange(60) % 20 == 19, action_space=spaces.Box(-1, 1, (2,)))


@pytest.fixture(scope="module")
def good_file(tmp_path_factory):
    """A real agent file with optimizer state (two gradient steps)."""
    agent = HDTAgent(tiny_dataset(), seed=0, **TINY)
    agent.learn(2)
    return agent.save(tmp_path_factory.mktemp("agent") / "good.zip")


def members(path):
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def write_zip(path, content, compression=zipfile.ZIP_STORED):
    with zipfile.ZipFile(path, "w", compression=compression) as archive:
        for name, data in content.items():
            archive.writestr(name, data)
    return path


def tampered(good_file, tmp_path, replace=None, drop=(), metadata=None,
             compression=zipfile.ZIP_STORED):
    """A copy of the good file with members replaced or dropped, or its metadata edited."""
    content = members(good_file)
    if metadata is not None:
        meta = json.loads(content["metadata.json"])
        metadata(meta)
        content["metadata.json"] = json.dumps(meta).encode()
    content.update(replace or {})
    for name in drop:
        del content[name]
    return write_zip(tmp_path / "tampered.zip", content, compression)


def load_error(path):
    """Load ``path``; return the AgentFileError after checking it is one clean error."""
    with pytest.raises(AgentFileError) as caught:
        HDTAgent.load(path, device="cpu")
    error = caught.value
    # One error from hdt-agent itself: no chained torch/zipfile/json traceback underneath.
    assert error.__cause__ is None
    assert error.__context__ is None or error.__suppress_context__
    assert "hdt_agent" in traceback.extract_tb(caught.tb)[-1].filename
    return str(error)


# ---------------------------------------------------------------- no code runs on load


class Payload:
    """Unpickling this creates the marker file: a stand-in for any code a stranger could run."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return open, (self.marker, "w")


def payloads(marker):
    """Each way a pickle could ride in an agent file, as {member: bytes}."""
    torch_file = io.BytesIO()
    torch.save({"weight": Payload(marker)}, torch_file)
    sb3_data = {"policy_class": {":type:": "<class 'type'>", ":serialized:": base64.b64encode(
        cloudpickle.dumps(Payload(marker))).decode()}}
    return {
        "pickle as model.safetensors": {"model.safetensors": pickle.dumps(Payload(marker))},
        "torch.save as optimizer.safetensors": {"optimizer.safetensors": torch_file.getvalue()},
        "pickle as metadata.json": {"metadata.json": pickle.dumps(Payload(marker))},
        "pickle as optimizer.json": {"optimizer.json": pickle.dumps(Payload(marker))},
        "SB3 data member": {"data": json.dumps(sb3_data).encode()},
        "SB3 policy.pth member": {"policy.pth": torch_file.getvalue()},
    }


PLACES = list(payloads("unused"))


def test_the_payloads_are_live(tmp_path):
    """The payloads do run code when unpickled the way SB3 and torch.load(weights_only=False)
    do, so the test below would see it if the loader ever did that."""
    marker = tmp_path / "ran"
    pickle.loads(pickle.dumps(Payload(marker)))
    assert marker.exists()
    marker.unlink()
    torch.load(io.BytesIO(payloads(marker)["torch.save as optimizer.safetensors"]
                          ["optimizer.safetensors"]), weights_only=False)
    assert marker.exists()


@pytest.mark.parametrize("place", PLACES)
def test_pickle_payloads_never_run(good_file, tmp_path, place):
    marker = tmp_path / "ran"
    path = tampered(good_file, tmp_path, replace=payloads(marker)[place])
    message = load_error(path)
    expected = {
        "pickle as model.safetensors": "weights are corrupted",
        "torch.save as optimizer.safetensors": "weights are corrupted",
        "pickle as metadata.json": "metadata is not valid JSON",
        "pickle as optimizer.json": "metadata is not valid JSON",
        "SB3 data member": r"holds members \['data'\] that no hdt-agent file has",
        "SB3 policy.pth member": r"holds members \['policy.pth'\] that no hdt-agent file has",
    }[place]
    assert re.search(expected, message), message
    assert not marker.exists()


UNSAFE_CALLS = {
    ("pickle", "load"), ("pickle", "loads"), ("pickle", "Unpickler"),
    ("cloudpickle", "load"), ("cloudpickle", "loads"), ("dill", "load"), ("dill", "loads"),
    ("joblib", "load"), ("marshal", "loads"), ("shelve", "open"), ("pd", "read_pickle"),
    ("jit", "load"),
}
# Stable-Baselines3 loads its own files with cloudpickle.
SB3_PICKLE_LOADERS = {"PPO", "SAC", "TD3", "A2C", "DQN", "DDPG", "TQC", "RecurrentPPO",
                      "VecNormalize"}
SB3_PICKLE_FUNCTIONS = {"load_from_zip_file", "load_from_pkl", "json_to_data"}


def unsafe_calls(source: str) -> list[str]:
    """Calls in ``source`` that could run code from data they read."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            names = [a.name for a in node.names] + [getattr(node, "module", None) or ""]
            found += [f"import {n}" for n in names if n.split(".")[0] in ("pickle", "cloudpickle",
                                                                          "dill", "marshal")]
        if not isinstance(node, ast.Call):
            continue
        func = node.func
        keywords = {k.arg: k.value for k in node.keywords}
        if isinstance(func, ast.Name) and func.id in ("eval", "exec", *SB3_PICKLE_FUNCTIONS):
            found.append(f"{func.id}(")
        if not isinstance(func, ast.Attribute):
            continue
        owner = ast.unparse(func.value)
        if (owner.split(".")[-1], func.attr) in UNSAFE_CALLS or func.attr in SB3_PICKLE_FUNCTIONS \
                or (owner in SB3_PICKLE_LOADERS and func.attr == "load"):
            found.append(f"{owner}.{func.attr}(")
        if owner == "torch" and func.attr == "load":
            safe = keywords.get("weights_only")
            if not (isinstance(safe, ast.Constant) and safe.value is True):
                found.append("torch.load( without weights_only=True")
        if owner == "yaml" and func.attr in ("load", "load_all", "unsafe_load", "full_load"):
            loader = keywords.get("Loader")
            if loader is None or "SafeLoader" not in ast.unparse(loader):
                found.append(f"yaml.{func.attr}( without SafeLoader")
        if func.attr == "load" and isinstance(keywords.get("allow_pickle"), ast.Constant) \
                and keywords["allow_pickle"].value is True:
            found.append(f"{owner}.load(allow_pickle=True)")
    return found


def test_the_source_scan_catches_unsafe_calls():
    bad = textwrap.dedent("""
        import pickle
        pickle.loads(b"")
        torch.load(f)
        torch.load(f, weights_only=False)
        yaml.load(text)
        eval("1")
        np.load(f, allow_pickle=True)
        torch.jit.load(f)
        PPO.load("ppo.zip")
        VecNormalize.load("stats.pkl", venv)
        load_from_zip_file("ppo.zip")
    """)
    assert len(unsafe_calls(bad)) == 11, unsafe_calls(bad)
    good = ("torch.load(f, weights_only=True)\nyaml.safe_load(t)\n"
            "yaml.load(t, Loader=yaml.SafeLoader)")
    assert unsafe_calls(good) == []


def test_no_module_deserialises_unsafely():
    files = [p for package in ("hdt_agent", "wrappers", "zoo")
             for p in sorted((ROOT / package).rglob("*.py"))]
    assert len(files) > 10
    problems = {str(p.relative_to(ROOT)): unsafe_calls(p.read_text()) for p in files}
    assert {k: v for k, v in problems.items() if v} == {}


# ---------------------------------------------------------------- bad files, clear errors


def test_random_zip(tmp_path):
    path = write_zip(tmp_path / "random.zip", {"notes.txt": os.urandom(100)})
    assert "is not an hdt-agent file: missing ['metadata.json'" in load_error(path)


def test_a_real_sb3_file(tmp_path):
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", "Pendulum-v1", n_steps=64, batch_size=64,
                policy_kwargs={"net_arch": [8]}, device="cpu")
    model.save(tmp_path / "ppo")
    message = load_error(tmp_path / "ppo.zip")
    assert "this looks like a Stable-Baselines3 file" in message


@pytest.mark.parametrize("cut", [0.5, 0.99])
def test_truncated_file(good_file, tmp_path, cut):
    data = good_file.read_bytes()
    path = tmp_path / "truncated.zip"
    path.write_bytes(data[: int(len(data) * cut)])
    assert "not a zip archive, or a truncated or corrupted one" in load_error(path)


def test_corrupted_compressed_bytes(good_file, tmp_path):
    data = bytearray(good_file.read_bytes())
    with zipfile.ZipFile(good_file) as archive:
        info = archive.getinfo("model.safetensors")
    middle = info.header_offset + 100 + info.compress_size // 2
    data[middle : middle + 64] = bytes(64)
    path = tmp_path / "corrupted.zip"
    path.write_bytes(bytes(data))
    assert "truncated or corrupted" in load_error(path)


def test_json_bomb_is_refused_unread(good_file, tmp_path):
    path = tampered(good_file, tmp_path, replace={"optimizer.json": b" " * (65 * 2**20)},
                    compression=zipfile.ZIP_DEFLATED)
    assert "far more than any agent's metadata" in load_error(path)


def test_duplicate_members(good_file, tmp_path):
    path = tampered(good_file, tmp_path)
    with pytest.warns(UserWarning, match="Duplicate name"):
        with zipfile.ZipFile(path, "a") as archive:
            archive.writestr("metadata.json", b"{}")
    assert "holds some members twice" in load_error(path)


def set_key(dotted, value):
    def edit(meta):
        *parents, last = dotted.split(".")
        target = meta
        for key in parents:
            target = target[key]
        target[last] = value
    return edit


METADATA_CASES = [
    ("format_version", FORMAT_VERSION + 1,
     f"has format version {FORMAT_VERSION + 1}; this hdt-agent reads versions up to "
     f"{FORMAT_VERSION}. Upgrade"),
    ("format_version", "1", "'format_version' must be a positive integer, got '1'"),
    ("format", "sb3", "metadata has no 'format': 'hdt-agent'"),
    ("algorithm", "PPO", "holds a 'PPO' agent; load it with that class, not HDTAgent"),
    ("config", [1, 2], "'config' must be a mapping of hyper-parameters"),
    ("config.batch_size", "8", r"wrong type for HDTConfig: batch_size='8' \(want int\)"),
    ("config.lr", 1e-3, r"unknown hyper-parameters \['lr'\]"),
    ("config.context_length", 0, "context_length must be > 0"),
    ("config.embed_dim", 32, "model.safetensors do not fit the model its metadata describes: .*"
                             r"high_level.embed.state.weight has shape \(16, 3\), the model "
                             r"needs \(32, 3\); .* and 41 more"),
    ("config.n_heads", 3, "describes a model that cannot be built"),
    ("state_mean", "abc", "'state_mean' must be a list of 3 finite numbers, got 'abc'"),
    ("state_mean", [0.0, 1.0], "'state_mean' must be a list of 3 finite numbers"),
    ("state_std", [1.0, 0.0, 1.0], "'state_std' must be a list of 3 finite positive numbers"),
    ("observation_space", {"type": "Discrete", "n": 3, "start": 0},
     "'observation_space' is invalid: observations must be Box or Dict-of-Box"),
    ("observation_space", {"type": "Set"}, "unsupported space type 'Set'"),
    ("action_space", {"type": "Discrete", "n": 0, "start": 0}, "n must be an integer >= 1"),
    ("observation_space", {"type": "Box", "shape": [4]}, "'observation_space' is invalid"),
    ("action_space", {"type": "Dict", "spaces": []},
     "'action_space' must be a Box or Discrete space"),
    ("data_stats", None, "'data_stats' must be a mapping"),
    ("data_stats.max_timestep", "1000", "'data_stats.max_timestep' must be an integer >= 1"),
    ("data_stats.max_timestep", 10, "embed_timestep.weight has shape "),
    ("data_stats.max_return", float("nan"), "'data_stats.max_return' must be a finite number"),
    ("num_timesteps", -1, "'num_timesteps' must be an integer >= 0"),
    ("num_timesteps", 1.5, "'num_timesteps' must be an integer >= 0"),
    ("n_updates", "2", "'n_updates' must be an integer >= 0"),
    ("seed", "0", r"'seed' must be an integer in \[0, 4294967295\] or null"),
    ("seed", 2**40, r"'seed' must be an integer in \[0, 4294967295\] or null"),
    ("data_stats.rtg_scale", "1", "'data_stats.rtg_scale' must be a finite number"),
    ("state_mean", [0.0, 1e300, 0.0], "'state_mean' must be a list of 3 finite numbers"),
    ("observation_space", {"type": "Dict", "spaces": [[1, {"type": "Box"}]]},
     "'observation_space' is invalid"),
    ("rng", [], "'rng' must be a mapping"),
    ("rng.sampler", {"bit_generator": "MT19937"}, "'rng.sampler' is invalid: not a PCG64"),
    ("rng.sampler.state", {"state": "x", "inc": 1}, "'rng.sampler' is invalid: malformed PCG64"),
    ("rng.torch", "abc", "'rng.torch' must be a mapping of base64 RNG states"),
    ("rng.torch.cpu", "not base64!", "'rng.torch.cpu' is not a base64 torch RNG state"),
    ("rng.torch.cpu", base64.b64encode(b"short").decode(), "'rng.torch.cpu' has 5 bytes"),
    ("data_stats.max_episode_length", 0, "'data_stats.max_episode_length' must be an integer"),
    ("data_stats.extra", 1.0, "'data_stats.extra' must be one of"),
    ("acting", [], "'acting' must be a mapping with context_keep"),
    ("acting.context_keep", 2.5, "context_keep must be None or an integer between 1"),
]


def test_files_from_before_acting_options_left_the_config_still_load(good_file, tmp_path):
    # Older files kept context_keep among the hyper-parameters and had no "acting" entry.
    def old_layout(meta):
        meta["config"]["context_keep"] = meta.pop("acting")["context_keep"]
    old = HDTAgent.load(tampered(good_file, tmp_path, metadata=old_layout), device="cpu")
    new = HDTAgent.load(good_file, device="cpu")
    assert old.context_keep is None and old.config == new.config
    observation = np.zeros(3, np.float32)
    np.testing.assert_array_equal(old.predict(observation)[0], new.predict(observation)[0])


@pytest.mark.parametrize("key,value,expected", METADATA_CASES,
                         ids=[f"{k}={v!r:.20}" for k, v, _ in METADATA_CASES])
def test_bad_metadata(good_file, tmp_path, key, value, expected):
    path = tampered(good_file, tmp_path, metadata=set_key(key, value))
    message = load_error(path)
    assert re.search(expected, message), message


def test_metadata_that_is_not_json(good_file, tmp_path):
    path = tampered(good_file, tmp_path, replace={"metadata.json": b"{'format': 'hdt-agent'"})
    assert "metadata is not valid JSON" in load_error(path)


def with_weights(good_file, tmp_path, edit, member="model.safetensors"):
    from safetensors.torch import load, save

    tensors = load(members(good_file)[member])
    edit(tensors)
    return tampered(good_file, tmp_path, replace={member: save(tensors)})


WEIGHT_CASES = {
    "missing tensor": (lambda w: w.pop("low_level.head.bias"),
                       r"missing tensors low_level.head.bias"),
    "extra tensor": (lambda w: w.update({"low_level.extra": torch.zeros(2)}),
                     r"unexpected tensors low_level.extra"),
    "extra network": (lambda w: w.update({"critic.weight": torch.zeros(2)}),
                      r"unexpected tensors critic.weight"),
    "missing network": (lambda w: [w.pop(k) for k in list(w) if k.startswith("high_level.")],
                        r"missing tensors high_level\."),
    "wrong shape": (lambda w: w.update({"low_level.head.bias": torch.zeros(5)}),
                    r"low_level.head.bias has shape \(5,\), the model needs \(2,\)"),
    "wrong dtype": (lambda w: w.update({"low_level.head.bias": torch.zeros(2, dtype=torch.int64)}),
                    r"low_level.head.bias has dtype torch.int64, the model needs torch.float32"),
    "NaN": (lambda w: w["low_level.head.bias"].fill_(float("nan")),
            r"low_level.head.bias contains NaN or inf"),
}


@pytest.mark.parametrize("case", list(WEIGHT_CASES))
def test_bad_weights(good_file, tmp_path, case):
    edit, expected = WEIGHT_CASES[case]
    message = load_error(with_weights(good_file, tmp_path, edit))
    assert re.search(expected, message), message


OPTIMIZER_CASES = {
    "wrong shape": (lambda t: t.update({"low_level.0.exp_avg": torch.zeros(7, 7)}),
                    "the state of optimizer 'low_level' is malformed: low_level.0.exp_avg has "
                    "shape"),
    "no such parameter": (lambda t: t.update({"low_level.999.exp_avg": torch.zeros(1)}),
                          "tensor 'low_level.999.exp_avg' names no parameter"),
    "unknown optimizer": (lambda t: t.update({"critic.0.exp_avg": torch.zeros(1)}),
                          r"optimizer state for unknown optimizers \['critic'\]"),
    "integer state": (lambda t: t.update({"low_level.0.step": torch.tensor(2)}),
                      "low_level.0.step has dtype torch.int64, not a floating-point type"),
}


@pytest.mark.parametrize("case", list(OPTIMIZER_CASES))
def test_bad_optimizer_tensors(good_file, tmp_path, case):
    edit, expected = OPTIMIZER_CASES[case]
    message = load_error(with_weights(good_file, tmp_path, edit, "optimizer.safetensors"))
    assert re.search(expected, message), message


def groups_edit(edit):
    def apply(good_file, tmp_path):
        groups = json.loads(members(good_file)["optimizer.json"])
        edit(groups)
        return tampered(good_file, tmp_path, replace={"optimizer.json": json.dumps(groups)})
    return apply


GROUP_CASES = {
    "betas as text": (lambda g: g["low_level"][0].update(betas="xx"),
                      "parameter group 0: betas='xx' is not a valid value"),
    "weight decay as text": (lambda g: g["high_level"][0].update(weight_decay="0"),
                             "parameter group 0: weight_decay='0' is not a valid value"),
    "params changed": (lambda g: g["low_level"][0].update(params=[0, 1]),
                       "parameter group 0 does not list the model's parameters"),
    "two groups": (lambda g: g["low_level"].append(g["low_level"][0]),
                   "want 1 parameter groups, the file has 2"),
    "missing optimizer": (lambda g: g.pop("low_level"),
                          r"optimizer.json has no state for \['low_level'\]"),
    "not a list": (lambda g: g.update(low_level={"lr": 1}),
                   "optimizer.json must map each optimizer to its list"),
}


@pytest.mark.parametrize("case", list(GROUP_CASES))
def test_bad_optimizer_groups(good_file, tmp_path, case):
    edit, expected = GROUP_CASES[case]
    message = load_error(groups_edit(edit)(good_file, tmp_path))
    assert re.search(expected, message), message


def test_the_good_file_loads_and_missing_files_say_so(good_file, tmp_path):
    assert HDTAgent.load(good_file, device="cpu").num_timesteps == 2
    with pytest.raises(FileNotFoundError, match="no agent file at"):
        HDTAgent.load(tmp_path / "nothing.zip")
    with pytest.raises(TypeError, match=r"unexpected arguments \['custom_objects'\]"):
        HDTAgent.load(good_file, custom_objects={})


# ---------------------------------------------------------------- atomic saves


def test_a_failing_save_touches_nothing(good_file, tmp_path):
    path = tmp_path / "agent.zip"
    path.write_bytes(good_file.read_bytes())
    agent = HDTAgent.load(path, device="cpu")
    with pytest.raises(TypeError, match="not JSON serializable"):
        write_agent_file(path, {"bad": object()}, agent.networks, agent.optimizers)
    assert path.read_bytes() == good_file.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["agent.zip"]


def test_saved_files_get_the_usual_permissions(good_file, tmp_path):
    umask = os.umask(0o022)
    os.umask(umask)
    path = HDTAgent.load(good_file).save(tmp_path / "agent")
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
    assert sorted(p.name for p in tmp_path.iterdir()) == ["agent.zip"]


SAVER = textwrap.dedent("""
    import resource, signal, sys
    import torch
    from hdt_agent.save_format import write_agent_file
    torch.set_num_threads(1)
    mode, path = sys.argv[1], sys.argv[2]
    if mode == "kill":
        # About 120 MB of weights: deflating them takes long enough to be killed halfway.
        networks = {"big": torch.nn.Linear(5500, 5500)}
    else:
        networks = {"medium": torch.nn.Linear(1000, 1000)}
        # The kernel refuses writes past 1 MB: the save fails partway with an OSError.
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (2**20, 2**20))
    try:
        write_agent_file(path, {"algorithm": "HDTAgent"}, networks, {})
    except OSError as error:
        print("failed:", error, flush=True)
""")


def start_saver(mode, path):
    return subprocess.Popen([sys.executable, "-c", SAVER, mode, str(path)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_a_save_killed_halfway_keeps_the_old_file(good_file, tmp_path):
    path = tmp_path / "agent.zip"
    path.write_bytes(good_file.read_bytes())
    saver = start_saver("kill", path)
    deadline = time.monotonic() + 120
    # Wait until the new file is being written, then kill the process mid-write.
    while not any(p.name != "agent.zip" for p in tmp_path.iterdir()):
        assert saver.poll() is None, saver.communicate()
        assert path.read_bytes() == good_file.read_bytes()
        assert time.monotonic() < deadline
        time.sleep(0.005)
    time.sleep(0.05)
    saver.send_signal(signal.SIGKILL)
    saver.wait()
    assert saver.returncode == -signal.SIGKILL
    assert path.read_bytes() == good_file.read_bytes()
    assert HDTAgent.load(path, device="cpu").num_timesteps == 2
    # What the kill left behind is a hidden temporary file, never the target's name.
    leftovers = [p.name for p in tmp_path.iterdir() if p.name != "agent.zip"]
    assert all(name.startswith(".agent.zip.") and name.endswith(".partial")
               for name in leftovers), leftovers


def test_a_save_failing_partway_cleans_up(good_file, tmp_path):
    path = tmp_path / "agent.zip"
    path.write_bytes(good_file.read_bytes())
    out, err = start_saver("limit", path).communicate(timeout=120)
    assert "failed: [Errno 27] File too large" in out, (out, err)
    assert path.read_bytes() == good_file.read_bytes()
    assert HDTAgent.load(path, device="cpu").num_timesteps == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["agent.zip"]

