"""Bad input and faults, over every subcommand: each is refused with its exit code and one line naming the problem,
without a traceback, and every file that was there before is byte-identical after.

The command line runs in-process through :func:`openmm_sc.cli.main`; a real pipe and a real SIGINT run it as a
process. Where a refusal must come before any work, the work itself is replaced by a function that fails the test.
"""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from openmm_sc.cli import main
from openmm_sc.io.store import read_packing, write_packing
from openmm_sc.model.packing import random_rods

REFERENCE = Path(__file__).parent / "data" / "alpha3_p1e-2_n200_seed1.h5"
TINY = ["--n", "40", "--alpha", "1", "--phi", "0.3", "--allow-small-box", "--no-progress"]


def files_under(root):
    """Every file under ``root`` with its bytes (links as the link, not their target)."""
    found = {}
    for path in sorted(Path(root).rglob("*")):
        if path.is_symlink():
            found[str(path)] = ("link", os.readlink(path))
        elif path.is_file():
            found[str(path)] = path.read_bytes()
    return found


def run_cli(argv, capsys):
    """``main(argv)`` in-process: (exit status, stdout, stderr)."""
    try:
        status = main([str(a) for a in argv])
    except SystemExit as stop:  # argparse's usage errors
        status = stop.code
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def assert_refused(argv, capsys, root, status, *words):
    """Run, then check the exit status, one error line naming ``words``, no traceback and ``root`` unchanged."""
    before = files_under(root)
    code, out, err = run_cli(argv, capsys)
    assert code == status, (code, out, err)
    assert "Traceback" not in err + out
    lines = [line for line in err.splitlines() if line.strip()]
    last = lines[-1] if lines else ""
    if status == 1:  # a failure is one line; a usage error follows argparse's usage lines
        assert len(lines) == 1 and last.startswith(f"openmm-sc {argv[0]}: error:"), err
        body = last.split(": error: ", 1)[1]
        assert "['" not in body and not (body.startswith("'") and body.endswith("'")), f"repr quotes: {last!r}"
    else:
        assert last.startswith("openmm-sc") and ": error: " in last, err
    for word in words:
        assert word in last, (word, last)
    assert files_under(root) == before, "a refused run changed or left files"
    return last


def forbid(monkeypatch, target):
    """Make ``target`` (module path) fail the test if called: the refusal must come before any work."""
    def never(*args, **kwargs):
        raise AssertionError(f"{target} ran, though the input was refused")

    monkeypatch.setattr(target, never)


@pytest.fixture
def packed(tmp_path):
    """A file with one small relaxed-looking packing (converged), and an unconverged one."""
    path = tmp_path / "packings.h5"
    good = random_rods(60, 1.0, 0.3, 1, allow_small_box=True)
    good.metadata.update(converged=True, stop_reason="both", pressure=1e-3)
    write_packing(path, "good", good)
    bad = random_rods(60, 1.0, 0.3, 2, allow_small_box=True)
    bad.metadata.update(converged=False, stop_reason="max_steps", pressure=1e-3)
    write_packing(path, "bad", bad)
    return path


# --- pack -----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("option, value, words", [
    ("--n", "1", ["n = 1"]),
    ("--alpha", "-1", ["alpha = -1"]),
    ("--phi", "1.5", ["phi = 1.5"]),
    ("--phi", "0", ["phi = 0"]),
    ("--pressure=-1e-3", None, ["pressure = -0.001"]),
    ("--force-tolerance=-1", None, ["-1"]),
    ("--max-steps", "0", ["max_steps = 0"]),
])
def test_pack_out_of_range_values_are_named(option, value, words, tmp_path, capsys):
    argv = ["pack", *TINY, "--out", tmp_path / "p.h5"]
    if option in argv:
        argv[argv.index(option) + 1] = value
    else:
        argv += [option] if value is None else [option, value]
    assert_refused(argv, capsys, tmp_path, 1, *words)


@pytest.mark.parametrize("argv_tail, words", [
    (["--phi", "abc"], ["--phi", "abc"]),
    (["--platform", "Foo"], ["--platform", "Foo", "Reference"]),
    (["--method", "newton"], ["--method", "newton"]),
    (["--bogus"], ["--bogus"]),
])
def test_pack_usage_errors_exit_2(argv_tail, words, tmp_path, capsys):
    argv = ["pack", "--n", "40", "--alpha", "1", "--out", tmp_path / "p.h5", "--phi", "0.3", *argv_tail]
    assert_refused(argv, capsys, tmp_path, 2, *words)


