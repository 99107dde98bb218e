import pytest

from graindem.lab.readers import Column, LabDataError, read_table
from graindem.lab.units import UnitError, parse_quantity


def test_parse_quantities_to_si():
    assert parse_quantity("6.35 mm", "length") == pytest.approx(6.35e-3)
    assert parse_quantity("15 mm/min", "speed") == pytest.approx(15e-3 / 60)
    assert parse_quantity("9.8 m/s^2", "acceleration") == pytest.approx(9.8)
    assert parse_quantity("2069.78 J/kg", "specific_energy") == pytest.approx(2069.78)
    assert parse_quantity("30 deg", "angle") == pytest.approx(0.5235987755982988)
    assert parse_quantity(32, "mass", default_unit="g") == pytest.approx(0.032)


def test_unit_errors_say_what_is_allowed():
    with pytest.raises(UnitError, match="has no unit"):
        parse_quantity("6.35", "length", field="[grain] length")
    with pytest.raises(UnitError, match="expected a length"):
        parse_quantity("3 s", "length")
    with pytest.raises(UnitError, match="unknown unit 'furlong'"):
        parse_quantity("3 furlong", "length")


COLS = [Column("grain", kind="text"), Column("mass", dimension="mass", default_unit="g", min=0, max=1,
                                             min_exclusive=True), Column("ok", kind="boolean")]


def test_read_csv_converts_units_and_skips_comments(tmp_path):
    p = tmp_path / "g.csv"
    p.write_text("# SYNTHETIC note\ngrain,mass [mg],ok\nA,35,yes\nB,40,0\n")
    t = read_table(p, COLS)
    assert list(t["mass"]) == pytest.approx([35e-6, 40e-6])
    assert list(t["ok"]) == [True, False]
    assert list(t.index) == [3, 4]


def test_csv_error_names_file_row_column_value(tmp_path):
    p = tmp_path / "g.csv"
    p.write_text("grain,mass [g],ok\nA,0.035,1\nB,abc,1\n")
    with pytest.raises(LabDataError) as err:
        read_table(p, COLS)
    msg = str(err.value)
    assert "g.csv" in msg and "row 3" in msg and "'mass'" in msg and "'abc'" in msg and "(0, 1] g" in msg


def test_range_is_checked_in_the_columns_unit(tmp_path):
    p = tmp_path / "g.csv"
    p.write_text("grain,mass [kg],ok\nA,2,1\n")
    with pytest.raises(LabDataError, match=r"out of range.*allowed: a number in \(0, 1\] g"):
        read_table(p, COLS)


def test_missing_column_and_header_unit(tmp_path):
    p = tmp_path / "g.csv"
    p.write_text("grain,ok\nA,1\n")
    with pytest.raises(LabDataError, match="missing column 'mass'"):
        read_table(p, COLS)
    q = tmp_path / "h.csv"
    q.write_text("grain,mass,ok\nA,0.03,1\n")
    assert read_table(q, COLS)["mass"].iloc[0] == pytest.approx(0.03e-3)   # bare header: default unit g


def test_read_xlsx_with_row_numbers(tmp_path):
    from openpyxl import Workbook

    wb = Workbook()
    ws = wb.active
    ws.append(["# exported"])
    ws.append(["grain", "mass [g]", "ok"])
    ws.append(["A", 0.035, 1])
    ws.append(["B", -1, 1])
    p = tmp_path / "g.xlsx"
    wb.save(p)
    with pytest.raises(LabDataError, match=r"g.xlsx, row 4, column 'mass'.*-1"):
        read_table(p, COLS)
