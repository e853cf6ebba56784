"""Real catalogues: TLE/OMM loading, the SGP4 wrapper, mean elements and TEME -> inertial."""

from __future__ import annotations

import csv
import json
import math
import shutil
import time
import tomllib
from importlib import resources
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np
import pytest
from sgp4.api import Satrec
from sgp4.exporter import export_omm
from sgp4.io import compute_checksum

from dyncrb import ParameterError
from dyncrb.constellation import Catalogue, load_catalogue, load_omm, load_tle
from dyncrb.propagation.frames import teme_to_inertial
from dyncrb.scenario import models_dir

DUP_NOTE = "duplicate element set(s) of 1 catalogue number(s) dropped: kept the newest epoch of each"
REPO = Path(__file__).resolve().parent.parent
SNAPSHOT = models_dir() / "starlink_2026-01.tle"
SHARED_SNAPSHOT = REPO.parent / "shared" / "data" / "starlink_2026-01.tle"
SGP4_VER = Path(str(resources.files("sgp4") / "SGP4-VER.TLE"))

# two real element sets of the snapshot (STARLINK-1008 and -1012)
NAME_A = "STARLINK-1008"
L1_A = "1 44714U 19074B   26013.33334491  .00010762  00000+0  67042-3 0  9990"
L2_A = "2 44714  53.0657  75.1067 0002699  79.3766  82.4805 15.10066292  5798"
L1_B = "1 44718U 19074F   26013.33334491  .00010643  00000+0  66772-3 0  9991"
L2_B = "2 44718  53.0643  75.1097 0001446 111.7537 168.3943 15.09820139  5799"


@pytest.fixture(autouse=True)
def _no_internet():
    from astropy.utils.data import conf

    with conf.set_temp("allow_internet", False):
        yield


def report(msg: str) -> None:
    """Print a measured figure (shown with ``pytest -s``)."""
    print("\n" + msg)  # noqa: T201


def fix(line: str) -> str:
    """``line`` with its checksum digit recomputed."""
    return line[:68] + str(compute_checksum(line))


def with_epoch(line1: str, epoch_field: str) -> str:
    """Line 1 with columns 19-32 (epoch) replaced and the checksum fixed."""
    assert len(epoch_field) == 14
    return fix(line1[:18] + epoch_field + line1[32:])


def write(tmp_path: Path, name: str, text: str | bytes) -> Path:
    p = tmp_path / name
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text, encoding="utf-8")
    return p


def one_line_error(exc: pytest.ExceptionInfo, path: Path, line: int | None) -> str:
    msg = str(exc.value)
    assert "\n" not in msg, msg
    assert str(path) in msg, msg
    if line is not None:
        assert f"{path}:{line}:" in msg, msg
    return msg


# ---------------------------------------------------------------- SGP4 wrapper adds no error
def _verification_sets() -> list[tuple[str, str, list[float]]]:
    """(line 1, line 2, tsince grid [min]) for each entry of SGP4-VER.TLE with valid
    checksums (the three deliberately broken error cases 33333-33335 have none)."""
    out = []
    lines = SGP4_VER.read_text(encoding="ascii").splitlines()
    for k, line in enumerate(lines):
        if not line.startswith("1 "):
            continue
        l1 = line.rstrip()[:69]
        raw2 = lines[k + 1]
        l2 = raw2[:69]
        start, stop, step = (float(x) for x in raw2[69:].split())
        grid = list(np.arange(start, stop + step / 2, step))
        if all(int(s[68]) == compute_checksum(s) for s in (l1, l2)):
            out.append((l1, l2, grid))
    return out


