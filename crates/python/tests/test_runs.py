"""The runs through the API: small MD, DEM, macro and part cases whose numbers are checked
against a closed form, a conservation law or another code, plus determinism and the GIL."""

import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import sinterscale as ss
from sinterscale import io

# Skorokhod free sintering (docs/continuum.md): 1 − ρ = (1 − ρ0) exp(−3 k t / (4 η0)), k = 3 γ_s / r0.
ETA0, GAMMA, R0, RHO0 = 4.0e10, 2.0, 3.97e-6, 0.65
SKOROKHOD = {"model": "skorokhod", "eta0_pa_s": ETA0, "surface_energy_j_m2": GAMMA, "particle_radius_m": R0}


def arrays_equal(a, b):
    """Equal arrays, NaN equal to NaN in a numeric column (a column of names has no NaN)."""
    return np.array_equal(a, b, equal_nan=np.asarray(a).dtype.kind == "f")


def free_closed_form(t):
    return 1 - (1 - RHO0) * np.exp(-3 * (3 * GAMMA / R0) * np.asarray(t) / (4 * ETA0))


def tiny_die(**extra):
    """150 NiAl spheres (r ≈ 4 µm) in a die of radius 25 µm, settled under 1e7 m/s², servo-pressed
    to 30 MPa (mass scaling 100): about 0.5 s on one core."""
    cfg = {
        "format_version": 1,
        "title": "tiny press",
        "material": {"card": "NiAl"},
        "die": {"radius_m": 25e-6},
        "particles": {
            "count": 150,
            "seed": 5,
            "insertion_solid_fraction": 0.3,
            "distribution": {"kind": "normal", "mean_m": 4e-6, "std_m": 0.4e-6},
        },
        "contact": {"friction": 0.3, "restitution": 0.5},
        "time": {"rayleigh_fraction": 0.15, "mass_scale": 100.0, "gravity_m_s2": 1e7, "skin_m": 1.6e-6},
        "settle": {"steps": 8000},
        "press": {"control": "servo", "pressure_pa": 30e6, "kp": 3.0, "v_max_m_s": 0.5, "gap_m": 0.2e-6, "steps": 12000},
        "output": {"dir": "tiny-press", "csv_every": 500},
    }
    cfg.update(extra)
    return cfg


def test_dem_press_reaches_the_target_in_equilibrium_and_is_thread_independent():
    """Cold pressing to 30 MPa: the servo holds the punch stress at the target (0.1 %); the
    compact is in static equilibrium (punch force + weight = bottom force + wall friction, to the
    unbalanced-force level, 1 %); the wall carries part of the load (bottom stress < punch
    stress, Janssen); the summary is the last row of press.csv; one and two threads give the same
    table bit for bit."""
    r1 = ss.dem_press(tiny_die(), threads=1, out="press-1")
    r2 = ss.dem_press(tiny_die(), threads=2, out="press-2")
    assert r1.kind == "dem_press" and r1.main == "press" and (r1.out_dir / "press.csv").exists()
    for c in r1.columns:
        if c != "wall_s":
            assert arrays_equal(r1.tables["press"][c], r2.tables["press"][c]), c
    s, last = r1.summary, r1.frame().iloc[-1]
    assert abs(s["axial_stress_pa"] / 30e6 - 1) < 1e-3
    assert last["axial_stress_pa"] == s["axial_stress_pa"] and last["relative_density"] == s["relative_density"]
    assert s["unbalanced_force_ratio"] < 1e-3 and s["kinetic_to_elastic_energy"] < 1e-2
    fs = s["final_state"]
    down = fs["punch_force_n"] + fs["weight_n"]
    up = fs["bottom_force_n"] + fs["wall_friction_up_n"]
    assert abs(up / down - 1) < 0.01, (up, down)
    assert 0.3 * s["axial_stress_pa"] < s["bottom_stress_pa"] < s["axial_stress_pa"]
    # pressing densifies the settled bed; a random packing of spheres pressed to 30 MPa at
    # E = 188 GPa stays between loose random packing (0.55 inside, less at the walls) and 0.7
    rho = r1["relative_density"]
    phase = r1["phase"]
    assert rho[phase == "pressing"][-1] > rho[phase == "settling"][-1]
    assert 0.45 < s["relative_density"] < 0.7 and s["relative_density_inner"] > s["relative_density"]
    assert (r1.out_dir / "config.toml").exists() and (r1.out_dir / "summary.json").exists()


