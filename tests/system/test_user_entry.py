"""The Python API is called the way users call it: a plain script without a main guard, code
piped to ``python -``, a notebook. FMU runs start worker processes; those never run the user's
code again."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from plant_models.fmus import build_fmu

ROOT = Path(__file__).resolve().parents[2]


def _user_code(fmu: Path, out: Path) -> str:
    return textwrap.dedent(f"""
        print("user code starts")
        from esn_fmu import FmuPlantConfig, RunConfig, Step, read_log, run
        plant = FmuPlantConfig(path={str(fmu)!r})
        config = RunConfig(method="fb", plant=plant, reference=Step(level=1.0), steps=30)
        run(config, range(4), {str(out)!r}, chunk_size=2)  # two chunks: a worker process each
        run(config, range(4), {str(out) + "-again"!r}, chunk_size=2)
        print("rows", len(read_log({str(out)!r})), len(read_log({str(out) + "-again"!r})))
    """)


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONWARNINGS": "ignore"}


@pytest.fixture(scope="module")
def fmu() -> Path:
    return build_fmu("nonlinear_plant", 2)


def _check(result: subprocess.CompletedProcess[str]) -> None:
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.count("user code starts") == 1, (
        result.stdout
    )  # no worker ran the user's code again
    assert "rows 120 120" in result.stdout


@pytest.mark.slow
def test_a_plain_script_without_a_main_guard_runs_an_fmu_plant(tmp_path, fmu):
    script = tmp_path / "study.py"
    script.write_text(_user_code(fmu, tmp_path / "r"))
    _check(
        subprocess.run(
            [sys.executable, str(script)],
            capture_output=True,
            text=True,
            cwd=tmp_path,
            env=_env(),
            timeout=600,
        )
    )


@pytest.mark.slow
def test_code_piped_to_python_runs_an_fmu_plant(tmp_path, fmu):
    _check(
        subprocess.run(
            [sys.executable, "-"],
            input=_user_code(fmu, tmp_path / "r"),
            capture_output=True,
            text=True,
            cwd=tmp_path,
            env=_env(),
            timeout=600,
        )
    )


@pytest.mark.slow
def test_a_notebook_runs_an_fmu_plant(tmp_path, fmu):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    notebook = nbformat.v4.new_notebook(
        cells=[nbformat.v4.new_code_cell(_user_code(fmu, tmp_path / "r"))]
    )
    nbclient.NotebookClient(
        notebook,
        timeout=600,
        kernel_name="python3",
        resources={"metadata": {"path": str(tmp_path)}},
    ).execute()
    text = "".join(output.get("text", "") for output in notebook.cells[0].outputs)
    assert text.count("user code starts") == 1 and "rows 120 120" in text, text


@pytest.mark.slow
@pytest.mark.parametrize("shadow", ["numpy.py", "random.py", "esn_fmu.py"])
def test_a_module_in_the_working_directory_shadows_nothing_in_a_worker(tmp_path, fmu, shadow):
    """The installed command (its own folder first on sys.path, not the working directory), whose
    FMU chunks run in worker processes."""
    (tmp_path / shadow).write_text(
        "raise ImportError('the user\\'s own module, not the library')\n"
    )
    command = Path(sys.executable).with_name("esn-fmu")
    result = subprocess.run(
        [
            str(command),
            "run",
            "--fmu",
            str(fmu),
            *"--method fb --steps 30 --seeds 2 --out r --quiet".split(),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=_env(),
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    assert "died" not in result.stderr


@pytest.mark.slow
def test_a_damaged_numba_cache_is_compiled_again_not_a_traceback(tmp_path):
    cache = tmp_path / "numba-cache"
    env = {**_env(), "NUMBA_CACHE_DIR": str(cache)}
    code = (
        "import logging; logging.basicConfig(); from esn_fmu import RunConfig, simulate; "
        "print(simulate(RunConfig(method='esn+fb', steps=30), seeds=[0]).signals['u'][0, -1])"
    )

    def once() -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600
        )

    first = once()
    assert first.returncode == 0, first.stderr
    for data in cache.rglob("*.nbc"):  # cut short, as a full disk leaves them
        data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    cut = once()
    assert cut.returncode == 0, cut.stderr
    assert (
        "numba's cache of" in cut.stderr
        and "is damaged" in cut.stderr
        and cut.stdout == first.stdout
    )
    for index in cache.rglob("*.nbi"):
        index.write_bytes(bytes(range(256)) * 4)
    garbled = once()
    assert garbled.returncode == 0, garbled.stderr
    assert garbled.stdout == first.stdout
    healed = once()
    assert (
        healed.returncode == 0 and "damaged" not in healed.stderr and healed.stdout == first.stdout
    )