def test_propagate_teme_equals_satrec_sgp4_on_the_verification_set(tmp_path):
    sets = _verification_sets()
    assert len(sets) == 30  # 33 entries in the file, 3 with broken checksums
    path = write(tmp_path, "ver.tle", "\n".join(f"{a}\n{b}" for a, b, _ in sets) + "\n")
    with pytest.warns(UserWarning, match="element epochs spread over 9444.51 days"):
        cat = load_tle(path)  # epochs 1980 .. 2006
    # 20413 is listed twice (two time ranges) with the same element set
    assert cat.n_sats == 29
    assert cat.notes == (f"1 {DUP_NOTE}",)
    assert cat.names == ("",) * 29
    grids: dict[str, list[float]] = {}
    for l1, _, grid in sets:
        grids.setdefault(l1[2:7].strip(), []).extend(grid)
    n_ok = n_err = n_points = 0
    worst = 0.0
    for i, sid in enumerate(cat.sat_ids):
        sat = Satrec.twoline2rv(*next((a, b) for a, b, _ in sets if a[2:7].strip() == sid))
        tsince = np.array(grids[sid])
        ref = [sat.sgp4(sat.jdsatepoch, sat.jdsatepochF + m / 1440.0) for m in tsince]
        codes = np.array([e for e, _, _ in ref])
        one = cat.subset([i])
        epoch = one.latest_epoch()
        if codes.any():
            n_err += 1
            with pytest.raises(ParameterError, match=f"{sid} error {codes[codes > 0][0]}"):
                one.propagate_teme(epoch, tsince * 60.0)
            r, _ = one.propagate_teme(epoch, tsince * 60.0, on_error="nan")
            assert np.array_equal(np.isnan(r[:, 0, 0]), codes > 0)
            continue
        n_ok += 1
        r, v = one.propagate_teme(epoch, tsince * 60.0)
        r_ref = np.array([p for _, p, _ in ref]) * 1e3
        v_ref = np.array([q for _, _, q in ref]) * 1e3
        dr = np.linalg.norm(r[:, 0] - r_ref, axis=-1).max()
        worst = max(worst, dr)
        assert dr < 1e-3, (sid, dr)
        assert np.linalg.norm(v[:, 0] - v_ref, axis=-1).max() < 1e-6
        n_points += tsince.size
    report(f"SGP4-VER: {n_ok} satellites, {n_points} states, max |dr| = {worst:.3g} m; "
          f"{n_err} satellites with SGP4 errors on their grid")
    assert n_ok >= 20


def test_vectorised_layout_equals_per_satellite_calls():
    cat = load_tle(SNAPSHOT).subset(np.arange(0, 9341, 311))
    epoch = cat.default_epoch()
    t_s = np.array([-600.0, 0.0, 10.0, 3600.0, 86400.0])
    r, v = cat.propagate_teme(epoch, t_s)
    assert r.shape == v.shape == (t_s.size, cat.n_sats, 3)
    jd, fr = epoch.utc.jd1, epoch.utc.jd2
    for j, sat in enumerate(cat.satrecs):
        for k, t in enumerate(t_s):
            e, p, q = sat.sgp4(jd, fr + t / 86400.0)
            assert e == 0
            assert np.linalg.norm(r[k, j] - np.array(p) * 1e3) < 1e-3
            assert np.linalg.norm(v[k, j] - np.array(q) * 1e3) < 1e-6


# ---------------------------------------------------------------- TEME -> propagation frame
def _astropy_chain(r, v, epoch, t_s, *, to_epoch):
    """astropy: TEME(obstime=t) -> CIRS(obstime=t) or, for the frame of the epoch, -> GCRS(t),
    whose axes do not depend on obstime, -> CIRS(obstime=epoch).  (astropy's own CIRS(t) ->
    CIRS(epoch) goes through ICRS and would move a geocentric point with the Earth's orbit.)"""
    import astropy.units as u
    from astropy.coordinates import (
        CIRS,
        GCRS,
        TEME,
        CartesianDifferential,
        CartesianRepresentation,
    )
    from astropy.time import TimeDelta

    n_t, n_s, _ = r.shape
    obstime = epoch + TimeDelta(np.repeat(t_s, n_s), format="sec")
    rep = CartesianRepresentation(
        r.reshape(-1, 3).T * u.m,
        differentials=CartesianDifferential(v.reshape(-1, 3).T * u.m / u.s),
    )
    teme = TEME(rep, obstime=obstime)
    if to_epoch:
        gcrs = teme.transform_to(GCRS(obstime=obstime))
        out = GCRS(gcrs.cartesian, obstime=epoch).transform_to(CIRS(obstime=epoch))
    else:
        out = teme.transform_to(CIRS(obstime=obstime))
    rr = out.cartesian.xyz.to_value(u.m).T.reshape(n_t, n_s, 3)
    vv = out.cartesian.differentials["s"].d_xyz.to_value(u.m / u.s).T.reshape(n_t, n_s, 3)
    return rr, vv


