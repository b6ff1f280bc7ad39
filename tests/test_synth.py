import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from livehps.body import BodyModel
from livehps.config import from_dict
from livehps.lidar.sensor import load_sensor
from livehps.motion.procedural import locomotion, random_joint_motion
from livehps.scene.config import SynthConfig
from livehps.synth.compose import generate_sequence
from livehps.synth.run import SPLITS, assign_splits, clip_group, jobs_for, load_synth_config, merge, run
from livehps.synth.storage import FRAME_KEYS, SynthSplit, merge_split, part_path, write_part

TINY = {"name": "tiny", "seed": 3, "frames_per_sequence": 12, "sequences": {"train": 2, "val": 1, "test": 1},
        "procedural_clips": 6, "static": {"count": [1, 2]}, "dynamic": {"count": [1, 1]}, "occluder_prob": 0.5,
        "distance_m": [6.0, 12.0]}  # fmt: skip


@pytest.fixture(scope="module")
def body32() -> BodyModel:
    return BodyModel()


@pytest.fixture(scope="module")
def clips(body32):
    return [locomotion(0, body32, seconds=4), random_joint_motion(1, body32, seconds=4)]


def tiny_config(**changes) -> SynthConfig:
    return from_dict(SynthConfig, {**TINY, **changes})


def test_shipped_configs_load():
    for name in ("noisemotion", "clean", "freemotion-like"):
        config = load_synth_config(name)
        assert config.name == name and config.frames_per_sequence >= 32
    assert load_synth_config("clean").static.count == (0, 0)
    with pytest.raises(ValueError, match="unknown key"):
        from_dict(SynthConfig, {"sensr": "os1-128"})


def test_import_version_of_shipped_configs_and_old_manifests(tmp_path):
    """The shipped model's synth configs keep BVH import version 4 (their clips are its training
    motion); a config of one's own gets the latest; a manifest written before the key existed
    reads as 4, so a resumed or merged old run does not switch importers half-way."""
    import json
    from dataclasses import asdict

    from livehps.motion import everyday
    from livehps.motion.retarget import LATEST_IMPORT
    from livehps.synth.run import config_of

    assert load_synth_config("noisemotion").import_version == load_synth_config("clean").import_version == 4
    assert load_synth_config("noisemotion").everyday_version == load_synth_config("clean").everyday_version == 4
    assert SynthConfig().import_version == LATEST_IMPORT == 8
    assert SynthConfig().everyday_version == everyday.LATEST == 5
    old = asdict(load_synth_config("noisemotion"))
    del old["import_version"], old["everyday_version"]
    (tmp_path / "manifest.json").write_text(json.dumps({"config": old}))
    assert config_of(tmp_path).import_version == 4 and config_of(tmp_path).everyday_version == 4


def test_new_motion_configs_change_only_the_motion_and_the_scenes():
    """`noisemotion-motion5` / `clean-motion5` (part 24's training data) differ from the shipped
    configs in the motion they draw and the scenes' seed only: the clip split, the ood groups and
    every scene setting stay, so their val, test and ood clips are the shipped splits' and their
    training scenes are new ones."""
    from dataclasses import asdict

    motion = {"import_version", "everyday_version", "grounding", "layered_clips", "arm_variants"}
    for base in ("noisemotion", "clean"):
        shipped, new = asdict(load_synth_config(base)), asdict(load_synth_config(f"{base}-motion5"))
        changed = {key for key in shipped if shipped[key] != new[key]}
        assert changed == motion | {"name", "seed"}, base
        assert new["import_version"] == 8 and new["everyday_version"] == 5 and new["grounding"] == "contacts"
        assert new["layered_clips"] > 0 and new["arm_variants"] > 0
    seeds = {load_synth_config(name).seed for name in ("noisemotion", "clean", "noisemotion-motion5", "clean-motion5")}
    assert len(seeds) == 4


