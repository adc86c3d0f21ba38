"""Fuzzers of what users bring: random model descriptions, random output
paths and random signal timing. The invariant: a run or an exit-2 message, nothing written on
exit 2, no traceback, no hang, nothing left in the temporary directory."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from esn_fmu import RunConfig, read_log, read_manifest, run
from esn_fmu.errors import ConfigError, FmuConfigError, OutputError
from esn_fmu.fmu import open_fmu
from plant_models.fmus import build_fmu

MUTATIONS = ("duplicate", "utf16", "utf8-bom", "doctype", "entity", "many", "garbage", "truncate")


def _mutate(md: str, how: str, n: int) -> bytes:
    if how == "duplicate":
        return md.replace('name="k_in"', 'name="k_out"', 1).encode()
    if how == "utf16":
        return md.replace('encoding="UTF-8"', 'encoding="UTF-16"').encode("utf-16")
    if how == "utf8-bom":
        return b"\xef\xbb\xbf" + md.encode()
    if how == "doctype":
        head, body = md.split("?>", 1)
        return (head + "?>\n<!DOCTYPE fmiModelDescription>" + body).encode()
    if how == "entity":
        head, body = md.split("?>", 1)
        return (
            head
            + '?>\n<!DOCTYPE x [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;">]>'
            + body.replace('description="', 'description="&b;', 1)
        ).encode()
    if how == "many":  # a huge count of extra variables, each with a name of its own
        start = md.index("<ScalarVariable")
        extra = "".join(
            f'<ScalarVariable name="extra{i}" valueReference="{100000 + i}" causality="local">'
            "<Real/></ScalarVariable>"
            for i in range(n)
        )
        return (md[:start] + extra + md[start:]).encode()
    if how == "garbage":
        return md[: n % len(md)].encode() + b"<<<&&&"
    return md[: n % len(md)].encode()  # truncated


@pytest.fixture(scope="module")
def model_description() -> tuple[dict[str, bytes], str]:
    with zipfile.ZipFile(build_fmu("tank", 2)) as z:
        items = {name: z.read(name) for name in z.namelist()}
    return items, items["modelDescription.xml"].decode()


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(how=st.sampled_from(MUTATIONS), n=st.integers(1, 20000))
def test_a_random_model_description_opens_or_is_refused_with_an_fmu_config_error(
    model_description, how, n
):
    items, md = model_description
    folder = Path(tempfile.mkdtemp())
    fmu = folder / "mutated.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        for name, data in items.items():
            z.writestr(name, _mutate(md, how, n) if name == "modelDescription.xml" else data)
    before = set(Path(tempfile.gettempdir()).iterdir())
    try:
        archive = open_fmu(fmu)
    except FmuConfigError as exc:
        assert str(exc).startswith("FMU mutated.fmu")
        assert how not in ("utf8-bom", "many")  # these are valid model descriptions
    else:
        archive.close()
        assert how in ("utf16", "utf8-bom", "many")  # the refused kinds never open
    assert set(Path(tempfile.gettempdir()).iterdir()) - before == set()  # no extraction left behind


SEGMENTS = st.sampled_from(
    [*"plain link-to-dir dangling loop file long-255 long-256 dotdot".split()]
)


def _usable(folder: Path, name: str) -> bool:
    """Whether ``folder`` is a directory where ``name`` can still be made (a too-long name is
    neither)."""
    try:
        return folder.is_dir() and not os.path.lexists(folder / name)
    except OSError:
        return False


def _make_out(root: Path, kinds: list[str]) -> Path:
    """An output path built segment by segment from ``kinds`` under ``root`` (links, loops,
    files, long names)."""
    path = root
    for i, kind in enumerate(kinds):
        name = f"s{i}"
        if kind == "plain":
            path = path / name
        elif kind == "link-to-dir":
            target = root / f"target{i}"
            target.mkdir(exist_ok=True)
            if _usable(path, name):
                (path / name).symlink_to(target)
            path = path / name
        elif kind == "dangling":
            if _usable(path, name):
                (path / name).symlink_to(root / f"nowhere{i}")
            path = path / name
        elif kind == "loop":
            if _usable(path, name):
                (path / name).symlink_to(path / f"{name}b")
                (path / f"{name}b").symlink_to(path / name)
            path = path / name
        elif kind == "file":
            if _usable(path, name):
                (path / name).write_text("not a directory")
            path = path / name
        elif kind == "long-255":
            path = path / ("L" * 255)
        elif kind == "long-256":
            path = path / ("L" * 256)
        else:
            path = path / ".."
    return path


@settings(max_examples=40, deadline=None)
@given(kinds=st.lists(SEGMENTS, min_size=1, max_size=3))
def test_a_random_output_path_runs_or_is_refused_with_a_clean_error_and_leaves_nothing(kinds):
    root = Path(tempfile.mkdtemp())
    out = _make_out(root, kinds)
    before = sorted(p.relative_to(root) for p in root.rglob("*")) if "loop" not in kinds else None
    try:
        summary = run(RunConfig(method="fb", steps=12), range(2), out)
    except (OutputError, ConfigError) as exc:
        assert str(exc)
        if before is not None:  # nothing was written
            assert sorted(p.relative_to(root) for p in root.rglob("*")) == before
    else:
        assert read_manifest(summary.out)["status"] == "complete"
        assert len(read_log(summary.out)) == 24
    if "loop" not in kinds:
        assert not [
            p for p in root.rglob("*") if p.name.endswith(".tmp") or p.name.endswith(".lock")
        ]


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="signals")
@settings(
    max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    delay=st.floats(0.0, 3.0),
    sig=st.sampled_from([signal.SIGINT, signal.SIGTERM]),
    command=st.sampled_from(["run", "run-processes", "reproduce"]),
)
def test_a_signal_at_a_random_moment_ends_cleanly(tmp_path_factory, delay, sig, command):
    tmp = tmp_path_factory.mktemp("signal")
    (tmp / "tmp").mkdir()
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "TMPDIR": str(tmp / "tmp")}
    args = {
        "run": [*"run --seeds 200 --chunk-size 50 --steps 3000 --out r".split()],
        "run-processes": [
            *(
                "run --seeds 200 --chunk-size 50 --steps 3000 --executor processes --workers 2 "
                "--out r"
            ).split(),
        ],
        "reproduce": [*"reproduce --seeds 20 --only step --out r".split()],
    }[command]
    process = subprocess.Popen(
        [sys.executable, "-m", "esn_fmu", *args, "--quiet"],
        cwd=tmp,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # the random moment is counted from the start of the work: a signal during Python's own
    # start-up, before
    # esn-fmu has run a line, is Python's KeyboardInterrupt (and nothing has been written then)
    deadline = time.monotonic() + 120
    while not (tmp / "r").exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(delay)
    process.send_signal(sig)
    try:
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode in (0, 1, 143, -sig), err
    assert "Traceback" not in err
    assert not list(tmp.rglob("*.tmp"))
    assert list((tmp / "tmp").iterdir()) == []
    runs = [tmp / "r"] if command != "reproduce" else list((tmp / "r" / "runs").glob("*"))
    for path in runs:
        if (path / "run.json").is_file():
            manifest = read_manifest(path)
            assert manifest["status"] in ("complete", "incomplete", "running")
            read_log(path)  # whatever was recorded reads back