def test_teme_to_inertial_against_astropy_full_chain():
    cat = load_tle(SNAPSHOT).subset(np.arange(0, 9341, 467))
    epoch = cat.default_epoch()
    t_s = np.linspace(0.0, 86400.0, 9)
    r_teme, v_teme = cat.propagate_teme(epoch, t_s)
    r, v = teme_to_inertial(r_teme, v_teme, epoch, t_s)
    # same instant: the same rotation as astropy's TEME -> CIRS(t) up to the TIO locator s'
    rr, vv = _astropy_chain(r_teme, v_teme, epoch, t_s, to_epoch=False)
    dr_now = np.linalg.norm(r - rr, axis=-1).max()
    dv_now = np.linalg.norm(v - vv, axis=-1).max()
    assert dr_now < 2e-3
    assert dv_now < 1e-5
    # CIRS of the epoch held fixed: the frame drift (precession-nutation) over one day
    rr, vv = _astropy_chain(r_teme, v_teme, epoch, t_s, to_epoch=True)
    dr = np.linalg.norm(r - rr, axis=-1).max(axis=1)
    dv = np.linalg.norm(v - vv, axis=-1).max(axis=1)
    report(f"TEME->inertial vs astropy: same instant {dr_now * 1e3:.2f} mm, "
          f"{dv_now * 1e3:.4f} mm/s; vs CIRS(epoch) after t = {t_s[-1]:g} s: "
          f"{dr[-1]:.2f} m, {dv[-1] * 1e3:.2f} mm/s (max over the day {dr.max():.2f} m, "
          f"{dv.max() * 1e3:.2f} mm/s)")
    assert dr.max() < 10.0
    assert dv.max() < 1e-2
    assert dr[0] < 2e-3


def test_teme_to_inertial_rejects_mismatched_shapes():
    r = np.zeros((3, 2, 3))
    with pytest.raises(ParameterError, match="n_times"):
        teme_to_inertial(r, r, "2026-01-13T11:48:00", np.zeros(4))


# ---------------------------------------------------------------- bad input
def _bad_cases():
    a = f"{NAME_A}\n{L1_A}\n{L2_A}\n"
    bad_sum = L1_A[:68] + str((int(L1_A[68]) + 3) % 10)
    other_num = fix(L2_A[:2] + "44999" + L2_A[7:])
    bad_ecc = fix(L2_A[:26] + "00a2699" + L2_A[33:])
    bad_inc = fix(L2_A[:8] + " 53.0x57" + L2_A[16:])
    bad_bstar = fix(L1_A[:53] + " 6704203" + L1_A[61:])
    return [
        ("checksum", f"{NAME_A}\n{bad_sum}\n{L2_A}\n", 2, "checksum failure: expected 0"),
        ("truncated", f"{NAME_A}\n{L1_A[:50]}\n{L2_A}\n", 2, "50 characters, expected 69"),
        ("too long", f"{NAME_A}\n{L1_A}  99\n{L2_A}\n", 2, "too long"),
        ("line 2 alone", f"{a}\n\nSTARLINK-X\n{L2_B}\n", 7, "line 2 .* without its line 1"),
        ("line 2 first", f"{L2_A}\n", 1, "without its line 1"),
        ("line 1 alone", f"{L1_A}\n{L1_B}\n{L2_B}\n", 1, "not followed by its line 2"),
        ("name alone", f"{a}{NAME_A}\n", 4, "not followed by a TLE line 1"),
        ("numbers differ", f"{L1_A}\n{other_num}\n", 2, "'44999' differs from line 1's '44714'"),
        ("eccentricity", f"{a}{NAME_A}\n{L1_A}\n{bad_ecc}\n", 6, "eccentricity .*27-33"),
        ("inclination", f"{L1_A}\n{bad_inc}\n", 2, "inclination"),
        ("bstar", f"{L1_A}\n{L2_A}\n{bad_bstar}\n{L2_A}\n", 3, "BSTAR"),
        ("blank only", "\n  \n\n", 3, "no TLE element sets"),
        ("empty", "", 1, "no TLE element sets"),
        ("non-utf8", f"{a}".encode() + b"STAR\xffLINK\n" + f"{L1_B}\n{L2_B}\n".encode(), 4,
         "0xff at column 5 is not UTF-8"),
    ]


