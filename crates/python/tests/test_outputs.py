"""What the field's tools read of our outputs, with their defaults (issue 20, docs/outputs.md):
every CSV of a quick chain through ``pandas.read_csv(path)``, the sidecars through ``tomllib``,
the VTK series' indexes, and ASE's reading of an extended XYZ trajectory against thermo.csv."""

import re
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import sinterscale as ss

# the convention of docs/outputs.md: lower-case snake case, the unit as a suffix
COLUMN = re.compile(r"^[a-z][a-z0-9]*(_[a-z0-9]+)*$")
CATEGORIES = {"stage": {"pressing", "heating", "hold", "cooling"}, "phase": {"settling", "pressing"}}


@pytest.fixture(scope="module")
def quick_chain(tmp_path_factory):
    """``sinter run --quick`` through the API (about 2 min on 2 cores)."""
    out = tmp_path_factory.mktemp("quick") / "run"
    return ss.run_chain(quick=True, out=str(out)).out_dir


def test_every_csv_of_a_quick_chain_reads_with_pandas_defaults(quick_chain):
    pd = pytest.importorskip("pandas")
    csvs = sorted(quick_chain.rglob("*.csv"))
    assert len(csvs) >= 20, csvs
    seen = set()
    for p in csvs:
        df = pd.read_csv(p)
        where = p.relative_to(quick_chain)
        assert len(df) > 0, where
        for c in df.columns:
            assert COLUMN.match(c), f"{where}: column {c!r} is outside the convention"
        for c, names in CATEGORIES.items():
            if c in df.columns:
                assert set(df[c]) <= names, f"{where}: {c} = {set(df[c])}"
                seen.add(c)
        # a numeric column is numeric (an empty cell is NaN, never the text NaN)
        for c in df.columns:
            if c in ("system", "species", "region", "regime") or c in CATEGORIES:
                continue
            assert df[c].dtype.kind in "fiu", f"{where}: {c} has dtype {df[c].dtype}"
    assert "stage" in seen
    sinter = pd.read_csv(quick_chain / "03-sintering" / "sinter.csv")
    hold = sinter[sinter.stage == "hold"]
    assert len(hold) > 0 and hold.temperature_k.min() > 1600


def test_sidecars_are_toml_and_say_what_the_table_is(quick_chain):
    tomllib = pytest.importorskip("tomllib") if sys.version_info >= (3, 11) else pytest.importorskip("tomli")
    table = quick_chain / "05-moduli" / "moduli-table.meta.toml"
    meta = tomllib.loads(table.read_text())
    assert meta["format"] == "sinterscale-moduli-table" and meta["reference_temperature_k"] > 1000
    # provenance paths are relative to the table, and name files that are there
    for run in meta["provenance"]["runs"]:
        assert (table.parent / run).exists(), run
    assert ".partial" not in table.read_text()
    synthetic = tomllib.loads((quick_chain / "04-calibration" / "measured-synthetic.meta.toml").read_text())
    assert synthetic["synthetic"] is True and synthetic["d0b_m2_per_s"] == 9e-5
    # the report links the stage directories relative to itself
    html = (quick_chain / "report.html").read_text()
    assert 'href="01-atomistic/"' in html and f"<td>{quick_chain}" not in html


def test_vtk_series_index_files_that_exist_from_t_zero(quick_chain):
    d = quick_chain / "03-sintering"
    series = {}
    for stem in ("particles", "walls", "necks"):
        root = ET.parse(d / f"{stem}.pvd").getroot()
        sets = root.findall(".//DataSet")
        series[stem] = [float(s.get("timestep")) for s in sets]
        for s in sets:
            assert (d / s.get("file")).exists(), s.get("file")
    assert series["particles"][0] == 0.0 and len(series["particles"]) >= 50
    assert series["walls"] == series["particles"] == series["necks"]


def test_ase_reads_extended_xyz_species_and_velocities(potential, tmp_path):
    """NVT-free NVE of 432 atoms from 900 K, 50 steps, an extxyz frame every 10 steps: ASE reads
    the species and the velocities (Å/fs) of every frame; its temperature, with 3N degrees of
    freedom, is thermo.csv's (3N − 3) within 1 % (their ratio (3N − 3)/3N is 0.9977 here)."""
    ase_io = pytest.importorskip("ase.io")
    cfg = {
        "system": {"lattice": "b2", "a": 2.87, "cells": [6, 6, 6]},
        "velocities": {"temperature_k": 900.0, "seed": 11},
        "potential": {"file": str(potential)},
        "output": {"dir": "md"},
        "stage": [{"kind": "nve", "steps": 50, "dt_ps": 0.001, "thermo_every": 10, "dump_every": 10, "dump_file": "traj.extxyz"}],
    }
    r = ss.md_run(cfg, out=str(tmp_path / "md"))
    frames = ase_io.read(r.out_dir / "traj.extxyz", index=":")
    assert len(frames) == 6
    thermo = r["temperature_k"]
    assert len(thermo) == 6
    for atoms, t in zip(frames, thermo):
        assert len(atoms) == 432 and set(atoms.get_chemical_symbols()) == {"Ni", "Al"}
        assert np.abs(atoms.get_velocities()).max() > 0
        assert abs(atoms.get_temperature() / t - 1) < 0.01, (atoms.get_temperature(), t)