def test_sequence_is_deterministic_and_consistent(body32, clips):
    config = tiny_config()
    sensor = load_sensor(config.sensor)
    first = generate_sequence(config, sensor, body32, clips, (3, 0, 0))
    second = generate_sequence(config, sensor, body32, clips, (3, 0, 0))
    other = generate_sequence(config, sensor, body32, clips, (3, 0, 1))
    for key, value in first.items():
        assert np.array_equal(value, second[key]), key
    assert not np.array_equal(first["poses"], other["poses"])
    n = config.frames_per_sequence
    assert first["points"].shape == (n, 256, 3) and first["human_points"].shape == (n, 256, 3)
    assert first["raw_offsets"][-1] == len(first["raw_points"]) == first["n_points"].sum()
    valid = first["valid"]
    # centred: the sampled points' mean is 0 and Loc puts them back inside the raw crop
    assert np.abs(first["points"][valid].mean(1)).max() < 1e-4
    raw = first["raw_points"][first["raw_offsets"][0] : first["raw_offsets"][1]]
    if valid[0]:
        restored = first["points"][0] + first["loc"][0]
        assert np.abs(restored[:, None] - raw[None]).sum(-1).min(1).max() < 1e-4  # every sample is a raw point
    # the detector's crop contains the person's points near the GT pelvis
    assert (first["noise_ratio"] >= 0).all() and (first["noise_ratio"] <= 1).all()
    human = first["raw_labels"] == 1
    assert human.any()
    pelvis = np.repeat(first["joints"][:, 0], first["n_points"], axis=0)
    assert np.linalg.norm((first["raw_points"][human] - pelvis[human])[:, :2], axis=1).max() < 1.2


def test_split_by_clip_group(body32):
    names = [f"clip{i}" for i in range(10)] + [f"clip{i}_mirror" for i in range(10)]
    fake = [type("Clip", (), {"name": name})() for name in names]
    splits = assign_splits(fake, {"train": 0.7, "val": 0.15, "test": 0.15}, seed=0)
    groups = {split: {clip_group(c.name) for c in clips} for split, clips in splits.items()}
    assert groups["train"].isdisjoint(groups["val"]) and groups["train"].isdisjoint(groups["test"])
    assert groups["val"].isdisjoint(groups["test"])
    assert sum(len(c) for c in splits.values()) == 20 and all(groups[s] for s in ("train", "val", "test"))
    assert not groups["ood"]
    held_out = assign_splits(fake, {"train": 0.7, "val": 0.15, "test": 0.15}, seed=0, ood=("clip3", "clip7"))
    ood = {split: {clip_group(c.name) for c in clips} for split, clips in held_out.items()}
    assert ood["ood"] == {"clip3", "clip7"} and len(held_out["ood"]) == 4  # the mirrors come along
    assert all(ood["ood"].isdisjoint(ood[s]) for s in ("train", "val", "test"))


def test_layered_clips_train_from_training_parents_only(body32):
    """``layered_clips: N`` adds N clips to train whose parents are captured training clips; val
    and test stay as they were."""
    from dataclasses import replace as replaced

    from livehps.synth.run import config_splits

    plain = config_splits(tiny_config(), body32)
    layered = config_splits(tiny_config(layered_clips=3), body32)
    for split in ("val", "test", "ood"):
        assert [c.name for c in layered[split]] == [c.name for c in plain[split]]
    made = [c for c in layered["train"] if c.source == "layered"]
    assert len(made) == 3 and len(layered["train"]) == len(plain["train"]) + 3
    captured = {clip_group(c.name) for c in plain["train"] if c.source not in ("procedural", "blend")}
    assert all({clip_group(part) for part in c.name.split("+")} <= captured for c in made)
    assert replaced(tiny_config(layered_clips=3), layered_clips=0) == tiny_config()


def test_arm_variants_train_only_from_training_clips(body32):
    """``arm_variants: N`` adds N training clips with another carriage of the arms, each from a
    training clip; val, test and ood stay as they were."""
    from livehps.synth.run import config_splits

    plain = config_splits(tiny_config(), body32)
    varied = config_splits(tiny_config(arm_variants=4), body32)
    for split in ("val", "test", "ood"):
        assert [c.name for c in varied[split]] == [c.name for c in plain[split]]
    made = [c for c in varied["train"] if c.source == "arms"]
    assert len(made) == 4 and len(varied["train"]) == len(plain["train"]) + 4
    assert {clip_group(c.name) for c in made} <= {clip_group(c.name) for c in plain["train"]}


def test_shipped_configs_hold_crawl_and_roll_out_of_training():
    for name in ("noisemotion", "clean"):
        config = load_synth_config(name)
        assert {"deepmimic_crawl", "deepmimic_roll"} <= set(config.ood_clips) and config.sequences["ood"] > 0


