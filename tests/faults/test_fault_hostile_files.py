"""Corrupt and hostile files are refused without running any code from them.

Proof by a marker: every hostile payload is a pickle whose `__reduce__` creates a file when unpickled (as
`torch.load` without weights_only, `pickle.load` or `np.load(allow_pickle=True)` would). After every reader
of the project has refused it - the policy file loader, the learner's checkpoints and version sidecar, the
bag readers, and the agent and learner processes started on such files - the marker must not exist.
(The existing tests refuse a pickle in a checkpoint and a policy file; here the point is the marker, the
torch.save format, lying headers, and the real processes.)
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import pickle
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from support.ros_procs import RosProcesses
from uav_duel_agents.policy_file import PolicyFileError, load_policy
from uav_duel_sim.bag.mcap_bag import BagError, iter_raw_messages
from uav_duel_sim.bag.recover import recover_bag


class Marker:
    """Unpickling this creates `path` (nothing else): the evidence that code from a file ran."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self) -> tuple:
        return (open, (self.path, "w"))


def hostile_payloads(tmp: Path, marker: Path) -> dict[str, bytes]:
    import torch

    torch_file = tmp / "model.pt"
    torch.save({"weights": Marker(marker)}, torch_file)  # the torch.save (zip + pickle) format
    lying = json.dumps(
        {
            "__metadata__": {"format": '"uav-duel-policy"'},
            "adv1/fc0.weight": {"dtype": "F32", "shape": [10**9, 14], "data_offsets": [0, 56 * 10**9]},
        }
    ).encode()
    return {
        "pickle": pickle.dumps(Marker(marker)),
        "torch.save": torch_file.read_bytes(),
        "header claims 8 EB": (2**63).to_bytes(8, "little") + b"{}",
        "tensor claims 56 GB": len(lying).to_bytes(8, "little") + lying + b"\0" * 64,
        "empty": b"",
    }


def test_policy_files_checkpoints_sidecars_and_bags_refuse_hostile_bytes(tmp_path: Path) -> None:
    from uav_duel_learner.checkpoint import MAX_STATE_BYTES, CheckpointError, load_checkpoint
    from uav_duel_learner.node_core import read_versions_file

    marker = tmp_path / "PWNED"
    payloads = hostile_payloads(tmp_path, marker)
    assert not marker.exists()
    for what, data in payloads.items():
        # a policy file
        p = tmp_path / "policy.safetensors"
        p.write_bytes(data)
        with pytest.raises(PolicyFileError):
            load_policy(p)
        # the tensors of a checkpoint, with a matching SHA-256 in its state.json (a deliberate forgery)
        ck = tmp_path / "ckpt"
        ck.mkdir(exist_ok=True)
        (ck / "tensors.safetensors").write_bytes(data)
        doc = {"format": "uav-duel-checkpoint", "format_version": 1, "state": {},
               "files": {"tensors.safetensors": hashlib.sha256(data).hexdigest()}}  # fmt: skip
        (ck / "state.json").write_text(json.dumps(doc))
        with pytest.raises(CheckpointError):
            load_checkpoint(ck)
        # a checkpoint's state.json, and the versions sidecar
        (ck / "state.json").write_bytes(data)
        with pytest.raises(CheckpointError):
            load_checkpoint(ck)
        (tmp_path / "versions.json").write_bytes(data)
        with pytest.raises(ValueError):
            read_versions_file(tmp_path)
        # a bag file (finished or not)
        bag = tmp_path / f"bag_{len(data)}"
        bag.mkdir(exist_ok=True)
        (bag / "bag_0.mcap").write_bytes(data)
        with pytest.raises(BagError):
            list(iter_raw_messages(bag))
        with contextlib.suppress(BagError):
            recover_bag(bag)  # may report the file as empty / unrecoverable, must not run it
        assert not marker.exists(), f"code ran from a {what} file"
    # A state.json claiming more than the limit is not even read.
    (ck / "state.json").write_bytes(b"")
    with open(ck / "state.json", "r+b") as f:
        f.truncate(MAX_STATE_BYTES + 1)  # sparse: costs no disk
    with pytest.raises(CheckpointError, match="larger"):
        load_checkpoint(ck)
    # The payloads themselves are live: unpickling one really creates the marker (else this proves nothing).
    pickle.loads(payloads["pickle"])
    assert marker.exists()


@pytest.mark.ros
def test_agent_and_learner_processes_refuse_hostile_files_and_run_nothing(
    ros: RosProcesses, tmp_path: Path
) -> None:
    marker = tmp_path / "PWNED"
    payloads = hostile_payloads(tmp_path, marker)
    procs = []
    for k, what in enumerate(("pickle", "torch.save")):
        policy = tmp_path / f"policy_{k}.safetensors"
        policy.write_bytes(payloads[what])
        procs.append(
            ros.run(
                "uav_duel_agents", "agent", "--ros-args", "-p", "uav:=adv1", "-p", "policy:=actor",
                "-p", f"policy_file:={policy}", name=f"agent_{k}",
            )
        )  # fmt: skip
        ck_dir = tmp_path / f"ckpts_{k}"
        ck = ck_dir / "ckpt-u0000000100"
        ck.mkdir(parents=True)
        (ck / "tensors.safetensors").write_bytes(payloads[what])
        doc = {"format": "uav-duel-checkpoint", "format_version": 1, "state": {"kind": "learner-node"},
               "files": {"tensors.safetensors": hashlib.sha256(payloads[what]).hexdigest()}}  # fmt: skip
        (ck / "state.json").write_text(json.dumps(doc))
        procs.append(
            ros.run(
                "uav_duel_learner",
                "learner",
                "--ros-args",
                "-p",
                f"checkpoint_dir:={ck_dir}",
                name=f"learner_{k}",
            )
        )
    for proc in procs:
        proc.popen.wait(120)
        out = proc.output()
        assert proc.popen.returncode == 2 and "cannot start" in out and "Traceback" not in out, (
            proc.name,
            out,
        )
    assert not marker.exists(), "a process ran code from a hostile file"