def test_dem_sinter_follows_the_cycle_and_densifies():
    """Hot pressing of the tiny compact (heating 1000 → 1673 K at 20 K/min, 10 min hold, 30 MPa):
    the temperature column is the schedule (the DEM steps in chunks at the chunk's mid-point
    temperature, and a row reports that one: up to 1 s of ramp, 1/3 K, behind the row's time;
    exactly 1673 K in the hold), the last row is at the end of the hold
    (2019 s + 600 s), the punch holds 30 MPa in the hold (5 %), the compact densifies
    monotonically in the hold by more than 1 %, and the summary is the last row."""
    cfg = tiny_die(
        sinter={
            "initial_temperature_k": 1000.0,
            "heating_rate_k_min": 20.0,
            "hold_temperature_k": 1673.0,
            "hold_min": 10.0,
            "settle_gravity_m_s2": 1e8,
        }
    )
    lines = []
    r = ss.dem_sinter(cfg, out="sinter", progress=lines.append)
    assert isinstance(r, ss.RunResult) and set(r.tables) == {"sinter", "press"}
    assert any("sintering stage" in m for m in lines)
    t, temp = r["time_s"], r["temperature_k"]
    th = (1673.0 - 1000.0) / 20.0 * 60.0
    assert abs(t[-1] - (th + 600.0)) < 1e-6
    schedule = np.minimum(1000.0 + 20.0 / 60.0 * t, 1673.0)
    assert np.all((temp <= schedule + 1e-9) & (temp >= schedule - 20.0 / 60.0 - 1e-9))
    hold = t >= th
    assert np.all(temp[t >= th + 1.0] == 1673.0)
    rho = r["relative_density"]
    assert np.all(np.diff(rho[hold]) >= 0)
    assert rho[-1] > rho[hold][0] + 0.01
    assert np.abs(r["punch_stress_pa"][hold] / 30e6 - 1).max() < 0.05
    assert rho[-1] == r.summary["relative_density_final"]


def test_dem_sinter_sweep_returns_one_result_per_pressure():
    """A pressure sweep: one run per pressure; the compact pressed and held at 30 MPa ends denser
    than at 10 MPa (the sintering stress is the same, the applied stress adds to it)."""
    cfg = tiny_die(
        sinter={
            "initial_temperature_k": 1000.0,
            "heating_rate_k_min": 20.0,
            "hold_temperature_k": 1673.0,
            "hold_min": 5.0,
            "settle_gravity_m_s2": 1e8,
            "pressures_pa": [10e6, 30e6],
        }
    )
    runs = ss.dem_sinter(cfg, out="sweep")
    assert [r.out_dir.name for r in runs] == ["p-10MPa", "p-30MPa"]
    low, high = (r.summary["relative_density_final"] for r in runs)
    assert high > low
    assert (runs[0].out_dir.parent / "sweep.json").exists()


def test_macro_free_sintering_matches_the_closed_form():
    """Free sintering, Skorokhod moduli, 10 h at 1673 K (θ = ½ scheme, 30 s steps): ρ(t) equals
    the closed form to 1e-6 at every step (the scheme's error, (λ Δt)²/12 with λ Δt = 8.5e-4, is
    ~1e-8 per step), and the frame's columns are the CSV's."""
    cfg = {
        "material": SKOROKHOD,
        "path": {"kind": "free", "initial_relative_density": RHO0, "end_time_s": 36000.0, "temperature_k": 1673.0},
        "solver": {"time_step_s": 30.0},
    }
    r = ss.macro_run(cfg, out="free")
    assert np.abs(r["relative_density"] - free_closed_form(r["time_s"])).max() < 1e-6
    assert abs(r["relative_density"][-1] - 0.8738) < 1e-4  # the example's 0.65 → 0.874
    df = r.frame()
    assert list(df.columns) == r.columns and len(df) == 1201
    assert df.attrs["summary"]["path"] == "free"
    assert io.read_summary(r.out_dir)["relative_density"] == r.summary["relative_density"]
    assert r.summary["case"] == str(r.out_dir / "config.toml")


