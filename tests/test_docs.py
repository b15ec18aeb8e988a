"""The documentation names code that exists: every ``module.name``, ``module.Class.member``
and ``Class.member`` that README.md and docs/architecture.md cite resolves in the package,
so that a rename or a removal cannot leave the map of the code behind."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import pytest

import artipose

ROOT = Path(__file__).resolve().parents[1]
MODULES = {m.name for m in pkgutil.iter_modules(artipose.__path__)}
# each page, and how many module citations it has at least (the pattern still finds them)
DOCS = {"README.md": 10, "docs/architecture.md": 50, "docs/stage1-trials.md": 0}
FILE_ENDINGS = {"json", "png", "csv", "toml", "mp4", "html", "md", "py", "npz", "txt", "gif"}
REFERENCE = re.compile(r"(?<![\w/.-])(?:artipose\.)?([a-z_]+)\.([A-Za-z_]\w*)(?:\.([A-Za-z_]\w*))?")

CLASS_MEMBER = re.compile(r"(?<![\w/.-])([A-Z][A-Za-z0-9]+)\.([A-Za-z_]\w*)")


def _classes() -> dict[str, type]:
    """The package's classes by name (the first module that defines a name wins)."""
    out: dict[str, type] = {}
    for m in sorted(MODULES - {"__main__"}):
        for name, obj in vars(importlib.import_module(f"artipose.{m}")).items():
            if inspect.isclass(obj) and obj.__module__.startswith("artipose."):
                out.setdefault(name, obj)
    return out


def references(text: str) -> list[tuple[str, str, str]]:
    """``(module, name, member)`` of every dotted name whose first part is a module of the
    package (file names such as ``hand.toml`` or ``lift.json`` left out)."""
    out = []
    for module, name, member in REFERENCE.findall(text):
        if module in MODULES and name not in FILE_ENDINGS:
            out.append((module, name, member))
    return sorted(set(out))


def _has(obj: object, name: str) -> bool:
    if name.endswith("_"):  # a prefix, as in ``kernels.fuse_*``
        return any(n.startswith(name) for n in dir(obj))
    if hasattr(obj, name):
        return True
    fields = getattr(obj, "__dataclass_fields__", {}) if dataclasses.is_dataclass(obj) else {}
    return name in fields or name in getattr(obj, "__annotations__", {})


def test_the_reference_pattern_finds_what_it_should():
    text = (
        "`polish.disagreement`, artipose.rough.TrackConfig.beam, `hand.toml`, "
        "`lift.json`, numpy.linalg.norm and ./rough.py"
    )
    assert references(text) == [("polish", "disagreement", ""), ("rough", "TrackConfig", "beam")]
    rough = importlib.import_module("artipose.rough")
    assert _has(rough.TrackConfig, "beam") and _has(rough, "smooth_")
    assert not _has(rough, "no_such_function") and not _has(rough.TrackConfig, "no_field")


@pytest.mark.parametrize("doc", DOCS)
def test_every_cited_name_exists(doc):
    refs = references((ROOT / doc).read_text(encoding="utf-8"))
    assert len(refs) >= DOCS[doc]
    missing = []
    for module, name, member in refs:
        mod = importlib.import_module(f"artipose.{module}")
        if not _has(mod, name):
            missing.append(f"{module}.{name}")
        elif member and not _has(getattr(mod, name), member):
            missing.append(f"{module}.{name}.{member}")
    assert not missing, f"{doc} cites names the package does not have: {missing}"


@pytest.mark.parametrize("doc", DOCS)
def test_every_cited_class_member_exists(doc):
    classes = _classes()
    text = (ROOT / doc).read_text(encoding="utf-8")
    refs = sorted({(c, m) for c, m in CLASS_MEMBER.findall(text) if c in classes})
    assert refs or not DOCS[doc]
    missing = [f"{c}.{m}" for c, m in refs if not _has(classes[c], m)]
    assert not missing, f"{doc} cites members the classes do not have: {missing}"


def test_the_readme_python_example_runs(monkeypatch):
    """The README's Python blocks run as written, from the repository root."""
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks
    monkeypatch.chdir(ROOT)
    scopes = []
    for code in blocks:
        scope: dict = {}
        exec(compile(code, "README.md", "exec"), scope)  # noqa: S102 - our own README
        scopes.append(scope)
    first, second = scopes
    assert first["pose"].shape == (25,) and first["index"].lengths.shape == (3, 2)
    track = second["chain_track"]
    assert second["lo"].shape == second["hi"].shape == (len(track.frames), len(track.names))
    assert (second["lo"] <= second["hi"]).all()
