"""Training speed on this CPU: small windows/s per stage of a schedule (``--schedule``, default
``default-scratch``: the paper's five stages, each at its batch size) and over it, the paper
model's step time at batch 8 (fine-tuning, every loss), with ``--models ...,livehps`` the LiveHPS
baseline's stages (``livehps-baseline``'s schedule, ``livehps-small``), FLOPs per window (PyTorch's counter,
``train/flops.py``), achieved GFLOP/s and utilisation of the measured fp32 GEMM peak, peak memory.
As the trainer runs: freed memory kept in the heap (``runtime.py``) and frozen modules' outputs
cached where a stage draws at least as many windows as the training set holds (``--windows``, the
shipped data's 2,324), the caching's time spread over the stage's steps (a cache that an earlier
stage built, and whose sources no stage since trained, taken free, as the trainer does). The fake frames hold as
many distinct points as the training windows do (``NETWORK_DISTINCT``), tiled to 256.

``--baseline-ref GIT_REF`` also runs this same bench on the code of ``GIT_REF`` (a git worktree on
``PYTHONPATH``), alternating the two twice, and prints each stage's speed ratio (ours / theirs):
this machine's speed swings between runs, a ratio measured side by side does not. Code from before
a feature runs without it (this script asks for what it finds). With ``--same-process PAIRS`` the
two run in this one process instead, one step of each in turn (``compare_in_process``: ``GIT_REF``'s
package imported beside this one as ``livehps_ref``), on fake batches of the same seed: the steadier
ratio. Each version reads its own copy of the schedule's file where it has one (``their_schedule``:
its batch sizes and vertex subset), so a ratio covers a schedule's change as well as the code's.
``--paths N``: this code's speed paths on and off (``compare_paths``; ``--switch pack,short,keys,covariance,skinning``
picks which, ``SPEED_PATHS``), alternated N times in one process.

    .venv/bin/python bench/train.py [--schedule default-scratch] [--baseline-ref HEAD~5 [--same-process 7]]
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import io
import json
import os
import re
import resource
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from types import ModuleType

import torch

from livehps.body import BodyModel
from livehps.models import build_model
from livehps.train.config import Stage
from livehps.train.flops import count_flops, peak_flops
from livehps.train.loop import model_config, set_trainable, step_losses, train_config
from livehps.train.losses import LossWeights

PAPER_BATCH = 8
BASELINE_SCHEDULE = "livehps-baseline"  # the LiveHPS baseline's stages (--models ...,livehps)

try:  # features the code under test may predate (--baseline-ref)
    from livehps.runtime import keep_freed_memory
except ImportError:
    keep_freed_memory = None
try:
    from livehps.train.loop import cacheable, collate, frozen_outputs
except ImportError:
    cacheable = None
try:  # a later stage takes an earlier stage's cache while its sources are unchanged
    from livehps.train.loop import cache_sources
except ImportError:
    cache_sources = None
try:  # the optimiser the trainer runs
    from livehps.train.loop import FUSED_ADAM
except ImportError:
    FUSED_ADAM = False


class FakeWindows:
    """The fake batch as a dataset (``frozen_outputs`` reads one)."""

    def __init__(self, batch: dict[str, torch.Tensor]):
        self.batch = batch

    def __len__(self) -> int:
        return len(self.batch["points"])

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        return {key: value[index] for key, value in self.batch.items() if key != "index"}


# Distinct points per frame of the training windows, deciles (5th, 15th, ..., 95th percentile),
# measured on val64 and clean/val (3:1, the training data's mix) behind the shipped segmenter, and
# of the GT-sampled human points that the guidance network reads: a frame with fewer points is
# tiled to 256, so the fake frames are tiled the same way (``PointNet.forward_distinct``).
NETWORK_DISTINCT = (25, 38, 46, 57, 67, 77, 94, 123, 165, 225)
HUMAN_DISTINCT = (20, 34, 43, 51, 65, 79, 112, 177, 256, 256)


def tiled_points(batch: int, length: int, deciles: tuple[int, ...], generator: torch.Generator) -> torch.Tensor:
    """(batch, length, 256, 3) random frames, each of a decile's count of distinct points, tiled."""
    points = 0.3 * torch.randn(batch, length, 256, 3, generator=generator)
    counts = torch.as_tensor(deciles)[torch.randint(len(deciles), (batch, length), generator=generator)]
    order = torch.arange(256) % counts[..., None]
    return torch.gather(points, 2, order[..., None].expand(-1, -1, -1, 3)).contiguous()