@pytest.mark.parametrize(("case", "text", "line", "match"), _bad_cases(),
                         ids=[c[0] for c in _bad_cases()])
def test_bad_tle_input_is_one_line_with_file_and_line(tmp_path, case, text, line, match):
    path = write(tmp_path, "bad.tle", text)
    with pytest.raises(ParameterError, match=match) as exc:
        load_tle(path)
    one_line_error(exc, path, line)


def test_missing_file_and_directory(tmp_path):
    missing = tmp_path / "none.tle"
    with pytest.raises(ParameterError, match="does not exist") as exc:
        load_tle(missing)
    one_line_error(exc, missing, None)
    with pytest.raises(ParameterError, match="is a directory") as exc:
        load_tle(tmp_path)
    one_line_error(exc, tmp_path, None)
    with pytest.raises(ParameterError, match="is a directory"):
        load_catalogue(tmp_path, fmt="omm")


def test_two_and_three_line_sets_mixed_with_zero_prefix(tmp_path):
    path = write(tmp_path, "mixed.txt", f"\n0 {NAME_A}   \n{L1_A}\n{L2_A}\n\n{L1_B}\n{L2_B}\n")
    cat = load_catalogue(path)
    assert cat.sat_ids == ("44714", "44718")
    assert cat.names == (NAME_A, "")
    assert cat.notes == ()
    assert cat.source == str(path)


def test_duplicates_keep_the_newest_epoch(tmp_path):
    old = with_epoch(L1_A, "26011.33334491")
    new = with_epoch(L1_A, "26013.50000000")
    older = with_epoch(L1_A, "26010.00000000")
    text = f"A1\n{old}\n{L2_A}\nB\n{L1_B}\n{L2_B}\nA2\n{new}\n{L2_A}\nA3\n{older}\n{L2_A}\n"
    cat = load_tle(write(tmp_path, "dup.tle", text))
    assert cat.sat_ids == ("44718", "44714")
    assert cat.names == ("B", "A2")
    assert cat.notes == (f"2 {DUP_NOTE}",)
    assert cat.satrecs[1].epochdays == pytest.approx(13.5, abs=1e-12)
    assert cat.latest_epoch().isot == "2026-01-13T12:00:00.000"


def test_epoch_spread_over_seven_days_warns(tmp_path):
    early = with_epoch(L1_B, "26005.25000000")
    text = f"{L1_A}\n{L2_A}\n{early}\n{L2_B}\n"
    with pytest.warns(UserWarning, match=r"spread over 8\.08 days .*more than 7 days"):
        load_tle(write(tmp_path, "spread.tle", text))
    # 6.9 days: no warning (warnings are errors in this suite)
    ok = with_epoch(L1_B, "26006.43334491")
    load_tle(write(tmp_path, "ok.tle", f"{L1_A}\n{L2_A}\n{ok}\n{L2_B}\n"))


def test_alpha5_catalogue_numbers(tmp_path):
    l1 = fix(L1_A[:2] + "A0042" + L1_A[7:])
    l2 = fix(L2_A[:2] + "A0042" + L2_A[7:])
    cat = load_tle(write(tmp_path, "a5.tle", f"{l1}\n{l2}\n{L1_B}\n{L2_B}\n"))
    assert cat.sat_ids == ("A0042", "44718")
    assert cat.catalogue_numbers.tolist() == [100042, 44718]
    assert cat.satrecs[0].satnum == 100042