def test_a_missing_motion_source_is_an_error_that_names_it(monkeypatch, body32):
    from livehps.motion import catalogue, deepmimic

    monkeypatch.setattr(deepmimic, "pybullet_available", lambda: False)
    with pytest.raises(RuntimeError, match="pybullet"):
        catalogue.library_clips(body32, 3, 0)


def test_window_reads_back_and_empty_frames_survive(tmp_path, body32, clips):
    config = tiny_config()
    sensor = load_sensor(config.sensor)
    parts = [generate_sequence(config, sensor, body32, clips, (3, 0, i)) for i in range(2)]
    far = tiny_config(distance_m=[300.0, 310.0], static={"count": [0, 0]}, dynamic={"count": [0, 0]}, occluder_prob=0.0)
    parts.append(generate_sequence(far, sensor, body32, clips, (3, 0, 2)))  # beyond max range: nothing returns
    for i, arrays in enumerate(parts):
        write_part(part_path(tmp_path, "train", i), arrays)
    split = SynthSplit(merge_split(tmp_path, "train", [0, 1, 2]))
    assert split.n_sequences == 3 and split.windows(4, 4)[:3] == [(0, 0), (0, 4), (0, 8)]
    window = split.window(1, 3, 6)
    for key in FRAME_KEYS:
        assert np.array_equal(window[key], parts[1][key][3:9]), key
    points, labels, _ = split.raw_frame(1, 5)
    low, high = parts[1]["raw_offsets"][5:7]
    assert np.array_equal(points, parts[1]["raw_points"][low:high])
    assert np.array_equal(labels, parts[1]["raw_labels"][low:high])
    empty = split.window(2, 0, config.frames_per_sequence)
    assert not empty["valid"].any() and (empty["n_points"] == 0).all() and not empty["points"].any()
    assert split.raw_frame(2, 0)[0].shape == (0, 3)
    with pytest.raises(IndexError, match="outside sequence"):
        split.window(0, 10, 6)


def read_all(out: Path) -> dict[str, dict[str, np.ndarray]]:
    import h5py

    result = {}
    for split in SPLITS:
        if not (out / f"{split}.h5").exists():
            continue
        with h5py.File(out / f"{split}.h5") as h5:
            result[split] = {key: h5[key][:] for key in h5}
    return result


def assert_same(a: dict, b: dict) -> None:
    for split in a:
        for key in a[split]:
            assert np.array_equal(a[split][key], b[split][key]), (split, key)


def test_shards_merge_to_the_single_run(tmp_path):
    config = tiny_config()
    run(config, tmp_path / "whole", progress=False)
    assert len(jobs_for(config, (0, 2))) + len(jobs_for(config, (1, 2))) == 4
    run(config, tmp_path / "sharded", shard=(0, 2), progress=False)
    run(config, tmp_path / "sharded", shard=(1, 2), progress=False)
    merge(tmp_path / "sharded", config)
    assert_same(read_all(tmp_path / "whole"), read_all(tmp_path / "sharded"))