def fake_batch(body: BodyModel, batch: int, length: int = 32) -> dict[str, torch.Tensor]:
    generator = torch.Generator().manual_seed(0)
    poses = 0.2 * torch.randn(batch, length, 24, 3, generator=generator)
    joints = torch.randn(batch, length, 24, 3, generator=generator)
    return {
        "points": tiled_points(batch, length, NETWORK_DISTINCT, generator),
        "loc": torch.randn(batch, length, 3),
        "human_points": tiled_points(batch, length, HUMAN_DISTINCT, generator),
        "human_loc": torch.randn(batch, length, 3),
        "joints": joints,
        "translation": joints[:, :, 0],
        "poses": poses,
        "rot6d": torch.randn(batch, length, 24, 6),
        "betas": torch.randn(batch, 10),
        "smpl_trans": torch.randn(batch, length, 3),
        "has_human": torch.ones(batch, length, dtype=torch.bool),
    }


def prepared_step(model, batch, stage: Stage, vertex_stride: int = 1, windows: int = 0,
                  reused: frozenset[str] = frozenset()):  # fmt: skip
    """(one training step of ``stage`` as a function, the seconds of frozen-output caching it
    carries): the trainer's cache of frozen outputs where it would build one for ``windows``
    training windows, its time per window x ``windows`` / the stage's steps charged to each step,
    except for the kinds ``reused`` from an earlier stage."""
    parameters = set_trainable(model, stage.train)
    optimizer = torch.optim.AdamW(parameters, lr=1e-4, fused=FUSED_ADAM)
    batch_size = len(batch["points"])
    cache_seconds, options = 0.0, {}
    if caches(model, stage, batch_size, windows):
        kinds = cacheable(model, stage)
        frozen_outputs(model, FakeWindows(batch), kinds)  # warm-up, as the steps get
        cache = {}
        for kind in kinds:
            started = time.perf_counter()
            cache.update(frozen_outputs(model, FakeWindows(batch), {kind}))
            if kind not in reused:
                cache_seconds += (time.perf_counter() - started) / batch_size * windows / stage.steps
        batch = collate(FakeWindows(batch), list(range(batch_size)))
        options = {"cache": cache}

    def step(update: bool = True) -> None:
        loss = sum(step_losses(model, batch, stage, LossWeights(), vertex_stride, **options).values())
        optimizer.zero_grad()
        loss.backward()
        if update:
            optimizer.step()

    return step, cache_seconds


def stage_size(stage: Stage, batch_size: int) -> int:
    """The windows a step of ``stage`` draws: its own batch size (code without one: ``batch_size``)."""
    return getattr(stage, "batch_size", 0) or batch_size


def caches(model, stage: Stage, batch_size: int, windows: int) -> bool:
    """Whether the trainer caches frozen outputs for ``stage`` (it draws at least ``windows``;
    ``batch_size``: the train config's, a stage's own taken first)."""
    size = stage_size(stage, batch_size)
    return cacheable is not None and stage.steps * size >= windows and bool(cacheable(model, stage))


def still_cached(model, stages: list[Stage], batch_size: int, windows: int) -> dict[str, frozenset[str]]:
    """Per stage (by name), the cached kinds it takes from an earlier stage, as the trainer does:
    built by a stage before it and none of their ``cache_sources`` trained since (none for code
    without)."""
    valid, reused = set(), {}
    for stage in stages:
        kinds = cacheable(model, stage) if caches(model, stage, batch_size, windows) else set()
        reused[stage.name] = frozenset(kinds & valid if cache_sources is not None else ())
        valid = {kind for kind in valid | kinds if cache_sources is not None
                 and not set(stage.train) & set(cache_sources(model, kind))}  # fmt: skip
    return reused