# ---------------------------------------------------------------- OMM
def _omm_records(cat: Catalogue) -> list[dict]:
    return [export_omm(s, n) for s, n in zip(cat.satrecs, cat.names, strict=True)]


def _write_csv(path: Path, recs: list[dict]) -> Path:
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(recs[0]))
        w.writeheader()
        w.writerows(recs)
    return path


def _write_xml(path: Path, recs: list[dict]) -> Path:
    meta = ("OBJECT_NAME", "OBJECT_ID", "CENTER_NAME", "REF_FRAME", "TIME_SYSTEM",
            "MEAN_ELEMENT_THEORY")
    mean = ("EPOCH", "MEAN_MOTION", "ECCENTRICITY", "INCLINATION", "RA_OF_ASC_NODE",
            "ARG_OF_PERICENTER", "MEAN_ANOMALY")

    def block(tag, rec, keys):
        inner = "".join(f"<{k}>{escape(str(rec[k]))}</{k}>" for k in keys if k in rec)
        return f"<{tag}>{inner}</{tag}>"

    segs = []
    for rec in recs:
        tle = [k for k in rec if k not in meta + mean]
        segs.append(f'<omm id="CCSDS_OMM_VERS" version="2.0"><header><CREATION_DATE/>'
                    f"</header><body>\n<segment>{block('metadata', rec, meta)}<data>"
                    f"{block('meanElements', rec, mean)}{block('tleParameters', rec, tle)}"
                    f"</data></segment></body></omm>")
    path.write_text('<?xml version="1.0" encoding="UTF-8"?>\n<ndm>\n' + "\n".join(segs)
                    + "\n</ndm>\n", encoding="utf-8")
    return path


def _write_json(path: Path, recs: list[dict]) -> Path:
    path.write_text(json.dumps(recs, indent=1), encoding="utf-8")
    return path


def test_omm_csv_xml_json_give_the_same_states_as_the_tle(tmp_path):
    from sgp4 import omm

    tle = load_tle(SNAPSHOT).subset(np.arange(0, 9341, 373))
    recs = _omm_records(tle)
    files = {
        "csv": _write_csv(tmp_path / "cat.csv", recs),
        "xml": _write_xml(tmp_path / "cat.xml", recs),
        "json": _write_json(tmp_path / "cat.json", recs),
    }
    # the XML is the layout sgp4's own reader takes
    with files["xml"].open() as fh:
        assert [f["NORAD_CAT_ID"] for f in omm.parse_xml(fh)] == list(tle.sat_ids)
    epoch = tle.default_epoch()
    t_s = np.arange(0.0, 86400.0, 3600.0)
    r_tle, v_tle = tle.propagate_teme(epoch, t_s)
    states = {}
    for fmt, path in files.items():
        cat = load_catalogue(path)
        assert cat.sat_ids == tle.sat_ids
        assert cat.names == tle.names
        states[fmt] = cat.propagate_teme(epoch, t_s)
    for fmt in ("xml", "json"):  # the same text fields: identical states
        assert np.array_equal(states[fmt][0], states["csv"][0])
    # export_omm truncates the epoch to whole microseconds (<= 1 us, i.e. <= 8 mm at 7.7 km/s)
    r, v = states["csv"]
    assert np.linalg.norm(r - r_tle, axis=-1).max() < 0.02
    assert np.linalg.norm(v - v_tle, axis=-1).max() < 1e-4
    # content sniffing without the suffix
    for fmt, path in files.items():
        other = shutil.copy(path, tmp_path / f"sniff_{fmt}.dat")
        assert load_catalogue(other).sat_ids == tle.sat_ids
        assert load_omm(other).sat_ids == tle.sat_ids