def test_killed_and_resumed_run_equals_uninterrupted(tmp_path):
    config_path = tmp_path / "tiny.yaml"
    config_path.write_text(yaml.safe_dump({**TINY, "sequences": {"train": 4, "val": 1, "test": 1}}))
    command = [sys.executable, "-m", "livehps.cli", "synth", "--config", str(config_path)]
    out = tmp_path / "killed"
    process = subprocess.Popen([*command, "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not list((out / "parts").rglob("*.npz")):
        time.sleep(0.05)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    written = list((out / "parts").rglob("*.npz"))
    assert 1 <= len(written) < 6, "the run should have been killed part-way"
    assert not (out / "test.h5").exists()
    subprocess.run([*command, "--out", str(out)], check=True, capture_output=True)
    subprocess.run([*command, "--out", str(tmp_path / "whole")], check=True, capture_output=True)
    assert_same(read_all(out), read_all(tmp_path / "whole"))


def test_two_workers_equal_one_and_stats_render_commands(tmp_path):
    from PIL import Image
    from typer.testing import CliRunner

    from livehps.cli import app

    config = tiny_config()
    run(config, tmp_path / "one", progress=False)
    run(config, tmp_path / "two", workers=2, progress=False)
    assert_same(read_all(tmp_path / "one"), read_all(tmp_path / "two"))
    runner = CliRunner()
    result = runner.invoke(app, ["synth", "stats", str(tmp_path / "one"), "--plot", str(tmp_path / "stats.png")])
    assert result.exit_code == 0, result.output
    assert "train: 2 sequences, 24 frames" in result.output and "labels: ground" in result.output
    assert (tmp_path / "stats.png").stat().st_size > 10_000
    result = runner.invoke(app, ["synth", "render", str(tmp_path / "one"), "--to", str(tmp_path / "seq.gif")])
    assert result.exit_code == 0, result.output
    with Image.open(tmp_path / "seq.gif") as image:
        assert image.n_frames == TINY["frames_per_sequence"]
    bad = runner.invoke(app, ["synth", "--config", "nosuchconfig", "--out", str(tmp_path / "x")])
    assert bad.exit_code == 2 and "no such synth config" in bad.output


def test_synth_clips_folder_of_bvh_files_writes_a_split_from_them(tmp_path, monkeypatch):
    """``livehps synth --clips-test DIR``: a folder of BVH files (written as CMU's exporters do)
    becomes the test split, recorded by name and digest in the manifest; ``--clips`` files join
    the library and are split by clip group, never in two splits; ``--everyday N`` adds N generated
    clips to training."""
    from test_motion import write_cmu_bvh
    from typer.testing import CliRunner

    from livehps.cli import app
    from livehps.motion.bvh import import_bvh
    from livehps.motion.catalogue import file_digest

    monkeypatch.setenv("LIVEHPS_CACHE", str(tmp_path / "cache"))
    body = BodyModel()
    held, more = tmp_path / "held", tmp_path / "more"
    held.mkdir(), more.mkdir()
    for k in range(2):
        write_cmu_bvh(held / f"walk{k}.bvh", body, n_frames=40, frame_time="0.1")
    for k in range(3):
        write_cmu_bvh(more / f"mine{k}.bvh", body, n_frames=40, frame_time="0.1")
    config = tmp_path / "tiny.yaml"
    config.write_text(yaml.safe_dump({**TINY, "sequences": {"train": 1, "test": 1}}))
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["synth", "--config", str(config), "--out", str(out), "--clips-test", str(held),
                                      "--clips", str(more), "--everyday", "1"])  # fmt: skip
    assert result.exit_code == 0, result.output
    manifest = __import__("json").loads((out / "manifest.json").read_text())
    assert manifest["config"]["everyday_clips"] == 1 and "everyday_0" in manifest["clips"]["train"]
    assert manifest["clips"]["test"] == ["held_walk0", "held_walk0_mirror", "held_walk1", "held_walk1_mirror"]
    mine = {f"more_mine{k}" for k in range(3)}
    where = {split: mine & set(names) for split, names in manifest["clips"].items()}
    assert set().union(*where.values()) == mine and not where["test"]  # split by clip, none in the fixed test
    assert sum(len(names) for names in where.values()) == 3
    files = {entry["name"]: entry["sha256"] for entry in manifest["clip_files"]}
    assert files["held_walk1"] == file_digest(held / "walk1.bvh") and len(files) == 5
    # the test sequence's articulation is the BVH motion (10 Hz as written: frames taken, not blended)
    test = SynthSplit(out / "test.h5")
    poses = test.window(0, 0, TINY["frames_per_sequence"])["poses"][:, 1:22]
    source = import_bvh(held / "walk0.bvh", body).poses[:, 1:22]
    nearest = np.abs(poses[:, None] - source[None]).max(axis=(2, 3)).min(1)
    assert np.median(nearest) < 1e-3, nearest
    missing = CliRunner().invoke(app, ["synth", "--config", str(config), "--out", str(tmp_path / "x"),
                                       "--clips", str(tmp_path / "nowhere")])  # fmt: skip
    assert missing.exit_code == 2 and "nowhere" in missing.output and "Traceback" not in missing.output


def test_library_split_stays_when_user_clips_join_and_train_only_groups_train(tmp_path):
    def fake(names):
        return [type("Clip", (), {"name": name})() for name in names]

    library = [f"lib{i}" for i in range(20)]
    ratios = {"train": 0.7, "val": 0.15, "test": 0.15}
    alone = assign_splits(fake(library), ratios, seed=0)
    user = tmp_path / "u"
    user.mkdir()
    for side in "ab":
        for k in range(6):
            (user / f"p{side}_{k}.bvh").touch()  # only the names are read to split
    config = SynthConfig(clips=[str(user)], train_only_clips=["lib1*"], same_split=[r"u_p[ab]_(\d)"])
    pairs = [f"u_p{side}_{k}" for side in "ab" for k in range(6)]
    joined = assign_splits(fake(library + pairs), ratios, seed=0, config=config)
    for split in ("train", "val", "test"):  # the library's split is the one it had alone, train-only moved
        expected = {c.name for c in alone[split]}
        if split == "train":
            expected |= {n for n in library if n.startswith("lib1")}
        else:
            expected -= {n for n in library if n.startswith("lib1")}
        assert {c.name for c in joined[split]} & set(library) == expected
        assert any(c.name in pairs for c in joined[split])  # user clips are cut by the ratios too
    for k in range(6):  # the two partners of one trial share a split
        homes = {s for s, clips in joined.items() for c in clips if c.name in (f"u_pa_{k}", f"u_pb_{k}")}
        assert len(homes) == 1


# `livehps synth` with every package of the dev extra unimportable: the README's `make demo` set-up
README_ONLY = """
import sys
for name in [name for name in sys.modules if name.split(".")[0] in DEV]:
    del sys.modules[name]
for name in DEV:  # None in sys.modules: `import` fails, `importlib.util.find_spec` says absent
    sys.modules[name] = None
from livehps.cli import main
sys.argv = ["livehps", *sys.argv[1:]]
main()
""".replace("DEV", repr({"pytest", "_pytest", "ruff", "pygltflib", "hypothesis"}))


def test_readme_set_up_synthesises_the_same_clips_and_manifest_as_the_dev_environment(tmp_path):
    """`livehps synth --config noisemotion` without the dev extra (README set-up) writes the same
    manifest (clips per split, each clip's digest) and the same sequences as in the dev environment."""
    import json

    import h5py

    arguments = ["synth", "--config", "noisemotion", "--sequences", "train=1,val=1,test=1,ood=1"]
    for name, prefix in (
        ("dev", [sys.executable, "-m", "livehps.cli"]),
        ("readme", [sys.executable, "-c", README_ONLY]),
    ):
        result = subprocess.run([*prefix, *arguments, "--out", str(tmp_path / name)], capture_output=True, text=True)
        assert result.returncode == 0, result.stderr[-2000:]
    manifests = {name: json.loads((tmp_path / name / "manifest.json").read_text()) for name in ("dev", "readme")}
    assert manifests["dev"] == manifests["readme"]
    assert any(name.startswith("deepmimic_") for name in manifests["dev"]["clips"]["train"])  # pybullet's clips
    for split in ("train", "test"):
        with (
            h5py.File(tmp_path / "dev" / f"{split}.h5") as dev,
            h5py.File(tmp_path / "readme" / f"{split}.h5") as readme,
        ):
            for key in ("poses", "trans", "points"):
                assert np.array_equal(dev[key][:], readme[key][:]), (split, key)


def test_synth_sequences_generates_exactly_the_splits_it_names(tmp_path):
    """`--sequences val=1` writes val.h5 and no other split (issue 16: it used to generate the
    config's train, test and ood too); an unknown split name is an error that names it."""
    import json

    from typer.testing import CliRunner

    from livehps.cli import app

    out = tmp_path / "only_val"
    result = CliRunner().invoke(app, ["synth", "--config", "clean", "--sequences", "val=1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert sorted(path.name for path in out.glob("*.h5")) == ["val.h5"]
    assert sorted(path.name for path in (out / "parts").iterdir()) == ["val"]
    assert json.loads((out / "manifest.json").read_text())["config"]["sequences"] == {
        "train": 0, "val": 1, "test": 0, "ood": 0}  # fmt: skip
    for given, named in (("vla=1", "vla"), ("train=many", "train=many"), ("train", "SPLIT=COUNT")):
        arguments = ["synth", "--config", "clean", "--sequences", given, "--out", str(tmp_path / "x")]
        bad = CliRunner().invoke(app, arguments)
        assert bad.exit_code == 2 and named in bad.output and "Traceback" not in bad.output, given