def test_part_free_cylinder_is_uniform_and_agrees_with_the_material_point():
    """Free sintering of a cylinder on a frictionless plate (FEM, 4 × 6 elements, 2 h): the
    density is uniform and equals the material point of sinter macro (another code, 1e-6) and
    the closed form; H/H0 = R/R0 = (ρ0/ρ)^(1/3) (mass conservation of an isotropic shrinkage,
    1e-6)."""
    part = ss.part_run(
        {
            "material": SKOROKHOD,
            "geometry": {"shape": "cylinder", "radius_m": 0.005, "height_m": 0.01},
            "process": {"kind": "free", "temperature_k": 1673.0, "end_time_s": 7200.0, "initial_relative_density": RHO0},
            "mesh": {"elements_radial": 4, "elements_axial": 6},
        },
        out="part",
    )
    point = ss.macro_run(
        {
            "material": {**SKOROKHOD, "elasticity": "rigid"},
            "path": {"kind": "free", "initial_relative_density": RHO0, "end_time_s": 7200.0, "temperature_k": 1673.0},
            "solver": {"time_step_s": 72.0},
        },
        out="point",
    )
    s = part.summary
    rho = part["mean_relative_density"]
    assert abs(s["max_relative_density"] - s["min_relative_density"]) < 1e-9
    assert abs(rho[-1] - point["relative_density"][-1]) < 1e-6
    assert abs(rho[-1] - free_closed_form(7200.0)) < 1e-6
    shrink = (RHO0 / rho[-1]) ** (1 / 3)
    assert abs(part["height_m"][-1] / 0.01 - shrink) < 1e-6
    assert abs(part["outer_radius_m"][-1] / 0.005 - shrink) < 1e-6


MD = {
    "system": {"lattice": "b2", "a": 2.87, "cells": [4, 4, 4]},
    "velocities": {"temperature_k": 600.0, "seed": 7},
    "output": {"dir": "md"},
}


def nve(dt_ps, steps, **stage):
    return [{"kind": "nve", "steps": steps, "dt_ps": dt_ps, "thermo_every": 1, **stage}]