def test_an_unknown_platform_lists_the_available_ones(tmp_path, capsys):
    import openmm

    last = assert_refused(["pack", *TINY, "--out", tmp_path / "p.h5", "--platform", "CUDA-not-here"], capsys,
                          tmp_path, 2)
    for index in range(openmm.Platform.getNumPlatforms()):
        assert openmm.Platform.getPlatform(index).getName() in last


def test_pack_refuses_to_replace_a_packing_and_names_both_parameter_sets(tmp_path, capsys):
    out = tmp_path / "b.h5"
    assert run_cli(["pack", *TINY, "--out", out], capsys)[0] == 0
    assert run_cli(["analyze", out], capsys)[0] == 0
    with h5py.File(out, "r") as h5:
        (name,) = list(h5["packings"])
    rerun = ["pack", *TINY, "--out", out, "--name", name]
    rerun[rerun.index("--phi") + 1] = "0.35"
    last = assert_refused(rerun, capsys, tmp_path, 1, str(out), name, "--overwrite", "phi 0.3 -> 0.35",
                          "phi = 0.3", "phi = 0.35", "analysis")
    assert "Stored:" in last and "Requested:" in last
    assert run_cli(rerun + ["--overwrite"], capsys)[0] == 0
    assert read_packing(out, name).metadata["phi_start"] == 0.35


def test_pack_records_its_criterion_tolerances_and_box_rule(tmp_path, capsys):
    out = tmp_path / "p.h5"
    argv = ["pack", *TINY, "--out", out, "--force-tolerance", "2e-9", "--criterion", "residual"]
    assert run_cli(argv, capsys)[0] == 0
    meta = read_packing(out).metadata
    assert (meta["criterion"], meta["force_tolerance"], meta["torque_tolerance"]) == ("residual", 2e-9, 1e-9)
    assert (meta["box_lengths"], bool(meta["allow_small_box"]), meta["pressure_tolerance"]) == (3.0, True, 0.05)
    assert json.loads(meta["pack_parameters"])["phi"] == 0.3


@pytest.mark.parametrize("where, words", [
    ("under_a_file", ["not a directory"]),
    ("a_directory", ["is a directory"]),
])
def test_pack_checks_its_output_before_any_work(where, words, tmp_path, capsys, monkeypatch):
    forbid(monkeypatch, "openmm_sc.cli.pack.random_packing")
    (tmp_path / "plain").write_text("x")
    (tmp_path / "folder").mkdir()
    out = {"under_a_file": tmp_path / "plain" / "p.h5", "a_directory": tmp_path / "folder"}[where]
    assert_refused(["pack", *TINY, "--out", out], capsys, tmp_path, 1, str(out), *words)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_pack_refuses_a_read_only_directory_before_any_work(tmp_path, capsys, monkeypatch):
    forbid(monkeypatch, "openmm_sc.cli.pack.random_packing")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        assert_refused(["pack", *TINY, "--out", locked / "p.h5"], capsys, tmp_path, 1, str(locked / "p.h5"))
    finally:
        locked.chmod(0o755)


def test_pack_writes_through_a_symbolic_link(tmp_path, capsys):
    target = tmp_path / "real.h5"
    write_packing(target, "kept", random_rods(40, 1.0, 0.3, 5, allow_small_box=True))
    link = tmp_path / "link.h5"
    link.symlink_to(target)
    assert run_cli(["pack", *TINY, "--out", link], capsys)[0] == 0
    assert link.is_symlink() and os.readlink(link) == str(target)
    with h5py.File(target, "r") as h5:
        assert len(h5["packings"]) == 2 and "kept" in h5["packings"]