def test_omm_xml_with_a_default_namespace(tmp_path):
    tle = load_tle(SNAPSHOT).subset([0, 1])
    path = _write_xml(tmp_path / "ns.xml", _omm_records(tle))
    path.write_text(path.read_text().replace("<ndm>", '<ndm xmlns="urn:ccsds:test">'))
    cat = load_omm(path)
    assert cat.sat_ids == tle.sat_ids
    r0, _ = tle.propagate_teme(tle.default_epoch(), [0.0])
    r1, _ = cat.propagate_teme(tle.default_epoch(), [0.0])
    assert np.linalg.norm(r1 - r0, axis=-1).max() < 0.02


def test_omm_catalogue_numbers_beyond_99999(tmp_path):
    base = _omm_records(load_tle(SNAPSHOT).subset([0]))[0]
    recs = []
    for num in (44714, 270000, 400000):
        rec = dict(base, NORAD_CAT_ID=num, OBJECT_NAME=f"OBJ {num}")
        recs.append(rec)
    cat = load_omm(_write_json(tmp_path / "big.json", recs))
    # no duplicates: the three numbers differ
    assert cat.sat_ids == ("44714", "270000", "400000")
    assert cat.catalogue_numbers.tolist() == [44714, 270000, 400000]
    assert [s.satnum for s in cat.satrecs] == [44714, 270000, 0]
    assert cat.satrecs[1].satnum_str == "T0000"  # Alpha-5 skips I and O
    r, _ = cat.propagate_teme(cat.default_epoch(), [0.0, 5400.0])
    # the catalogue number is only a label in SGP4
    assert np.array_equal(r[:, 0], r[:, 1])
    assert np.array_equal(r[:, 0], r[:, 2])


@pytest.mark.parametrize("fmt", ["csv", "json", "xml"])
def test_omm_record_missing_a_field(tmp_path, fmt):
    recs = _omm_records(load_tle(SNAPSHOT).subset([0, 1, 2]))
    writer = {"csv": _write_csv, "json": _write_json, "xml": _write_xml}[fmt]
    if fmt == "csv":
        recs[1]["BSTAR"] = ""  # an empty cell
    else:
        del recs[1]["BSTAR"]
    path = writer(tmp_path / f"missing.{fmt}", recs)
    # where record 2 starts: CSV its row (header is line 1), JSON its '{', XML its <segment>
    text = path.read_text().splitlines()
    key = {"csv": recs[1]["OBJECT_NAME"], "json": "{", "xml": "<segment>"}[fmt]
    starts = [k + 1 for k, s in enumerate(text) if key in s]
    line = starts[0] if fmt == "csv" else starts[1]
    with pytest.raises(ParameterError, match=r"record 2: OMM record lacks field.* BSTAR") as exc:
        load_omm(path)
    one_line_error(exc, path, line)


def test_omm_csv_header_without_a_column(tmp_path):
    recs = [{k: v for k, v in r.items() if k != "MEAN_MOTION"}
            for r in _omm_records(load_tle(SNAPSHOT).subset([0]))]
    path = _write_csv(tmp_path / "hdr.csv", recs)
    with pytest.raises(ParameterError, match=r"header lacks column.*MEAN_MOTION") as exc:
        load_omm(path)
    one_line_error(exc, path, 1)


@pytest.mark.parametrize(("field", "value", "match"), [
    ("EPOCH", "2026/01/13 11:48", "EPOCH"),
    ("MEAN_MOTION", "fast", "MEAN_MOTION .* not a number"),
    ("ECCENTRICITY", "1.5", r"outside \[0, 1\)"),
    ("NORAD_CAT_ID", "44x14", "not an integer"),
])
def test_omm_bad_field_values(tmp_path, field, value, match):
    recs = _omm_records(load_tle(SNAPSHOT).subset([0, 1]))
    recs[1][field] = value
    path = _write_csv(tmp_path / "bad.csv", recs)
    with pytest.raises(ParameterError, match=match) as exc:
        load_omm(path)
    one_line_error(exc, path, 3)