def test_md_run_conserves_energy_and_its_files_agree(potential):
    """NVE of 128 atoms of B2 NiAl from 600 K, 0.2 ps: the total energy's excursion falls as dt²
    when dt is halved (ratio 4, accepted 3 to 5.5); the final PE in thermo.csv equals the ASE
    calculator on final.data (1e-10 relative: the data file keeps 17 digits); the last dump frame
    is final.data unwrapped; the kinetic energy is ½ Σ m v² of final.data's velocities."""
    runs = {}
    for dt in (0.001, 0.0005):
        steps = int(round(0.2 / dt))
        cfg = {**MD, "potential": {"file": str(potential)}, "stage": nve(dt, steps, dump_every=steps // 2, dump_file="traj.dump")}
        runs[dt] = ss.md_run(cfg, out=f"md-{dt}")
    exc = {dt: np.abs(r["etotal_ev"] - r["etotal_ev"][0]).max() for dt, r in runs.items()}
    assert exc[0.001] / 128 < 1e-4
    assert 3.0 < exc[0.001] / exc[0.0005] < 5.5, exc

    r = runs[0.001]
    assert r.summary["steps"] == 200 and r.summary["atoms"] == 128
    data = io.read_lammps_data(r.out_dir / "final.data")
    assert data["type_names"] == ["Ni", "Al"]
    ase = pytest.importorskip("ase")
    from sinterscale.ase import EAMCalculator

    atoms = ase.Atoms(
        symbols=[data["type_names"][t - 1] for t in data["types"]],
        positions=data["positions"] - np.array(data["box_lo"]),
        cell=np.diag(data["box_len"]),
        pbc=True,
    )
    atoms.calc = EAMCalculator(potential)
    assert abs(atoms.get_potential_energy() / r["pe_ev"][-1] - 1) < 1e-10

    traj = io.read_dumps(r.out_dir / "traj.dump")
    assert list(traj.timesteps) == [0, 100, 200] and traj.elements[:2] == ["Ni", "Al"]
    unwrapped = data["positions"] + data["images"] * np.array(data["box_len"])
    assert np.abs(traj.positions[-1] - unwrapped).max() < 1e-9
    # KE = ½ Σ m v², m in amu, v in Å/ps → eV (LAMMPS metal mvv2e)
    mvv2e = 1.0364269e-4
    m = np.array(data["type_masses"])[data["types"] - 1]
    ke = 0.5 * mvv2e * (m[:, None] * data["velocities"] ** 2).sum()
    assert abs(ke / r["ke_ev"][-1] - 1) < 1e-9
    again = traj.to_ase(-1)
    assert len(again) == 128 and again.get_chemical_symbols()[:2] == ["Ni", "Al"]


def test_runs_release_the_gil(potential):
    """While an MD run works in a thread, the main thread keeps running Python: it ticks (sleeps
    of 5 ms) at least 30 % as often as it does alone. With the GIL held by the run it could not
    tick at all until the run ended."""

    def ticks_while(alive):
        n, t0 = 0, time.perf_counter()
        while alive():
            time.sleep(0.005)
            n += 1
        return n, time.perf_counter() - t0

    t_end = time.perf_counter() + 0.3
    alone, wall_alone = ticks_while(lambda: time.perf_counter() < t_end)
    # the run must last long enough to measure (>= 0.2 s): longer on a faster machine
    for steps in (4000, 32000, 256000):
        cfg = {**MD, "potential": {"file": str(potential)}, "stage": nve(0.001, steps, thermo_every=0)}
        done = []
        th = threading.Thread(target=lambda: done.append(ss.md_run(cfg, out=f"gil-{steps}")))
        th.start()
        during, wall = ticks_while(th.is_alive)
        th.join()
        assert done and done[0].summary["steps"] == steps
        if wall > 0.2:
            break
    assert wall > 0.2, "the run must last long enough to measure"
    assert during / wall > 0.3 * alone / wall_alone, (during, wall, alone, wall_alone)


def test_importing_needs_neither_pandas_nor_ase():
    """pandas and ASE are optional: importing sinterscale (and running a case) loads neither."""
    code = (
        "import sys, sinterscale\n"
        "r = sinterscale.macro_run({'material': %r, 'path': {'kind': 'free', 'initial_relative_density': 0.65,"
        " 'end_time_s': 600.0, 'temperature_k': 1673.0}}, out='m')\n"
        "assert r['relative_density'][-1] > 0.65\n"
        "print(sorted(m for m in ('pandas', 'ase') if m in sys.modules))\n"
    ) % (SKOROKHOD,)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_run_chain_on_a_tiny_case_is_reproducible_and_reused(tmp_path):
    """The whole chain (`sinter run`) on a dict case: the tiny specimen, no MD (the card's
    values), one calibration specimen, the die specimen's moduli at 15 and 30 MPa (`source =
    "die"`, the periodic cell's default is tested by the Rust chain test; ~20 s). The seven stages run in
    order and, run again with the same dict, are all reused (the dict's TOML is the same text);
    the provenance hashes the kept config.toml (sha256 checked with hashlib); the sintering
    stage's table is what dem_sinter gives on the config it records (bit for bit); the
    calibration recovers the synthetic curve's D0b = 9e-5 m²/s within a factor 2 (that curve is
    another 150-sphere packing: the specimen spread of so few spheres, not the optimiser, sets
    the error; measured 1.13e-4)."""
    import hashlib
    import json

    die = tiny_die(
        sinter={
            "initial_temperature_k": 1000.0,
            "heating_rate_k_min": 20.0,
            "hold_temperature_k": 1673.0,
            "hold_min": 10.0,
            "settle_gravity_m_s2": 1e8,
        }
    )
    (tmp_path / "tiny-die.toml").write_text(ss.to_toml(die))
    case = {
        "case": {"name": "tiny"},
        "atomistic": {"study": "none"},
        "dem": {"sinter": "tiny-die.toml"},
        "calibration": {"specimens": 1, "tolerance_ln": 0.2},
        "moduli": {"pressures_pa": [15e6, 30e6], "source": "die"},
    }
    r = ss.run_chain(case, out="chain")
    stages = r.summary["stages"]
    assert [s["name"] for s in stages] == ["atomistic", "pressing", "sintering", "calibration", "moduli", "macro", "part"]
    assert all(s["status"] == "ran" for s in stages)
    for f in ("report.html", "report.md", "provenance.json", "config.toml"):
        assert (r.out_dir / f).exists(), f
    again = ss.run_chain(case, out="chain")
    assert all(s["status"] == "reused" for s in again.summary["stages"])

    prov = json.loads((r.out_dir / "provenance.json").read_text())
    kept = r.out_dir / "config.toml"
    assert prov["input_files_sha256"][str(kept)] == hashlib.sha256(kept.read_bytes()).hexdigest()
    assert not any(".sinterscale-config" in k for k in prov["input_files_sha256"])

    sdir = r.out_dir / "03-sintering"
    same = ss.dem_sinter(sdir / "sinter.toml", out="again", d0b=io.read_summary(sdir)["d0b_m2_s"])
    chain_table = r.tables["sintering/sinter"]
    for c in chain_table:
        assert arrays_equal(chain_table[c], same.tables["sinter"][c]), c

    d0b = next(s for s in stages if s["name"] == "calibration")["summary"]["d0b_m2_s"]
    assert 4.5e-5 < d0b < 1.8e-4, d0b
    assert "moduli/moduli-table" in r.tables and len(r.tables["moduli/moduli-table"]["relative_density"]) >= 2

    with pytest.raises(ss.InputError, match="unknown stage `sinter`; the stages are atomistic, pressing"):
        ss.run_chain(case, out="chain", only="sinter")
