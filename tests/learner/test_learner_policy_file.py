"""The actor policy file: round trip, the documented numpy-only loader, refusal of malformed files."""

from __future__ import annotations

import itertools
import json
import re
import struct
from pathlib import Path

import numpy as np
import pytest

from uav_duel_agents.policy_file import NumpyActor, PolicyFileError, load_policy, save_policy
from uav_duel_sim.core.features import EGO, FeatureSpec

DOC = Path(__file__).resolve().parents[2] / "docs" / "policy-file.md"


def _actor(seed: int, sizes: tuple[int, ...] = (14, 64, 64, 6)) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    out = {}
    for layer, (fin, fout) in enumerate(itertools.pairwise(sizes)):
        out[f"fc{layer}.weight"] = (rng.standard_normal((fout, fin)) / np.sqrt(fin)).astype(np.float32)
        out[f"fc{layer}.bias"] = (rng.standard_normal(fout) * 0.1).astype(np.float32)
    return out


def _reference_logits(t: dict[str, np.ndarray], obs: np.ndarray) -> np.ndarray:
    h = obs.astype(np.float64)
    n = len(t) // 2
    for layer in range(n):
        h = h @ t[f"fc{layer}.weight"].T.astype(np.float64) + t[f"fc{layer}.bias"]
        if layer < n - 1:
            h = np.maximum(h, 0)
    return h


def _save(path: Path) -> dict[str, dict[str, np.ndarray]]:
    actors = {"adv1": _actor(1), "adv2": _actor(2), "adv3": _actor(3, (14, 32, 6))}
    save_policy(path, actors, {"algorithm": "cm-maddpg", "provenance": {"seed": 7, "command": "test"}})
    return actors


def test_round_trip_and_forward(tmp_path: Path) -> None:
    actors = _save(tmp_path / "p.safetensors")
    pf = load_policy(tmp_path / "p.safetensors")
    assert list(pf.actors) == ["adv1", "adv2", "adv3"]
    assert pf.metadata["format"] == "uav-duel-policy" and pf.metadata["format_version"] == 2
    assert pf.metadata["features"] == {"name": "raw"}
    assert pf.metadata["provenance"] == {"seed": 7, "command": "test"}
    assert pf.metadata["architecture"]["adv3"] == {"type": "mlp-relu", "sizes": [14, 32, 6]}
    obs = np.random.default_rng(0).standard_normal((20, 14)).astype(np.float32)
    for name, t in actors.items():
        a = pf.actors[name]
        assert (a.obs_dim, a.n_actions) == (14, 6)
        np.testing.assert_allclose(a.logits(obs), _reference_logits(t, obs), rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(a.logits(obs[3]), _reference_logits(t, obs[3]), rtol=1e-4, atol=1e-5)
        assert a.greedy(obs[3]) == int(np.argmax(_reference_logits(t, obs[3])))
        assert isinstance(a.greedy(obs[3]), int)
        np.testing.assert_array_equal(a.greedy(obs), _reference_logits(t, obs).argmax(-1))
        for k, v in a.tensors().items():
            np.testing.assert_array_equal(v, t[k])


def test_sample_follows_softmax_over_tau() -> None:
    a = NumpyActor(_actor(4))
    obs = np.random.default_rng(1).standard_normal(14).astype(np.float32)
    rng = np.random.default_rng(2)
    tau = 2.0
    n = 20000
    counts = np.bincount([a.sample(obs, tau, rng) for _ in range(n)], minlength=6) / n
    lg = a.logits(obs) / tau
    p = np.exp(lg - lg.max())
    p /= p.sum()
    assert np.abs(counts - p).max() < 0.015
    batch = a.sample(np.tile(obs, (5, 1)), tau, rng)
    assert batch.shape == (5,)
    with pytest.raises(ValueError, match="tau"):
        a.sample(obs, 0.0, rng)


def _doc_snippet() -> dict:
    text = DOC.read_text()
    code = re.search(r"## Loading it with numpy alone.*?```python\n(.*?)```", text, re.S).group(1)
    ns: dict = {}
    exec(compile(code, str(DOC), "exec"), ns)  # our own documentation, not a file under test
    return ns


def test_documented_numpy_loader_reads_what_save_policy_writes(tmp_path: Path) -> None:
    actors = _save(tmp_path / "p.safetensors")
    ns = _doc_snippet()
    tensors, meta = ns["load_policy_numpy"](tmp_path / "p.safetensors")
    assert meta["actors"] == ["adv1", "adv2", "adv3"] and meta["algorithm"] == "cm-maddpg"
    obs = np.random.default_rng(3).standard_normal(14).astype(np.float32)
    pf = load_policy(tmp_path / "p.safetensors")
    for name, t in actors.items():
        for k, v in t.items():
            np.testing.assert_array_equal(tensors[f"{name}/{k}"], v)
        np.testing.assert_allclose(
            ns["logits"](tensors, name, obs), pf.actors[name].logits(obs), rtol=1e-5, atol=1e-6
        )


def _rewrite_header(path: Path, edit) -> None:
    raw = path.read_bytes()
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8 : 8 + n])
    edit(header)
    hb = json.dumps(header).encode()
    path.write_bytes(struct.pack("<Q", len(hb)) + hb + raw[8 + n :])


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda h: h["__metadata__"].update(format='"other"'), "format"),
        (lambda h: h["__metadata__"].update(format_version="3"), "format_version"),
        (lambda h: h["__metadata__"].update(format_version="true"), "format_version"),
        (lambda h: h["__metadata__"].pop("features"), "features"),
        (lambda h: h["__metadata__"].update(features='{"name": "polar"}'), "features"),
        (
            lambda h: h["__metadata__"].update(
                features='{"name": "ego-v1", "n_team": 3, "n_opp": 3, "t_cool": 5}'
            ),
            "features ego-v1 give 31",
        ),
        (lambda h: h["__metadata__"].update(actors='["adv1"]'), "belongs to no listed actor"),
        (lambda h: h["__metadata__"].update(actors="not json"), "JSON"),
        (lambda h: h.pop("__metadata__"), "__metadata__"),
        (lambda h: h["adv1/fc0.bias"].update(dtype="F64"), "float32"),
        (
            lambda h: h["__metadata__"].update(architecture='{"adv1": {"type": "mlp-relu", "sizes": [1]}}'),
            "architecture",
        ),
        (lambda h: h.__setitem__("adv1/fc7.weight", dict(h["adv1/fc0.bias"])), "fc"),
    ],
)
def test_malformed_headers_are_refused(tmp_path: Path, edit, match: str) -> None:
    p = tmp_path / "p.safetensors"
    _save(p)
    _rewrite_header(p, edit)
    with pytest.raises(PolicyFileError, match=match):
        load_policy(p)


