"""The native FMUs under AddressSanitizer, UndefinedBehaviorSanitizer and ThreadSanitizer, loaded
with dlopen by the C drivers of c/ (the FMU's own sources compiled with the sanitizers)."""

from __future__ import annotations

import json

import pytest

from native_support import guid_of, run_sanitized

#: Random call sequences per seed; each is 40-80 calls (about 120 000 calls per seed).
SEQUENCES = 2000
SEEDS = (1, 2, 3, 4, 5)

#: Whole module in the full suite only (builds and runs of several seconds each).
pytestmark = pytest.mark.slow


@pytest.mark.parametrize("model, overrides", [
    ("BeltDrive", ["two_way=1", "rpm=4000"]),   # feedback inputs acting, near the resonance band
    ("BeltDrive", []),
    ("Nothing", []),
    ("ViscoelasticString", []),                  # integral law: the hereditary memory
    ("ViscoelasticString", ["material=2", "strain=1", "df0[2]=0.05"]),   # ETDRK4, averaged strain
    ("ViscoelasticString", ["material=0", "max_step=1e-5"]),             # elastic, own step
    # the material frame at k3 = 1 (the inflow record grows, states of other lengths restored),
    # moving at 20-40 m/s
    ("ViscoelasticString", ["frame=1", "inflow_strain=4e-4", "eta2=614231226.819347", "speed=30"]),
    ("ViscoelasticString", ["frame=1", "material=2", "strain=1", "eta2=614231226.819347",
                            "speed=30"]),
])
def test_scenario_runs_clean_under_asan_and_ubsan(sanitized_drivers, model, overrides):
    """Varying inputs, rollback replayed twice to the bit, a serialized state continued in
    another instance to the bit, refused blobs, a bad call sequence with recovery, two threads
    equal to their solo runs, and every allocation freed."""
    lib = sanitized_drivers / f"lib_{model}" / f"{model}.so"
    proc = run_sanitized([str(sanitized_drivers / f"scenario_{model}"), str(lib), "all",
                          *overrides])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "checks passed, 0 failed" in proc.stdout, proc.stdout
    passed = int(proc.stdout.split("scenario: ")[1].split()[0])
    assert passed >= 60, f"only {passed} checks ran"


@pytest.mark.parametrize("model, overrides", [("BeltDrive", ["two_way=1"]),
                                             ("ViscoelasticString", ["material=1"])])
def test_two_instances_in_threads_run_clean_under_tsan(thread_sanitized_drivers, model,
                                                       overrides):
    lib = thread_sanitized_drivers / f"lib_{model}" / f"{model}.so"
    proc = run_sanitized([str(thread_sanitized_drivers / f"scenario_{model}"), str(lib),
                          "threads", *overrides])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "checks passed, 0 failed" in proc.stdout, proc.stdout


@pytest.mark.slow
@pytest.mark.parametrize("model", ["BeltDrive", "ViscoelasticString"])
def test_random_call_sequences_answer_as_fmi_prescribes(sanitized_drivers, native_nothing_fmu,
                                                        model):
    """Thousands of random call sequences against the oracle in c/fuzz.c: no crash, no sanitizer
    report, every illegal call answered fmi2Error with a message naming the function, every
    instance usable after fmi2Reset, every allocation freed."""
    lib = sanitized_drivers / f"lib_{model}" / f"{model}.so"
    foreign = sanitized_drivers / "lib_Nothing" / "Nothing.so"
    totals: dict[str, int] = {}
    for seed in SEEDS:
        proc = run_sanitized([str(sanitized_drivers / f"fuzz_{model}"), str(lib), str(foreign),
                              guid_of(native_nothing_fmu), str(SEQUENCES), str(seed)])
        assert proc.returncode == 0, f"seed {seed}:\n{proc.stdout}\n{proc.stderr[-4000:]}"
        counts = json.loads(proc.stdout.strip().splitlines()[-1])
        assert counts["mismatches"] == 0, f"seed {seed}: {counts}\n{proc.stderr[-4000:]}"
        for key, value in counts.items():
            totals[key] = totals.get(key, 0) + value
    n = SEQUENCES * len(SEEDS)
    assert totals["calls"] > 500_000, totals
    assert totals["errors_answered"] == totals["illegal"] > 50_000, totals
    assert totals["messages"] >= totals["errors_answered"] + totals["physics_errors"], totals
    assert totals["null_instance_calls"] > 1000 and totals["instantiations_refused"] > 300, totals
    assert totals["sequences_usable"] == n - totals["instantiations_refused"], \
        f"an instance was not usable after fmi2Reset: {totals}"
    # the sequences reach the model, not only the argument checks
    for key, least in (("steps_ok", 5000), ("exits_ok", 5000), ("restores_ok", 5000),
                       ("deserialized_ok", 1000), ("discards", 1000), ("physics_errors", 20)):
        assert totals[key] >= least, f"{key} = {totals[key]} < {least}: {totals}"
    assert totals["live_allocations"] == 0, totals