@pytest.mark.parametrize("damage", ["text", "truncated", "empty"])
def test_a_damaged_output_is_named_and_left_alone(damage, tmp_path, capsys, monkeypatch):
    forbid(monkeypatch, "openmm_sc.cli.pack.random_packing")
    out = tmp_path / "damaged.h5"
    if damage == "text":
        out.write_text("not hdf5\n")
    else:
        write_packing(out, "x", random_rods(40, 1.0, 0.3, 5, allow_small_box=True))
        data = out.read_bytes()
        out.write_bytes(data[: len(data) // 2] if damage == "truncated" else b"")
    assert_refused(["pack", *TINY, "--out", out], capsys, tmp_path, 1, str(out), "HDF5")


def test_below_the_minimum_image_no_option_helps(tmp_path, capsys, monkeypatch):
    forbid(monkeypatch, "openmm_sc.cli.pack.random_packing")
    argv = ["pack", "--n", "30", "--alpha", "3", "--phi", "0.3", "--allow-small-box", "--out", tmp_path / "p.h5"]
    last = assert_refused(argv, capsys, tmp_path, 1, "--n 30", "2 (l + d), the minimum image",
                          "the fewest rods that fit are --n")
    assert "--allow-small-box" not in last


def test_the_box_rule_names_the_options_and_the_fewest_rods(tmp_path, capsys, monkeypatch):
    forbid(monkeypatch, "openmm_sc.cli.pack.random_packing")
    # alpha = 3 at phi = 0.3: 90 rods clear the minimum image but not the rule of 3 rod lengths.
    argv = ["pack", "--n", "90", "--alpha", "3", "--phi", "0.3", "--out", tmp_path / "p.h5"]
    last = assert_refused(argv, capsys, tmp_path, 1, "--n 90", "--box-lengths", "--allow-small-box",
                          "the fewest rods that fit are --n")
    assert "allow_small_box=True" not in last
    fewest = int(last.rsplit("--n", 1)[1].split()[0])
    argv[argv.index("--n") + 1] = str(fewest - 1)
    assert_refused(argv, capsys, tmp_path, 1, f"--n {fewest - 1}")
    argv[argv.index("--n") + 1] = str(fewest)
    monkeypatch.undo()
    assert run_cli(argv + ["--no-progress", "--max-steps", "1"], capsys)[0] in (0, 3)


def test_a_pressure_below_the_minimum_image_is_refused_before_any_work(tmp_path, capsys, monkeypatch):
    forbid(monkeypatch, "openmm_sc.cli.pack.random_packing")
    argv = ["pack", "--n", "30", "--alpha", "1", "--phi", "0.3", "--pressure", "0.5", "--allow-small-box",
            "--out", tmp_path / "p.h5"]
    assert_refused(argv, capsys, tmp_path, 1, "--n 30", "p = 0.5", "minimum image", "the fewest rods that fit")


def test_the_pressure_protocol_stops_by_name_at_the_minimum_image(tmp_path, capsys):
    # Feasible at the start and at the random-contact bound, but p = 0.5 needs a denser box than 50 rods allow.
    argv = ["pack", "--n", "50", "--alpha", "1", "--phi", "0.3", "--pressure", "0.5", "--allow-small-box",
            "--pressure-method", "bisection", "--no-progress", "--out", tmp_path / "p.h5"]
    assert_refused(argv, capsys, tmp_path, 1, "minimum image", "the fewest rods that fit")


def test_sigint_is_one_line_and_exit_130(tmp_path, capsys, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("openmm_sc.cli.pack.random_packing", interrupted)
    code, out, err = run_cli(["pack", *TINY, "--out", tmp_path / "p.h5"], capsys)
    assert code == 130 and err.strip() == "openmm-sc pack: interrupted" and not list(tmp_path.iterdir())


def _cli_process(argv, **options):
    return subprocess.Popen([sys.executable, "-m", "openmm_sc.cli", *map(str, argv)], stderr=subprocess.PIPE,
                            text=True, **options)


def test_a_broken_pipe_is_quiet(tmp_path):
    process = _cli_process(["pack", *TINY, "--out", tmp_path / "p.h5"], stdout=subprocess.PIPE)
    process.stdout.close()  # the reader goes away before the first line, as `| head -0` would
    err = process.stderr.read()
    assert process.wait(timeout=120) == 141
    assert err == ""


def test_a_real_sigint_is_one_line(tmp_path):
    # A packing near jamming (p = 1e-6), which takes well over 30 s; a quench at phi = 0.62 relaxed in 3 to 7 s.
    argv = ["pack", "--n", "3000", "--alpha", "3", "--phi", "0.5", "--pressure", "1e-6", "--max-steps", "10000000",
            "--no-progress", "--out", tmp_path / "p.h5"]
    # SIGINT as a terminal delivers it, even where this run inherited it ignored (a background job of a shell).
    process = _cli_process(argv, stdout=subprocess.DEVNULL,
                           preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(3.0)  # imports and the random start take about a second
    process.send_signal(signal.SIGINT)
    try:
        _, err = process.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        process.kill()
        raise
    assert process.returncode == 130, err
    assert err.strip() == "openmm-sc pack: interrupted", err
    assert not (tmp_path / "p.h5").exists() and not list(tmp_path.glob("*.partial"))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(n=st.one_of(st.integers(-5, 1), st.integers(40, 60)),
       alpha=st.one_of(st.floats(max_value=-1e-9), st.just(float("nan")), st.floats(0, 3)),
       phi=st.one_of(st.floats(max_value=0), st.floats(min_value=1), st.just(float("inf")), st.floats(0.2, 0.3)))
def test_pack_fuzzed_state_points_fail_in_one_line(n, alpha, phi, tmp_path_factory, capsys):
    # At least one of n, alpha, phi is out of range in every example that reaches here.
    if n >= 2 and alpha >= 0 and 0 < phi < 1:
        return
    root = tmp_path_factory.mktemp("fuzz")
    argv = ["pack", f"--n={n}", f"--alpha={alpha!r}", f"--phi={phi!r}", "--allow-small-box", "--out", root / "p.h5"]
    before = files_under(root)
    code, out, err = run_cli(argv, capsys)
    assert code == 1, (code, err)
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert files_under(root) == before


# --- analyze --------------------------------------------------------------------------------------------------


def test_analyze_a_missing_file_is_named(tmp_path, capsys):
    assert_refused(["analyze", tmp_path / "nothing.h5"], capsys, tmp_path, 1, str(tmp_path / "nothing.h5"),
                   "no such file")


def test_analyze_a_file_that_is_not_hdf5(tmp_path, capsys):
    (tmp_path / "notes.h5").write_text("hello\n")
    assert_refused(["analyze", tmp_path / "notes.h5"], capsys, tmp_path, 1, "notes.h5", "not a readable HDF5 file")


def test_analyze_a_missing_packing_is_named_without_quotes(packed, capsys):
    last = assert_refused(["analyze", packed, "--name", "absent"], capsys, packed.parent, 1, "absent", "good", "bad")
    assert "['" not in last


def test_analyze_a_file_without_packings(tmp_path, capsys):
    with h5py.File(tmp_path / "empty.h5", "w"):
        pass
    assert_refused(["analyze", tmp_path / "empty.h5"], capsys, tmp_path, 1, "holds no packings")


def test_analyze_flags_unconverged_packings(packed, capsys):
    code, out, err = run_cli(["analyze", packed], capsys)
    assert code == 0, err
    rows = {line.split()[0]: line for line in out.splitlines()[1:]}
    assert "NOT CONVERGED (max_steps)" in rows["bad"]
    assert "NOT CONVERGED" not in rows["good"] and rows["good"].rstrip().endswith("ok")


# --- moduli ---------------------------------------------------------------------------------------------------


def test_moduli_refuses_an_unconverged_packing_before_any_work(packed, capsys, monkeypatch):
    forbid(monkeypatch, "openmm_sc.cli.moduli.bulk_modulus")
    assert_refused(["moduli", packed, "--name", "bad", "--bulk"], capsys, packed.parent, 1, "bad",
                   "NOT CONVERGED", "--allow-unconverged")


def test_moduli_refuses_an_unjammed_packing_without_a_strain_step(tmp_path, capsys, monkeypatch):
    forbid(monkeypatch, "openmm_sc.cli.moduli.bulk_modulus")
    loose = random_rods(60, 1.0, 0.3, 1, allow_small_box=True)
    loose.metadata.update(converged=True, stop_reason="both", pressure=0.0)
    write_packing(tmp_path / "loose.h5", "loose", loose)
    assert_refused(["moduli", tmp_path / "loose.h5", "--bulk"], capsys, tmp_path, 1, "loose", "p = 0",
                   "--strain-step")


def test_moduli_refuses_a_strain_that_crosses_the_minimum_image(packed, capsys, monkeypatch):
    forbid(monkeypatch, "openmm_sc.cli.moduli.bulk_modulus")
    last = assert_refused(["moduli", packed, "--name", "good", "--bulk", "--strain-step", "0.2", "--steps", "8"],
                          capsys, packed.parent, 1, "good", "minimum image", "--strain-step", "--steps")
    assert "strain step" in last


def test_moduli_refuses_a_box_below_the_minimum_image(tmp_path, capsys, monkeypatch):
    forbid(monkeypatch, "openmm_sc.cli.moduli.bulk_modulus")
    small = random_rods(60, 1.0, 0.3, 1, allow_small_box=True)
    small.box = small.box * 0.5
    small.metadata.update(converged=True, stop_reason="both", pressure=1e-3)
    write_packing(tmp_path / "small.h5", "small", small)
    assert_refused(["moduli", tmp_path / "small.h5", "--bulk"], capsys, tmp_path, 1, "small", "minimum image")


def test_moduli_exits_3_on_a_fit_that_is_not_linear(tmp_path, capsys, monkeypatch):
    path = tmp_path / "reference.h5"
    path.write_bytes(REFERENCE.read_bytes())
    import openmm_sc.cli.moduli as command

    real = command.bulk_modulus

    def not_linear(*args, **kwargs):
        return dataclasses.replace(real(*args, **kwargs), linear=False)

    monkeypatch.setattr(command, "bulk_modulus", not_linear)
    code, out, err = run_cli(["moduli", path, "--bulk", "--steps", "1", "--no-progress"], capsys)
    assert code == 3 and "NOT LINEAR" in out, (code, out, err)
    code, out, err = run_cli(["moduli", path, "--bulk", "--steps", "1", "--no-progress", "--accept-nonlinear"], capsys)
    assert code == 0, (code, out, err)


def test_moduli_default_strain_step_is_1e_4_p(tmp_path, capsys):
    path = tmp_path / "reference.h5"
    path.write_bytes(REFERENCE.read_bytes())
    with h5py.File(REFERENCE, "r") as h5:
        (name,) = list(h5["packings"])
    pressure = read_packing(path, name).metadata["pressure"]
    assert run_cli(["moduli", path, "--bulk", "--steps", "1", "--no-progress"], capsys)[0] == 0
    with h5py.File(path, "r") as h5:
        step = h5[f"packings/{name}/moduli/bulk"].attrs["strain_step"]
    assert step == pytest.approx(1e-4 * pressure, rel=1e-12) and step != 1e-5


# --- sweep ----------------------------------------------------------------------------------------------------


def test_sweep_without_the_ensembles_extra_names_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    last = assert_refused(["sweep", "--alpha", "1", "--phi", "0.3", "--n", "40", "--seeds", "1", "--store",
                           tmp_path / "store"], capsys, tmp_path, 1)
    assert last == ("openmm-sc sweep: error: `openmm-sc sweep` needs the `ensembles` extra (distributed is not "
                    "installed): pip install 'openmm-sc[ensembles]'")


def test_sweep_refuses_a_state_point_below_the_box_rule_before_any_work(tmp_path, capsys, monkeypatch):
    forbid(monkeypatch, "openmm_sc.cli.sweep.run_sweep")
    assert_refused(["sweep", "--alpha", "1", "--pressure", "0.5", "--n", "30", "--seeds", "1", "--allow-small-box",
                    "--store", tmp_path / "store"], capsys, tmp_path, 1, "--n 30", "minimum image",
                   "the fewest rods that fit are --n")


def test_sweep_checks_the_platform_only_for_its_own_cluster(tmp_path, capsys, monkeypatch):
    forbid(monkeypatch, "openmm_sc.cli.sweep.run_sweep")
    base = ["sweep", "--alpha", "1", "--phi", "0.3", "--n", "60", "--seeds", "1", "--allow-small-box", "--store",
            tmp_path / "store", "--platform", "Foo"]
    assert_refused(base, capsys, tmp_path, 1, "--platform", "Foo", "Reference")
    # With a scheduler the workers decide: the refusal here is the forbidden run_sweep, reached past the check.
    last = assert_refused(base + ["--scheduler", "tcp://127.0.0.1:1"], capsys, tmp_path, 1, "run_sweep ran")
    assert "--platform" not in last


def test_sweep_into_a_store_that_is_a_file(tmp_path, capsys):
    (tmp_path / "store").write_text("x")
    assert_refused(["sweep", "--alpha", "1", "--phi", "0.3", "--n", "40", "--seeds", "1", "--store",
                    tmp_path / "store"], capsys, tmp_path, 1, "not a directory")


def test_a_refused_sweep_rerun_leaves_the_store_and_its_index_as_they_were(tmp_path, capsys):
    pytest.importorskip("distributed")
    base = ["sweep", "--alpha", "1", "--phi", "0.3", "--n", "40", "--seeds", "1", "--store", tmp_path / "store",
            "--allow-small-box", "--threads", "--workers", "1", "--no-progress"]
    assert run_cli(base, capsys)[0] == 0
    index = json.loads((tmp_path / "store" / "index.json").read_text())
    assert {entry["status"] for entry in index["tasks"].values()} == {"complete"}
    assert_refused(base + ["--pressure-tolerance", "0.01"], capsys, tmp_path, 1, "other parameters",
                   "--overwrite", "nothing was run")


# --- plot and export ------------------------------------------------------------------------------------------


def test_plot_a_missing_store_says_so(tmp_path, capsys):
    pytest.importorskip("pandas")
    pytest.importorskip("matplotlib")
    assert_refused(["plot", tmp_path / "absent", "--out", tmp_path / "figures"], capsys, tmp_path, 1,
                   str(tmp_path / "absent"), "no such")


def test_plot_checks_its_output_directory_before_reading_the_store(tmp_path, capsys, monkeypatch):
    pytest.importorskip("pandas")
    pytest.importorskip("matplotlib")
    forbid(monkeypatch, "openmm_sc.cli.plot.plot_store")
    (tmp_path / "plain").write_text("x")
    assert_refused(["plot", tmp_path, "--out", tmp_path / "plain" / "figures"], capsys, tmp_path, 1,
                   "not a directory")


@pytest.mark.parametrize("module", ["pandas", "matplotlib"])
def test_plot_without_the_ensembles_extra_names_it(module, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, module, None)
    assert_refused(["plot", tmp_path, "--out", tmp_path / "figures"], capsys, tmp_path, 1,
                   "`openmm-sc plot` needs the `ensembles` extra", module, "pip install 'openmm-sc[ensembles]'")


@pytest.mark.parametrize("file_format, module", [("gsd", "gsd"), ("h5", "tables")])
def test_export_without_the_extra_names_it(file_format, module, packed, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, module, None)
    assert_refused(["export", packed, "--name", "good", "--format", file_format, "--out", packed.parent / "x"],
                   capsys, packed.parent, 1, f"`openmm-sc export --format {file_format}` needs the `ensembles` extra",
                   module)


def test_export_h5_works_with_the_ensembles_extra(packed, capsys):
    pytest.importorskip("tables")
    out = packed.parent / "good.h5"
    assert run_cli(["export", packed, "--name", "good", "--format", "h5", "--out", out], capsys)[0] == 0
    assert out.stat().st_size > 0


def test_export_an_ambiguous_file_names_the_packings(packed, capsys):
    assert_refused(["export", packed, "--format", "pdb", "--out", packed.parent / "x.pdb"], capsys, packed.parent, 1,
                   "2 packings", "good", "bad", "name one")


def test_export_into_a_directory_that_is_a_file(packed, capsys):
    (packed.parent / "plain").write_text("x")
    assert_refused(["export", packed, "--name", "good", "--format", "pdb", "--out", packed.parent / "plain" / "x.pdb"],
                   capsys, packed.parent, 1, "not a directory")


# --- the command line as a whole ------------------------------------------------------------------------------


def test_version(capsys):
    from openmm_sc import __version__

    code, out, _ = run_cli(["--version"], capsys)
    assert code == 0 and out.strip() == f"openmm-sc {__version__}"


@pytest.mark.parametrize("command", ["pack", "analyze", "moduli", "sweep", "plot", "export"])
def test_help_shows_the_exit_codes_and_the_defaults(command, capsys):
    code, out, _ = run_cli([command, "--help"], capsys)
    assert code == 0
    for line in ("0    success", "2    usage error", "3    a result is not trustworthy", "4    some tasks of a sweep"):
        assert line in out
    if command == "pack":
        assert "random seed (default: 0)" in out and "(default: 1e-09)" in out and "(default: Reference)" in out


def test_unexpected_errors_are_one_line_too(tmp_path, capsys, monkeypatch):
    def broken(*args, **kwargs):
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr("openmm_sc.cli.pack.random_packing", broken)
    last = assert_refused(["pack", *TINY, "--out", tmp_path / "p.h5"], capsys, tmp_path, 1, "ZeroDivisionError")
    assert last.endswith("ZeroDivisionError: division by zero")