def step_time(model, batch, stage: Stage, vertex_stride: int = 1, repeats: int = 3,
              windows: int = 0, reused: frozenset[str] = frozenset()) -> tuple[float, int]:  # fmt: skip
    """(median seconds of a training step, FLOPs of one step's forward and backward); with the
    trainer's cache of frozen outputs where it would build one (``prepared_step``)."""
    step, cache_seconds = prepared_step(model, batch, stage, vertex_stride, windows, reused)
    _, flops = count_flops(lambda: step(update=False))
    times = []
    for _ in range(repeats + 1):
        start = time.perf_counter()
        step()
        times.append(time.perf_counter() - start)
    return sorted(times[1:])[len(times[1:]) // 2] + cache_seconds, flops


def vertex_stride(name: str, schedule) -> int:
    """The vertex loss's subset as the trainer runs it: the schedule's (the paper's config, its own)."""
    return train_config("paper").vertex_stride if name == "paper" else schedule.vertex_stride


def measure(schedule: str, models: tuple[str, ...], windows: int) -> dict:
    """Per model and stage: seconds per step, windows/s, GFLOP per window, GFLOP/s, utilisation."""
    if keep_freed_memory is not None:
        keep_freed_memory()
    body = BodyModel()
    config = train_config(schedule)
    peak = peak_flops(torch.float32)
    figures: dict = {"peak_gflops": peak / 1e9, "threads": torch.get_num_threads()}
    stages = {stage.name: stage for stage in config.stages}
    for name in models:
        if name == "livehps":
            model = build_model("livehps", model_config("livehps-small", {}, "livehps"), body=body)
            baseline = train_config(BASELINE_SCHEDULE)
            stride, model_stages = baseline.vertex_stride, {stage.name: stage for stage in baseline.stages}
            batch_size = baseline.batch_size
        else:
            model = build_model("livehps++", model_config(name), body=body)
            stride = vertex_stride(name, config)
            model_stages = stages
            batch_size = PAPER_BATCH if name == "paper" else config.batch_size
        rows = figures[name] = {"parameters_m": sum(p.numel() for p in model.parameters()) / 1e6, "stages": {},
                                "batch": batch_size}  # fmt: skip
        total_windows = total_seconds = total_flops = 0.0
        reused = still_cached(model, list(model_stages.values()), batch_size, windows)
        batches = FakeBatches(body, batch_size, fixed=name == "paper")
        for label, stage in model_stages.items():
            if name == "paper" and label != "finetune":
                continue
            batch = batches(stage)
            size = len(batch["points"])
            seconds, flops = step_time(model, batch, stage, stride, 1 if name == "paper" else 5, windows,
                                       reused[label])  # fmt: skip
            total_windows, total_seconds, total_flops = (total_windows + stage.steps * size,
                                                         total_seconds + stage.steps * seconds,
                                                         total_flops + stage.steps * flops)  # fmt: skip
            rows["stages"][label] = {"seconds": seconds, "windows_per_s": size / seconds, "batch": size,
                                     "gflop_per_window": flops / size / 1e9, "gflops": flops / seconds / 1e9,
                                     "utilisation": flops / seconds / peak}  # fmt: skip
        rows["schedule_windows_per_s"] = total_windows / total_seconds
        rows["schedule_utilisation"] = total_flops / total_seconds / peak
    figures["max_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return figures


def report(figures: dict, schedule: str) -> None:
    print(f"fp32 GEMM peak (measured, {figures['threads']} threads): {figures['peak_gflops']:.0f} GFLOP/s")
    for name in ("small", "paper", "livehps"):
        if name not in figures:
            continue
        rows = figures[name]
        print(f"{name}: {rows['parameters_m']:.1f} M parameters (guidance included), "
              f"schedule {BASELINE_SCHEDULE if name == 'livehps' else schedule}")  # fmt: skip
        for label, row in rows["stages"].items():
            print(f"  train step, batch {row['batch']}, stage {label:9s}: {row['seconds']:6.2f} s -> "
                  f"{row['windows_per_s']:5.1f} w/s, {row['gflop_per_window']:6.2f} GFLOP/window, "
                  f"{row['gflops']:6.1f} GFLOP/s, utilisation {100 * row['utilisation']:4.1f} %")  # fmt: skip
        if name != "paper":
            print(f"  over the schedule's stages (window-weighted): {rows['schedule_windows_per_s']:5.1f} windows/s, "
                  f"utilisation {100 * rows['schedule_utilisation']:4.1f} %")  # fmt: skip
    print(f"peak memory (max RSS): {figures['max_rss_mb']:.0f} MB")


def run_elsewhere(src: Path | None, schedule: str, models: str, windows: int) -> dict:
    """This bench in a fresh process, on the package under ``src`` (None: this checkout's)."""
    with tempfile.NamedTemporaryFile(suffix=".json") as out:
        env = dict(os.environ)
        if src is not None:
            env["PYTHONPATH"] = str(src)
        subprocess.run([sys.executable, __file__, "--schedule", schedule, "--models", models, "--json", out.name,
                        "--windows", str(windows)], check=True, env=env, stdout=subprocess.DEVNULL)  # fmt: skip
        return json.loads(Path(out.name).read_text())


def compare(ref: str, schedule: str, models: str, windows: int) -> None:
    """Ours and ``ref``'s bench alternated twice (A B A B); the faster of each pair's runs per stage."""
    from livehps.config import CONFIG_ROOT, named_yaml

    root = Path(__file__).resolve().parents[1]
    path = named_yaml(CONFIG_ROOT / "train", schedule, "train config").resolve()
    with tempfile.TemporaryDirectory() as folder:
        tree = Path(folder) / "ref"
        subprocess.run(["git", "-C", str(root), "worktree", "add", "--detach", str(tree), ref], check=True,
                       capture_output=True)  # fmt: skip
        theirs = their_schedule(path, tree / "src" / "livehps")  # each version its own schedule file
        try:
            runs = {"ours": [], "ref": []}
            for _ in range(2):
                runs["ours"].append(run_elsewhere(None, str(path), models, windows))
                runs["ref"].append(run_elsewhere(tree / "src", str(theirs), models, windows))
        finally:
            subprocess.run(["git", "-C", str(root), "worktree", "remove", "--force", str(tree)], capture_output=True)
    print(f"\nside by side with {ref} (best of 2 alternated runs each; ratio = ours / {ref}):")
    for name in models.split(","):
        for label in runs["ours"][0][name]["stages"]:
            ours = max(r[name]["stages"][label]["windows_per_s"] for r in runs["ours"])
            theirs = max(r[name]["stages"].get(label, {}).get("windows_per_s", float("nan")) for r in runs["ref"])
            print(f"  {name} {label:9s}: {ours:6.1f} vs {theirs:6.1f} windows/s, ratio {ours / theirs:5.2f}")
        ours = max(r[name]["schedule_windows_per_s"] for r in runs["ours"])
        theirs = max(r[name]["schedule_windows_per_s"] for r in runs["ref"])
        print(f"  {name} schedule : {ours:6.1f} vs {theirs:6.1f} windows/s, ratio {ours / theirs:5.2f}")


# The speed paths that ``--paths`` turns off, by name: (module, attribute, its value when off).
# Off is the computation of the code before each (the same numbers up to rounding).
SPEED_PATHS = {
    "pack": ("livehps.models.layers", "PACK_DISTINCT", False),  # each frame's distinct points once
    "short": ("livehps.models.layers", "SHORT_KEYS", -1),  # short attention as two matmuls
    "keys": ("livehps.models.livehps_pp", "VelocityPredictor.distinct_keys", False),  # NVP over distinct keys
    "covariance": ("livehps.models.layers", "POOLED_FROM_COVARIANCE", False),  # pooled layer from the rows' covariance
    "skinning": ("livehps.body.model", "SHARED_SHAPE_SKINNING", False),  # a window's frames skinned by one GEMM
}


def _path_owner(name: str) -> tuple[object, str]:
    """The object that holds speed path ``name``'s switch, and the switch's attribute name."""
    module_name, attribute, _ = SPEED_PATHS[name]
    owner: object = importlib.import_module(module_name)
    *parents, leaf = attribute.split(".")
    for parent in parents:
        owner = getattr(owner, parent)
    return owner, leaf


def set_paths(values: dict[str, object]) -> None:
    for name, value in values.items():
        setattr(*_path_owner(name), value)


def current_paths(names: tuple[str, ...]) -> dict[str, object]:
    return {name: getattr(*_path_owner(name)) for name in names}


def alternated(stages: list[Stage], variants: dict[str, Callable[[Stage], tuple[Callable[[], None], float, int]]],
               pairs: int) -> dict[str, list[float]]:  # fmt: skip
    """Seconds per window of each variant at each stage: ``variants[label](stage)`` prepares a step
    (the caching seconds it carries, ``prepared_step``, and its windows); one step of each in turn,
    ``pairs`` times, in this one process, so the machine's swings hit every variant alike; medians."""
    seconds: dict[str, list[float]] = {label: [] for label in variants}
    for stage in stages:
        steps = {label: prepare(stage) for label, prepare in variants.items()}
        times: dict[str, list[float]] = {label: [] for label in steps}
        for step, _, _ in steps.values():
            step()  # warm-up
        for _ in range(pairs):
            for label, (step, _, _) in steps.items():
                started = time.perf_counter()
                step()
                times[label].append(time.perf_counter() - started)
        for label, (_, cache_seconds, size) in steps.items():
            seconds[label].append((statistics.median(times[label]) + cache_seconds) / size)
    return seconds


def print_ratios(stages: list[Stage], seconds: dict[str, list[float]], sizes: list[int], ours: str,
                 theirs: str) -> None:  # fmt: skip
    """Each stage's and the schedule's windows/s of ``ours`` and ``theirs`` (seconds per window,
    ``alternated``) and their ratio; the schedule weighs a stage by its windows (steps x ``sizes``)."""
    for stage, mine, other in zip(stages, seconds[ours], seconds[theirs], strict=True):
        print(f"  {stage.name:9s}: {1 / mine:6.1f} vs {1 / other:6.1f} windows/s, ratio {other / mine:5.2f}")
    windows = [stage.steps * size for stage, size in zip(stages, sizes, strict=True)]
    mine, other = (sum(w * t for w, t in zip(windows, seconds[k], strict=True)) for k in (ours, theirs))
    print(f"  schedule : {sum(windows) / mine:6.1f} vs {sum(windows) / other:6.1f} windows/s, "
          f"ratio {other / mine:5.2f}")  # fmt: skip


class FakeBatches:
    """One fake batch per batch size (``fake_batch``), built on first use."""

    def __init__(self, body, default: int, fixed: bool = False):
        self.body, self.default, self.fixed, self.made = body, default, fixed, {}

    def __call__(self, stage: Stage) -> dict[str, torch.Tensor]:
        size = self.default if self.fixed else stage_size(stage, self.default)
        if size not in self.made:
            self.made[size] = fake_batch(self.body, size)
        return self.made[size]


def sized(prepare: Callable, batches: FakeBatches, stage: Stage) -> tuple[Callable[[], None], float, int]:
    """``prepare(stage, batch)`` on ``stage``'s fake batch, with the batch's windows."""
    batch = batches(stage)
    step, cache_seconds = prepare(stage, batch)
    return step, cache_seconds, len(batch["points"])


def prepare_on_path(values: dict[str, object], model, stride: int, windows: int, stage: Stage,
                    batch) -> tuple[Callable[[], None], float]:  # fmt: skip
    """``prepared_step`` with the speed paths set to ``values`` (its cache built on them), and a
    step that sets them before it runs."""
    set_paths(values)
    step, cache_seconds = prepared_step(model, batch, stage, stride, windows)
    return partial(run_on_path, values, step), cache_seconds


def run_on_path(values: dict[str, object], step: Callable[[], None]) -> None:
    set_paths(values)
    step()


def prepare_in_schedule(prepared: Callable, model, stride: int, windows: int, reused: dict[str, frozenset[str]],
                        stage: Stage, batch) -> tuple[Callable[[], None], float]:  # fmt: skip
    """``prepared`` (a ``prepared_step``) with the kinds ``stage`` takes from an earlier stage's cache
    (``reused``: None for code without)."""
    options = {} if reused is None else {"reused": reused[stage.name]}
    return prepared(model, batch, stage, vertex_stride=stride, windows=windows, **options)


def by_name(prepare: Callable, stages: list, stage: Stage) -> tuple[Callable[[], None], float, int]:
    """``prepare`` on the stage of ``stages`` (another version's ``Stage`` objects) named as ``stage``."""
    return prepare({other.name: other for other in stages}[stage.name])


def compare_paths(schedule: str, models: tuple[str, ...], windows: int, pairs: int,
                  names: tuple[str, ...] = tuple(SPEED_PATHS)) -> None:  # fmt: skip
    """Each stage's step with the speed paths ``names`` (``SPEED_PATHS``) on and off (``alternated``)
    on the same model and batch: medians and their ratio."""
    settings = {"on": current_paths(names), "off": {name: SPEED_PATHS[name][2] for name in names}}
    body = BodyModel()
    config = train_config(schedule)
    for name in models:
        model = build_model("livehps++", model_config(name), body=body)
        paper = name == "paper"
        batches = FakeBatches(body, PAPER_BATCH if paper else config.batch_size, fixed=paper)
        variants = {label: partial(sized, partial(prepare_on_path, values, model, vertex_stride(name, config), windows),
                                   batches) for label, values in settings.items()}  # fmt: skip
        stages = [stage for stage in config.stages if not paper or stage.name == "finetune"]
        print(f"\n{name}: paths {','.join(names)} on vs off, one step each in turn x {pairs} (medians):")
        seconds = alternated(stages, variants, pairs)
        set_paths(settings["on"])
        print_ratios(stages, seconds, [len(batches(stage)["points"]) for stage in stages], "on", "off")


def reference_bench(ref: str, folder: Path) -> ModuleType:
    """``ref``'s ``bench/train.py`` on ``ref``'s package, importable in this process beside this
    checkout's: ``git archive`` into ``folder``, the package renamed ``livehps_ref`` and the imports
    of it rewritten."""
    root = Path(__file__).resolve().parents[1]
    archive = subprocess.run(["git", "-C", str(root), "archive", ref, "src/livehps", "bench/train.py"],
                             check=True, capture_output=True).stdout  # fmt: skip
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(folder, filter="data")
    (folder / "src" / "livehps").rename(folder / "livehps_ref")
    for path in [*(folder / "livehps_ref").rglob("*.py"), folder / "bench" / "train.py"]:
        text = re.sub(r"^(\s*)import livehps$", r"\1import livehps_ref as livehps", path.read_text(), flags=re.M)
        text = re.sub(r"\bfrom livehps\b", "from livehps_ref", text).replace('"livehps.', '"livehps_ref.')
        path.write_text(text)
    sys.path.insert(0, str(folder))
    spec = importlib.util.spec_from_file_location("train_ref", folder / "bench" / "train.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["train_ref"] = module
    spec.loader.exec_module(module)
    for needed in ("prepared_step", "model_config", "train_config", "build_model", "BodyModel"):
        if not hasattr(module, needed):
            raise SystemExit(f"{ref}: its bench/train.py has no {needed}; use --baseline-ref without --same-process")
    return module


def their_schedule(path: Path, package: Path) -> Path:
    """Train config ``path`` (ours) as another version's package under ``package`` has it (its own
    batch sizes and vertex subset; the same stages by name); ``path`` itself where it is not one of
    the packaged configs or that version has none."""
    from livehps.config import CONFIG_ROOT

    root = CONFIG_ROOT.resolve().parent
    if not path.is_relative_to(root):
        return path
    theirs = package / path.relative_to(root)
    return theirs if theirs.exists() else path


def compare_in_process(ref: str, schedule: str, models: tuple[str, ...], windows: int, pairs: int,
                       only: tuple[str, ...] = ()) -> None:  # fmt: skip
    """Each stage's step on this code and on ``ref``'s (``reference_bench``), alternated in this one
    process (``alternated``), each on its own model of the same seed and its own version of the
    schedule (``their_schedule``), on fake batches of the same seed (``only``: those stages)."""
    from livehps.config import CONFIG_ROOT, named_yaml

    path = named_yaml(CONFIG_ROOT / "train", schedule, "train config").resolve()
    config = train_config(str(path))
    with tempfile.TemporaryDirectory() as folder:
        theirs = reference_bench(ref, Path(folder))
        their_config = theirs.train_config(str(their_schedule(path, Path(folder) / "livehps_ref")))
        for name in models:
            body, their_body = BodyModel(), theirs.BodyModel()
            paper = name == "paper"
            batches = FakeBatches(body, PAPER_BATCH if paper else config.batch_size, fixed=paper)
            their_batches = FakeBatches(body, PAPER_BATCH if paper else their_config.batch_size, fixed=paper)
            torch.manual_seed(0)
            model = build_model("livehps++", model_config(name), body=body)
            torch.manual_seed(0)
            their_model = theirs.build_model("livehps++", theirs.model_config(name), body=their_body)
            reused = still_cached(model, config.stages, config.batch_size, windows)
            their_reused = None
            if hasattr(theirs, "still_cached"):  # code that reuses caches across stages: as its trainer does
                their_reused = theirs.still_cached(their_model, their_config.stages, their_config.batch_size, windows)
            ours_prepare = partial(prepare_in_schedule, prepared_step, model, vertex_stride(name, config), windows,
                                   reused)  # fmt: skip
            theirs_prepare = partial(prepare_in_schedule, theirs.prepared_step, their_model,
                                     vertex_stride(name, their_config), windows, their_reused)  # fmt: skip
            variants = {
                "ours": partial(sized, ours_prepare, batches),
                "ref": partial(by_name, partial(sized, theirs_prepare, their_batches), their_config.stages),
            }
            stages = [stage for stage in config.stages if not paper or stage.name == "finetune"]
            stages = [stage for stage in stages if not only or stage.name in only]
            print(f"\n{name}: this code vs {ref}, in one process, one step each in turn x {pairs} (medians):")
            sizes = [len(batches(stage)["points"]) for stage in stages]
            print_ratios(stages, alternated(stages, variants, pairs), sizes, "ours", "ref")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--schedule", default="default-scratch", help="train config whose stages are timed")
    parser.add_argument("--models", default="small,paper")
    parser.add_argument("--baseline-ref", default="", help="git ref to compare with, side by side")
    parser.add_argument("--json", default="", help="write the figures here (used by --baseline-ref)")
    parser.add_argument("--windows", type=int, default=2324, help="training windows (decides and costs the caching)")
    parser.add_argument("--paths", type=int, default=0, help="alternate the speed paths on/off this many times")
    parser.add_argument("--switch", default=",".join(SPEED_PATHS), help="which speed paths --paths turns off")
    parser.add_argument("--stages", default="", help="with --same-process: only these stages (comma-separated)")
    parser.add_argument("--same-process", type=int, default=0, metavar="PAIRS",
                        help="--baseline-ref in this one process, alternated this many times")  # fmt: skip
    args = parser.parse_args()
    if args.baseline_ref and args.same_process:
        keep_freed_memory()
        compare_in_process(args.baseline_ref, args.schedule, tuple(args.models.split(",")), args.windows,
                           args.same_process, tuple(filter(None, args.stages.split(","))))  # fmt: skip
        return
    if args.paths:
        keep_freed_memory()
        compare_paths(args.schedule, tuple(args.models.split(",")), args.windows, args.paths,
                      tuple(args.switch.split(",")))  # fmt: skip
        return
    figures = measure(args.schedule, tuple(args.models.split(",")), args.windows)
    if args.json:
        Path(args.json).write_text(json.dumps(figures))
        return
    report(figures, args.schedule)
    if args.baseline_ref:
        compare(args.baseline_ref, args.schedule, args.models, args.windows)


if __name__ == "__main__":
    main()
