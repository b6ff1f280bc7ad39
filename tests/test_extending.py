"""docs/extending.md runs: every Python block, in order, in one namespace, in an empty folder."""

import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "extending.md"


def test_extending_examples_run(tmp_path, monkeypatch):
    from livehps.capture.export import EXPORTERS
    from livehps.capture.io import READERS
    from livehps.models import registry

    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(blocks) == 6
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("LIVEHPS_CACHE", str(tmp_path / "cache"))
    # the examples register a model, an exporter and a reader: undone afterwards
    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    monkeypatch.setattr(registry, "_CONFIGS", dict(registry._CONFIGS))
    monkeypatch.setitem(EXPORTERS, "npz", EXPORTERS["npz"])
    monkeypatch.setitem(READERS, ".npy", READERS[".npy"])
    namespace: dict = {"__name__": "extending"}
    try:
        for number, block in enumerate(blocks, 1):
            exec(compile(block, f"{DOC.name} block {number}", "exec"), namespace)
    finally:
        EXPORTERS.pop("csv", None)
        READERS.pop(".xyz", None)
    assert (tmp_path / "out" / "wave.csv").exists() and (tmp_path / "predictions" / "README.md").exists()