def test_garbage_and_truncation_are_refused(tmp_path: Path) -> None:
    p = tmp_path / "p.safetensors"
    _save(p)
    raw = p.read_bytes()
    for bad, match in [(b"", "too short"), (b"\xff" * 16, "header length"), (raw[:-10], "safetensors"),
                       (raw[:8] + b"[1,2]" + raw[13:], "JSON")]:  # fmt: skip
        p.write_bytes(bad)
        with pytest.raises(PolicyFileError, match=match):
            load_policy(p)
    import pickle

    p.write_bytes(pickle.dumps({"adv1": 1}))
    with pytest.raises(PolicyFileError):
        load_policy(p)
    with pytest.raises(PolicyFileError, match="cannot read"):
        load_policy(tmp_path / "missing.safetensors")


def test_bad_actor_tensors_are_refused() -> None:
    good = _actor(5)
    cases = [
        ({**good, "fc1.weight": good["fc1.weight"][:, :10]}, "input size"),
        ({**good, "fc0.bias": good["fc0.bias"][:3]}, "fc0.bias"),
        ({k: v for k, v in good.items() if k != "fc2.bias"}, "names"),
        ({**good, "fc0.weight": np.full((64, 14), np.nan, np.float32)}, "non-finite"),
        ({**good, "fc0.weight": good["fc0.weight"].astype(np.int32)}, "dtype"),
        ({**good, "net.0.weight": good["fc0.weight"]}, "unexpected name"),
        ({}, "non-empty"),
    ]
    for tensors, match in cases:
        with pytest.raises(PolicyFileError, match=match):
            NumpyActor(tensors)
    with pytest.raises(PolicyFileError, match="actor name"):
        save_policy("/nonexistent/x.safetensors", {"bad name": good}, {})
    with pytest.raises(PolicyFileError, match="written by save_policy"):
        save_policy("/nonexistent/x.safetensors", {"adv1": good}, {"format": "x"})
    a = NumpyActor(good)
    with pytest.raises(ValueError, match="obs"):
        a.logits(np.zeros(13, np.float32))


SHIPPED_V1 = (
    Path(__file__).resolve().parents[2] / "ros2_ws/src/uav_duel_agents/policies/cm_maddpg_red.safetensors"
)


def test_a_version_1_file_still_loads_and_reads_the_raw_observation(tmp_path: Path) -> None:
    pf = load_policy(SHIPPED_V1)
    assert pf.metadata["format_version"] == 1 and "features" not in pf.metadata
    a = pf.actors["adv1"]
    assert a.features.name == "raw" and a.obs_dim == a.in_dim == 14
    # Written again, it is a version 2 file naming the raw features, with the same logits.
    save_policy(tmp_path / "v2.safetensors", {n: x.tensors() for n, x in pf.actors.items()}, {})
    v2 = load_policy(tmp_path / "v2.safetensors").actors["adv1"]
    obs = np.random.default_rng(5).standard_normal((7, 14)).astype(np.float32)
    np.testing.assert_array_equal(v2.logits(obs), a.logits(obs))


def test_a_version_2_file_carries_its_feature_function(tmp_path: Path) -> None:
    spec = FeatureSpec(EGO, 3, 3, t_cool=5)
    actors = {"adv1": _actor(8, (31, 16, 6)), "adv2": _actor(9, (31, 16, 6))}
    save_policy(tmp_path / "ego.safetensors", actors, {"algorithm": "mappo"}, spec)
    pf = load_policy(tmp_path / "ego.safetensors")
    assert pf.metadata["features"] == spec.to_dict()
    a = pf.actors["adv2"]
    assert (a.obs_dim, a.in_dim, a.features) == (14, 31, spec)
    obs = np.random.default_rng(6).standard_normal((9, 14)).astype(np.float32)
    cool = np.arange(9) % 6
    want = _reference_logits(actors["adv2"], spec.apply(obs, cool))
    np.testing.assert_allclose(a.logits(obs, cool), want, rtol=1e-4, atol=1e-5)
    np.testing.assert_array_equal(a.greedy(obs, cool), want.argmax(-1))
    assert a.greedy(obs[2], cool[2]) == int(want[2].argmax())
    with pytest.raises(ValueError, match="obs"):
        a.logits(np.zeros((2, 31), np.float32))  # features are computed here, not passed in
    with pytest.raises(PolicyFileError, match="features"):
        save_policy(tmp_path / "bad.safetensors", {"adv1": _actor(1)}, {}, spec)  # fc0 reads 14, not 31
    with pytest.raises(PolicyFileError, match="written by save_policy"):
        save_policy(tmp_path / "bad.safetensors", actors, {"features": {"name": "raw"}})
