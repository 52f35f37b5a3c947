"""The arithmetic make reproduce pins (pdmap._repo.arithmetic): on which CPUs, and that a
notebook kernel computes in it."""

import json
import os
import subprocess
import sys

import nbformat
import pytest

from pdmap._repo import arithmetic, notebooks

AVX2 = frozenset({"fpu", "sse2", *arithmetic.NEEDED_FLAGS})


def test_an_x86_cpu_with_avx2_and_fma_is_pinned_and_any_other_is_not():
    assert arithmetic.pins("x86_64", AVX2) == arithmetic.PINS
    assert arithmetic.pins("AMD64", AVX2 | {"avx512f"}) == arithmetic.PINS  # AVX-512 as AVX2
    for flag in arithmetic.NEEDED_FLAGS:  # kernels it could not run
        assert arithmetic.pins("x86_64", AVX2 - {flag}) == {}, flag
    assert arithmetic.pins("x86_64", frozenset()) == {}
    assert arithmetic.pins("aarch64", AVX2) == {}


def test_the_cpu_flags_are_read_from_cpuinfo(tmp_path):
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text("processor\t: 0\nmodel name\t: Some CPU\nflags\t\t: fpu avx avx2 fma\n\n")
    assert arithmetic.cpu_flags(cpuinfo) == {"fpu", "avx", "avx2", "fma"}
    assert arithmetic.cpu_flags(tmp_path / "missing") == frozenset()
    (tmp_path / "no_flags").write_text("processor\t: 0\n")
    assert arithmetic.cpu_flags(tmp_path / "no_flags") == frozenset()
    (tmp_path / "garbage").write_bytes(b"\xff\xfe flags : avx2\n\x00")  # not text: no flags line
    assert arithmetic.cpu_flags(tmp_path / "garbage") == frozenset()
    assert arithmetic.cpu_flags(tmp_path) == frozenset()  # a folder
    assert arithmetic.pins("x86_64", list(AVX2)) == arithmetic.PINS  # any iterable of flags
    assert arithmetic.pins("x86_64", " ".join(AVX2)) == arithmetic.PINS  # or cpuinfo's text


def test_the_command_prints_words_env_can_take_but_what_the_user_set():
    environment = {k: v for k, v in os.environ.items() if k not in arithmetic.PINS}

    def printed(**extra):
        run = [sys.executable, "-m", "pdmap._repo.arithmetic"]
        out = subprocess.run(run, capture_output=True, text=True, check=True, env={**environment, **extra})
        return dict(word.split("=", 1) for word in out.stdout.split())

    assert printed() == arithmetic.pins()
    own = printed(OPENBLAS_CORETYPE="SkylakeX")
    assert "OPENBLAS_CORETYPE" not in own
    assert own == {k: v for k, v in arithmetic.pins().items() if k != "OPENBLAS_CORETYPE"}


def test_the_pinned_numba_target_is_haswell_with_no_feature_of_the_host():
    """numba compiles for the CPU it is named with exactly the features it is given."""
    if not arithmetic.pins():
        pytest.skip("nothing is pinned on this CPU")
    code = "from numba.core import config; print(config.CPU_NAME, config.CPU_FEATURES)"
    environment = {**{k: v for k, v in os.environ.items() if k not in arithmetic.PINS}, **arithmetic.pins()}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=environment)
    assert out.stdout.split() == ["haswell", "+avx2,+fma"]


def test_a_kernel_started_by_the_runner_computes_in_the_pinned_arithmetic(tmp_path, monkeypatch):
    pinned = arithmetic.pins()
    for name in pinned:  # not inherited from the tests' own settings (conftest)
        monkeypatch.delenv(name, raising=False)
    notebook = nbformat.v4.new_notebook()
    notebook.cells = [
        nbformat.v4.new_code_cell(
            "import json, os\nimport numpy\n"
            "from numpy._core._multiarray_umath import __cpu_features__\n"
            "from threadpoolctl import threadpool_info\n"
            f"print(json.dumps({{'env': {{k: os.environ.get(k) for k in {list(arithmetic.PINS)}}}, "
            "'avx512': __cpu_features__['X86_V4'], "
            "'blas': sorted({i.get('architecture') for i in threadpool_info() if i['user_api'] == 'blas'})}))"
        )
    ]
    nbformat.write(notebook, tmp_path / "pins.ipynb")
    notebooks.run(tmp_path / "pins.ipynb", tmp_path / "executed.ipynb", timeout_s=60)
    seen = json.loads(
        nbformat.read(tmp_path / "executed.ipynb", as_version=4).cells[0].outputs[0]["text"]
    )
    assert {k: v for k, v in seen["env"].items() if v is not None} == pinned
    if pinned:  # NumPy runs no AVX-512 loop, OpenBLAS its Haswell kernels
        assert seen["avx512"] is False
        assert seen["blas"] == ["Haswell"]
    assert all(
        name not in os.environ for name in pinned
    )  # the runner's own environment is restored