def test_omm_syntax_errors_and_empty(tmp_path):
    path = write(tmp_path, "bad.json", '[\n{"EPOCH": "2026-01-13T00:00:00",\n')
    with pytest.raises(ParameterError, match="JSON syntax error") as exc:
        load_omm(path)
    one_line_error(exc, path, None)
    path = write(tmp_path, "bad.xml", "<ndm>\n<omm>\n</ndm>\n")
    with pytest.raises(ParameterError, match="XML syntax error") as exc:
        load_omm(path)
    one_line_error(exc, path, 3)
    path = write(tmp_path, "empty.json", "[]\n")
    with pytest.raises(ParameterError, match="no OMM element sets") as exc:
        load_omm(path)
    one_line_error(exc, path, 1)


def test_load_catalogue_rejects_an_unknown_format(tmp_path):
    path = write(tmp_path, "a.tle", f"{L1_A}\n{L2_A}\n")
    with pytest.raises(ParameterError, match="fmt = 'sp3'"):
        load_catalogue(path, fmt="sp3")
    assert load_catalogue(path, fmt="tle").n_sats == 1


# ---------------------------------------------------------------- epochs, subsets, elements
def test_default_epoch_and_subset(tmp_path):
    a = with_epoch(L1_A, "26013.49999999")  # 11:59:59.999 UTC
    cat = load_tle(write(tmp_path, "e.tle", f"{a}\n{L2_A}\n{L1_B}\n{L2_B}\n"))
    latest = cat.latest_epoch()
    assert latest.scale == "utc"
    assert cat.default_epoch().isot == "2026-01-13T11:59:00.000"
    assert 0.0 <= (latest - cat.default_epoch()).sec < 60.0
    # exactly on a minute: unchanged
    b = with_epoch(L1_A, "26013.50000000")
    cat2 = load_tle(write(tmp_path, "f.tle", f"{b}\n{L2_A}\n"))
    assert cat2.default_epoch().isot == "2026-01-13T12:00:00.000"
    sub = cat.subset(np.array([False, True]))
    assert sub.sat_ids == ("44718",)
    assert cat.subset([1, 0]).sat_ids == ("44718", "44714")
    assert cat.subset([-1]).sat_ids == ("44718",)
    for bad, match in (([2], "out of range"), (np.array([True]), "shape"),
                       (np.array([False, False]), "empty"), ([0.5], "dtype")):
        with pytest.raises(ParameterError, match=match):
            cat.subset(bad)
    with pytest.raises(ParameterError, match="on_error"):
        cat.propagate_teme(None, [0.0], on_error="ignore")
    with pytest.raises(ParameterError, match="finite"):
        cat.propagate_teme(None, [np.nan])
    with pytest.raises(ParameterError, match="ISO-8601"):
        cat.propagate_teme("yesterday", [0.0])


def test_mean_elements_at_the_element_epoch_are_the_elements():
    cat = load_tle(SNAPSHOT).subset([0])
    sat = cat.satrecs[0]
    me = cat.mean_elements_at(cat.latest_epoch())
    assert abs(me.dt_s[0]) < 1e-4
    assert me.a_m[0] == pytest.approx(sat.a * sat.radiusearthkm * 1e3, rel=1e-15)
    assert me.ecc[0] == sat.ecco
    assert me.inc_rad[0] == sat.inclo
    assert me.raan_rad[0] == pytest.approx(sat.nodeo, abs=1e-12)
    assert me.argp_rad[0] == pytest.approx(sat.argpo, abs=1e-12)
    assert me.mean_anomaly_rad[0] == pytest.approx(sat.mo, abs=1e-11)


def test_mean_elements_equal_sgp4s_own_without_drag(tmp_path):
    from astropy.time import Time

    # with B* = 0 every SGP4 drag term vanishes, so SGP4's mean elements at t (Satrec.am, em,
    # im, Om, om, mm after a call) are exactly the secular ones mean_elements_at gives
    lines = []
    for l1, l2 in ((L1_A, L2_A), (L1_B, L2_B)):
        lines += [fix(l1[:53] + " 00000+0" + l1[61:]), l2]
    cat = load_tle(write(tmp_path, "nodrag.tle", "\n".join(lines) + "\n"))
    epoch = "2026-01-16T10:00:00"
    me = cat.mean_elements_at(epoch)
    # both element epochs are day 13.33334491 of 2026; the epoch is day 16 + 10 h
    assert me.dt_s == pytest.approx((16.0 + 10.0 / 24.0 - 13.33334491) * 86400.0, abs=1e-3)
    t = Time(epoch, scale="utc")
    for i, sat in enumerate(cat.satrecs):
        assert sat.sgp4(t.jd1, t.jd2)[0] == 0
        wrap = lambda x: math.remainder(x, 2 * math.pi)
        assert me.a_m[i] == pytest.approx(sat.am * sat.radiusearthkm * 1e3, abs=1e-6)
        assert me.ecc[i] == pytest.approx(sat.em, abs=1e-15)
        assert me.inc_rad[i] == pytest.approx(sat.im, abs=1e-15)
        for mine, theirs in ((me.raan_rad, sat.Om), (me.argp_rad, sat.om),
                             (me.mean_anomaly_rad, sat.mm)):
            assert abs(wrap(mine[i] - theirs)) < 1e-9
        # u = argp + true anomaly
        e = me.ecc[i]
        big_e = me.mean_anomaly_rad[i]
        for _ in range(30):
            big_e = me.mean_anomaly_rad[i] + e * math.sin(big_e)
        nu = 2 * math.atan2(math.sqrt(1 + e) * math.sin(big_e / 2),
                            math.sqrt(1 - e) * math.cos(big_e / 2))
        assert abs(wrap(me.u_rad[i] - me.argp_rad[i] - nu)) < 1e-12


# ---------------------------------------------------------------- the packaged snapshot
def test_snapshot_is_packaged_and_declared():
    assert SNAPSHOT.is_file()
    if SHARED_SNAPSHOT.is_file():
        assert SNAPSHOT.read_bytes() == SHARED_SNAPSHOT.read_bytes()
    assert (models_dir() / "CATALOGUE.md").is_file()
    pyproject = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    assert "*.tle" in pyproject["tool"]["setuptools"]["package-data"]["dyncrb._models"]
    assert any(d.replace(" ", "").startswith("sgp4>=") for d in
               pyproject["project"]["dependencies"])


def test_real_snapshot_loads_and_propagates_one_orbit():
    from astropy.time import Time

    t0 = time.perf_counter()
    cat = load_catalogue(SNAPSHOT)
    t_load = time.perf_counter() - t0
    assert cat.n_sats == 9341
    assert len(set(cat.sat_ids)) == 9341
    assert cat.notes == ()
    assert all(n.startswith("STARLINK") for n in cat.names)
    epochs = cat.element_epochs()
    assert epochs.min() >= Time("2026-01-10T00:00:00", scale="utc")
    assert epochs.max() < Time("2026-01-14T00:00:00", scale="utc")
    latest = cat.latest_epoch()
    assert latest == epochs.max()
    default = cat.default_epoch()
    assert default.isot.endswith(":00.000")
    assert 0.0 <= (latest - default).sec < 60.0
    # one orbit of the median mean motion, 10 s steps
    n_rev_day = np.median([s.no_kozai for s in cat.satrecs]) * 1440.0 / (2.0 * math.pi)
    t_s = np.arange(0.0, 86400.0 / n_rev_day, 10.0)
    t0 = time.perf_counter()
    r, v = cat.propagate_teme(default, t_s)  # raises on any SGP4 error
    t_prop = time.perf_counter() - t0
    t0 = time.perf_counter()
    r_i, _ = teme_to_inertial(r, v, default, t_s)
    t_conv = time.perf_counter() - t0
    alt = np.linalg.norm(r_i, axis=-1) - 6378137.0
    assert alt.min() > 150e3
    assert alt.max() < 700e3
    assert np.allclose(np.linalg.norm(r_i, axis=-1), np.linalg.norm(r, axis=-1))
    report(f"snapshot: {cat.n_sats} satellites, epochs {epochs.min().isot} .. {latest.isot}, "
          f"default epoch {default.isot}; load {t_load:.2f} s, propagate {t_s.size} epochs "
          f"{t_prop:.2f} s, TEME->inertial {t_conv:.2f} s")
